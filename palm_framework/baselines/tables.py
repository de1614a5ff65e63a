"""Growing numpy tables of an R-MAXQ solver: its pairs' rows, and what it knows of states.

Domains only grow, so both tables append and double their capacity as needed; their live
parts are views of the first ``n`` entries.
"""

from __future__ import annotations

import numpy as np

from palm_framework.baselines.primitive_models import Row

#: The status of a ground state for one subtask: not looked at yet, running, ended.
UNSEEN, RUN, END = 0, 1, 2


class PairTable:
    """Per pair: its state's domain index and its child's row, padded to a common width."""

    def __init__(self) -> None:
        self.n = 0
        self._state = np.zeros(0, dtype=np.int64)
        self._raw = np.zeros(0)
        self._imagined = np.zeros(0)
        self._ends = np.full((0, 1), -1, dtype=np.int64)
        self._weights = np.zeros((0, 1))

    def add(self, state: int, count: int) -> int:
        """Append ``count`` pairs of domain state ``state``; return the first one's index."""
        first = self.n
        self.n += count
        self._grow(self.n, 1)
        self._state[first : self.n] = state
        return first

    def write(self, j: int, row: Row) -> None:
        width = len(row.ends)
        self._grow(self.n, width)
        self._raw[j] = row.reward
        self._imagined[j] = row.imagined
        self._ends[j, :width] = row.ends
        self._ends[j, width:] = -1
        self._weights[j, :width] = row.weights
        self._weights[j, width:] = 0.0

    @property
    def state(self) -> np.ndarray:
        return self._state[: self.n]

    @property
    def raw(self) -> np.ndarray:
        return self._raw[: self.n]

    @property
    def imagined(self) -> np.ndarray:
        return self._imagined[: self.n]

    @property
    def ends(self) -> np.ndarray:
        """Ground state ids of each pair's ends, -1 in the padding."""
        return self._ends[: self.n]

    @property
    def weights(self) -> np.ndarray:
        return self._weights[: self.n]

    def _grow(self, n: int, width: int) -> None:
        rows, cols = self._ends.shape
        if n <= rows and width <= cols:
            return
        new_rows, new_cols = (max(n, 2 * rows, 64) if n > rows else rows), max(width, cols)
        ends = np.full((new_rows, new_cols), -1, dtype=np.int64)
        weights = np.zeros((new_rows, new_cols))
        ends[:rows, :cols] = self._ends
        weights[:rows, :cols] = self._weights
        self._ends, self._weights = ends, weights
        if new_rows > rows:
            extra = new_rows - rows
            self._state = np.r_[self._state, np.zeros(extra, dtype=np.int64)]
            self._raw = np.r_[self._raw, np.zeros(extra)]
            self._imagined = np.r_[self._imagined, np.zeros(extra)]


class StateTable:
    """Per ground state id: its domain index (-1 if none), status, and value where it ends."""

    def __init__(self) -> None:
        self.local = np.full(0, -1, dtype=np.int64)
        self.status = np.zeros(0, dtype=np.int8)
        self.value = np.zeros(0)

    def cover(self, state: int) -> None:
        """Make room for ground state id ``state``."""
        if state < len(self.status):
            return
        old = len(self.status)
        extra = max(state + 1, 2 * old, 64) - old
        self.local = np.r_[self.local, np.full(extra, -1, dtype=np.int64)]
        self.status = np.r_[self.status, np.zeros(extra, dtype=np.int8)]
        self.value = np.r_[self.value, np.zeros(extra)]
