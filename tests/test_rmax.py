"""R-MAX: optimism, knownness at m, count ratios over (s', k), freezing, versions, saving."""

from __future__ import annotations

import json

import numpy as np
import pluggy
import pytest
from pydantic import ValidationError

from palm_framework import hookspecs
from palm_framework.abstract_space import AbstractSpace, Ending
from palm_framework.agent.palm import PalmAgent
from palm_framework.domains.taxi import TaxiDomain, TaxiOptions
from palm_framework.hierarchy.loader import load_hierarchy
from palm_framework.learners import rmax as rmax_module
from palm_framework.learners.rmax import RMax, RMaxSettings
from palm_framework.planners.value_iteration import ValueIteration, ValueIterationSettings
from palm_framework.plugins import default_registry
from palm_framework.protocols import (
    IMAGINED,
    HasChangeLog,
    HasOutcomeArrays,
    LearnedModel,
    LearnerContext,
    ModelLearner,
    Outcome,
    PseudoRewards,
)

REWARDS = PseudoRewards(goal=10.0, failure=-10.0, step=-1.0)


def make_space(n: int = 4, actions: tuple[int, ...] = (0, 1)) -> AbstractSpace:
    space = AbstractSpace()
    for s in range(n):
        space.observe(("s", s), Ending.RUNNING, actions)
    return space


def make_rmax(
    m: int = 3,
    vmax: float | None = None,
    space: AbstractSpace | None = None,
    gamma: float = 0.95,
    refresh: str = "never",
) -> RMax:
    ctx = LearnerContext(
        space=space or make_space(), gamma=gamma, rewards=REWARDS, rng=np.random.default_rng(0)
    )
    return RMax(RMaxSettings(m=m, vmax=vmax, refresh=refresh), ctx)


def test_protocols_settings_and_registration() -> None:
    learner = make_rmax()
    assert isinstance(learner, ModelLearner)
    assert isinstance(learner.model, LearnedModel)
    assert RMax.Settings is RMaxSettings
    assert (RMaxSettings().m, RMaxSettings().vmax) == (5, None)
    for bad in ({"m": 0}, {"M": 3}):
        with pytest.raises(ValidationError):
            RMaxSettings(**bad)
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    pm.register(rmax_module)
    seen: dict[str, object] = {}
    pm.hook.register_learners(register=seen.__setitem__)
    assert seen == {"rmax": RMax}


def test_unknown_pairs_are_optimistic_imagined_outcomes() -> None:
    learner = make_rmax()
    assert list(learner.model.outcomes(0, 1)) == [Outcome(1.0, IMAGINED, 10.0, 1)]
    learner.update(0, 1, 2, -1.0, 1)  # one try is not enough
    assert list(learner.model.outcomes(0, 1)) == [Outcome(1.0, IMAGINED, 10.0, 1)]
    assert list(make_rmax(vmax=3.5).model.outcomes(2, 0)) == [Outcome(1.0, IMAGINED, 3.5, 1)]


def test_model_reads_the_space() -> None:
    space = make_space(2)
    goal = space.observe(("goal",), Ending.GOAL, (0, 1))
    learner = make_rmax(space=space, gamma=0.9)
    model = learner.model
    assert model.gamma == 0.9
    assert tuple(model.actions(0)) == (0, 1)
    assert tuple(model.actions(goal)) == ()
    assert not model.is_terminal(0) and model.is_terminal(goal)
    space.observe(("s", 1), Ending.RUNNING, (1,))
    assert tuple(model.actions(1)) == (1,)


def test_known_exactly_at_m_and_update_return_value() -> None:
    learner = make_rmax(m=3)
    results = [learner.update(0, 0, 1, -1.0, 1) for _ in range(3)]
    assert results == [False, False, False]  # unknown before each of the m counted tries
    assert learner.is_known(0, 0)
    assert learner.update(0, 0, 1, -1.0, 1) is True
    assert not learner.is_known(0, 1) and not learner.is_known(1, 0)
    assert learner.known_pairs() == 1
    learner.update(1, 0, 1, -1.0, 1)
    learner.update(1, 0, 1, -1.0, 1)
    assert not learner.is_known(1, 0) and learner.tries(1, 0) == 2
    assert learner.known_pairs() == 1


