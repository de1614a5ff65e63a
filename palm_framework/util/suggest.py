"""The "did you mean" guesses of every error message, so they agree everywhere.

Two strengths: :func:`closest` is difflib's single close match (field names, expression
names, subtasks: the caller usually lists the known names too); :func:`likeliest` also
accepts other case, prefixes, initials ('vi' for value_iteration) and substrings, for plugin
names that a user types from memory.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["closest", "likeliest", "suggest"]


def closest(name: str, known: Iterable[str]) -> str | None:
    """The known name closest to ``name`` (difflib's default cutoff), or None."""
    close = difflib.get_close_matches(name, list(known), n=1)
    return close[0] if close else None


def suggest(name: str, known: Iterable[str]) -> str:
    """``; did you mean 'x'?`` for the known name closest to ``name``, or nothing."""
    guess = closest(name, known)
    return f"; did you mean {guess!r}?" if guess is not None else ""


def likeliest(name: str, known: Iterable[str]) -> str | None:
    """The likeliest intended name: difflib first (ignoring case), then prefixes and
    initials ('vi'), then substrings."""
    names = list(known)
    if not names:
        return None
    lowered = {k.lower(): k for k in names}
    close = difflib.get_close_matches(name.lower(), list(lowered), n=1, cutoff=0.6)
    if close:
        return lowered[close[0]]
    low = name.lower()
    if not low:
        return None
    for candidate in sorted(names):
        words = [w for w in candidate.lower().replace("-", "_").split("_") if w]
        initials = "".join(w[0] for w in words)
        if low == initials or candidate.lower().startswith(low):
            return candidate
    for candidate in sorted(names):
        if low in candidate.lower():
            return candidate
    return None
