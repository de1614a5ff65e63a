"""Exact policy iteration over the reachable part of a learned SMDP, cached per model version.

Each round evaluates the current policy exactly, by one dense linear solve of
``(I - P_pi) v = r_pi`` where ``P_pi`` carries the discount ``gamma**k`` of every multi-time
outcome, then switches every state whose best action beats its current one by more than a
tolerance.  That stops after finitely many rounds at an optimal policy, and its values are
exact up to the linear algebra, with no sweep count to choose.

Dense solves cost ``n**3`` in the ``n`` reachable states: this is a planner for the small
models of subtasks (a few thousand states at most), not for flat problems on large grids.
It needs ``gamma < 1``, for an undiscounted policy that never ends has no finite value.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from palm_framework.hookspecs import hookimpl
from palm_framework.protocols import IMAGINED, LearnedModel
from pydantic import BaseModel, Field

#: A state switches action only for a gain above this (relative to 1 or the value).
IMPROVE_TOLERANCE = 1e-10
#: Actions whose Q-value is within this of the best are tied; the rng picks among them.
TIE_TOLERANCE = 1e-9


class PolicyIterationSettings(BaseModel, extra="forbid"):
    """How many improvement rounds policy iteration may take."""

    max_iterations: int = Field(
        1000,
        ge=1,
        description="Improvement rounds at most (each evaluates its policy exactly); "
        "optimal policies are usually found in a handful.",
    )


@dataclass(frozen=True, slots=True)
class Solution:
    """The reachable states, their values, each action's Q and the greedy action."""

    states: list[int]
    values: dict[int, float]
    q: dict[int, dict[int, float]]
    policy: dict[int, int]
    iterations: int


class _Entry:
    __slots__ = ("policy", "ref", "version")

    def __init__(self, ref: Callable[[], Any]) -> None:
        self.ref = ref
        self.version: int | None = None
        self.policy: dict[int, int] = {}


