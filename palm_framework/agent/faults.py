"""Messages for a plugin that breaks its contract in the middle of an episode.

A planner that raises, or answers with an action its subtask does not offer, stops the
run with a :class:`~palm_framework.errors.PluginFault` that names the planner, the
subtask and the state, each feature by name; the runner adds the agent and trial.
"""

from __future__ import annotations

from typing import Any

from palm_framework.errors import PluginFault
from palm_framework.state import State


def named_state(state: State) -> str:
    """``taxi.x=1, taxi.y=2, p0.in_taxi=False``: every feature of ``state`` by name."""
    try:
        parts = [
            f"{obj}.{attr}={value!r}"
            for obj, attrs in state.as_dict().items()
            for attr, value in attrs.items()
        ]
    except Exception:  # not a State of a layout: show it as it is
        return repr(state)
    return ", ".join(parts) or "(no features)"


def planner_fault(node: Any, state: State, what: str) -> PluginFault:
    """The fault of ``node``'s planner, which ``what`` (e.g. "raised ValueError: ...")."""
    planner = node.spec.planner.name
    return PluginFault(
        f"planner {planner!r} of subtask {node.label} {what}, at state {named_state(state)}; "
        f"the subtask's abstract state was {node.abstract(state)!r}"
    )
