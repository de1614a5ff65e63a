"""Segments of demonstrations as Phase 1 merges them: episodes, instances, object roles."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from palm_framework.discovery.cat import Trajectory
from palm_framework.discovery.decompose import Segment
from palm_framework.discovery.goals import Static
from palm_framework.discovery.variables import GroundVar, Vocabulary
from palm_framework.state import State

Role = tuple[str, int | None]
"""``(class, n)``: the n-th object of a class in a goal; ``(class, None)`` a singleton."""


@dataclass
class Episode:
    """One demonstration as Phase 1 reads it."""

    index: int
    traj: Trajectory
    static: Static
    root: Segment


@dataclass
class Instance:
    """A segment with the roles its goal gives to objects."""

    episode: Episode
    segment: Segment
    roles: dict[Role, str]  # role -> object


def roles_of(goal: Mapping[GroundVar, Any], state: State, vocab: Vocabulary) -> dict[Role, str]:
    """Roles of the objects a goal speaks of, numbered per class in goal order."""
    roles: dict[Role, str] = {}
    counts: dict[str, int] = {}
    for obj, _ in sorted(goal):
        cls = state.layout.object_class[obj]
        if cls in vocab.singletons:
            roles.setdefault((cls, None), obj)
        elif obj not in roles.values():
            roles[(cls, counts.get(cls, 0))] = obj
            counts[cls] = counts.get(cls, 0) + 1
    return roles


def signature(
    goal: Mapping[GroundVar, Any], roles: Mapping[Role, str]
) -> frozenset[tuple[Role, str]]:
    by_object = {obj: role for role, obj in roles.items()}
    return frozenset((by_object[obj], attr) for obj, attr in goal)
