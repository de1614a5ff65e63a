"""Bounded RTDP: bounds that bracket exact values, valid warm starts, optimism, PALM."""

from __future__ import annotations

import gc
from pathlib import Path

import numpy as np
import pluggy
import pytest
from mdp_fixtures import TableModel, exact_solution, random_smdp, reachable
from pydantic import ValidationError
from test_value_iteration import _NoWeakref

from palm_framework import hookspecs
from palm_framework.abstract_space import AbstractSpace, Ending
from palm_framework.agent.palm import PalmAgent
from palm_framework.domains.taxi import MOVES, TaxiDomain, TaxiOptions
from palm_framework.errors import ProblemsError
from palm_framework.hierarchy.loader import check_hierarchy, read_json
from palm_framework.learners.rmax import RMax, RMaxSettings
from palm_framework.planners import brtdp as brtdp_module
from palm_framework.planners import uct as uct_module
from palm_framework.planners.brtdp import BRTDP, BRTDPSettings
from palm_framework.planners.model_cache import STRONG_CACHE_SIZE
from palm_framework.plugins import PluginRegistry, load_plugins
from palm_framework.protocols import (
    IMAGINED,
    LearnerContext,
    Outcome,
    Planner,
    PseudoRewards,
)
from palm_framework.state import Action

HIERARCHIES = Path(__file__).resolve().parents[1] / "hierarchies"
#: the classic taxi starts at (0, 3); cells are numbered x * 5 + y
TAXI_START = 3
#: slack for floating-point sums when comparing a bound with an exact value
SLACK = 1e-9


def make(seed: int = 0, **settings: object) -> BRTDP:
    return BRTDP(BRTDPSettings(**settings), np.random.default_rng(seed))


def taxi_navigation(goal: str, correct: float = 1.0, gamma: float = 0.99) -> TableModel:
    """The true navigation SMDP of classic Taxi: cells, 4 moves, 10 on reaching ``goal``.

    Read from the task's own exact transitions, so walls and slips are the domain's.
    """
    options = TaxiOptions(layout="classic", correct_move_probability=correct)
    task = TaxiDomain().sample_task(options, np.random.default_rng(0))
    depot = task.static_objects["depot"][goal]
    height = task.height
    goal_cell = depot["x"] * height + depot["y"]
    start = task.initial_state()
    table: dict[int, dict[int, list[Outcome]]] = {}
    for x in range(task.width):
        for y in range(height):
            cell = x * height + y
            if cell == goal_cell:
                continue
            here = start.replace([("taxi", "x", x), ("taxi", "y", y)])
            table[cell] = {}
            for a, move in enumerate(MOVES):
                outs = []
                for p, nxt, _ in task.transitions(here, Action(move)):
                    to = nxt.get("taxi", "x") * height + nxt.get("taxi", "y")
                    outs.append(Outcome(p, to, 10.0 if to == goal_cell else 0.0, 1))
                table[cell][a] = outs
    return TableModel(table, terminal=[goal_cell], gamma=gamma)


def assert_brackets(planner: BRTDP, model: TableModel, v_star: dict[int, float]) -> None:
    """Every bound the planner holds is a valid bound on the exact value."""
    held = planner.known_bounds(model)
    assert held
    for s, (low, up) in held.items():
        assert low <= v_star[s] + SLACK and v_star[s] <= up + SLACK, (s, low, v_star[s], up)


# --------------------------------------------------------------------------- settings


def test_protocol_and_default_settings() -> None:
    assert isinstance(make(), Planner)
    assert BRTDP.Settings is BRTDPSettings
    d = BRTDPSettings()
    assert (d.epsilon, d.tau, d.trial_depth, d.max_trials) == (1e-3, 10.0, 200, 10_000)
    assert (d.act_on, d.initial_bounds) == ("lower", "reachable")


