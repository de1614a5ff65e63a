"""Baseline agents to set beside PALM: flat Q-learning and R-MAXQ (Jong & Stone 2008).

Each is an agent kind registered through the ``register_agents`` hook, as a plugin's kind
would be (:class:`~palm_framework.protocols.AgentKind`): it declares its entry's settings
(``params`` under ``Settings``), whether it reads a hierarchy, and builds its agents for the
runner, which runs them through the one episode loop of :mod:`palm_framework.agent.episode`.
"""

from __future__ import annotations

from palm_framework.baselines.qlearning import QLearningAgent, QLearningSettings, QLearningSpec
from palm_framework.baselines.rmaxq import RMaxQAgent, RMaxQSettings, RMaxQSpec, resolved_settings

__all__ = [
    "QLearningAgent",
    "QLearningSettings",
    "QLearningSpec",
    "RMaxQAgent",
    "RMaxQSettings",
    "RMaxQSpec",
    "resolved_settings",
]
