"""Policy iteration: optimal on random SMDPs (checked against every deterministic policy,
each evaluated by a linear solve), greedy ties drawn at random, plans cached per version."""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np
import pytest
from palm_framework.planners.value_iteration import ValueIteration, ValueIterationSettings
from palm_framework.protocols import IMAGINED, LearnedModel, Outcome, Planner
from pydantic import ValidationError

from palm_example.policy_iteration import PolicyIteration, PolicyIterationSettings

Table = dict[int, dict[int, tuple[Outcome, ...]]]


class TableModel:
    """A LearnedModel read from ``{state: {action: outcomes}}``; ``version`` set by hand."""

    def __init__(self, table: Table, terminal: Sequence[int] = (), gamma: float = 0.9) -> None:
        self.table = table
        self.terminal = set(terminal)
        self.gamma = gamma
        self.version = 0

    def actions(self, state: int) -> Sequence[int]:
        return tuple(self.table.get(state, {}))

    def outcomes(self, state: int, action: int) -> Sequence[Outcome]:
        return self.table[state][action]

    def is_terminal(self, state: int) -> bool:
        return state in self.terminal

    def reward_bounds(self) -> tuple[float, float]:
        rewards = [o.reward for acts in self.table.values() for os in acts.values() for o in os]
        return min(0.0, *rewards), max(0.0, *rewards)


def random_smdp(seed: int, n: int = 6, actions: int = 3, gamma: float = 0.9) -> TableModel:
    """States 0..n-1 with multi-time stochastic outcomes; n-1 terminal; some IMAGINED."""
    rng = np.random.default_rng(seed)
    table: Table = {}
    for s in range(n - 1):
        table[s] = {}
        for a in range(int(rng.integers(1, actions + 1))):
            probs = rng.dirichlet(np.ones(int(rng.integers(1, 4))))
            outs = []
            for p in probs:
                nxt = IMAGINED if rng.random() < 0.1 else int(rng.integers(n))
                outs.append(Outcome(float(p), nxt, float(rng.normal()), int(rng.integers(1, 4))))
            table[s][a] = tuple(outs)
    return TableModel(table, terminal=[n - 1], gamma=gamma)


def best_of_all_policies(model: TableModel, n: int) -> np.ndarray:
    """The optimal values: the elementwise best over every deterministic policy, each
    evaluated exactly by ``numpy.linalg.solve``."""
    live = [s for s in range(n) if not model.is_terminal(s) and model.actions(s)]
    best = np.full(n, -np.inf)
    for choice in itertools.product(*(model.actions(s) for s in live)):
        matrix, rhs = np.eye(n), np.zeros(n)
        for s, a in zip(live, choice, strict=True):
            for o in model.outcomes(s, a):
                rhs[s] += o.probability * o.reward
                if o.next_state != IMAGINED:
                    matrix[s, o.next_state] -= o.probability * model.gamma**o.k
        best = np.maximum(best, np.linalg.solve(matrix, rhs))
    return best


def make(seed: int = 0, **settings: int) -> PolicyIteration:
    return PolicyIteration(PolicyIterationSettings(**settings), np.random.default_rng(seed))


def test_settings_and_protocol() -> None:
    assert PolicyIterationSettings().max_iterations == 1000
    with pytest.raises(ValidationError):
        PolicyIterationSettings(max_iterations=0)
    with pytest.raises(ValidationError):
        PolicyIterationSettings(sweeps=3)
    assert isinstance(make(), Planner)
    assert isinstance(random_smdp(0), LearnedModel)


@pytest.mark.parametrize("seed", range(15))
def test_values_are_those_of_the_best_policy(seed: int) -> None:
    model = random_smdp(seed)
    solution = make(seed).solve(model, 0)
    optimum = best_of_all_policies(model, 6)
    for s in solution.states:
        assert solution.values[s] == pytest.approx(optimum[s], abs=1e-9)
    # the greedy action is optimal, and value iteration agrees to its tolerance
    for s, action in solution.policy.items():
        assert solution.q[s][action] == pytest.approx(optimum[s], abs=1e-9)
    vi = ValueIteration(ValueIterationSettings(max_delta=1e-12), np.random.default_rng(0))
    states, values, _ = vi.solve(model, 0)
    assert sorted(states) == sorted(solution.states)
    for s, v in zip(states, values, strict=True):
        assert solution.values[s] == pytest.approx(v, abs=1e-8)