@pytest.mark.parametrize(
    "bad",
    [
        {"epsilon": 0.0},
        {"epsilon": "0.1"},
        {"epsilon": float("nan")},
        {"tau": 1.0},
        {"trial_depth": 0},
        {"trial_depth": 2.5},
        {"max_trials": "100"},
        {"act_on": "middle"},
        {"initial_bounds": "vmax"},
        {"eps": 0.1},
    ],
)
def test_bad_settings_are_rejected(bad: dict[str, object]) -> None:
    with pytest.raises(ValidationError):
        BRTDPSettings(**bad)


# --------------------------------------------------------------------------- exact values


@pytest.mark.parametrize("initial_bounds", ["reachable", "reward_bounds"])
@pytest.mark.parametrize("seed", range(10))
def test_start_bounds_are_within_epsilon_of_exact_values(seed: int, initial_bounds: str) -> None:
    model = random_smdp(seed, n_states=14, gamma=0.9 + 0.005 * seed)
    v_star, _ = exact_solution(model, sorted(reachable(model, 0)))
    planner = make(seed, epsilon=1e-4, initial_bounds=initial_bounds)
    low, up = planner.bounds(model, 0)
    assert planner.last_report is not None and planner.last_report.converged
    assert up - low < 1e-4
    assert low <= v_star[0] + SLACK <= up + 2 * SLACK
    assert_brackets(planner, model, v_star)


@pytest.mark.parametrize("correct", [1.0, 0.85])
@pytest.mark.parametrize("goal", ["R", "G", "B", "Y"])
def test_taxi_navigation_values_and_actions_match_the_exact_solution(
    goal: str, correct: float
) -> None:
    model = taxi_navigation(goal, correct)
    v_star, q_star = exact_solution(model, sorted(reachable(model, TAXI_START)))
    planner = make(1)
    eps = planner.settings.epsilon
    low, up = planner.bounds(model, TAXI_START)
    assert up - low < eps and low <= v_star[TAXI_START] + SLACK <= up + 2 * SLACK
    for s in q_star:  # acting by the lower bound is epsilon-optimal everywhere
        a = planner.plan(model, s)
        assert q_star[s][a] >= v_star[s] - eps, (s, a, q_star[s])
    assert_brackets(planner, model, v_star)


def test_multi_time_discount_is_applied_once() -> None:
    model = TableModel(
        {
            0: {0: [Outcome(0.5, 1, 2.0, 3), Outcome(0.5, 1, 2.0, 1)]},
            1: {0: [Outcome(1.0, 2, 4.0, 1)]},
        },
        terminal=[2],
        gamma=0.5,
    )
    low, up = make(epsilon=1e-9).bounds(model, 0)
    exact = 2.0 + 0.5 * 0.125 * 4.0 + 0.5 * 0.5 * 4.0
    assert low == pytest.approx(exact, abs=1e-9) and up == pytest.approx(exact, abs=1e-9)


@pytest.mark.parametrize("act_on", ["lower", "upper"])
def test_an_unchecked_optimistic_action_is_not_taken(act_on: str) -> None:
    # 0 -> 1 loops forever for nothing; 0 -> 2 then an unknown pair worth 10.  The start's
    # gap closes through 2 while 1 may still sit at the constant upper bound 10, so "the
    # upper bound is as high for 1" is no reason to go there.
    model = TableModel(
        {
            0: {0: [Outcome(1.0, 1, 0.0, 1)], 1: [Outcome(1.0, 2, 0.0, 1)]},
            1: {0: [Outcome(1.0, 1, 0.0, 1)]},
            2: {0: [Outcome(1.0, IMAGINED, 10.0, 1)]},
        },
        gamma=0.99,
    )
    assert {make(seed, act_on=act_on).plan(model, 0) for seed in range(20)} == {1}


@pytest.mark.parametrize("act_on", ["lower", "upper"])
def test_both_acting_bounds_choose_near_optimal_actions(act_on: str) -> None:
    for seed in range(5):
        model = random_smdp(100 + seed, gamma=0.9)
        _, q_star = exact_solution(model, sorted(reachable(model, 0)))
        planner = make(seed, act_on=act_on, epsilon=1e-6)
        for s in q_star:
            a = planner.plan(model, s)
            assert q_star[s][a] >= max(q_star[s].values()) - 1e-6


