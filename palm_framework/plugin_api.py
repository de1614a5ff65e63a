"""The plugin-API version a plugin may require, checked when the plugin is registered.

A plugin module (or the object its entry point names) says which API it is written against
with an attribute ``PALM_PLUGIN_API = (1, 0)`` (a ``"1.0"`` string is accepted too).  It
loads when the major numbers are equal and the framework's minor is at least the plugin's:
minors only add, majors change what plugins rely on.  A plugin without the attribute loads
as before.  A refused plugin becomes a :class:`~palm_framework.plugins.PluginProblem` that
says which version it needs and which one is installed, so the fix is plain.
"""

from __future__ import annotations

from typing import Any

from palm_framework import PLUGIN_API, __version__

#: The attribute a plugin sets to the plugin API it needs.
REQUIRES_ATTRIBUTE = "PALM_PLUGIN_API"


def parse_api(value: Any) -> tuple[int, int]:
    """``(1, 0)``, ``[1, 0]``, ``(1,)``, ``"1.0"`` or ``"1"`` as ``(major, minor)``;
    :class:`ValueError` for anything else."""
    parts: list[Any]
    if isinstance(value, str):
        parts = value.strip().split(".")
    elif isinstance(value, tuple | list):
        parts = list(value)
    else:
        raise ValueError(f"expected (major, minor) or 'major.minor', got {value!r}")
    if not 1 <= len(parts) <= 2:
        raise ValueError(f"expected (major, minor) or 'major.minor', got {value!r}")
    numbers = []
    for part in parts:
        if isinstance(part, bool):
            raise ValueError(f"expected whole numbers, got {value!r}")
        try:
            number = int(part)
        except (TypeError, ValueError):
            raise ValueError(f"expected whole numbers, got {value!r}") from None
        if number < 0:
            raise ValueError(f"expected numbers of at least 0, got {value!r}")
        numbers.append(number)
    return numbers[0], numbers[1] if len(numbers) > 1 else 0


def api_text(api: tuple[int, int]) -> str:
    return f"{api[0]}.{api[1]}"


def api_problem(plugin: object, provided: tuple[int, int] = PLUGIN_API) -> str | None:
    """Why ``plugin`` cannot load under the ``provided`` API, or None when it can."""
    try:
        required = getattr(plugin, REQUIRES_ATTRIBUTE, None)
    except Exception:  # a module's __getattr__ that raises: treat as undeclared
        return None
    if required is None:
        return None
    try:
        needed = parse_api(required)
    except ValueError as err:
        return f"{REQUIRES_ATTRIBUTE} = {required!r} is not a version: {err}"
    have = f"palm-framework {__version__} provides plugin API {api_text(provided)}"
    if needed[0] > provided[0] or (needed[0] == provided[0] and needed[1] > provided[1]):
        return (
            f"requires plugin API {api_text(needed)}, but {have}; upgrade palm-framework "
            "(pip install -U palm-framework) or install an older release of this plugin"
        )
    if needed[0] < provided[0]:
        return (
            f"was written for plugin API {api_text(needed)}, and {have}, whose major version "
            f"changed what plugins rely on; install a release of this plugin for "
            f"{provided[0]}.x (see CHANGELOG.md), or an older palm-framework"
        )
    return None
