"""A learned model's rows, flattened once and patched as the model changes.

A planner that sweeps a model needs it as arrays: per (state, action) pair its expected
reward and its discounted successor weights.  Building those from the model at every replan
costs far more than the sweep; so they are kept per model, by *slot* (a state's place in the
store), and only the states the model reports changed (:class:`~palm_framework.protocols.
HasChangeLog`) are read again, as arrays when the model hands them over
(:class:`~palm_framework.protocols.HasOutcomeArrays`), else from ``outcomes``.  A re-read row
is appended and its old place left as garbage, which a compaction drops once it is half
the store.

Two forms are kept, because PALM's replans are mostly tiny (a handful of states) and a numpy
call costs more than a few Python operations: every row as a Python tuple (what small
systems are solved from, see :func:`~palm_framework.planners.kernel.sweep_small`), and the
flattened numpy arrays (what large systems are assembled from, without a Python loop),
brought up to date with the Python rows only when a large system needs them.  Rows read in
bulk (many at once, as a cold start does) go to the arrays first, and to Python tuples only
if a small system asks.
"""

from __future__ import annotations

from collections.abc import Callable, Container, Sequence

import numpy as np

from palm_framework.planners.kernel import SweepMatrix, ranges
from palm_framework.protocols import IMAGINED, Outcome, OutcomeArrays, discount, discounts

#: A state's row in Python: per pair ``(action, reward, ((next slot, weight), ...))``.
PyRow = tuple[tuple[int, float, tuple[tuple[int, float], ...]], ...]

#: Rows read with more outcomes than this at once go straight to the arrays.
BULK_OUTCOMES = 2048
#: Ids below this many times the store's size (plus a floor) map to slots by a table.
_TABLE_SLACK = 4
_TABLE_FLOOR = 65536


class _Grow:
    """A numpy array that grows at its end, amortised."""

    __slots__ = ("data", "size")

    def __init__(self, dtype: type) -> None:
        self.data: np.ndarray = np.zeros(16, dtype=dtype)
        self.size = 0

    def view(self) -> np.ndarray:
        return self.data[: self.size]

    def extend(self, values: np.ndarray) -> int:
        """Append ``values``; return where they start."""
        at, n = self.size, len(values)
        if at + n > len(self.data):
            grown = np.zeros(max(2 * len(self.data), at + n), dtype=self.data.dtype)
            grown[:at] = self.data[:at]
            self.data = grown
        self.data[at : at + n] = values
        self.size = at + n
        return at

    def reset(self, values: np.ndarray) -> None:
        self.size = 0
        self.extend(values)