# --------------------------------------------------------------------------- bounds


def palm_like_chain(n: int, gamma: float = 0.99) -> TableModel:
    """PALM's pseudo-rewards: 0 a step, +10 at the goal (the end), -10 at a failure."""
    table = {
        s: {0: [Outcome(1.0, s + 1, 0.0, 1)], 1: [Outcome(1.0, n + 1, -10.0, 1)]} for s in range(n)
    }
    table[n - 1][0] = [Outcome(1.0, n, 10.0, 1)]
    return TableModel(table, terminal=[n, n + 1], gamma=gamma)


def test_reachable_bounds_are_tighter_than_reward_bounds_and_both_exact() -> None:
    chain = palm_like_chain(30)
    # One backup at the start shows the constants: U(0) = gamma U0, L(0) = max(gamma L0, -10).
    # From the reachable rewards they are +-10; from reward_bounds(), +-10 / (1 - gamma).
    for initial_bounds, expected in (("reachable", (-9.9, 9.9)), ("reward_bounds", (-10, 990))):
        planner = make(initial_bounds=initial_bounds, max_trials=1, trial_depth=1)
        assert planner.bounds(chain, 0) == pytest.approx(expected)
    model = taxi_navigation("G")
    v_star, _ = exact_solution(model, sorted(reachable(model, TAXI_START)))
    tight, loose = make(initial_bounds="reachable"), make(initial_bounds="reward_bounds")
    for planner in (tight, loose):
        low, up = planner.bounds(model, TAXI_START)
        assert low <= v_star[TAXI_START] + SLACK <= up + 2 * SLACK and up - low < 1e-3
        assert_brackets(planner, model, v_star)
    assert 5 * tight.last_report.trials < loose.last_report.trials


def test_undiscounted_tasks_need_zero_step_rewards() -> None:
    model = palm_like_chain(6, gamma=1.0)
    low, up = make().bounds(model, 0)  # a stochastic-shortest-path task: bounded by +-10
    assert low == pytest.approx(10.0) and up == pytest.approx(10.0)
    with pytest.raises(ValueError, match="no finite value bounds"):
        make(initial_bounds="reward_bounds").bounds(model, 0)


def test_trial_limits_are_honoured() -> None:
    model = palm_like_chain(40)
    capped = make(max_trials=1, trial_depth=5)
    capped.bounds(model, 0)
    assert capped.last_report.trials == 1 and not capped.last_report.converged
    shallow = make(trial_depth=1, max_trials=5)
    shallow.bounds(model, 0)
    # one-step trials only ever back up the start and its successor
    assert shallow.last_report.trials == 5
    touched = {s for s, (lo, up) in shallow.known_bounds(model).items() if (lo, up) != (-10, 10)}
    assert touched <= {0, 1, 40, 41}


# --------------------------------------------------------------------------- model changes


def detour_model() -> TableModel:
    """From 0: a sure 5 now, or a walk 0 -> 1 -> 2 to a goal worth 1, or a bad gamble at 4.

    The gamble keeps a reward of 10 reachable, so the constants need not move when the goal
    at 2 is later raised to 10.
    """
    return TableModel(
        {
            0: {
                0: [Outcome(1.0, 1, 0.0, 1)],
                1: [Outcome(1.0, 9, 5.0, 1)],
                2: [Outcome(1.0, 4, 0.0, 1)],
            },
            1: {0: [Outcome(1.0, 2, 0.0, 1)]},
            2: {0: [Outcome(1.0, 9, 1.0, 1)]},
            4: {0: [Outcome(0.1, 9, 10.0, 1), Outcome(0.9, 9, -10.0, 1)]},
        },
        terminal=[9],
        gamma=0.95,
    )