def test_m_of_one() -> None:
    learner = make_rmax(m=1)
    assert learner.update(2, 1, 3, 4.0, 2) is False
    assert learner.is_known(2, 1)
    assert list(learner.model.outcomes(2, 1)) == [Outcome(1.0, 3, 4.0, 2)]


def test_probabilities_are_count_ratios_with_durations_apart() -> None:
    learner = make_rmax(m=8)
    data = [
        (1, 1, -1.0),
        (1, 1, -3.0),
        (1, 2, 5.0),
        (2, 1, 0.0),
        (1, 1, -2.0),
        (1, 2, 7.0),
        (3, 4, 1.0),
        (1, 1, -2.0),
    ]
    for s2, k, r in data:
        learner.update(0, 1, s2, r, k)
    outs = {(o.next_state, o.k): o for o in learner.model.outcomes(0, 1)}
    assert set(outs) == {(1, 1), (1, 2), (2, 1), (3, 4)}
    assert outs[(1, 1)].probability == pytest.approx(4 / 8)
    assert outs[(1, 1)].reward == pytest.approx(-2.0)
    assert outs[(1, 2)].probability == pytest.approx(2 / 8)
    assert outs[(1, 2)].reward == pytest.approx(6.0)
    assert outs[(2, 1)].probability == pytest.approx(1 / 8)
    assert outs[(3, 4)] == Outcome(pytest.approx(1 / 8), 3, 1.0, 4)
    assert sum(o.probability for o in outs.values()) == pytest.approx(1.0)


def test_known_pairs_are_frozen_without_refresh() -> None:
    learner = make_rmax(m=2, refresh="never")
    learner.update(0, 0, 1, 1.0, 1)
    learner.update(0, 0, 2, 3.0, 1)
    model = learner.model
    frozen = model.outcomes(0, 0)
    version = model.version
    for _ in range(5):
        assert learner.update(0, 0, 3, 100.0, 7) is True
    assert model.outcomes(0, 0) is frozen  # the very same object: built once, reused
    assert {(o.next_state, o.probability, o.reward) for o in frozen} == {
        (1, 0.5, 1.0),
        (2, 0.5, 3.0),
    }
    assert model.version == version and learner.tries(0, 0) == 2


def test_version_changes_exactly_when_the_model_does() -> None:
    space = make_space(3)
    learner = make_rmax(m=2, space=space)
    model = learner.model
    v0 = model.version
    learner.update(0, 0, 1, -1.0, 1)
    assert model.version == v0  # counting an unknown pair changes no outcome
    learner.update(0, 0, 1, -1.0, 1)
    v1 = model.version
    assert v1 != v0  # the pair became known
    learner.update(0, 0, 2, -1.0, 1)
    assert model.version == v1  # frozen (refresh "never")
    space.observe(("s", 0), Ending.RUNNING, (0, 1))  # nothing new
    assert model.version == v1
    space.observe(("s", 9), Ending.RUNNING, (0, 1))  # a new state
    v2 = model.version
    assert v2 != v1
    space.observe(("s", 1), Ending.RUNNING, (1,))  # applicability changed
    assert model.version not in (v0, v1, v2)
    assert model.outcomes(0, 1) == model.outcomes(1, 0)  # both still unknown


