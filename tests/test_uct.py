"""UCT: optimal choices on a known MDP, exact sampling, optimism, reuse, seeding, PALM."""

from __future__ import annotations

import gc

import numpy as np
import pluggy
import pytest
from mdp_fixtures import TableModel, exact_solution, reachable
from pydantic import ValidationError
from test_brtdp import (
    TAXI_START,
    expert_hierarchy_with,
    palm_like_chain,
    planner_registry,
    rmax_corridor,
    taxi_navigation,
)
from test_value_iteration import _NoWeakref

from palm_framework import hookspecs
from palm_framework.agent.palm import PalmAgent
from palm_framework.domains.taxi import TaxiDomain, TaxiOptions
from palm_framework.errors import ProblemsError
from palm_framework.planners import uct as uct_module
from palm_framework.planners.model_cache import STRONG_CACHE_SIZE
from palm_framework.planners.uct import UCT, UCTSettings
from palm_framework.protocols import IMAGINED, Outcome, Planner


def make(seed: int = 0, **settings: object) -> UCT:
    return UCT(UCTSettings(**settings), np.random.default_rng(seed))


def two_step_smdp() -> TableModel:
    """0 gambles (to 1 in one step, or to 2 in two) or takes a sure 1.2; 2 may go imagined.

    Exact Q at 0 with gamma 0.5: 0.5 (1 + 0.5 * 2) + 0.5 (0 + 0.25 * 5) = 1.625 and 1.2.
    """
    return TableModel(
        {
            0: {
                0: [Outcome(0.5, 1, 1.0, 1), Outcome(0.5, 2, 0.0, 2)],
                1: [Outcome(1.0, 3, 1.2, 1)],
            },
            1: {0: [Outcome(1.0, 3, 2.0, 1)]},
            2: {0: [Outcome(1.0, 3, 4.0, 1)], 1: [Outcome(1.0, IMAGINED, 5.0, 1)]},
        },
        terminal=[3],
        gamma=0.5,
    )


# --------------------------------------------------------------------------- settings


def test_protocol_and_default_settings() -> None:
    assert isinstance(make(), Planner)
    assert UCT.Settings is UCTSettings
    d = UCTSettings()
    assert (d.rollouts, d.depth, d.exploration) == (50, 40, 1.0)
    assert (d.transpositions, d.reuse_tree, d.backup) == ("state", True, "bellman")


@pytest.mark.parametrize(
    "bad",
    [
        {"rollouts": 0},
        {"rollouts": "100"},
        {"rollouts": 10.5},
        {"depth": 0},
        {"exploration": -0.1},
        {"exploration": float("inf")},
        {"transpositions": "path"},
        {"reuse_tree": "yes"},
        {"backup": "max"},
        {"iterations": 100},
    ],
)
def test_bad_settings_are_rejected(bad: dict[str, object]) -> None:
    with pytest.raises(ValidationError):
        UCTSettings(**bad)


# --------------------------------------------------------------------------- choices


def test_picks_an_optimal_action_in_at_least_95_percent_of_taxi_navigation_states() -> None:
    good = total = 0
    for goal in "RGBY":
        model = taxi_navigation(goal)
        _, q_star = exact_solution(model, sorted(reachable(model, TAXI_START)))
        planner = make(3, rollouts=2000, backup="return")
        for s in sorted(q_star):
            a = planner.plan(model, s)
            good += q_star[s][a] >= max(q_star[s].values()) - 1e-9
            total += 1
    assert total == 96
    assert good >= 0.95 * total


def test_bellman_backups_are_optimal_in_every_taxi_navigation_state() -> None:
    # Mean returns on state nodes mix horizons and early exploration (the test above allows
    # 5% of wrong moves); Bellman backups on the same nodes are sampled value iteration.
    good = total = 0
    worst = 1.0
    for goal in "RGBY":
        model = taxi_navigation(goal)
        _, q_star = exact_solution(model, sorted(reachable(model, TAXI_START)))
        planner = make(3, rollouts=50, backup="bellman")
        for s in sorted(q_star):
            a = planner.plan(model, s)
            best = max(q_star[s].values())
            good += q_star[s][a] >= best - 1e-9
            worst = min(worst, q_star[s][a] / best)
            assert planner.last_report.q[a] == pytest.approx(q_star[s][a], abs=1e-6)
            total += 1
    assert (good, total) == (96, 96)
    assert worst >= 0.99