@pytest.mark.parametrize("initial_bounds", ["reachable", "reward_bounds"])
def test_a_change_that_raises_values_upstream_is_not_missed(initial_bounds: str) -> None:
    model = detour_model()
    planner = make(initial_bounds=initial_bounds, epsilon=1e-6)
    assert planner.plan(model, 0) == 1  # the sure 5
    old_low, old_up = planner.bounds(model, 0)
    model.set_outcomes(2, 0, [Outcome(1.0, 9, 10.0, 1)])
    v_star, _ = exact_solution(model, [0, 1, 2, 4, 9])
    # Only state 2's outcomes changed, yet 0's old upper bound is now far too low: keeping
    # the bounds of unchanged states alone would be wrong here.
    assert old_up < v_star[0] - 4
    assert planner.plan(model, 0) == 0
    low, up = planner.bounds(model, 0)
    assert low <= v_star[0] + SLACK <= up + 2 * SLACK and up - low < 1e-6
    assert_brackets(planner, model, v_star)
    assert (old_low, v_star[0]) == (pytest.approx(5.0), pytest.approx(0.95**2 * 10))


@pytest.mark.parametrize("initial_bounds", ["reachable", "reward_bounds"])
def test_a_reward_beyond_the_old_constants_restarts_the_bounds(initial_bounds: str) -> None:
    # From 0: a sure 1, a gamble, or on to 1, which rarely reaches 2.  A trial stops at 1
    # (2 matters little), so 2 keeps the constant bounds that 1's bounds were made from.
    model = TableModel(
        {
            0: {
                0: [Outcome(1.0, 1, 0.0, 1)],
                1: [Outcome(1.0, 9, 1.0, 1)],
                2: [Outcome(0.5, 9, -5.0, 1), Outcome(0.5, 9, 2.0, 1)],
            },
            1: {0: [Outcome(0.999, 9, 0.0, 1), Outcome(0.001, 2, 0.0, 1)]},
            2: {0: [Outcome(1.0, 9, 1.0, 1)]},
        },
        terminal=[9],
        gamma=0.9,
    )
    planner = make(initial_bounds=initial_bounds)
    assert planner.plan(model, 0) == 1
    held = planner.known_bounds(model)
    assert 2 not in held or held[2][1] - held[2][0] > 1  # never backed up
    # 2 now pays far more than any old bound allowed: 1's bounds, built on 2's old
    # constants, are wrong although 1's own outcomes did not change
    model.set_outcomes(2, 0, [Outcome(1.0, 9, 10_000.0, 1)])
    assert planner.plan(model, 0) == 0
    v_star, _ = exact_solution(model, [0, 1, 2, 9])
    assert v_star[0] == pytest.approx(0.9 * 0.001 * 0.9 * 10_000)
    assert_brackets(planner, model, v_star)


def test_bounds_that_stay_valid_are_kept_across_a_version() -> None:
    model = detour_model()
    planner = make(epsilon=1e-6)
    planner.bounds(model, 0)
    assert planner.last_report.trials > 0
    model.set_outcomes(2, 0, [Outcome(1.0, 9, 0.5, 1)])  # the walk gets worse: 5 still wins
    assert planner.plan(model, 0) == 1
    assert planner.last_report.trials == 0  # 0's bounds survived the check, gap still closed
    v_star, _ = exact_solution(model, [0, 1, 2, 4, 9])
    assert_brackets(planner, model, v_star)


@pytest.mark.parametrize("initial_bounds", ["reachable", "reward_bounds"])
@pytest.mark.parametrize("seed", range(6))
def test_random_model_changes_keep_every_bound_valid(seed: int, initial_bounds: str) -> None:
    rng = np.random.default_rng(seed)
    model = random_smdp(seed, n_states=12, gamma=0.9)
    planner = make(seed, initial_bounds=initial_bounds, epsilon=1e-5)
    for _ in range(8):
        live = [s for s in model.table if not model.is_terminal(s) and s < 10]
        v_star, _ = exact_solution(model, sorted(reachable(model, 0)))
        low, up = planner.bounds(model, 0)
        assert up - low < 1e-5 and low <= v_star[0] + SLACK <= up + 2 * SLACK
        assert_brackets(planner, model, v_star)
        # change one pair (or add one): new successors, rewards up to 3x as large or small
        s = int(rng.choice(live))
        outs = [
            Outcome(p, int(rng.choice([IMAGINED, *range(10)])), float(3 * rng.normal()), 1 + i)
            for i, p in enumerate(rng.dirichlet(np.ones(int(rng.integers(1, 4)))))
        ]
        model.set_outcomes(s, int(rng.integers(0, 6)), outs)