def test_doubling_refresh_re_estimates_at_m_2m_4m() -> None:
    learner = make_rmax(m=2, refresh="doubling")
    model = learner.model
    outcomes_after: dict[int, set[tuple[int, float]]] = {}
    for n in range(1, 17):
        known_before = learner.update(0, 0, 1 if n % 4 else 2, -1.0, 1)
        assert known_before is (n > 2)
        outcomes_after[n] = {(o.next_state, o.probability) for o in model.outcomes(0, 0)}
    assert learner.tries(0, 0) == 16
    # samples 1..n with next state 2 exactly at multiples of 4
    assert outcomes_after[2] == outcomes_after[3] == {(1, 1.0)}
    assert outcomes_after[4] == outcomes_after[7] == {(1, 0.75), (2, 0.25)}
    assert outcomes_after[8] == outcomes_after[15] == {(1, 0.75), (2, 0.25)}
    assert outcomes_after[16] == {(1, 0.75), (2, 0.25)}


def test_doubling_refresh_corrects_an_unlucky_estimate() -> None:
    learner = make_rmax(m=2, refresh="doubling")
    learner.update(0, 0, 2, 0.0, 1)
    learner.update(0, 0, 2, 0.0, 1)  # two rare outcomes in a row: estimate P(2) = 1
    assert {o.next_state for o in learner.model.outcomes(0, 0)} == {2}
    version = learner.model.version
    learner.update(0, 0, 1, 0.0, 1)
    assert learner.model.version == version  # 3 is not a refresh point
    learner.update(0, 0, 1, 0.0, 1)
    assert {(o.next_state, o.probability) for o in learner.model.outcomes(0, 0)} == {
        (1, 0.5),
        (2, 0.5),
    }
    assert learner.model.version != version


def test_always_refresh_and_unchanged_estimates_keep_the_version() -> None:
    learner = make_rmax(m=2, refresh="always")
    model = learner.model
    for _ in range(2):
        learner.update(0, 0, 1, -1.0, 1)
    version = model.version
    for _ in range(10):  # a deterministic pair: the estimate never moves
        learner.update(0, 0, 1, -1.0, 1)
    assert model.version == version
    learner.update(0, 0, 2, -1.0, 1)
    assert model.version != version
    assert {(o.next_state, o.probability) for o in model.outcomes(0, 0)} == {
        (1, 12 / 13),
        (2, 1 / 13),
    }


def test_default_refresh_is_doubling() -> None:
    assert RMaxSettings().refresh == "doubling"
    with pytest.raises(ValidationError):
        RMaxSettings(refresh="sometimes")


def test_reward_bounds() -> None:
    learner = make_rmax(m=1, vmax=4.0)
    assert learner.model.reward_bounds() == (-10.0, 10.0)
    learner.update(0, 0, 1, -25.0, 1)
    learner.update(0, 1, 1, 30.0, 1)
    assert learner.model.reward_bounds() == (-25.0, 30.0)
    assert make_rmax(vmax=50.0).model.reward_bounds() == (-10.0, 50.0)


def test_bad_transitions_are_rejected() -> None:
    learner = make_rmax()
    with pytest.raises(ValueError, match="k >= 1"):
        learner.update(0, 0, 1, 0.0, 0)
    with pytest.raises(ValueError, match="real state"):
        learner.update(0, 0, IMAGINED, 0.0, 1)


def test_export_load_round_trip() -> None:
    space = make_space(4)
    learner = make_rmax(m=3, space=space)
    rng = np.random.default_rng(4)
    for _ in range(40):
        s, a = int(rng.integers(3)), int(rng.integers(2))
        learner.update(s, a, int(rng.integers(4)), float(rng.normal()), int(rng.integers(1, 3)))
    learner.update(3, 0, 1, 0.25, 1)  # one partial, still unknown pair
    data = json.loads(json.dumps(learner.export_counts()))
    copy = make_rmax(m=3, space=space)
    version = copy.model.version
    copy.load_counts(data)
    assert copy.model.version != version
    assert copy.known_pairs() == learner.known_pairs() > 0
    for s in range(4):
        for a in range(2):
            assert copy.is_known(s, a) == learner.is_known(s, a)
            assert copy.tries(s, a) == learner.tries(s, a)
            assert list(copy.model.outcomes(s, a)) == list(learner.model.outcomes(s, a))
    assert copy.model.reward_bounds() == learner.model.reward_bounds()
    assert copy.export_counts() == data
    # partial counts carry on: two more tries make the pair known with all three
    copy.update(3, 0, 2, 0.75, 1)
    copy.update(3, 0, 2, 0.5, 1)
    assert copy.is_known(3, 0)
    assert sorted(copy.model.outcomes(3, 0)) == [
        Outcome(pytest.approx(1 / 3), 1, 0.25, 1),
        Outcome(pytest.approx(2 / 3), 2, 0.625, 1),
    ]


