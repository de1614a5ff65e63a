"""The value bound of R-MAX's model and value iteration's ``skip_dominated`` setting.

``skip_dominated`` takes an action without solving where an action leading surely to the
imagined state beats every other whatever the values.  The claim is checked against full
solves: at every state where it fires, a solve ties exactly the actions it draws among.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from mdp_fixtures import TableModel, grid_learning

from palm_framework.abstract_space import AbstractSpace, Ending
from palm_framework.experiments.config import load_experiment
from palm_framework.experiments.runner import make_agent, trial_task
from palm_framework.learners.rmax import RMax, RMaxSettings
from palm_framework.planners.value_iteration import (
    ValueIteration,
    ValueIterationSettings,
    _imagined_winners,
)
from palm_framework.plugins import default_registry
from palm_framework.protocols import (
    IMAGINED,
    BoundsValues,
    LearnerContext,
    Outcome,
    PseudoRewards,
    pair_value_bound,
)
from palm_framework.util.ties import TIE_TOLERANCE

ROOT = Path(__file__).resolve().parent.parent


def test_pair_value_bound_known_answers() -> None:
    gamma = 0.9
    # a step worth 1 back to a real state: H = 1 / (1 - 0.9) = 10
    assert pair_value_bound([Outcome(1.0, 3, 1.0, 1)], gamma) == pytest.approx(10.0)
    # half the time the goal (10, ends), else a real state two steps on at no reward
    assert pair_value_bound(
        [Outcome(0.5, IMAGINED, 10.0, 1), Outcome(0.5, 4, 0.0, 2)], gamma
    ) == pytest.approx(5.0 / (1 - 0.5 * 0.81))
    assert pair_value_bound([Outcome(1.0, 3, -1.0, 1)], gamma) == 0.0  # costs bound nothing
    assert pair_value_bound([Outcome(1.0, 3, 1.0, 1)], 1.0) == math.inf


@pytest.mark.parametrize(("seed", "step_reward"), [(0, -1.0), (1, 0.0), (2, 0.4)])
def test_rmax_value_bound_caps_every_solved_value(seed: int, step_reward: float) -> None:
    vi = ValueIteration(ValueIterationSettings(max_delta=1e-10), np.random.default_rng(0))
    checked = 0
    for i, (model, s) in enumerate(
        grid_learning(seed, 5, 2500, 2, "doubling", "rmax", step_reward)
    ):
        assert isinstance(model, BoundsValues)
        if i % 50:
            continue
        _, values, _ = vi.solve(model, s)
        assert values.max() <= model.value_bound() + 1e-9
        checked += 1
    assert checked == 50
    # a positive step reward lifts the bound above vmax (10): 0.4 / (1 - 0.95) = 8, and the
    # goal's 10 is paid once, so the bound is what the learned pairs say
    assert model.value_bound() >= 10.0


@pytest.mark.parametrize(("seed", "step_reward"), [(3, -1.0), (4, 0.0), (5, 0.4), (6, 0.8)])
def test_where_it_skips_a_solve_ties_exactly_its_actions(seed: int, step_reward: float) -> None:
    vi = ValueIteration(ValueIterationSettings(max_delta=1e-10), np.random.default_rng(0))
    fired = declined = 0
    for model, s in grid_learning(seed, 6, 3000, 3, "never", "rmax", step_reward):
        winners = _imagined_winners(model, s, model.value_bound())
        _, _, q = vi.solve(model, s)
        best = max(q[s].values())
        tied = tuple(a for a, v in q[s].items() if v >= best - TIE_TOLERANCE)
        if winners is None:
            declined += 1
        else:
            fired += 1
            assert winners == tied
    assert fired > 150 and declined > 100  # both cases met often


def test_it_declines_where_a_known_pair_ties_the_imagined_reward() -> None:
    # action 0 is unknown (vmax 10 to the imagined state); action 1 surely reaches the goal
    # with 10: both are worth 10, so the known one must be in the draw: a solve decides
    unknown = [Outcome(1.0, IMAGINED, 10.0, 1)]
    model = TableModel({0: {0: unknown, 1: [Outcome(1.0, 1, 10.0, 1)]}}, terminal=[1], gamma=0.9)
    assert _imagined_winners(model, 0, 10.0) is None
    # with a step to a real state worth at most 10, 9 < 10: the unknown action wins alone
    model = TableModel({0: {0: unknown, 1: [Outcome(1.0, 2, 0.0, 1)]}, 2: {0: unknown}}, gamma=0.9)
    assert _imagined_winners(model, 0, 10.0) == (0,)
    # ...unless the bound allows the real state more than 10 / 0.9
    assert _imagined_winners(model, 0, 11.2) is None


def _agent(tmp_path: Path, path: Path, label: str, trial: int, skip: bool):  # type: ignore[no-untyped-def]
    """The agent ``label`` of the experiment at ``path`` for ``trial``, with value
    iteration's skip_dominated on or off everywhere it plans (and its environment's rng)."""
    spec = json.loads(path.read_text())
    spec.pop("$schema", None)
    spec["agents"] = [a for a in spec["agents"] if a["label"] == label]
    planner = {"name": "value_iteration", "params": {"skip_dominated": skip}}
    spec["agents"][0]["overrides"] = {"defaults": {"planner": planner}}
    written = tmp_path / f"{label}-skip-{skip}.json"
    written.write_text(json.dumps(spec))
    registry = default_registry()
    experiment = load_experiment(str(written), registry)
    task = trial_task(experiment, trial)
    return make_agent(experiment, experiment.agents[0], task, trial, registry)


def _cleanup_run(tmp_path: Path, skip: bool, episodes: int) -> tuple[list[int], int, int]:
    """Trial 0 of Cleanup 7 x 5 with PALM-EC, skip_dominated on or off: steps per episode,
    plans computed and decisions skipped."""
    path = ROOT / "experiments/scaling/scaling-cleanup-7x5.json"
    agent, rng = _agent(tmp_path, path, "palm-ec", 0, skip)
    steps = [agent.run_episode(rng).steps for _ in range(episodes)]
    planners = [m.planner for m in agent.models.values()]
    return steps, sum(p.plans_computed for p in planners), sum(p.plans_skipped for p in planners)


def test_an_agent_with_it_skips_most_early_solves_reproducibly(tmp_path: Path) -> None:
    steps, computed, skipped = _cleanup_run(tmp_path, True, 12)
    assert (steps, computed, skipped) == _cleanup_run(tmp_path, True, 12)  # same seed, same run
    _, computed_off, skipped_off = _cleanup_run(tmp_path, False, 12)
    assert skipped_off == 0 and skipped > computed
    assert computed < computed_off / 3


class _Bounded(TableModel):
    """A table model that declares a value bound (``BoundsValues``)."""

    def value_bound(self) -> float:
        return 10.0


def test_a_draw_is_kept_as_a_solves_plan_would_keep_it() -> None:
    # states 0 and 1 each have three unknown actions (10 to the imagined state): dominated
    unknown = [Outcome(1.0, IMAGINED, 10.0, 1)]
    table = {s: {a: unknown for a in range(3)} for s in (0, 1)}
    model = _Bounded(table, gamma=0.9)
    vi = ValueIteration(ValueIterationSettings(skip_dominated=True), np.random.default_rng(0))
    first = vi.plan(model, 0)
    assert (vi.plans_skipped, vi.plans_reused, vi.plans_computed) == (1, 0, 0)
    assert vi.plan(model, 0) == first and vi.plans_reused == 1  # the same state: kept
    vi.plan(model, 1)  # another state: a solve there would have drawn every choice afresh
    vi.plan(model, 0)
    assert (vi.plans_skipped, vi.plans_reused) == (3, 1)
    vi.plan(model, 0)
    assert (vi.plans_skipped, vi.plans_reused) == (3, 2)
    # a new version of a model without a change log may have changed state 0: drawn again
    model.set_outcomes(1, 0, [Outcome(1.0, 0, 0.0, 1)])
    vi.plan(model, 0)
    assert (vi.plans_skipped, vi.plans_reused) == (4, 2)


def test_a_change_elsewhere_keeps_the_draw_under_a_change_log() -> None:
    space = AbstractSpace()
    acts = [space.action_id(a) for a in "abc"]
    s0, s1 = (space.observe(k, Ending.RUNNING, acts) for k in ("s0", "s1"))
    context = LearnerContext(space, 0.9, PseudoRewards(), np.random.default_rng(0))
    learner = RMax(RMaxSettings(m=2), context)
    vi = ValueIteration(ValueIterationSettings(skip_dominated=True), np.random.default_rng(3))
    drawn = vi.plan(learner.model, s0)
    version = learner.model.version
    for _ in range(2):  # s1's pair (s1, a) becomes known: a new version, logged at s1 only
        learner.update(s1, acts[0], s1, 0.0, 1)
    assert learner.model.version != version
    assert vi.plan(learner.model, s0) == drawn
    assert (vi.plans_skipped, vi.plans_reused) == (1, 1)
    for _ in range(2):  # now s0 itself changes: drawn anew
        learner.update(s0, acts[0], s1, 0.0, 1)
    vi.plan(learner.model, s0)
    assert vi.plans_skipped == 2


SLOW = pytest.mark.skipif(
    not os.environ.get("PALM_SLOW"), reason="slow: set PALM_SLOW=1 to check it on real runs"
)


@SLOW
@pytest.mark.parametrize(
    ("file", "label", "trials", "episodes"),
    [
        ("baseline-b-taxi-fickle.json", "palm-et", 3, 60),
        ("cleanup-b-3rooms-7x7.json", "palm-ec", 1, 30),
    ],
)
def test_on_real_runs_every_skipped_decision_ties_as_a_full_solve(
    file: str,
    label: str,
    trials: int,
    episodes: int,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # PALM_SLOW=1 python -m pytest -q tests/test_skip_dominated.py -k real_runs
    checker = ValueIteration(ValueIterationSettings(), np.random.default_rng(0))
    dominated = ValueIteration._dominated
    checked: list[int] = []

    def compared(self, model, entry, state):  # type: ignore[no-untyped-def]
        action = dominated(self, model, entry, state)
        if action is not None:
            _, _, q = checker.solve(model, state)
            best = max(q[state].values())
            tied = tuple(a for a, v in q[state].items() if v >= best - TIE_TOLERANCE)
            assert entry.winners[state] == tied and action in tied
            checked.append(state)
        return action

    monkeypatch.setattr(ValueIteration, "_dominated", compared)
    for trial in range(trials):
        agent, rng = _agent(tmp_path, ROOT / "experiments" / file, label, trial, True)
        for _ in range(episodes):
            agent.run_episode(rng)
    assert len(checked) > 1000
    print(f"{len(checked):,} skipped decisions tied as full solves")  # for the docs' figure