def rmax_corridor() -> tuple[RMax, int, int, int, int]:
    """R-MAX on start --left--> hall (whose one action is unknown), start --right--> ?."""
    space = AbstractSpace()
    left, right, stay = (space.action_id(a) for a in ("left", "right", "stay"))
    start = space.observe("start", Ending.RUNNING, [left, right])
    hall = space.observe("hall", Ending.RUNNING, [stay])
    fail = space.observe("fail", Ending.FAILURE, [])
    context = LearnerContext(space, 0.95, PseudoRewards(), np.random.default_rng(0))
    learner = RMax(RMaxSettings(m=1), context)
    learner.update(start, left, hall, 0.0, 1)
    return learner, start, left, right, fail


@pytest.mark.parametrize("act_on", ["lower", "upper"])
def test_an_unknown_pair_is_attractive_until_it_is_known(act_on: str) -> None:
    learner, start, left, right, fail = rmax_corridor()
    planner = make(act_on=act_on)
    # right is unknown: vmax = 10 now; left is known but leads to an unknown pair: 0.95 * 10
    assert learner.model.outcomes(start, right)[0].next_state == IMAGINED
    assert planner.plan(learner.model, start) == right
    assert planner.bounds(learner.model, start) == pytest.approx((10.0, 10.0))
    learner.update(start, right, fail, -10.0, 1)
    assert planner.plan(learner.model, start) == left
    assert planner.bounds(learner.model, start) == pytest.approx((9.5, 9.5))


# --------------------------------------------------------------------------- plumbing


def test_same_seed_same_choices_other_seed_other_ties() -> None:
    model = taxi_navigation("G")  # many cells have two equally short ways

    def choices(seed: int) -> list[int]:
        planner = make(seed)
        return [planner.plan(model, s) for s in sorted(model.table) for _ in range(2)]

    assert choices(7) == choices(7)
    assert choices(7) != choices(8)


def test_root_must_be_a_live_state_and_ids_must_be_valid() -> None:
    model = TableModel({0: {0: [Outcome(1.0, 1, 0.0, 1)]}, 2: {}}, terminal=[1])
    with pytest.raises(ValueError, match="terminal"):
        make().plan(model, 1)
    with pytest.raises(ValueError, match="no applicable actions"):
        make().plan(model, 2)
    bad = TableModel({0: {0: [Outcome(1.0, -2, 0.0, 1)], 1: [Outcome(1.0, 0, 0.0, 1)]}})
    with pytest.raises(ValueError, match="IMAGINED"):
        make().plan(bad, 0)


def test_converged_decisions_are_reused_until_the_model_changes() -> None:
    model = taxi_navigation("B", correct=0.85)
    planner = make()
    first = [planner.plan(model, s) for s in sorted(model.table)]
    calls = model.outcome_calls
    again = [planner.plan(model, s) for s in sorted(model.table)]
    assert again == first and planner.last_report.cached
    assert model.outcome_calls == calls  # no work at all
    model.set_outcomes(TAXI_START, 0, model.table[TAXI_START][0])  # a new version, same MDP
    assert planner.plan(model, TAXI_START) == first[TAXI_START]
    assert not planner.last_report.cached and model.outcome_calls > calls


