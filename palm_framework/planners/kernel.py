"""The value-iteration sweep kernel: one sparse product and one per-state reduce per sweep.

An SMDP to sweep is a set of *columns* (the states with a value) and *pairs* (one per state
and applicable action, grouped by state): ``q = W v + r`` with ``W[pair, col]`` the summed
``P(s', k) gamma**k`` of the pair's outcomes into that column, and ``v[col] = max`` of its
state's pairs.  ``W`` is kept in CSR form (``indptr``, ``indices``, ``data``) and multiplied
by scipy's compiled CSR routine, row by row in outcome order from 0, so ``W v`` is bitwise the
sum an ``np.bincount`` over the outcomes gives (the kernel before this one): the same values,
the same sweeps, the same ties.

:func:`sweep` also restricts the work to what can still move: after its first sweep over
every column, only the columns that can reach (through ``W``) a value that moved in it can
move again, so later sweeps multiply only their pairs' rows.  Each sweep is still exactly a
Jacobi sweep of the whole system: a column that reaches no moved value computes what it
already holds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: Below this many columns the later sweeps run over every column (finding what can move
#: costs more than it saves).
RESTRICT_MIN_COLUMNS = 256
#: From this many entries on, ``W v`` is scipy's compiled CSR loop; below, ``np.bincount``
#: (the same sums, in the same order: smaller systems do not pay scipy's import).
CSR_MIN_ENTRIES = 20_000

_CSR_MATVEC: list[Any] = []


def _csr_matvec() -> Any:
    """scipy's CSR product loop (the one behind ``csr_array @ vector``), imported once."""
    if not _CSR_MATVEC:
        try:
            from scipy.sparse._sparsetools import csr_matvec
        except ImportError:  # pragma: no cover - a scipy without it: the public product
            from scipy.sparse import csr_array

            def csr_matvec(n_row, n_col, indptr, indices, data, x, y):
                y += csr_array((data, indices, indptr), shape=(n_row, n_col)) @ x

        _CSR_MATVEC.append(csr_matvec)
    return _CSR_MATVEC[0]


