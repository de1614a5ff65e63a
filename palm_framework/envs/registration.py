"""The ``palm/...`` ids: each built-in preset's domain and options, registered with Gymnasium.

Gymnasium 1.x finds no environments through package entry points, so the ids are registered
when :mod:`palm_framework.envs` is imported (``gymnasium.make("palm_framework.envs:palm/
Taxi-v0")`` imports it for you); :func:`register_envs` does it again if the registry was
cleared.  Options given to ``gymnasium.make`` override the id's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

ENTRY_POINT = "palm_framework.envs.env:PalmEnv"
NAMESPACE = "palm"


@dataclass(frozen=True)
class EnvId:
    """One registered id: the domain, its options, and the preset it mirrors."""

    id: str
    domain: str
    options: dict[str, Any] = field(default_factory=dict)
    #: the experiment preset with the same domain and options (None: no such preset)
    preset: str | None = None
    doc: str = ""


_FICKLE = {"fickle_probability": 0.05, "fickle_mode": "per_step"}
_TWO_ROOMS = {"layout": "two_rooms", "width": 5, "height": 5, "blocks": 2}

ENV_IDS: tuple[EnvId, ...] = (
    EnvId("palm/Taxi-v0", "taxi", {"layout": "classic"}, "taxi-classic", "Dietterich's 5 x 5"),
    EnvId("palm/TaxiSmall-v0", "taxi", {"layout": "small"}, "taxi-small", "a 1 x 5 corridor"),
    EnvId(
        "palm/TaxiMedium-v0",
        "taxi",
        {"layout": "medium"},
        None,
        "4 x 4, the passenger's trip drawn at every reset",
    ),
    EnvId("palm/TaxiLarge-v0", "taxi", {"layout": "large"}, "taxi-large", "20 x 20"),
    EnvId(
        "palm/TaxiFickle-v0",
        "taxi",
        {"layout": "classic", **_FICKLE},
        "taxi-classic-fickle",
        "classic; a riding passenger changes its goal with probability 0.05 a move",
    ),
    EnvId(
        "palm/Taxi2Fickle-v0",
        "taxi",
        {"layout": "classic", "passengers": 2, **_FICKLE},
        "taxi-classic-2-fickle",
        "classic, two fickle passengers",
    ),
    EnvId(
        "palm/TaxiFuel-v0",
        "taxi-fuel",
        {"layout": "classic", "fuel": 14, "fuel_start": 8},
        "taxi-fuel",
        "classic with a tank of 14 (8 at the start); an empty tank is a failure",
    ),
    EnvId(
        "palm/Cleanup-v0",
        "cleanup",
        {"layout": "three_rooms", "width": 7, "height": 5, "blocks": 1, "targets": 1},
        "cleanup-3rooms-7x5",
        "three rooms, 7 x 5, one target block",
    ),
    EnvId(
        "palm/Cleanup7x7-v0",
        "cleanup",
        {"layout": "three_rooms", "width": 7, "height": 7, "blocks": 1, "targets": 1},
        "cleanup-3rooms-7x7",
        "three rooms, 7 x 7, one target block",
    ),
    EnvId(
        "palm/CleanupTwoRooms-v0",
        "cleanup",
        {**_TWO_ROOMS, "targets": 1},
        "cleanup-2rooms-5x5-1target",
        "two rooms, 5 x 5, a target and a distractor",
    ),
    EnvId(
        "palm/CleanupTwoRooms2Targets-v0",
        "cleanup",
        {**_TWO_ROOMS, "targets": 2},
        "cleanup-2rooms-5x5-2targets",
        "two rooms, 5 x 5, two targets",
    ),
)

#: Any registered domain, a plugin's too: ``gymnasium.make(GENERIC_ID, domain="four_rooms")``.
GENERIC_ID = "palm/Domain-v0"


def register_envs() -> list[str]:
    """Register every ``palm/...`` id that Gymnasium's registry lacks; return all of them."""
    for env in ENV_IDS:
        if env.id not in gym.registry:
            gym.register(env.id, ENTRY_POINT, kwargs={"domain": env.domain, "options": env.options})
    if GENERIC_ID not in gym.registry:
        gym.register(GENERIC_ID, ENTRY_POINT)
    return [env.id for env in ENV_IDS] + [GENERIC_ID]
