"""``check_planner``: does a planner choose applicable actions, reproducibly, on any model?

It plans on small explicit models (:func:`~palm_framework.testing.fake_model`): a chain with
stochastic, multi-time outcomes and an imagined state; a state whose every action is
unknown (R-MAX's optimism: each leads to the imagined state); states whose every action
ends in a terminal state; ties that only the planner's generator can break; and a model
that changes (a new version without the action the planner chose).
"""

from __future__ import annotations

import functools
import numbers
from typing import Any

import numpy as np
from pydantic import BaseModel

from palm_framework.protocols import IMAGINED
from palm_framework.testing.fake_model import FakeModel, fake_model
from palm_framework.testing.report import CheckReport, Collector, check_settings, raised


def sample_models() -> dict[str, FakeModel]:
    """The models planners are checked on, by what each is about."""
    return {
        "a chain with stochastic multi-time outcomes": fake_model(
            {
                0: {0: [(0.8, 1, -1.0, 1), (0.2, 0, -1.0, 1)], 1: [(1.0, 2, -3.0, 3)]},
                1: {0: [(0.5, 2, -1.0, 2), (0.5, IMAGINED, 2.0, 1)], 1: [(1.0, 0, 0.0, 1)]},
                2: {0: [(1.0, 3, 10.0, 1)], 2: [(0.6, 1, -0.5, 1), (0.4, 2, -0.5, 4)]},
            },
            terminal=[3],
        ),
        "every action unknown (leads to the imagined state)": fake_model(
            {0: {a: [(1.0, IMAGINED, 10.0, 1)] for a in range(4)}}
        ),
        "every action ends in a terminal state (actions 3, 5, 7)": fake_model(
            {
                0: {
                    3: [(1.0, 1, 10.0, 1)],
                    5: [(1.0, 2, -10.0, 1)],
                    7: [(0.5, 1, 10.0, 1), (0.5, 2, -10.0, 1)],
                },
            },
            terminal=[1, 2],
        ),
        "ties between equal actions": fake_model(
            {s: {a: [(1.0, (s + 1) % 3, -1.0, 1)] for a in range(3)} for s in range(3)}
        ),
    }


def check_planner(
    planner: Any,
    settings: BaseModel | dict[str, Any] | None = None,
    *,
    seed: int = 0,
    name: str | None = None,
) -> CheckReport:
    """Check a planner class (built as ``Cls(settings, rng)``) with ``settings`` (default:
    its ``Settings()``).  Returns a :class:`CheckReport` listing every problem."""
    label = name or getattr(planner, "__name__", type(planner).__name__)
    out = Collector("planner", str(label))
    parsed: list[BaseModel] = []
    out.run(
        "Settings is a pydantic model and the settings validate",
        lambda p: check_settings(planner, settings, parsed, p, "planner"),
    )
    if not parsed:
        return out.report

    def build(rng_seed: int = seed) -> Any:
        return planner(parsed[0], np.random.default_rng(rng_seed))

    if not out.run("builds as Cls(settings, rng) and has plan()", lambda p: _builds(build, p)):
        return out.report
    for about, model in sample_models().items():
        out.run(
            f"returns an applicable action: {about}",
            functools.partial(_applicable_of, build, model),
        )
    out.run("is deterministic under a seed", lambda p: _deterministic(build, p))
    out.run("plans on the new version when the model changes", lambda p: _replans(build(), p))
    return out.report


def _builds(build: Any, problems: list[str]) -> None:
    try:
        made = build()
    except Exception as exc:
        problems.append(f"Cls(settings, rng) raised {raised(exc)}")
        return
    if not callable(getattr(made, "plan", None)):
        problems.append("the planner has no plan(model, state) method")


def _applicable_of(build: Any, model: FakeModel, problems: list[str]) -> None:
    _applicable(build(), model, problems)


def _live(model: FakeModel) -> list[int]:
    return [s for s in model.states() if not model.is_terminal(s) and model.actions(s)]


def _applicable(planner: Any, model: FakeModel, problems: list[str]) -> None:
    for state in _live(model):
        problem = _choice_problem(planner, model, state)
        if problem:
            problems.append(problem)


def _choice_problem(planner: Any, model: FakeModel, state: int) -> str | None:
    try:
        action = planner.plan(model, state)
    except Exception as exc:
        return f"plan(model, {state}) raised {raised(exc)}"
    actions = list(model.actions(state))
    if not isinstance(action, numbers.Integral) or isinstance(action, bool):
        return f"plan(model, {state}) returned {action!r}, not an action id (an int)"
    if action not in actions:
        return (
            f"plan(model, {state}) returned action {action}, which is not applicable there "
            f"(model.actions({state}) = {actions}); choose among model.actions(state) only"
        )
    return None


def _deterministic(build: Any, problems: list[str]) -> None:
    runs = []
    for _ in range(2):
        planner = build()
        chosen = []
        for model in sample_models().values():
            for state in _live(model) * 3:
                chosen.append(planner.plan(model, state))
        runs.append(chosen)
    if runs[0] != runs[1]:
        problems.append(
            "two planners built with generators seeded alike chose different actions on the "
            "same models; draw every random choice (ties, rollouts) from the rng given to "
            "the constructor"
        )


def _replans(planner: Any, problems: list[str]) -> None:
    model = fake_model({0: {a: [(1.0, 1, 1.0 + a, 1)] for a in range(3)}}, terminal=[1])
    first = planner.plan(model, 0)
    if first not in model.actions(0):
        return  # reported by the applicability checks
    model.remove_action(0, int(first))
    model.set_outcomes(0, 5, [(1.0, 1, 0.0, 1)])
    problem = _choice_problem(planner, model, 0)
    if problem:
        problems.append(
            f"after the model changed (version 0 -> {model.version}: action {first} removed, "
            f"action 5 added) {problem}; a plan cached per model must be dropped when "
            "model.version changes"
        )


__all__ = ["check_planner", "sample_models"]