class FlatModel:
    """The rows of one model's states, by slot.

    A Python row is a tuple of pairs ``(action, reward, ((next slot, weight), ...))`` with
    ``reward`` the pair's ``sum(P r)`` (in outcome order, from 0) and ``weight`` its
    ``P gamma**k``, real successors only.  The arrays hold the same: per slot its pair range;
    per pair its action, reward and outcome range; per outcome the successor's slot (-1 for
    the imagined state) and weight.  A state with no pairs (terminal or without actions) is
    absorbing, worth 0.
    """

    def __init__(self) -> None:
        self.ids: list[int] = []  # slot -> state id
        self.slot_of: dict[int, int] = {}
        self.fresh = bytearray()  # per slot: its row matches the model
        #: per slot, its distinct real successors' slots (None: not made yet)
        self.succ: list[tuple[int, ...] | None] = []
        #: per slot, its Python row (None: only in the arrays)
        self.rows: list[PyRow | None] = []
        self._unsynced: dict[int, None] = {}  # slots whose arrays lag their Python row
        self.p_lo, self.p_hi = _Grow(np.int64), _Grow(np.int64)
        self.action, self.reward = _Grow(np.int64), _Grow(np.float64)
        self.o_lo, self.o_hi = _Grow(np.int64), _Grow(np.int64)
        self.nxt, self.weight = _Grow(np.int64), _Grow(np.float64)
        self._live_pairs = 0
        self._col_of = np.full(1, -1, dtype=np.int64)
        self._table = np.full(0, -1, dtype=np.int64)  # id -> slot, for small ids (see slots)
        self._tabled = 0  # slots the table knows
        self._bulk_read = False  # whether the last refresh read rows in bulk
        #: per slot, what ``outcomes`` returned when its row was read (models without arrays)
        self.read: dict[int, tuple[tuple[int, ...], tuple[object, ...]]] = {}

    def __len__(self) -> int:
        return len(self.ids)

    # ------------------------------------------------------------------ slots

    def slot(self, state: int) -> int:
        """The slot of ``state``, made (not fresh, no row) if it has none."""
        found = self.slot_of.get(state)
        if found is None:
            found = self.slot_of[state] = len(self.ids)
            self.ids.append(state)
            self.fresh.append(0)
            self.succ.append(())
            self.rows.append(())
        return found

    def slots(self, ids: np.ndarray) -> np.ndarray:
        """The slot of each state id (made where missing), for many ids at once."""
        ids = np.asarray(ids, dtype=np.int64)
        if len(ids) > 256 and int(ids.max()) < _TABLE_SLACK * (len(self.ids) + len(ids)) + (
            _TABLE_FLOOR
        ):
            return self._slots_by_table(ids)
        slot_of = self.slot_of
        listed = ids.tolist()
        new = [x for x in dict.fromkeys(listed) if x not in slot_of]
        if new:
            self._add(new)
        get = slot_of.__getitem__
        return np.fromiter(map(get, listed), np.int64, len(listed))

    def _add(self, new: list[int]) -> None:
        """Give slots to these new state ids, in order."""
        start, n = len(self.ids), len(new)
        self.slot_of.update(zip(new, range(start, start + n), strict=True))
        self.ids.extend(new)
        self.fresh.extend(bytes(n))
        self.succ.extend([()] * n)
        self.rows.extend([()] * n)

    def _slots_by_table(self, ids: np.ndarray) -> np.ndarray:
        """:meth:`slots` through a table id -> slot (ids are small integers)."""
        top = int(ids.max())
        table = self._table
        if len(table) <= top:
            table = np.full(max(top + 1, 2 * len(table)), -1, dtype=np.int64)
            table[: len(self._table)] = self._table
            self._table = table
        if self._tabled < len(self.ids):  # slots made one by one since the table was used
            made = np.asarray(self.ids[self._tabled :], dtype=np.int64)
            fits = made < len(table)
            table[made[fits]] = np.arange(self._tabled, len(self.ids))[fits]
            self._tabled = len(self.ids)
        found = table[ids]
        missing = found < 0
        if missing.any():
            mark = np.zeros(top + 1, dtype=bool)
            mark[ids[missing]] = True
            new = np.flatnonzero(mark)
            table[new] = np.arange(len(self.ids), len(self.ids) + len(new))
            self._add(new.tolist())
            self._tabled = len(self.ids)
            found = table[ids]
        return found

    def forget_rows(self, ids: Sequence[int] | None) -> None:
        """Mark the rows of these states (all, for None) as to be read again."""
        fresh = self.fresh
        if ids is None:
            self.fresh = bytearray(len(fresh))
            return
        slot_of = self.slot_of
        for x in ids:
            found = slot_of.get(x)
            if found is not None:
                fresh[found] = 0

    # ------------------------------------------------------------------ rows

    def install(self, slots: Sequence[int], arrays: OutcomeArrays) -> None:
        """Make ``arrays`` (rows of the states of ``slots``, in that order) their rows."""
        if (
            len(arrays.action) != len(arrays.outcome_start) - 1
            or len(arrays.pair_start) != len(slots) + 1
        ):
            raise ValueError("outcome arrays: pair_start or outcome_start has the wrong length")
        if len(arrays.next_state) > BULK_OUTCOMES:
            self._install_arrays(np.asarray(slots, dtype=np.int64), arrays)
            return
        pair_start = arrays.pair_start.tolist()
        outcome_start = arrays.outcome_start.tolist()
        action = arrays.action.tolist()
        nxt = arrays.next_state.tolist()
        prob = arrays.probability.tolist()
        reward = arrays.reward.tolist()
        discount = arrays.discount.tolist()
        slot, rows, succ, fresh = self.slot, self.rows, self.succ, self.fresh
        unsynced = self._unsynced
        for i, at in enumerate(slots):
            pairs = []
            nexts: dict[int, None] = {}
            for j in range(pair_start[i], pair_start[i + 1]):
                r = 0.0  # sum(P r) in outcome order from 0: what np.bincount gives
                entries = []
                for o in range(outcome_start[j], outcome_start[j + 1]):
                    p, y = prob[o], nxt[o]
                    r += p * reward[o]
                    if y >= 0:
                        y = slot(y)
                        entries.append((y, p * discount[o]))
                        nexts[y] = None
                    elif y != IMAGINED:
                        raise ValueError(
                            f"an outcome names next state {y}; ids are >= 0 or IMAGINED"
                        )
                pairs.append((action[j], r, tuple(entries)))
            rows[at] = tuple(pairs)
            succ[at] = tuple(nexts)
            fresh[at] = 1
            unsynced[at] = None

    def install_outcomes(
        self,
        slots: Sequence[int],
        rows: Sequence[Sequence[tuple[int, Sequence[Outcome]]]],
        gamma: float,
    ) -> None:
        """:meth:`install` from ``Outcome`` tuples (per slot, its pairs ``(action,
        outcomes)``), without arrays: for a few rows, where building arrays costs more than
        the rows.  The same arithmetic in the same order, so the same rows."""
        slot, store, succ, fresh = self.slot, self.rows, self.succ, self.fresh
        unsynced = self._unsynced
        for at, row in zip(slots, rows, strict=True):
            pairs = []
            nexts: dict[int, None] = {}
            for a, outs in row:
                r = 0.0  # sum(P r) in outcome order from 0, as install adds it
                entries = []
                for p, y, reward, k in outs:
                    r += p * reward
                    if y >= 0:
                        y = slot(y)
                        entries.append((y, p * discount(gamma, k)))
                        nexts[y] = None
                    elif y != IMAGINED:
                        raise ValueError(
                            f"an outcome names next state {y}; ids are >= 0 or IMAGINED"
                        )
                pairs.append((a, r, tuple(entries)))
            store[at] = tuple(pairs)
            succ[at] = tuple(nexts)
            fresh[at] = 1
            unsynced[at] = None

    def _install_arrays(self, slots: np.ndarray, arrays: OutcomeArrays) -> None:
        """:meth:`install` for many rows: straight into the arrays."""
        pair_start = np.asarray(arrays.pair_start, dtype=np.int64)
        outcome_start = np.asarray(arrays.outcome_start, dtype=np.int64)
        nxt_ids = np.asarray(arrays.next_state, dtype=np.int64)
        prob = np.asarray(arrays.probability, dtype=np.float64)
        n_pairs, n_out = len(arrays.action), len(nxt_ids)
        bad = (nxt_ids < 0) & (nxt_ids != IMAGINED)
        if bad.any():
            x = int(nxt_ids[np.argmax(bad)])
            raise ValueError(f"an outcome names next state {x}; ids are >= 0 or IMAGINED")
        o_pair = np.repeat(np.arange(n_pairs), np.diff(outcome_start))
        # Per pair, sum(P r) in outcome order from 0 (np.bincount adds in order).
        reward = np.bincount(
            o_pair, weights=prob * np.asarray(arrays.reward, dtype=np.float64), minlength=n_pairs
        )
        weight = prob * np.asarray(arrays.discount, dtype=np.float64)
        real = nxt_ids >= 0
        nxt = np.full(n_out, -1, dtype=np.int64)
        nxt[real] = self.slots(nxt_ids[real])
        action = np.asarray(arrays.action, dtype=np.int64)
        self._store(slots, pair_start, action, reward, outcome_start, nxt, weight)
        self._bulk_read = True
        # No Python row or successor tuple: both are made from the arrays if asked for.
        first, n = int(slots[0]) if len(slots) else 0, len(slots)
        if n and int(slots[-1]) == first + n - 1 and bool((np.diff(slots) == 1).all()):
            self.succ[first : first + n] = [None] * n  # a run of slots, as a cold read gives
            self.rows[first : first + n] = [None] * n
            self.fresh[first : first + n] = b"\x01" * n
        else:
            succ, rows, fresh = self.succ, self.rows, self.fresh
            for at in slots.tolist():
                succ[at] = None
                rows[at] = None
                fresh[at] = 1
        unsynced = self._unsynced
        if unsynced:
            for at in slots.tolist():
                unsynced.pop(at, None)

    def _store(
        self,
        slots: np.ndarray,
        pair_start: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        outcome_start: np.ndarray,
        nxt: np.ndarray,
        weight: np.ndarray,
    ) -> None:
        """Append these rows to the arrays and point their slots at them."""
        self._fit()
        p_lo, p_hi = self.p_lo.view(), self.p_hi.view()
        self._live_pairs += len(action) - int((p_hi[slots] - p_lo[slots]).sum())
        o_base = self.nxt.extend(nxt)
        self.weight.extend(weight)
        p_base = self.action.extend(action)
        self.reward.extend(reward)
        self.o_lo.extend(outcome_start[:-1] + o_base)
        self.o_hi.extend(outcome_start[1:] + o_base)
        p_lo, p_hi = self.p_lo.view(), self.p_hi.view()
        p_lo[slots] = pair_start[:-1] + p_base
        p_hi[slots] = pair_start[1:] + p_base
        if self.action.size > 2 * self._live_pairs + 1024:
            self._compact()

    def _fit(self) -> None:
        """Give every slot its pair range in the arrays (empty for slots made since)."""
        missing = len(self.ids) - self.p_lo.size
        if missing > 0:
            self.p_lo.extend(np.zeros(missing, dtype=np.int64))
            self.p_hi.extend(np.zeros(missing, dtype=np.int64))

    def _sync(self) -> None:
        """Bring the arrays up to date with the Python rows installed since last time."""
        if not self._unsynced:
            return
        slots = list(self._unsynced)
        self._unsynced = {}
        rows = self.rows
        pair_start, action, reward, outcome_start, nxt, weight = [0], [], [], [0], [], []
        for at in slots:
            row = rows[at]
            assert row is not None  # an unsynced slot was installed as a Python row
            for a, r, entries in row:
                action.append(a)
                reward.append(r)
                for y, w in entries:
                    nxt.append(y)
                    weight.append(w)
                outcome_start.append(len(nxt))
            pair_start.append(len(action))
        self._store(
            np.asarray(slots, dtype=np.int64),
            np.asarray(pair_start, dtype=np.int64),
            np.asarray(action, dtype=np.int64),
            np.asarray(reward, dtype=np.float64),
            np.asarray(outcome_start, dtype=np.int64),
            np.asarray(nxt, dtype=np.int64),
            np.asarray(weight, dtype=np.float64),
        )

    def python_row(self, at: int) -> PyRow:
        """The Python row of slot ``at`` (made from the arrays if it has none yet)."""
        row = self.rows[at]
        if row is None:
            pairs = []
            nxt, weight = self.nxt.data, self.weight.data
            o_lo, o_hi = self.o_lo.data, self.o_hi.data
            for j in range(int(self.p_lo.data[at]), int(self.p_hi.data[at])):
                entries = tuple(
                    (y, w)
                    for y, w in zip(
                        nxt[o_lo[j] : o_hi[j]].tolist(),
                        weight[o_lo[j] : o_hi[j]].tolist(),
                        strict=True,
                    )
                    if y >= 0
                )
                pairs.append((int(self.action.data[j]), float(self.reward.data[j]), entries))
            row = self.rows[at] = tuple(pairs)
        return row

    def _compact(self) -> None:
        """Drop the rows no slot points at any more."""
        self._fit()
        lo, hi = self.p_lo.view(), self.p_hi.view()
        pairs = ranges(lo, hi)
        o_lo, o_hi = self.o_lo.view()[pairs], self.o_hi.view()[pairs]
        outs = ranges(o_lo, o_hi)
        counts = hi - lo
        new_lo = np.zeros(len(counts), dtype=np.int64)
        np.cumsum(counts[:-1], out=new_lo[1:])
        o_counts = o_hi - o_lo
        new_o_lo = np.zeros(len(pairs), dtype=np.int64)
        np.cumsum(o_counts[:-1], out=new_o_lo[1:])
        self.nxt.reset(self.nxt.view()[outs])
        self.weight.reset(self.weight.view()[outs])
        self.action.reset(self.action.view()[pairs])
        self.reward.reset(self.reward.view()[pairs])
        self.o_lo.reset(new_o_lo)
        self.o_hi.reset(new_o_lo + o_counts)
        self.p_lo.reset(new_lo)
        self.p_hi.reset(new_lo + counts)
        self._live_pairs = len(pairs)

    # ------------------------------------------------------------------ reachability

    def reachable(self, roots: Sequence[int], refresh: Callable[[list[int]], None]) -> list[int]:
        """Slots reachable from ``roots`` (theirs first); ``refresh`` is called, a batch at a
        time, on the reached slots whose rows are not fresh, before they are expanded.

        A Python breadth-first search, which is what a replan's few states need; after a
        refresh that read rows in bulk (a cold start), a layer at a time in numpy."""
        order = list(dict.fromkeys(roots))
        seen = set(order)
        pos = 0
        while True:
            succ, fresh = self.succ, self.fresh
            deferred = []
            while pos < len(order):
                x = order[pos]
                pos += 1
                if not fresh[x]:
                    deferred.append(x)
                    continue
                nexts = succ[x]
                if nexts is None:  # read in bulk earlier: made from its row once
                    nexts = self._successors(x)
                for y in nexts:
                    if y not in seen:
                        seen.add(y)
                        order.append(y)
            if not deferred:
                return order
            self._bulk_read = False
            refresh(deferred)
            if self._bulk_read:  # many rows at once (a cold start): go on in numpy
                return self._reachable_arrays(roots, refresh)
            succ = self.succ
            for x in deferred:
                nexts = succ[x]
                if nexts is None:
                    nexts = self._successors(x)
                for y in nexts:
                    if y not in seen:
                        seen.add(y)
                        order.append(y)

    def reachable_outside(
        self,
        root: int,
        refresh: Callable[[list[int]], None],
        known: Container[int],
        limit: int,
    ) -> list[int] | None:
        """Slots reachable from slot ``root`` without entering a state whose id is in
        ``known`` (``root`` first), as :meth:`reachable` finds them; None once more than
        ``limit`` are found.  ``known`` is meant to be closed under successors, so what this
        finds is what :meth:`reachable` adds to it."""
        ids = self.ids
        order = [root]
        seen = {root}
        pos = 0
        while True:
            succ, fresh = self.succ, self.fresh
            deferred = []
            while pos < len(order):
                x = order[pos]
                pos += 1
                if not fresh[x]:
                    deferred.append(x)
                    continue
                nexts = succ[x]
                if nexts is None:
                    nexts = self._successors(x)
                for y in nexts:
                    if y not in seen and ids[y] not in known:
                        seen.add(y)
                        order.append(y)
            if len(order) > limit:
                return None
            if not deferred:
                return order
            refresh(deferred)
            succ = self.succ
            for x in deferred:
                nexts = succ[x]
                if nexts is None:
                    nexts = self._successors(x)
                for y in nexts:
                    if y not in seen and ids[y] not in known:
                        seen.add(y)
                        order.append(y)

    def _successors(self, at: int) -> tuple[int, ...]:
        """The distinct real successors of slot ``at``, made from its row and kept."""
        row = self.python_row(at)
        found = self.succ[at] = tuple(dict.fromkeys(y for _, _, e in row for y, _ in e))
        return found

    def _reachable_arrays(
        self, roots: Sequence[int], refresh: Callable[[list[int]], None]
    ) -> list[int]:
        """:meth:`reachable` by layers over the arrays."""
        order = np.asarray(list(dict.fromkeys(roots)), dtype=np.int64)
        parts = [order]
        frontier = order
        seen = np.zeros(len(self.ids), dtype=bool)
        seen[frontier] = True
        while len(frontier):
            fresh = np.frombuffer(self.fresh, dtype=np.uint8)
            stale = frontier[fresh[frontier] == 0]
            del fresh  # a view of the flags, which reading rows may grow (new slots)
            if len(stale):
                refresh(stale.tolist())
            self._sync()
            self._fit()
            if len(seen) < len(self.ids):
                seen = np.concatenate([seen, np.zeros(len(self.ids) - len(seen), dtype=bool)])
            pairs = ranges(self.p_lo.data[frontier], self.p_hi.data[frontier])
            nxt = self.nxt.data[ranges(self.o_lo.data[pairs], self.o_hi.data[pairs])]
            nxt = nxt[nxt >= 0]
            nxt = nxt[~seen[nxt]]
            mark = np.zeros(len(seen), dtype=bool)
            mark[nxt] = True
            frontier = np.flatnonzero(mark)
            seen[frontier] = True
            parts.append(frontier)
        return np.concatenate(parts).tolist()

    # ------------------------------------------------------------------ sweeping

    def system(self, order: list[int]) -> tuple[SweepMatrix, np.ndarray, np.ndarray, np.ndarray]:
        """The sweep matrix over the states of ``order`` that have pairs (its columns, in
        order): the matrix, their positions in ``order``, their slots, every pair's action."""
        self._sync()
        self._fit()
        slots = np.array(order, dtype=np.int64)
        if len(slots) > 4096:  # columns in store order: the gathers below run in sequence
            where = np.empty(len(self.ids), dtype=np.int64)
            where[slots] = np.arange(len(slots))
            slots = np.sort(slots)
            position = where[slots]
        else:
            position = np.arange(len(slots))
        lo, hi = self.p_lo.data[slots], self.p_hi.data[slots]
        counts = hi - lo
        has = np.flatnonzero(counts)
        active = position[has]
        if len(has) < len(slots):
            slots, lo, hi, counts = slots[has], lo[has], hi[has], counts[has]
        col_of = self._columns()
        col_of[slots] = np.arange(len(slots))
        ends = np.cumsum(counts)
        starts = ends - counts
        pairs = np.arange(ends[-1]) + np.repeat(lo - starts, counts) if len(ends) else ends
        o_lo, o_hi = self.o_lo.data[pairs], self.o_hi.data[pairs]
        outs = ranges(o_lo, o_hi)
        cols = col_of[self.nxt.data[outs]]
        col_of[slots] = -1
        keep = np.flatnonzero(cols >= 0)
        kept = np.zeros(len(outs) + 1, dtype=np.int64)
        kept[1 + keep] = 1
        np.cumsum(kept, out=kept)
        indptr = np.zeros(len(pairs) + 1, dtype=np.int64)
        np.cumsum(o_hi - o_lo, out=indptr[1:])
        matrix = SweepMatrix(
            kept[indptr], cols[keep], self.weight.data[outs[keep]], self.reward.data[pairs], starts
        )
        return matrix, active, slots, self.action.data[pairs]

    def small_system(self, order: list[int]) -> tuple[list[int], list[int], list[PyRow]]:
        """The system over the states of ``order`` that have pairs, as Python rows whose
        entries name columns (positions among those states): their positions in ``order``,
        their slots and their rows."""
        rows = self.rows
        active, slots, found = [], [], []
        for i, x in enumerate(order):
            row = rows[x]
            if row is None:
                row = self.python_row(x)
            if row:
                active.append(i)
                slots.append(x)
                found.append(row)
        get = dict(zip(slots, range(len(slots)), strict=True)).get
        local = [
            tuple(
                (a, r, tuple((c, w) for y, w in entries if (c := get(y)) is not None))
                for a, r, entries in row
            )
            for row in found
        ]
        return active, slots, local

    def _columns(self) -> np.ndarray:
        """A scratch table slot -> column, all -1 (its last entry stands for the imagined
        state); whoever fills it resets it."""
        if len(self._col_of) < len(self.ids) + 1:
            self._col_of = np.full(2 * len(self.ids) + 1, -1, dtype=np.int64)
        return self._col_of


