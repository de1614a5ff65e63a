"""Table-backed learned models, random SMDPs and an exact solver, for planner tests."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from palm_framework.abstract_space import AbstractSpace, Ending
from palm_framework.learners.e3 import E3, E3Settings
from palm_framework.learners.rmax import RMax, RMaxSettings
from palm_framework.protocols import IMAGINED, LearnerContext, Outcome, PseudoRewards

Table = dict[int, dict[int, Sequence[Outcome]]]


class TableModel:
    """A LearnedModel read from a table ``{state: {action: outcomes}}``.

    ``outcome_calls`` counts calls of :meth:`outcomes`, so tests can see whether a planner
    did any work.  ``as_lists`` makes it hand out fresh lists instead of stored tuples.
    """

    def __init__(
        self,
        table: Table,
        terminal: Iterable[int] = (),
        gamma: float = 0.95,
        as_lists: bool = False,
    ) -> None:
        self.table: Table = {s: {a: tuple(o) for a, o in acts.items()} for s, acts in table.items()}
        self.terminal = set(terminal)
        self.gamma = gamma
        self.version = 0
        self.as_lists = as_lists
        self.outcome_calls = 0

    def actions(self, state: int) -> Sequence[int]:
        return tuple(self.table.get(state, {}))

    def outcomes(self, state: int, action: int) -> Sequence[Outcome]:
        self.outcome_calls += 1
        outs = self.table[state][action]
        return list(outs) if self.as_lists else outs

    def is_terminal(self, state: int) -> bool:
        return state in self.terminal

    def reward_bounds(self) -> tuple[float, float]:
        rewards = [o.reward for acts in self.table.values() for outs in acts.values() for o in outs]
        return min([0.0, *rewards]), max([0.0, *rewards])

    def set_outcomes(self, state: int, action: int, outcomes: Sequence[Outcome]) -> None:
        """Change one pair (adding it if new) and bump the version, like a learner would."""
        self.table.setdefault(state, {})[action] = tuple(outcomes)
        self.version += 1


def random_smdp(
    seed: int,
    n_states: int = 12,
    n_actions: int = 4,
    max_k: int = 3,
    n_terminal: int = 2,
    gamma: float = 0.95,
    n_unreachable: int = 2,
) -> TableModel:
    """A random SMDP from state 0: multi-time outcomes, terminals, some IMAGINED outcomes.

    The last ``n_unreachable`` states only lead among themselves, so nothing reaches them
    from state 0.  Some outcomes share a next state but differ in ``k``.
    """
    rng = np.random.default_rng(seed)
    reach = n_states - n_unreachable
    terminal = set(range(reach - n_terminal, reach))
    table: Table = {}
    for s in range(n_states):
        if s in terminal:
            continue
        pool = np.arange(reach) if s < reach else np.arange(reach, n_states)
        n_acts = int(rng.integers(1, n_actions + 1))
        acts = rng.choice(n_actions + 2, size=n_acts, replace=False)
        table[s] = {}
        for a in acts:
            n_out = int(rng.integers(1, 5))
            probs = rng.dirichlet(np.ones(n_out))
            outs = []
            for p in probs:
                nxt = IMAGINED if rng.random() < 0.1 and s < reach else int(rng.choice(pool))
                k = int(rng.integers(1, max_k + 1))
                outs.append(Outcome(float(p), nxt, float(rng.normal()), k))
            if n_out > 1 and rng.random() < 0.5:  # same next state, another duration
                o = outs[0]
                outs[0] = o._replace(probability=o.probability / 2)
                outs.append(o._replace(probability=o.probability / 2, k=o.k % max_k + 1))
            table[s][int(a)] = outs
    return TableModel(table, terminal, gamma)


def reachable(model: TableModel, start: int) -> set[int]:
    """Plain breadth-first reachability, the reference for the planner's."""
    seen, todo = {start}, [start]
    while todo:
        s = todo.pop()
        if model.is_terminal(s):
            continue
        for a in model.actions(s):
            for o in model.outcomes(s, a):
                if o.next_state != IMAGINED and o.next_state not in seen:
                    seen.add(o.next_state)
                    todo.append(o.next_state)
    return seen


def exact_solution(
    model: TableModel, states: Sequence[int]
) -> tuple[dict[int, float], dict[int, dict[int, float]]]:
    """Optimal values and Q by policy iteration, each policy evaluated by a linear solve.

    ``states`` must be closed under the model's outcomes (e.g. a reachable set).
    """
    pos = {s: i for i, s in enumerate(states)}
    n = len(states)
    live = [s for s in states if not model.is_terminal(s) and model.actions(s)]

    def backup(s: int, a: int, v: np.ndarray) -> tuple[float, np.ndarray]:
        r, row = 0.0, np.zeros(n)
        for o in model.outcomes(s, a):
            r += o.probability * o.reward
            if o.next_state != IMAGINED:
                row[pos[o.next_state]] += o.probability * model.gamma**o.k
        return r, row

    policy = {s: model.actions(s)[0] for s in live}
    v = np.zeros(n)
    for _ in range(1000):
        p_mat, r_vec = np.zeros((n, n)), np.zeros(n)
        for s in live:
            r_vec[pos[s]], p_mat[pos[s]] = backup(s, policy[s], v)
        v = np.linalg.solve(np.eye(n) - p_mat, r_vec)
        q = {
            s: {a: (lambda rr: rr[0] + rr[1] @ v)(backup(s, a, v)) for a in model.actions(s)}
            for s in live
        }
        stable = True
        for s in live:
            best = max(q[s], key=q[s].__getitem__)
            if q[s][best] > q[s][policy[s]] + 1e-12:
                policy[s] = best
                stable = False
        if stable:
            return {s: float(v[pos[s]]) for s in states}, q
    raise AssertionError("policy iteration did not converge")


def grid_learning(  # type: ignore[no-untyped-def]
    seed: int,
    width: int,
    steps: int,
    m: int,
    refresh: str,
    kind: str = "rmax",
    step_reward: float = -1.0,
):
    """A random walk on a slippery grid fed to R-MAX (or E3); yields (model, state) after
    each transition.  Transitions last 1 or 2 steps; the far corner is the goal (10)."""
    rng = np.random.default_rng(seed)
    space = AbstractSpace()
    moves = [(1, 0), (-1, 0), (0, 1), (0, -1)]
    acts = [space.action_id(mv) for mv in moves]
    goal = (width - 1, width - 1)

    def observe(cell: tuple[int, int]) -> int:
        return space.observe(cell, Ending.GOAL if cell == goal else Ending.RUNNING, acts)

    context = LearnerContext(space, 0.95, PseudoRewards(goal=10.0, step=step_reward), rng)
    learner: RMax | E3 = (
        RMax(RMaxSettings(m=m, refresh=refresh), context)  # type: ignore[arg-type]
        if kind == "rmax"
        else E3(E3Settings(m=m), context)
    )
    cell = (0, 0)
    s = observe(cell)
    for _ in range(steps):
        a = int(rng.integers(4))
        dx, dy = moves[a] if rng.random() < 0.8 else moves[int(rng.integers(4))]
        nxt = (min(max(cell[0] + dx, 0), width - 1), min(max(cell[1] + dy, 0), width - 1))
        s2 = observe(nxt)
        learner.update(s, a, s2, 10.0 if nxt == goal else step_reward, int(rng.integers(1, 3)))
        cell, s = ((0, 0), observe((0, 0))) if nxt == goal else (nxt, s2)
        yield learner.model, s