class PolicyIteration:
    """Greedy planner by exact policy iteration on the states reachable from where it plans.

    Terminal states, states without actions and the imagined state are absorbing with value
    0.  The plan for a model is kept until its ``version`` changes; the next solve starts
    from the previous policy.
    """

    Settings = PolicyIterationSettings

    def __init__(self, settings: PolicyIterationSettings, rng: np.random.Generator) -> None:
        self.settings = settings
        self.rng = rng
        self.plans_computed = 0
        self.plans_reused = 0
        self._cache: dict[int, _Entry] = {}
        self._strong: list[Any] = []  # models that cannot be weakly referenced: kept alive

    def plan(self, model: LearnedModel, state: int) -> int:
        """The greedy action at ``state``; reuses the plan while the model is unchanged."""
        entry = self._entry(model)
        if entry.version == model.version and state in entry.policy:
            self.plans_reused += 1
            return entry.policy[state]
        solution = self.solve(model, state)
        if entry.version != model.version:
            entry.policy = {}
        entry.policy.update(solution.policy)
        entry.version = model.version
        self.plans_computed += 1
        return solution.policy[state]

    def solve(self, model: LearnedModel, state: int) -> Solution:
        """Solve the SMDP reachable from ``state`` exactly; leaves the cached plan alone."""
        if not model.gamma < 1.0:
            raise ValueError("policy iteration evaluates policies exactly and needs gamma < 1")
        if model.is_terminal(state) or not model.actions(state):
            raise ValueError(f"state {state} is terminal or has no actions: nothing to plan")
        states = _reachable(model, state)
        index = {s: i for i, s in enumerate(states)}
        n = len(states)
        # Every (state, action) pair and its outcomes, flattened.
        pair_state: list[int] = []
        pair_action: list[int] = []
        o_pair: list[int] = []
        o_prob: list[float] = []
        o_reward: list[float] = []
        o_weight: list[float] = []
        o_next: list[int] = []
        gamma = float(model.gamma)
        for i, s in enumerate(states):
            for a in model.actions(s):
                pair = len(pair_action)
                pair_state.append(i)
                pair_action.append(a)
                for o in model.outcomes(s, a):
                    o_pair.append(pair)
                    o_prob.append(o.probability)
                    o_reward.append(o.reward)
                    o_weight.append(o.probability * gamma**o.k)
                    o_next.append(index.get(o.next_state, -1) if o.next_state >= 0 else -1)
        n_pairs = len(pair_action)
        owner = np.asarray(pair_state)
        of_pair = np.asarray(o_pair)
        r_bar = np.bincount(of_pair, np.asarray(o_prob) * np.asarray(o_reward), n_pairs)
        nxt, weight = np.asarray(o_next), np.asarray(o_weight)
        live = nxt >= 0  # absorbing successors add nothing
        live_pair, live_next, live_weight = of_pair[live], nxt[live], weight[live]
        # the rows of absorbing states (terminal, or without actions) stay v = 0
        has_pairs = np.zeros(n, dtype=bool)
        has_pairs[owner] = True
        starts = np.searchsorted(owner, np.arange(n))

        def q_of(v: np.ndarray) -> np.ndarray:
            return r_bar + np.bincount(live_pair, live_weight * v[live_next], n_pairs)

        choice = self._initial_policy(model, states, starts, has_pairs, pair_action, r_bar)
        iterations = 0
        while True:
            iterations += 1
            v = self._evaluate(n, choice, has_pairs, r_bar, live_pair, live_next, live_weight)
            q = q_of(v)
            best = _segment_argmax(q, owner, n)
            gain = q[best] - q[choice]
            switch = has_pairs & (gain > IMPROVE_TOLERANCE * np.maximum(1.0, np.abs(v)))
            if not switch.any() or iterations >= self.settings.max_iterations:
                break
            choice = np.where(switch, best, choice)
        policy = self._greedy(q, owner, has_pairs, pair_action, states)
        values = {s: float(v[i]) for i, s in enumerate(states)}
        q_table: dict[int, dict[int, float]] = {}
        for p in range(n_pairs):
            q_table.setdefault(states[pair_state[p]], {})[pair_action[p]] = float(q[p])
        return Solution(states, values, q_table, policy, iterations)

    # ------------------------------------------------------------------ internals

    def _entry(self, model: LearnedModel) -> _Entry:
        key = id(model)
        entry = self._cache.get(key)
        if entry is not None and entry.ref() is model:
            return entry
        try:
            ref: Callable[[], Any] = weakref.ref(
                model, lambda _, key=key: self._cache.pop(key, None)
            )
        except TypeError:
            self._strong.append(model)
            ref = (lambda m: lambda: m)(model)
        entry = self._cache[key] = _Entry(ref)
        return entry

    def _initial_policy(
        self,
        model: LearnedModel,
        states: list[int],
        starts: np.ndarray,
        has_pairs: np.ndarray,
        pair_action: list[int],
        r_bar: np.ndarray,
    ) -> np.ndarray:
        """The last plan's action where it still applies, else the best immediate reward."""
        entry = self._cache.get(id(model))
        previous = entry.policy if entry is not None else {}
        ends = [*starts[1:].tolist(), len(pair_action)]
        choice = np.zeros(len(states), dtype=np.int64)
        for i, s in enumerate(states):
            if not has_pairs[i]:
                continue
            lo, hi = int(starts[i]), ends[i]
            actions = pair_action[lo:hi]
            old = previous.get(s)
            if old in actions:
                choice[i] = lo + actions.index(old)
            else:
                choice[i] = lo + int(np.argmax(r_bar[lo:hi]))
        return choice

    @staticmethod
    def _evaluate(
        n: int,
        choice: np.ndarray,
        has_pairs: np.ndarray,
        r_bar: np.ndarray,
        live_pair: np.ndarray,
        live_next: np.ndarray,
        live_weight: np.ndarray,
    ) -> np.ndarray:
        """Solve ``(I - P_pi) v = r_pi`` for the policy ``choice`` (pair per state)."""
        row_of_pair = np.full(len(r_bar), -1, dtype=np.int64)
        rows = np.flatnonzero(has_pairs)
        row_of_pair[choice[rows]] = rows
        used = row_of_pair[live_pair] >= 0
        matrix = np.eye(n)
        np.add.at(matrix, (row_of_pair[live_pair[used]], live_next[used]), -live_weight[used])
        rhs = np.zeros(n)
        rhs[rows] = r_bar[choice[rows]]
        return np.linalg.solve(matrix, rhs)

    def _greedy(
        self,
        q: np.ndarray,
        owner: np.ndarray,
        has_pairs: np.ndarray,
        pair_action: list[int],
        states: list[int],
    ) -> dict[int, int]:
        """Per state with actions, one drawn uniformly among those within TIE_TOLERANCE."""
        best = np.full(len(states), -np.inf)
        np.maximum.at(best, owner, q)
        tied = q >= best[owner] - TIE_TOLERANCE
        candidates: dict[int, list[int]] = {}
        for p in np.flatnonzero(tied).tolist():
            candidates.setdefault(int(owner[p]), []).append(pair_action[p])
        policy = {}
        for i in np.flatnonzero(has_pairs).tolist():
            options = candidates[i]
            pick = (
                options[0] if len(options) == 1 else options[int(self.rng.integers(len(options)))]
            )
            policy[states[i]] = pick
        return policy


def _reachable(model: LearnedModel, root: int) -> list[int]:
    """``root`` and every real state its outcomes reach, in discovery order."""
    states, seen = [root], {root}
    pos = 0
    while pos < len(states):
        s = states[pos]
        pos += 1
        if model.is_terminal(s):
            continue
        for a in model.actions(s):
            for o in model.outcomes(s, a):
                nxt = o.next_state
                if nxt == IMAGINED:
                    continue
                if nxt < 0:
                    raise ValueError(f"outcome {o!r} names next state {nxt}")
                if nxt not in seen:
                    seen.add(nxt)
                    states.append(nxt)
    return states


def _segment_argmax(q: np.ndarray, owner: np.ndarray, n: int) -> np.ndarray:
    """Per state, the index of its first best pair (0 for states without pairs)."""
    order = np.lexsort((np.arange(len(q)), -q, owner))
    first = np.ones(len(q), dtype=bool)
    first[1:] = owner[order][1:] != owner[order][:-1]
    best = np.zeros(n, dtype=np.int64)
    best[owner[order][first]] = order[first]
    return best


@hookimpl
def register_planners(register: Callable[[str, Any], None]) -> None:
    """Offer exact policy iteration as the planner ``policy_iteration``."""
    register("policy_iteration", PolicyIteration)