def _first_seen(orders: list[np.ndarray]) -> np.ndarray:
    """The union of ``orders``, each element where it first appears."""
    joined = np.concatenate(orders)
    _, first = np.unique(joined, return_index=True)
    return joined[np.sort(first)]


def arrays_from_outcomes(
    acts: Sequence[Sequence[int]],
    outs: Sequence[Sequence[Sequence[Sequence[object]]]],
    gamma: float,
) -> OutcomeArrays:
    """Rows read through ``outcomes`` (per state its actions and their outcome lists) as
    arrays; checks that each outcome is ``(probability, next_state, reward, k)``."""
    flat = [o for state in outs for action in state for o in action]
    if any(len(o) != 4 for o in flat):
        raise ValueError("an outcome is (probability, next_state, reward, k)")
    table = np.array(flat, dtype=np.float64).reshape(-1, 4)
    pair_start = np.zeros(len(acts) + 1, dtype=np.int64)
    np.cumsum([len(a) for a in acts], out=pair_start[1:])
    lengths = [len(action) for state in outs for action in state]
    outcome_start = np.zeros(len(lengths) + 1, dtype=np.int64)
    np.cumsum(lengths, out=outcome_start[1:])
    return OutcomeArrays(
        pair_start,
        np.array([a for state in acts for a in state], dtype=np.int64),
        outcome_start,
        table[:, 1].astype(np.int64),
        table[:, 0],
        table[:, 2],
        discounts(gamma, table[:, 3]),
    )
