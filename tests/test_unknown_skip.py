"""No replan where every action is unknown (issue 14): value iteration installs the one-state
plan without a sweep, and agents act exactly as with the sweep."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from palm_framework.abstract_space import AbstractSpace, Ending
from palm_framework.agent.palm import PalmAgent
from palm_framework.domains.cleanup import CleanupDomain, CleanupOptions
from palm_framework.domains.taxi import TaxiDomain, TaxiOptions
from palm_framework.hierarchy.loader import load_hierarchy
from palm_framework.learners.rmax import RMax, RMaxSettings
from palm_framework.planners import value_iteration
from palm_framework.planners.value_iteration import ValueIteration, ValueIterationSettings
from palm_framework.plugins import default_registry
from palm_framework.protocols import LearnerContext, PseudoRewards

HIERARCHIES = Path(__file__).resolve().parents[1] / "hierarchies"
REGISTRY = default_registry()


def test_a_state_of_unknown_actions_is_planned_without_a_sweep() -> None:
    space = AbstractSpace()
    learner = RMax(
        RMaxSettings(m=1),
        LearnerContext(space, 0.9, PseudoRewards(), np.random.default_rng(0)),
    )
    a, b = space.action_id("a"), space.action_id("b")
    s0 = space.observe("s0", Ending.RUNNING, (a, b))
    s1 = space.observe("s1", Ending.RUNNING, (a, b))
    planner = ValueIteration(ValueIterationSettings(), np.random.default_rng(1))
    choice = planner.plan(learner.model, s0)
    assert choice in (a, b)
    report = planner.last_report
    assert (report.states, report.sweeps, report.cached) == (1, 0, False)
    assert planner.plan(learner.model, s0) == choice  # kept for the version
    assert planner.last_report.cached
    learner.update(s0, a, s1, 0.0, 1)  # s0's action a now known: s0 needs a real plan
    planner.plan(learner.model, s0)
    assert planner.last_report.sweeps > 0


def run(name: str, task, count: int, skip: bool, monkeypatch) -> list[tuple]:
    with monkeypatch.context() as patch:
        if not skip:
            patch.setattr(value_iteration, "_imagined_only", lambda model, state: None)
        agent = PalmAgent(load_hierarchy(HIERARCHIES / f"{name}.json", REGISTRY), task, REGISTRY, 3)
        env = np.random.default_rng(5)
        results = [agent.run_episode(env) for _ in range(count)]
    return [(r.steps, r.reward, r.decisions, r.reached_goal) for r in results]


@pytest.mark.parametrize(
    ("name", "task", "count"),
    [
        (
            "taxi-expert",
            TaxiDomain().sample_task(
                TaxiOptions(layout="classic", fickle_probability=0.05), np.random.default_rng(0)
            ),
            60,
        ),
        (
            "cleanup-expert",
            CleanupDomain().sample_task(CleanupOptions(), np.random.default_rng(1)),
            15,
        ),
    ],
    ids=["fickle-et", "cleanup-ec"],
)
def test_the_same_episodes_with_and_without_the_skip(name, task, count, monkeypatch) -> None:
    skipped = []
    original = ValueIteration._plan_alone

    def counting(self, *args):
        skipped.append(1)
        return original(self, *args)

    monkeypatch.setattr(ValueIteration, "_plan_alone", counting)
    with_skip = run(name, task, count, True, monkeypatch)
    assert len(skipped) > 50
    assert run(name, task, count, False, monkeypatch) == with_skip
