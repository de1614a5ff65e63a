"""Value iteration: exact values, optimal greedy actions, stopping, ties, caching."""

from __future__ import annotations

import gc
from collections.abc import Sequence

import numpy as np
import pluggy
import pytest
from mdp_fixtures import TableModel, exact_solution, random_smdp, reachable
from pydantic import ValidationError

from palm_framework import hookspecs
from palm_framework.planners import value_iteration as vi_module
from palm_framework.planners.model_cache import STRONG_CACHE_SIZE
from palm_framework.planners.value_iteration import (
    PlanReport,
    ValueIteration,
    ValueIterationSettings,
    solve,
)
from palm_framework.protocols import IMAGINED, LearnedModel, Outcome, Planner

PRECISE = ValueIterationSettings(max_delta=1e-11, max_sweeps=100_000)


def make_vi(seed: int = 0, settings: ValueIterationSettings = PRECISE) -> ValueIteration:
    return ValueIteration(settings, np.random.default_rng(seed))


def chain(n: int, gamma: float = 0.9, goal: float = 10.0) -> TableModel:
    """0 -> 1 -> ... -> n (terminal, reward ``goal``); action 0 stays put with reward 0."""
    table = {s: {0: [Outcome(1.0, s, 0.0, 1)], 1: [Outcome(1.0, s + 1, 0.0, 1)]} for s in range(n)}
    table[n - 1][1] = [Outcome(1.0, n, goal, 1)]
    return TableModel(table, terminal=[n], gamma=gamma)


def test_protocols_and_settings() -> None:
    vi = make_vi()
    assert isinstance(vi, Planner)
    assert isinstance(chain(3), LearnedModel)
    assert ValueIteration.Settings is ValueIterationSettings
    defaults = ValueIterationSettings()
    assert (defaults.max_delta, defaults.max_sweeps) == (1e-6, 1000)
    for bad in ({"max_delta": 0}, {"max_sweeps": 0}, {"sweeps": 3}):
        with pytest.raises(ValidationError):
            ValueIterationSettings(**bad)


@pytest.mark.parametrize("seed", range(20))
def test_values_match_exact_linear_solve(seed: int) -> None:
    model = random_smdp(seed, n_states=14, gamma=0.9 + 0.005 * (seed % 10))
    vi = make_vi(seed)
    states, values, q = vi.solve(model, 0)
    assert set(states) == reachable(model, 0)
    assert vi.last_report is not None and vi.last_report.converged
    v_star, q_star = exact_solution(model, states)
    np.testing.assert_allclose(values, [v_star[s] for s in states], atol=1e-6, rtol=0)
    assert set(q) == set(q_star)
    for s in q:
        assert set(q[s]) == set(q_star[s])
        np.testing.assert_allclose(
            [q[s][a] for a in q[s]], [q_star[s][a] for a in q[s]], atol=1e-6, rtol=0
        )
    for s in q_star:  # the greedy action is optimal at every reachable decision state
        a = vi.plan(model, s)
        assert q_star[s][a] >= max(q_star[s].values()) - 1e-6


def test_default_settings_are_close_enough() -> None:
    model = random_smdp(3, gamma=0.9)
    states, values, _ = solve(model, 0)
    v_star, _ = exact_solution(model, states)
    # stopping at delta 1e-6 bounds the error by 1e-6 * gamma / (1 - gamma)
    np.testing.assert_allclose(values, [v_star[s] for s in states], atol=1e-5, rtol=0)


def test_terminal_and_imagined_successors_are_worth_zero() -> None:
    model = TableModel(
        {
            0: {0: [Outcome(1.0, 1, 1.0, 2)], 1: [Outcome(1.0, 2, 0.0, 1)]},
            2: {0: [Outcome(1.0, IMAGINED, 7.0, 3)]},
            1: {0: [Outcome(1.0, 0, 100.0, 1)]},  # terminal: its actions are never used
        },
        terminal=[1],
        gamma=0.5,
    )
    states, values, q = make_vi().solve(model, 0)
    assert set(states) == {0, 1, 2}
    assert q[2] == {0: pytest.approx(7.0)}  # the imagined reward, no discount, then 0
    assert q[0][0] == pytest.approx(1.0)  # reward into the terminal, terminal worth 0
    assert q[0][1] == pytest.approx(0.5 * 7.0)
    assert values[states.index(1)] == 0.0
    assert 1 not in q


