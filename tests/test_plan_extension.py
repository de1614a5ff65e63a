"""A plan extended rather than re-solved (issue 14): under an unchanged model version, a
decision at a state outside a plan whose values are a bit-for-bit fixed point solves only
the new states, and agents choose exactly as when every root is solved again."""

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
from palm_framework.planners.value_iteration import ValueIteration, ValueIterationSettings
from palm_framework.plugins import default_registry
from palm_framework.protocols import LearnerContext, PseudoRewards

HIERARCHIES = Path(__file__).resolve().parents[1] / "hierarchies"
REGISTRY = default_registry()


def q_table(planner: ValueIteration, model) -> dict[int, list[tuple[int, float]]]:
    """Every planned state's (action, Q) pairs, in the cached plan."""
    entry = planner._models.get(model)
    return {
        s: list(zip(entry.actions[lo:hi], entry.qs[lo:hi], strict=True))
        for s, (lo, hi) in zip(entry.states, entry.bounds, strict=True)
        if hi
    }


def test_an_extended_plan_has_the_q_of_a_full_solve() -> None:
    space = AbstractSpace()
    learner = RMax(
        RMaxSettings(m=1), LearnerContext(space, 0.9, PseudoRewards(), np.random.default_rng(0))
    )
    a, b = space.action_id("a"), space.action_id("b")
    s = [space.observe(f"s{i}", Ending.RUNNING, (a, b)) for i in range(4)]
    for x, y in ((0, 1), (1, 1), (2, 3), (3, 1)):
        learner.update(s[x], a, s[y], -1.0, 1)  # s1 loops on itself, s3 leads to it
    learner.update(s[3], b, s[3], -0.5, 2)
    model = learner.model
    plans = {}
    for extend in (True, False):
        planner = ValueIteration(ValueIterationSettings(), np.random.default_rng(1))
        planner.extend = extend
        planner.plan(model, s[0])  # s0, s1
        while not planner._models.get(model).fixed:  # sweep until a fixed point bit for bit
            planner._models.get(model).roots = []
            planner.plan(model, s[0] if planner.last_report.cached else s[1])
            planner._models.get(model).version = None
            planner.plan(model, s[0])
        computed = planner.plans_computed
        planner.plan(model, s[2])  # s2, s3 new; s3 leads into the plan
        assert planner.plans_computed == computed + 1
        plans[extend] = (q_table(planner, model), planner.last_report.sweeps)
    assert plans[True] == plans[False]
    assert len(plans[True][0]) == 4


def run(name: str, task, count: int, extend: bool, monkeypatch) -> list[tuple]:
    chosen: list[int] = []
    with monkeypatch.context() as patch:
        original = ValueIteration.plan

        def recording(self, model, state):
            self.extend = extend
            action = original(self, model, state)
            chosen.append(action)
            return action

        patch.setattr(ValueIteration, "plan", recording)
        agent = PalmAgent(load_hierarchy(HIERARCHIES / f"{name}.json", REGISTRY), task, REGISTRY, 3)
        env = np.random.default_rng(5)
        results = [agent.run_episode(env) for _ in range(count)]
    return [(r.steps, r.reward, r.decisions, r.reached_goal) for r in results] + [chosen]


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
def test_the_same_choices_with_and_without_extending(name, task, count, monkeypatch) -> None:
    extended = []
    original = ValueIteration._extend

    def counting(self, *args):
        found = original(self, *args)
        if found is not None:
            extended.append(1)
        return found

    monkeypatch.setattr(ValueIteration, "_extend", counting)
    with_extension = run(name, task, count, True, monkeypatch)
    assert len(extended) > 50
    assert run(name, task, count, False, monkeypatch) == with_extension