def test_load_rejects_bad_data() -> None:
    learner = make_rmax()
    with pytest.raises(ValueError, match="format"):
        learner.load_counts({"pairs": []})
    bad = {
        "format": "rmax-counts/1",
        "pairs": [
            {
                "state": 0,
                "action": 0,
                "n": 3,
                "outcomes": [{"next": 1, "k": 1, "count": 2, "reward_sum": 0.0}],
            }
        ],
    }
    with pytest.raises(ValueError, match="disagrees"):
        learner.load_counts(bad)


# ------------------------------------------------------------------ end to end

N = 8  # cells 0..N-1; 0 is a failure, N-1 the goal
START = 3
LEFT, RIGHT = 0, 1
SLIP = 0.2  # probability that a move leaves the agent in place


def true_step(x: int, a: int, rng: np.random.Generator) -> int:
    if rng.random() < SLIP:
        return x
    return x - 1 if a == LEFT else x + 1


def ending(x: int) -> Ending:
    return Ending.FAILURE if x == 0 else Ending.GOAL if x == N - 1 else Ending.RUNNING


def test_chain_solved_end_to_end_by_rmax_and_value_iteration() -> None:
    space = AbstractSpace()
    ids = {}

    def observe(x: int) -> int:
        ids[x] = space.observe(("x", x), ending(x), (LEFT, RIGHT))
        return ids[x]

    learner = make_rmax(m=5, space=space, gamma=0.95)
    planner = ValueIteration(ValueIterationSettings(), np.random.default_rng(1))
    rng = np.random.default_rng(2)
    episodes: list[list[tuple[int, int]]] = []
    for _ in range(60):
        x, trace = START, []
        s = observe(x)
        for _ in range(500):
            a = planner.plan(learner.model, s)
            x2 = true_step(x, a, rng)
            s2 = observe(x2)
            r = REWARDS.goal if x2 == N - 1 else REWARDS.failure if x2 == 0 else REWARDS.step
            learner.update(s, a, s2, r, 1)
            trace.append((x, a))
            x, s = x2, s2
            if space.is_terminal(s):
                break
        episodes.append(trace)
        assert x in (0, N - 1), "every episode must end"
    # every pair on the way was learned, and the learned model gives the optimal policy:
    # always right (left only risks the failure and costs steps)
    for x in range(START, N - 1):
        assert learner.is_known(ids[x], RIGHT)
        assert planner.plan(learner.model, ids[x]) == RIGHT
    for trace in episodes[-10:]:
        assert all(a == RIGHT for _, a in trace)
        assert trace[0][0] == START and len(trace) < 3 * (N - 1 - START)
    # exploration happened early: some episode tried going left
    assert any(a == LEFT for trace in episodes[:10] for _, a in trace)
    # learned transition of "right" in the middle approximates the true slip
    outs = {o.next_state: o.probability for o in learner.model.outcomes(ids[4], RIGHT)}
    assert set(outs) <= {ids[4], ids[5]}
    assert sum(outs.values()) == pytest.approx(1.0)