@dataclass(slots=True)
class SweepMatrix:
    """``q = W v + r`` over ``n_cols`` values, pairs grouped by column (``starts``)."""

    indptr: np.ndarray  # int64, n_pairs + 1
    indices: np.ndarray  # int64 column of each entry
    data: np.ndarray  # float64 weight of each entry
    reward: np.ndarray  # float64 expected immediate reward of each pair
    starts: np.ndarray  # int64 first pair of each column (every column has a pair)
    _entry_row: np.ndarray | None = field(default=None, repr=False)  # pair of each entry
    _csr: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    _padded: tuple[np.ndarray, np.ndarray, int] | bool | None = field(default=None, repr=False)

    @property
    def n_pairs(self) -> int:
        return len(self.reward)

    @property
    def n_cols(self) -> int:
        return len(self.starts)

    def q(self, v: np.ndarray) -> np.ndarray:
        """Every pair's ``W v + r``."""
        return self.product(v) + self.reward

    def product(self, v: np.ndarray) -> np.ndarray:
        """``W v``, each row summed in entry order from 0 (so bitwise the same either way)."""
        n = len(self.reward)
        if len(self.data) >= CSR_MIN_ENTRIES:
            indices = self._indices32()
            assert self._csr is not None  # made by _indices32
            out = np.zeros(n)
            _csr_matvec()(n, len(v), self._csr[0], indices, self.data, v, out)
            return out
        if self._entry_row is None:
            self._entry_row = np.repeat(np.arange(n), np.diff(self.indptr))
        return np.bincount(self._entry_row, weights=self.data * v[self.indices], minlength=n)

    def best(self, v: np.ndarray) -> np.ndarray:
        """Per column, the largest of its pairs' ``W v + r``: one sweep's new values.

        Large systems multiply a copy whose rows are padded to the same number per column
        (empty rows worth ``-inf``), so that the per-column maximum runs over strided
        columns of ``q`` instead of ``np.maximum.reduceat`` (several times slower); the same
        entries in the same order, so the same bits."""
        if len(self.data) < CSR_MIN_ENTRIES or self._padded is False:
            return np.maximum.reduceat(self.q(v), self.starts)
        if self._padded is None:
            self._padded = self._pad()
        padded = self._padded
        if not isinstance(padded, tuple):  # False: padding does not pay here
            return np.maximum.reduceat(self.q(v), self.starts)
        indptr, reward, width = padded
        out = np.zeros(len(reward))
        _csr_matvec()(len(out), len(v), indptr, self._indices32(), self.data, v, out)
        out += reward
        table = out.reshape(-1, width)
        new = table[:, 0].copy()
        for r in range(1, width):
            np.maximum(new, table[:, r], out=new)
        return new

    def _pad(self) -> tuple[np.ndarray, np.ndarray, int] | bool:
        """Row pointers and rewards with every column given ``width`` rows, or False where
        that would add more than half again as many rows."""
        counts = np.diff(np.append(self.starts, self.n_pairs))
        width = int(counts.max())
        if width * self.n_cols > 1.5 * self.n_pairs + 64:
            return False
        rank = np.arange(self.n_pairs) - np.repeat(self.starts, counts)
        at = np.repeat(np.arange(self.n_cols) * width, counts) + rank
        per_row = np.zeros(width * self.n_cols, dtype=np.int64)
        per_row[at] = np.diff(self.indptr)
        indptr = np.zeros(width * self.n_cols + 1, dtype=self._indices32().dtype)
        np.cumsum(per_row, out=indptr[1:])
        reward = np.full(width * self.n_cols, -np.inf)
        reward[at] = self.reward
        return indptr, reward, width

    def _indices32(self) -> np.ndarray:
        """The CSR form with 32-bit indices where they fit (less to read per entry)."""
        if self._csr is None:
            index = np.int32 if len(self.data) < 2**31 and self.n_cols < 2**31 else np.int64
            self._csr = (self.indptr.astype(index), self.indices.astype(index))
        return self._csr[1]

    def rows(self, cols: np.ndarray) -> SweepMatrix:
        """The part of the system whose pairs belong to ``cols`` (columns stay numbered as
        before, so the result multiplies the same full ``v``)."""
        ends = np.append(self.starts[1:], self.n_pairs)
        pairs = ranges(self.starts[cols], ends[cols])
        lo, hi = self.indptr[pairs], self.indptr[pairs + 1]
        entries = ranges(lo, hi)
        indptr = np.zeros(len(pairs) + 1, dtype=np.int64)
        np.cumsum(hi - lo, out=indptr[1:])
        counts = ends[cols] - self.starts[cols]
        starts = np.zeros(len(cols), dtype=np.int64)
        np.cumsum(counts[:-1], out=starts[1:])
        return SweepMatrix(
            indptr, self.indices[entries], self.data[entries], self.reward[pairs], starts
        )