def test_exact_on_a_hand_computed_chain() -> None:
    # 0 --a0 (k=2)--> 1 --a0--> 2 (terminal, +10 on the way in); 0 --a1--> imagined, +7
    model = TableModel(
        {
            0: {0: (Outcome(1.0, 1, -1.0, 2),), 1: (Outcome(1.0, IMAGINED, 7.0, 1),)},
            1: {0: (Outcome(1.0, 2, 10.0, 1),)},
        },
        terminal=[2],
        gamma=0.9,
    )
    solution = make().solve(model, 0)
    assert solution.states == [0, 1, 2]
    assert solution.values == pytest.approx({0: -1 + 0.81 * 10, 1: 10.0, 2: 0.0})
    assert solution.q[0] == pytest.approx({0: 7.1, 1: 7.0})
    assert solution.policy == {0: 0, 1: 0}
    assert make().plan(model, 0) == 0


def test_exact_ties_are_drawn_at_random_and_others_never() -> None:
    same = (Outcome(1.0, 1, 1.0, 1),)
    model = TableModel({0: {0: same, 1: same, 2: (Outcome(1.0, 1, 0.5, 1),)}, 1: {}}, terminal=[1])
    assert {make(seed).plan(model, 0) for seed in range(30)} == {0, 1}


def test_plans_are_cached_per_version_and_warm_started() -> None:
    model = random_smdp(3)
    planner = make()
    first = planner.plan(model, 0)
    others = [s for s in planner.solve(model, 0).policy if s != 0]
    assert planner.plan(model, 0) == first
    for s in others:
        planner.plan(model, s)  # covered by the first plan
    assert (planner.plans_computed, planner.plans_reused) == (1, 1 + len(others))
    model.version += 1  # nothing really changed: the old policy is optimal at once
    planner.plan(model, 0)
    assert planner.plans_computed == 2
    assert planner.solve(model, 0).iterations == 1
    # a real change is planned for: make action 0 at state 0 by far the best
    model.table[0] = {**model.table[0], 0: (Outcome(1.0, IMAGINED, 100.0, 1),)}
    model.version += 1
    assert planner.plan(model, 0) == 0


def test_refuses_what_it_cannot_solve() -> None:
    model = TableModel({0: {0: (Outcome(1.0, 0, 0.0, 1),)}}, terminal=[1], gamma=1.0)
    with pytest.raises(ValueError, match="gamma < 1"):
        make().plan(model, 0)
    model.gamma = 0.9
    with pytest.raises(ValueError, match="terminal or has no actions"):
        make().plan(model, 1)
    bad = TableModel({0: {0: (Outcome(1.0, -5, 0.0, 1),)}})
    with pytest.raises(ValueError, match="next state -5"):
        make().plan(bad, 0)


def test_max_iterations_stops_early() -> None:
    # a long chain whose first policy (best immediate reward) is wrong everywhere
    n = 8
    table: Table = {}
    for s in range(n):
        table[s] = {0: (Outcome(1.0, IMAGINED, 0.1, 1),), 1: (Outcome(1.0, s + 1, 0.0, 1),)}
    table[n - 1][1] = (Outcome(1.0, n, 10.0, 1),)
    model = TableModel(table, terminal=[n], gamma=0.99)
    full = make().solve(model, 0)
    assert all(full.policy[s] == 1 for s in range(n))
    assert full.iterations > 2
    short = make(max_iterations=1).solve(model, 0)
    assert short.iterations == 1
    assert short.values[0] == pytest.approx(0.1)  # the first policy, evaluated exactly