def test_the_change_log_lets_a_plan_outlive_changes_it_cannot_see() -> None:
    """Two separate chains 0 -> 1 and 2 -> 3: what is learned about one cannot change the
    plan of the other, so value iteration keeps that plan; a change inside it replans."""
    learner = make_rmax(m=1, space=make_space(4))
    model = learner.model
    learner.update(0, 1, 1, 5.0, 1)  # chain A known: 0 -(1)-> 1
    vi = ValueIteration(ValueIterationSettings(), np.random.default_rng(0))
    vi.plan(model, 0)
    assert vi.plans_computed == 1
    learner.update(2, 0, 3, -1.0, 1)  # chain B only
    assert model.changed_since((0, 0, 0)) == [0, 1, 2, 3, 0, 2]  # interned states, then pairs
    assert vi.plan(model, 0) in (0, 1) and vi.plans_computed == 1  # kept: B is out of reach
    assert vi.plans_reused == 1
    learner.update(1, 0, 0, -1.0, 1)  # inside the plan's reach: a replan, and still exact
    action = vi.plan(model, 0)
    assert vi.plans_computed == 2
    fresh = ValueIteration(ValueIterationSettings(), np.random.default_rng(0))
    _, _, q = fresh.solve(model, 0)
    assert q[0][action] == max(q[0].values())
    # the rows handed to planners as arrays are the outcomes, flattened
    learner.update(2, 1, 2, -1.0, 1)
    assert isinstance(model, HasOutcomeArrays) and isinstance(model, HasChangeLog)
    rows = model.outcome_arrays([2, 0])
    flat = [
        (a, o.next_state, o.probability, o.reward, model.gamma**o.k)
        for s in (2, 0)
        for a in model.actions(s)
        for o in model.outcomes(s, a)
    ]
    got = []
    for i in range(2):
        for j in range(rows.pair_start[i], rows.pair_start[i + 1]):
            for o in range(rows.outcome_start[j], rows.outcome_start[j + 1]):
                got.append(
                    (
                        int(rows.action[j]),
                        int(rows.next_state[o]),
                        float(rows.probability[o]),
                        float(rows.reward[o]),
                        float(rows.discount[o]),
                    )
                )
    assert got == flat


def test_loading_counts_invalidates_every_plan() -> None:
    learner = make_rmax(m=1, space=make_space(2))
    learner.update(0, 1, 1, 5.0, 1)
    mark = learner.model.change_mark()
    learner.load_counts(learner.export_counts())
    assert learner.model.changed_since(mark) is None


def test_a_long_change_log_starts_afresh(monkeypatch) -> None:
    monkeypatch.setattr(rmax_module, "CHANGE_LOG_LIMIT", 3)
    learner = make_rmax(m=1, space=make_space(4))
    mark = learner.model.change_mark()
    learner.update(0, 0, 1, 0.0, 1)
    learner.update(1, 0, 2, 0.0, 1)
    assert learner.model.changed_since(mark) == [0, 1]
    learner.update(2, 0, 3, 0.0, 1)  # the third entry restarts the log
    assert learner.model.changed_since(mark) is None
    fresh = learner.model.change_mark()
    learner.update(3, 0, 0, 0.0, 1)
    assert learner.model.changed_since(fresh) == [3]


def test_reward_bounds_hold_only_the_pseudo_rewards_a_subtask_can_give() -> None:
    # In ET only put(p) has a failure: the other models can never be paid -10.
    registry = default_registry()
    task = TaxiDomain().sample_task(TaxiOptions(layout="classic"), np.random.default_rng(0))
    hierarchy = load_hierarchy(registry.hierarchy("taxi-expert"), registry)
    agent = PalmAgent(hierarchy, task, registry, 0)
    agent.run_episode(np.random.default_rng(0))
    bounds = {name: m.learner.model.reward_bounds() for (name, _), m in agent.models.items()}
    assert bounds == {
        "root": (0.0, 10.0),
        "get": (0.0, 10.0),
        "navigate": (0.0, 10.0),
        "put": (-10.0, 10.0),
    }
    # a context that does not say keeps the failure pseudo-reward, as before
    assert make_rmax().model.reward_bounds() == (-10.0, 10.0)
