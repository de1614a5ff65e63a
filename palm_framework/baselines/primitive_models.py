"""R-MAX models of the primitive actions over ground states, shared by every R-MAXQ subtask.

Unlike PALM's per-subtask abstract models, R-MAXQ keeps one model per primitive action over
the task's ground states: what a move does in a cell is learned once, whichever subtask made
it.  Ground states are interned to small integers as they are met.

An option model "row" (:class:`Row`) says, for one action (primitive or subtask) taken in one
ground state, its expected discounted reward, the discounted mass that ends in R-MAX's
imagined state (an unknown pair, worth ``vmax`` to whoever weighs it), and the discounted
distribution of the ground states where it ends.  The discount is folded into the weights,
so a row of a primitive has weights ``gamma * P(s' | s, a)``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal, NamedTuple

import numpy as np

from palm_framework.state import Action, State

_EMPTY_IDS = np.zeros(0, dtype=np.int64)
_EMPTY_WEIGHTS = np.zeros(0)


class Row(NamedTuple):
    """An option model at one ground state: reward, imagined mass, ends and their weights."""

    reward: float
    imagined: float
    ends: np.ndarray  # ground state ids
    weights: np.ndarray  # discounted probabilities

    def close_to(self, other: Row, tolerance: float = 1e-9) -> bool:
        """Whether two rows say the same, within ``tolerance`` on every figure."""
        if abs(self.reward - other.reward) > tolerance:
            return False
        if abs(self.imagined - other.imagined) > tolerance:
            return False
        if not np.array_equal(self.ends, other.ends):
            return False
        return bool(np.all(np.abs(self.weights - other.weights) <= tolerance))


#: The row of an unknown primitive pair: straight to the imagined state.
UNKNOWN = Row(0.0, 1.0, _EMPTY_IDS, _EMPTY_WEIGHTS)
#: The row of a state where nothing can be done: nothing happens, nothing is gained.
STUCK = Row(0.0, 0.0, _EMPTY_IDS, _EMPTY_WEIGHTS)

Refresh = Literal["never", "doubling", "always"]
Pair = tuple[int, Action]


class PrimitiveModels:
    """Counts of every primitive (ground state, action) pair, and the rows they make.

    A pair is known after ``m`` tries; ``refresh`` says whether its later tries re-estimate
    it, as for the ``rmax`` learner.  ``on_change(state id, action)`` is called whenever a
    pair's row changes, so the subtasks that read it can be solved again.
    """

    def __init__(self, m: int, gamma: float, refresh: Refresh) -> None:
        self.m = m
        self.gamma = gamma
        self.refresh = refresh
        self.states: list[State] = []
        self.index: dict[State, int] = {}
        self._tries: dict[Pair, int] = {}
        self._tally: dict[Pair, dict[int, int]] = {}
        self._reward_sum: dict[Pair, float] = {}
        self._known: dict[Pair, Row] = {}
        self.changes = 0
        self.on_change: Callable[[int, Action], None] | None = None

    def intern(self, state: State) -> int:
        found = self.index.get(state)
        if found is None:
            found = self.index[state] = len(self.states)
            self.states.append(state)
        return found

    def row(self, state: int, action: Action) -> Row:
        return self._known.get((state, action), UNKNOWN)

    def is_known(self, state: int, action: Action) -> bool:
        return (state, action) in self._known

    def known_pairs(self) -> int:
        return len(self._known)

    def update(self, state: int, action: Action, next_state: int, reward: float) -> None:
        """Count one primitive transition; re-estimate the pair when it is due."""
        pair = (state, action)
        known = pair in self._known
        if known and self.refresh == "never":
            return
        tally = self._tally.setdefault(pair, {})
        tally[next_state] = tally.get(next_state, 0) + 1
        self._reward_sum[pair] = self._reward_sum.get(pair, 0.0) + reward
        n = self._tries[pair] = self._tries.get(pair, 0) + 1
        if n == self.m or (known and self._refresh_due(n)):
            self._estimate(pair, n)

    def _refresh_due(self, n: int) -> bool:
        if self.refresh == "always":
            return True
        ratio, rest = divmod(n, self.m)
        return rest == 0 and ratio & (ratio - 1) == 0

    def _estimate(self, pair: Pair, n: int) -> None:
        tally = self._tally[pair]
        ends = np.array(sorted(tally), dtype=np.int64)
        weights = np.array([self.gamma * tally[s] / n for s in ends.tolist()])
        row = Row(self._reward_sum[pair] / n, 0.0, ends, weights)
        old = self._known.get(pair)
        if old is not None and old.close_to(row, 0.0):
            return
        self._known[pair] = row
        self.changes += 1
        if self.on_change is not None:
            self.on_change(*pair)
