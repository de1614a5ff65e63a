"""The module the ``palm_example`` entry point names: every hook this plugin implements.

palm-framework registers this module with its pluggy plugin manager and calls each
``register_*`` hook with a ``register(name, obj)`` callback.
"""

from __future__ import annotations

from importlib.resources import files
from importlib.resources.abc import Traversable

from palm_framework.hookspecs import Register, hookimpl

from palm_example.four_rooms import register_domains
from palm_example.policy_iteration import register_planners
from palm_example.sarsa import register_agents

__all__ = [
    "hierarchy_files",
    "register_agents",
    "register_domains",
    "register_hierarchies",
    "register_planners",
]

#: The plugin API this plugin is written against: palm-framework refuses to load it, with a
#: message saying so, if its own API is older (or of another major version).
PALM_PLUGIN_API = (1, 0)


def hierarchy_files() -> list[Traversable]:
    """The hierarchy files shipped in the package's ``hierarchies/`` folder."""
    folder = files("palm_example") / "hierarchies"
    return sorted((e for e in folder.iterdir() if e.name.endswith(".json")), key=lambda e: e.name)


@hookimpl
def register_hierarchies(register: Register) -> None:
    """Register each shipped hierarchy under its file name without ``.json``."""
    for entry in hierarchy_files():
        register(entry.name.removesuffix(".json"), entry)