def test_bellman_backups_converge_to_exact_q_values_of_a_stochastic_smdp() -> None:
    planner = make(1, rollouts=2000, depth=5, backup="bellman")
    assert planner.plan(two_step_smdp(), 0) == 0
    assert planner.last_report.q[0] == pytest.approx(1.625, abs=1e-12)
    assert planner.last_report.q[1] == pytest.approx(1.2, abs=1e-12)


@pytest.mark.parametrize("transpositions", ["state", "state_and_depth"])
def test_mean_returns_converge_to_exact_q_values(transpositions: str) -> None:
    planner = make(1, rollouts=20_000, depth=5, transpositions=transpositions, backup="return")
    assert planner.plan(two_step_smdp(), 0) == 0
    q = planner.last_report.q
    # the gamble's mean carries a little exploration of the worse action at state 2
    assert q[0] == pytest.approx(1.625, abs=0.02)
    assert q[1] == pytest.approx(1.2, abs=1e-12)


def test_depth_limits_the_lookahead() -> None:
    # a reward of 10 three decisions away, or 1 now: only a long enough search sees the 10
    model = TableModel(
        {
            0: {0: [Outcome(1.0, 1, 0.0, 1)], 1: [Outcome(1.0, 9, 1.0, 1)]},
            1: {0: [Outcome(1.0, 2, 0.0, 1)]},
            2: {0: [Outcome(1.0, 9, 10.0, 1)]},
        },
        terminal=[9],
        gamma=0.9,
    )
    assert make(depth=2, rollouts=200).plan(model, 0) == 1
    assert make(depth=3, rollouts=200).plan(model, 0) == 0


def test_an_unknown_pair_is_attractive_until_it_is_known() -> None:
    learner, start, left, right, fail = rmax_corridor()
    planner = make(rollouts=200)
    # right is unknown: vmax = 10 now; left is known but leads to an unknown pair: 0.95 * 10
    assert planner.plan(learner.model, start) == right
    assert planner.last_report.q == {right: pytest.approx(10.0), left: pytest.approx(9.5)}
    learner.update(start, right, fail, -10.0, 1)
    assert planner.plan(learner.model, start) == left
    assert planner.last_report.q[right] == pytest.approx(-10.0)


# --------------------------------------------------------------------------- caching


def test_statistics_accumulate_until_the_model_changes() -> None:
    model = two_step_smdp()
    planner = make(rollouts=50)
    planner.plan(model, 0)
    assert planner.last_report.root_visits == 50
    planner.plan(model, 0)
    assert planner.last_report.root_visits == 100  # the earlier simulations still count
    model.set_outcomes(0, 1, [Outcome(1.0, 3, 3.0, 1)])  # the sure thing is now the best
    assert planner.plan(model, 0) == 1
    assert planner.last_report.root_visits == 50
    fresh = make(rollouts=50, reuse_tree=False)
    fresh.plan(model, 0)
    fresh.plan(model, 0)
    assert fresh.last_report.root_visits == 50


def test_decisions_are_not_frozen_per_model_version() -> None:
    # 0 pays 20 one time in twenty (1 on average), 1 pays 1.5 surely: after a lucky draw
    # for 0 a frozen answer would stay wrong; every decision's new simulations correct it
    model = TableModel(
        {
            0: {
                0: [Outcome(0.05, 9, 20.0, 1), Outcome(0.95, 9, 0.0, 1)],
                1: [Outcome(1.0, 9, 1.5, 1)],
            }
        },
        terminal=[9],
        gamma=0.9,
    )
    planner = make(0, rollouts=2, backup="return")
    picks = [planner.plan(model, 0) for _ in range(300)]
    assert picks[1:4] == [0, 0, 0]  # the lucky draw came early with this seed
    assert picks[-50:] == [1] * 50
    assert planner.last_report.root_visits == 600