def test_bounds_are_kept_per_model_and_dropped_with_it() -> None:
    planner = make()
    a, b = palm_like_chain(5), detour_model()
    assert planner.plan(a, 0) == 0 and planner.plan(b, 0) == 1
    assert planner.plan(a, 0) == 0 and planner.last_report.trials == 0
    del a, b
    gc.collect()
    assert len(planner._models) == 0


def test_models_without_weak_references_are_cached_boundedly() -> None:
    planner = make()
    models = [_NoWeakref(palm_like_chain(3)) for _ in range(STRONG_CACHE_SIZE + 5)]
    for model in models:
        assert planner.plan(model, 0) == 0
    assert len(planner._models) == STRONG_CACHE_SIZE


def test_registers_through_pluggy_and_the_plugin_loader() -> None:
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    pm.register(brtdp_module)
    seen: dict[str, object] = {}
    pm.hook.register_planners(register=seen.__setitem__)
    assert seen == {"brtdp": BRTDP}
    registry = planner_registry()
    assert registry.problems == []
    assert registry.planner("brtdp") is BRTDP
    assert registry.planners["brtdp"].plugin == "brtdp"


# --------------------------------------------------------------------------- PALM


def planner_registry() -> PluginRegistry:
    """The built-ins by their entry points, and the search planners as direct plugins."""
    return load_plugins(
        only=("taxi", "rmax", "value_iteration", "hierarchies", "palm"),
        extra=[("uct", uct_module), ("brtdp", brtdp_module)],
    )


def expert_hierarchy_with(planner: dict[str, object], registry: PluginRegistry):
    data = read_json(HIERARCHIES / "taxi-expert.json")
    data["defaults"]["planner"] = planner
    return check_hierarchy(data, str(HIERARCHIES / "taxi-expert.json"), registry)


def test_a_hierarchy_file_gets_its_brtdp_settings_checked() -> None:
    registry = planner_registry()
    hierarchy = expert_hierarchy_with({"name": "brtdp", "params": {"tau": 20.0}}, registry)
    assert all(s.planner.settings == BRTDPSettings(tau=20.0) for s in hierarchy.subtasks.values())
    with pytest.raises(ProblemsError, match="epsilon"):
        expert_hierarchy_with({"name": "brtdp", "params": {"epsilon": "small"}}, registry)


def test_palm_with_brtdp_everywhere_settles_on_the_optimal_15_steps() -> None:
    registry = planner_registry()
    hierarchy = expert_hierarchy_with({"name": "brtdp"}, registry)
    task = TaxiDomain().sample_task(TaxiOptions(layout="classic"), np.random.default_rng(0))
    agent = PalmAgent(hierarchy, task, registry, 0)
    env = np.random.default_rng(0)
    steps = [agent.run_episode(env).steps for _ in range(200)]
    assert steps[0] > 15  # it had to learn
    assert steps[-30:] == [15] * 30
    assert {type(m.planner) for m in agent.models.values()} == {BRTDP}


def test_a_change_log_rereads_only_changed_rows_with_the_same_episodes(monkeypatch) -> None:
    """R-MAX's change log tells BRTDP which rows to read again at a new version; reading
    every remembered row instead (a model without the log) gives the same episodes."""
    registry = planner_registry()
    hierarchy = expert_hierarchy_with({"name": "brtdp"}, registry)
    options = TaxiOptions(layout="classic", fickle_probability=0.3)
    reads: list[int] = []
    original = BRTDP._read

    def counted(self, model, state):
        reads[-1] += 1
        return original(self, model, state)

    monkeypatch.setattr(BRTDP, "_read", counted)

    def run() -> list[int]:
        reads.append(0)
        task = TaxiDomain().sample_task(options, np.random.default_rng(0))
        agent = PalmAgent(hierarchy, task, registry, 0)
        env = np.random.default_rng(0)
        return [agent.run_episode(env).steps for _ in range(40)]

    with_log = run()

    class NoModelHasIt:  # the capability check of a model without the change log
        pass

    monkeypatch.setattr(brtdp_module, "HasChangeLog", NoModelHasIt)
    assert run() == with_log
    assert reads[0] < reads[1] / 2
