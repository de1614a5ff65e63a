"""Baseline agents to set beside PALM: flat Q-learning and R-MAXQ (Jong & Stone 2008).

Every agent kind an experiment can name is built with the same arguments as
:class:`~palm_framework.agent.palm.PalmAgent`, ``(hierarchy, task, registry, seed, settings)``,
and runs episodes through :meth:`Agent.run_episode`, so the experiment runner treats all kinds
alike.  A baseline's settings are a pydantic model, set from the ``params`` of an agent in an
experiment file and validated when the file is loaded.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from pydantic import BaseModel

from palm_framework.agent.palm import EpisodeResult, StepObserver
from palm_framework.baselines.qlearning import QLearningAgent, QLearningSettings
from palm_framework.baselines.rmaxq import RMaxQAgent, RMaxQSettings, resolved_settings


class Agent(Protocol):
    """What the runner needs of an agent: episodes, and an optional per-step observer."""

    on_step: StepObserver | None

    def run_episode(self, env_rng: np.random.Generator) -> EpisodeResult: ...


#: Settings model per baseline kind (``palm`` agents take their settings from the hierarchy).
SETTINGS: dict[str, type[BaseModel]] = {
    "qlearning": QLearningSettings,
    "rmaxq": RMaxQSettings,
}
#: Whether a kind reads a hierarchy file.
USES_HIERARCHY: dict[str, bool] = {"palm": True, "qlearning": False, "rmaxq": True}
KINDS: tuple[str, ...] = tuple(USES_HIERARCHY)


def make_baseline(
    kind: str,
    hierarchy: Any,
    task: Any,
    registry: Any,
    seed: np.random.SeedSequence,
    settings: BaseModel,
    step_cap: int | None = None,
) -> Agent:
    """A fresh baseline agent of ``kind`` for one task."""
    if kind == "qlearning":
        return QLearningAgent(hierarchy, task, registry, seed, settings, step_cap=step_cap)  # type: ignore[arg-type]
    if kind == "rmaxq":
        return RMaxQAgent(hierarchy, task, registry, seed, settings, step_cap=step_cap)  # type: ignore[arg-type]
    raise ValueError(f"unknown baseline kind {kind!r}; known: {', '.join(SETTINGS)}")


__all__ = [
    "KINDS",
    "SETTINGS",
    "USES_HIERARCHY",
    "Agent",
    "QLearningAgent",
    "QLearningSettings",
    "RMaxQAgent",
    "RMaxQSettings",
    "make_baseline",
    "resolved_settings",
]