def test_statistics_are_kept_per_model_and_dropped_with_it() -> None:
    planner = make()
    a, b = two_step_smdp(), two_step_smdp()
    b.set_outcomes(0, 1, [Outcome(1.0, 3, 3.0, 1)])
    assert planner.plan(a, 0) == 0 and planner.plan(b, 0) == 1
    assert planner.plan(a, 0) == 0 and planner.last_report.root_visits == 100
    del a, b
    gc.collect()
    assert len(planner._models) == 0


# --------------------------------------------------------------------------- plumbing


def test_same_seed_same_choices_other_seed_other_choices() -> None:
    model = taxi_navigation("G", correct=0.85)

    def choices(seed: int) -> list[int]:
        planner = make(seed, rollouts=30, backup="return")  # noisy means: seeds show
        return [planner.plan(model, s) for s in sorted(model.table)]

    assert choices(5) == choices(5)
    assert choices(5) != choices(6)


def test_a_single_action_needs_no_search() -> None:
    model = TableModel({0: {4: [Outcome(1.0, 1, 0.0, 1)]}}, terminal=[1])
    planner = make()
    assert planner.plan(model, 0) == 4
    assert planner.simulations == 0


def test_root_must_be_a_live_state_and_ids_must_be_valid() -> None:
    model = TableModel({0: {0: [Outcome(1.0, 1, 0.0, 1)]}, 2: {}}, terminal=[1])
    with pytest.raises(ValueError, match="terminal"):
        make().plan(model, 1)
    with pytest.raises(ValueError, match="no applicable actions"):
        make().plan(model, 2)
    bad = TableModel({0: {0: [Outcome(1.0, -2, 0.0, 1)], 1: [Outcome(1.0, 0, 0.0, 1)]}})
    with pytest.raises(ValueError, match="IMAGINED"):
        make().plan(bad, 0)


def test_models_without_weak_references_are_cached_boundedly() -> None:
    planner = make()
    models = [_NoWeakref(palm_like_chain(3)) for _ in range(STRONG_CACHE_SIZE + 5)]
    for model in models:
        assert planner.plan(model, 0) == 0
    assert len(planner._models) == STRONG_CACHE_SIZE


def test_registers_through_pluggy_and_the_plugin_loader() -> None:
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    pm.register(uct_module)
    seen: dict[str, object] = {}
    pm.hook.register_planners(register=seen.__setitem__)
    assert seen == {"uct": UCT}
    registry = planner_registry()
    assert registry.problems == []
    assert registry.planner("uct") is UCT


def test_a_hierarchy_file_gets_its_uct_settings_checked() -> None:
    registry = planner_registry()
    hierarchy = expert_hierarchy_with({"name": "uct", "params": {"rollouts": 80}}, registry)
    assert all(s.planner.settings == UCTSettings(rollouts=80) for s in hierarchy.subtasks.values())
    with pytest.raises(ProblemsError, match="rollouts"):
        expert_hierarchy_with({"name": "uct", "params": {"rollouts": "many"}}, registry)


@pytest.mark.parametrize(("backup", "settled"), [("bellman", 15), ("return", 17)])
def test_palm_with_uct_everywhere_settles_on_the_optimal_15_steps(
    backup: str, settled: int
) -> None:
    # Mean returns on state nodes settle two steps above the optimum here, once the UCB
    # bonus spans the rewards the subtasks can give (before, a failure pseudo-reward that
    # navigate cannot give doubled it, and the extra exploration hid this).
    registry = planner_registry()
    params = {"backup": backup}
    hierarchy = expert_hierarchy_with({"name": "uct", "params": params}, registry)
    task = TaxiDomain().sample_task(TaxiOptions(layout="classic"), np.random.default_rng(0))
    agent = PalmAgent(hierarchy, task, registry, 0)
    env = np.random.default_rng(0)
    steps = [agent.run_episode(env).steps for _ in range(120)]
    assert steps[0] > 15
    assert steps[-20:] == [settled] * 20
    assert {type(m.planner) for m in agent.models.values()} == {UCT}