def reduce_max(q: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Per column, the largest of its pairs' ``q`` (every column has at least one pair)."""
    return np.maximum.reduceat(q, starts) if len(starts) else q[:0]


def ranges(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``concatenate([arange(l, h) for l, h in zip(lo, hi)])`` without a Python loop."""
    counts = hi - lo
    ends = np.cumsum(counts)
    if len(ends) == 0:
        return np.zeros(0, dtype=np.int64)
    return np.arange(ends[-1]) + np.repeat(lo - ends + counts, counts)


@dataclass(frozen=True, slots=True)
class SweepResult:
    """The swept values and how the sweeps went."""

    v: np.ndarray
    sweeps: int
    max_delta: float
    converged: bool


def sweep(
    m: SweepMatrix,
    v: np.ndarray,
    max_delta: float,
    max_sweeps: int,
    restrict_min: int = RESTRICT_MIN_COLUMNS,
) -> SweepResult:
    """Jacobi sweeps ``v <- max_a (W v + r)`` from ``v`` until no value moves by ``max_delta``.

    The first sweep covers every column; later ones only the columns that can reach a value
    the first one moved (see the module docstring), once there are ``restrict_min`` columns.
    """
    v = np.array(v, dtype=np.float64)
    sweeps, delta, converged = 0, float("inf"), False
    if m.n_cols == 0:
        return SweepResult(v, 0, 0.0, True)
    part, cols = m, None
    while sweeps < max_sweeps:
        new = part.best(v)
        old = v if cols is None else v[cols]
        change = new - old
        delta = max(float(change.max()), -float(change.min()))
        sweeps += 1
        if cols is None:
            v = new
        else:
            v[cols] = new
        if delta < max_delta:
            converged = True
            break
        if sweeps == 1 and m.n_cols >= restrict_min:
            moved = np.flatnonzero(new != old)
            if 2 * len(moved) > m.n_cols:  # it could not save even half: sweep everything
                continue
            cols = ancestors(m, moved)
            if len(cols) < m.n_cols:
                part = m.rows(cols)
            else:
                cols = None
    return SweepResult(v, sweeps, delta, converged)


def ancestors(m: SweepMatrix, targets: np.ndarray) -> np.ndarray:
    """The columns from which some path through ``W`` leads to one of ``targets`` (sorted,
    ``targets`` included): a breadth-first search on the reversed entries, a layer a step."""
    n = m.n_cols
    pair_col = np.repeat(np.arange(n), np.diff(np.append(m.starts, m.n_pairs)))
    entry_col = np.repeat(pair_col, np.diff(m.indptr))
    by_target = np.argsort(m.indices, kind="stable")
    source = entry_col[by_target]  # the states leading into each column, grouped by column
    first = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(m.indices, minlength=n), out=first[1:])
    reached = np.zeros(n, dtype=bool)
    frontier = np.unique(targets)
    reached[frontier] = True
    while len(frontier):
        before = source[ranges(first[frontier], first[frontier + 1])]
        frontier = np.unique(before[~reached[before]])
        reached[frontier] = True
    return np.flatnonzero(reached)


def sweep_small(
    rows: Sequence[Sequence[tuple[int, float, Sequence[tuple[int, float]]]]],
    v: list[float],
    max_delta: float,
    max_sweeps: int,
) -> tuple[list[float], int, float, bool]:
    """:func:`sweep` in plain Python, for systems of a few states (where one numpy call costs
    more than the whole sweep): per column its pairs ``(action, reward, ((col, weight), ...))``.

    The same arithmetic in the same order (each pair's ``0 + w v + ...`` in entry order, plus
    its reward), so the same bits as the array kernel.  Returns the values, the sweeps, the
    last largest change and whether it converged.
    """
    sweeps, delta, converged = 0, float("inf"), False
    while sweeps < max_sweeps:
        new = [max([r + sum_products(entries, v) for _, r, entries in pairs]) for pairs in rows]
        delta = max([abs(a - b) for a, b in zip(new, v, strict=True)], default=0.0)
        v = new
        sweeps += 1
        if delta < max_delta:
            converged = True
            break
    return v, sweeps, delta, converged


def sum_products(entries: Sequence[tuple[int, float]], v: list[float]) -> float:
    """``0 + w1 v[c1] + w2 v[c2] + ...``, added left to right (as ``np.bincount`` does)."""
    acc = 0.0
    for c, w in entries:
        acc += w * v[c]
    return acc


def q_small(
    rows: Sequence[Sequence[tuple[int, float, Sequence[tuple[int, float]]]]], v: list[float]
) -> list[float]:
    """Every pair's ``W v + r``, pairs grouped by column in order (see :func:`sweep_small`)."""
    return [r + sum_products(entries, v) for pairs in rows for _, r, entries in pairs]
