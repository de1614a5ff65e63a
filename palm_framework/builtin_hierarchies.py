"""Registers the hierarchy files shipped with palm-framework (the top-level hierarchies/).

A wheel installs that folder as the data package ``palm_framework.hierarchies_data``; in a
source checkout (an editable install) the folder is read where it stands.
"""

from __future__ import annotations

from importlib.resources import files
from importlib.resources.abc import Traversable
from pathlib import Path

from palm_framework.hookspecs import Register, hookimpl

SOURCE_FOLDER = Path(__file__).resolve().parent.parent / "hierarchies"


def hierarchy_folder() -> Traversable:
    try:
        return files("palm_framework.hierarchies_data")
    except ModuleNotFoundError:
        return SOURCE_FOLDER


@hookimpl
def register_hierarchies(register: Register) -> None:
    for entry in sorted(hierarchy_folder().iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".json"):
            register(entry.name.removesuffix(".json"), entry)
