"""Abstract state and child keys as JSON, and back.

In memory keys are tuples of feature values (strings, numbers, booleans, None and nested
tuples); JSON has only lists, so lists are read back as tuples.  No key holds a list.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any


def key_to_json(key: Any) -> Any:
    """Tuples become lists, recursively; scalars stay."""
    if isinstance(key, tuple):
        return [key_to_json(part) for part in key]
    if key is None or isinstance(key, bool | int | float | str):
        return key
    raise TypeError(f"a model key holds {type(key).__name__} {key!r}, which JSON cannot hold")


def key_from_json(value: Any) -> Hashable:
    """Lists become tuples, recursively (the inverse of :func:`key_to_json`)."""
    if isinstance(value, list):
        return tuple(key_from_json(part) for part in value)
    return value