def test_imagined_outcomes_drive_optimism() -> None:
    vmax = 10.0
    model = TableModel(
        {
            0: {0: [Outcome(1.0, 3, 9.0, 1)], 1: [Outcome(1.0, 1, 0.0, 1)]},
            1: {0: [Outcome(1.0, IMAGINED, vmax, 1)]},
        },
        terminal=[3],
        gamma=0.95,
    )
    vi = make_vi()
    _, _, q = vi.solve(model, 0)
    assert q[1][0] == pytest.approx(vmax)
    assert q[0][1] == pytest.approx(0.95 * vmax)
    assert vi.plan(model, 0) == 1  # 9.5 of optimism beats a known 9
    model.set_outcomes(1, 0, [Outcome(1.0, 3, 0.0, 1)])  # the pair became known: worth 0
    assert vi.plan(model, 0) == 0


def test_multi_time_discount_applied_once() -> None:
    model = TableModel(
        {
            0: {0: [Outcome(0.5, 1, 2.0, 3), Outcome(0.5, 1, 2.0, 1)]},
            1: {0: [Outcome(1.0, 2, 4.0, 1)]},
        },
        terminal=[2],
        gamma=0.5,
    )
    _, _, q = make_vi().solve(model, 0)
    assert q[0][0] == pytest.approx(2.0 + 0.5 * 0.125 * 4.0 + 0.5 * 0.5 * 4.0)


def test_reachable_set_excludes_unreachable_states() -> None:
    model = random_smdp(7, n_states=16, n_unreachable=5)
    states, _, q = make_vi().solve(model, 0)
    assert set(states) == reachable(model, 0)
    assert not set(states) & set(range(11, 16))
    assert not set(q) & set(range(11, 16))
    # planning at an unreachable state plans over its own closed component
    states2, _, _ = make_vi().solve(model, 12)
    assert set(states2) <= set(range(11, 16))


def test_max_sweeps_is_honoured_and_reported() -> None:
    model = chain(30)
    vi = make_vi(settings=ValueIterationSettings(max_sweeps=4))
    vi.plan(model, 0)
    report = vi.last_report
    assert report == PlanReport(
        states=31, sweeps=4, max_delta=report.max_delta, converged=False, cached=False
    )
    assert report.max_delta >= 1e-6
    vi = make_vi(settings=ValueIterationSettings())
    vi.plan(model, 0)
    assert vi.last_report.converged and vi.last_report.sweeps < 1000
    assert vi.last_report.max_delta < 1e-6
    # deterministic chain: exact after the longest path has been swept, then one quiet sweep
    assert vi.last_report.sweeps == 31


def test_warm_start_from_previous_values() -> None:
    model = random_smdp(11, n_states=20)
    vi = make_vi()
    vi.solve(model, 0)
    cold = vi.last_report.sweeps
    assert cold > 5
    vi.solve(model, 0)
    assert vi.last_report.sweeps == 1 and vi.last_report.converged


def test_ties_are_broken_randomly_but_reproducibly() -> None:
    model = TableModel(
        {
            0: {
                3: [Outcome(1.0, 1, 1.0, 1)],
                5: [Outcome(1.0, 1, 1.0 + 1e-12, 1)],
                7: [Outcome(1.0, 1, 0.5, 1)],
            }
        },
        terminal=[1],
    )
    picks = [make_vi(seed).plan(model, 0) for seed in range(40)]
    assert set(picks) == {3, 5}
    assert picks == [make_vi(seed).plan(model, 0) for seed in range(40)]
    # a real difference of 1e-6 is not a tie
    model.set_outcomes(0, 5, [Outcome(1.0, 1, 1.0 + 1e-6, 1)])
    assert {make_vi(seed).plan(model, 0) for seed in range(20)} == {5}


def test_plan_cache_reused_until_the_model_changes() -> None:
    model = chain(50)
    vi = make_vi()
    assert vi.plan(model, 0) == 1
    calls = model.outcome_calls
    assert (vi.plans_computed, vi.plans_reused) == (1, 0)
    assert vi.last_report.cached is False and vi.last_report.sweeps > 0
    for s in (0, 10, 49):  # anywhere inside the cached reachable set: no work at all
        assert vi.plan(model, s) == 1
        assert vi.last_report.cached is True and vi.last_report.sweeps == 0
    assert model.outcome_calls == calls
    assert (vi.plans_computed, vi.plans_reused) == (1, 3)
    # a change (new version) forces a replan, which sees the change
    model.set_outcomes(25, 0, [Outcome(1.0, 50, 20.0, 1)])
    assert vi.plan(model, 25) == 0
    assert (vi.plans_computed, vi.plans_reused) == (2, 3)
    assert vi.last_report.cached is False and model.outcome_calls > calls


def test_new_state_on_unchanged_version_extends_the_plan() -> None:
    model = TableModel(
        {0: {0: [Outcome(1.0, 1, 1.0, 1)]}, 5: {0: [Outcome(1.0, 6, 2.0, 1)]}}, terminal=[1, 6]
    )
    vi = make_vi()
    vi.plan(model, 0)
    assert vi.last_report.states == 2
    assert vi.plan(model, 5) == 0  # not in the cached set: planned, without dropping 0
    assert vi.plans_computed == 2 and vi.last_report.states == 4
    vi.plan(model, 0)
    vi.plan(model, 5)
    assert (vi.plans_computed, vi.plans_reused) == (2, 2)


def test_plans_are_kept_per_model() -> None:
    a, b = chain(5), chain(5, goal=-10.0)
    b.table[0][1] = (Outcome(1.0, 1, -1.0, 1),)  # going on costs; staying is worth 0
    vi = make_vi()
    assert vi.plan(a, 0) == 1
    assert vi.plan(b, 0) == 0
    assert vi.plan(a, 0) == 1 and vi.plan(b, 0) == 0
    assert (vi.plans_computed, vi.plans_reused) == (2, 2)


def test_mutable_outcome_lists_are_not_trusted() -> None:
    model = chain(4)
    model.as_lists = True
    vi = make_vi()
    _, v1, _ = vi.solve(model, 0)
    model.table[3][1] = (Outcome(1.0, 4, 20.0, 1),)
    model.version += 1
    _, v2, _ = vi.solve(model, 0)
    np.testing.assert_allclose(v2, 2 * v1)


def test_sparse_state_ids_give_the_same_answer() -> None:
    dense = random_smdp(5)
    shift = 10**9

    def move(s: int) -> int:
        return s if s == IMAGINED else s + shift

    sparse = TableModel(
        {
            move(s): {
                a: [o._replace(next_state=move(o.next_state)) for o in outs]
                for a, outs in acts.items()
            }
            for s, acts in dense.table.items()
        },
        terminal=[move(s) for s in dense.terminal],
        gamma=dense.gamma,
    )
    s1, v1, _ = make_vi().solve(dense, 0)
    s2, v2, _ = make_vi().solve(sparse, move(0))
    assert [move(s) for s in s1] == s2
    np.testing.assert_allclose(v1, v2, atol=1e-12)


def test_no_actions_or_terminal_state_is_an_error() -> None:
    model = TableModel({0: {0: [Outcome(1.0, 1, 0.0, 1)]}, 2: {}}, terminal=[1])
    vi = make_vi()
    with pytest.raises(ValueError, match="no applicable actions"):
        vi.plan(model, 2)
    with pytest.raises(ValueError, match="terminal"):
        vi.plan(model, 1)
    with pytest.raises(ValueError, match="no applicable actions"):
        vi.solve(model, 9)


def test_bad_next_state_is_an_error() -> None:
    model = TableModel({0: {0: [Outcome(1.0, -2, 0.0, 1)]}})
    with pytest.raises(ValueError, match="IMAGINED"):
        make_vi().plan(model, 0)


def test_cache_does_not_keep_models_alive() -> None:
    vi = make_vi()
    for _ in range(10):
        vi.plan(chain(3), 0)
    gc.collect()
    assert len(vi._models) == 0


def test_unreferenceable_models_are_cached_boundedly() -> None:
    vi = make_vi()
    models = []
    for _ in range(STRONG_CACHE_SIZE + 8):
        m = _NoWeakref(chain(3))
        models.append(m)
        assert vi.plan(m, 0) == 1
    assert len(vi._models) == STRONG_CACHE_SIZE
    assert vi.plan(models[-1], 0) == 1 and vi.last_report.cached
    vi.plan(models[0], 0)  # evicted: planned again
    assert not vi.last_report.cached


class _NoWeakref:
    """Delegates to a TableModel; ``__slots__`` without ``__weakref__``."""

    __slots__ = ("_inner",)

    def __init__(self, inner: TableModel) -> None:
        self._inner = inner

    @property
    def version(self) -> int:
        return self._inner.version

    @property
    def gamma(self) -> float:
        return self._inner.gamma

    def actions(self, state: int) -> Sequence[int]:
        return self._inner.actions(state)

    def outcomes(self, state: int, action: int) -> Sequence[Outcome]:
        return self._inner.outcomes(state, action)

    def is_terminal(self, state: int) -> bool:
        return self._inner.is_terminal(state)

    def reward_bounds(self) -> tuple[float, float]:
        return self._inner.reward_bounds()


def test_registers_itself_through_pluggy() -> None:
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    pm.register(vi_module)
    seen: dict[str, object] = {}
    pm.hook.register_planners(register=seen.__setitem__)
    assert seen == {"value_iteration": ValueIteration}
