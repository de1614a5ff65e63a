"""The sweep kernel and the kept, patched rows: exact answers, the old kernel's bits, patches.

* Values against exact linear solves: ``(I - gamma^k P_pi) v = r`` for the greedy policy, and
  the optimum by policy iteration, on random SMDPs.
* The same bits and the same number of sweeps as the kernel before it (written out below as
  the reference: flatten everything, ``np.bincount`` per sweep), for the array kernel (either
  product), its restricted later sweeps and the plain-Python one.
* Rows kept and patched from R-MAX's change log give the same values, sweeps and plans as
  rows read afresh through ``outcomes`` at every replan.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
from mdp_fixtures import TableModel, exact_solution, grid_learning, random_smdp, reachable

from palm_framework.planners import kernel
from palm_framework.planners.flat_model import FlatModel, arrays_from_outcomes
from palm_framework.planners.kernel import SweepMatrix, sweep, sweep_small
from palm_framework.planners.value_iteration import ValueIteration, ValueIterationSettings
from palm_framework.protocols import (
    IMAGINED,
    HasChangeLog,
    HasOutcomeArrays,
    LearnedModel,
    Outcome,
)


def flat_of(model: TableModel, start: int = 0) -> tuple[FlatModel, list[int]]:
    """Every state reachable from ``start`` read into a FlatModel in one bulk install."""
    states = sorted(reachable(model, start))
    flat = FlatModel()
    slots = flat.slots(np.asarray(states)).tolist()
    acts = [() if model.is_terminal(s) else model.actions(s) for s in states]
    outs = [[model.outcomes(s, a) for a in a_s] for s, a_s in zip(states, acts, strict=True)]
    flat.install(slots, arrays_from_outcomes(acts, outs, model.gamma))
    return flat, slots


def old_kernel(
    model: TableModel, states: Sequence[int], v0: dict[int, float], max_delta: float, sweeps: int
) -> tuple[dict[int, float], int]:
    """The kernel before this one, as it was: flatten every pair, bincount per sweep."""
    active = [s for s in states if not model.is_terminal(s) and model.actions(s)]
    col = {s: i for i, s in enumerate(active)}
    pair_of, starts, flat = [], [], []
    for s in active:
        starts.append(len(pair_of))
        for a in model.actions(s):
            for o in model.outcomes(s, a):
                flat.append((len(pair_of), *o))
            pair_of.append(s)
    table = np.array(flat, dtype=np.float64)
    o_pair = table[:, 0].astype(np.int64)
    prob, nxt, reward, k = table[:, 1], table[:, 2].astype(np.int64), table[:, 3], table[:, 4]
    n_pairs = len(pair_of)
    r_bar = np.bincount(o_pair, weights=prob * reward, minlength=n_pairs)
    o_next = np.array([col.get(int(x), -1) for x in nxt], dtype=np.int64)
    keep = o_next >= 0
    o_weight = (prob * np.power(float(model.gamma), k))[keep]
    o_pair_k, o_next = o_pair[keep], o_next[keep]
    v = np.array([v0.get(s, 0.0) for s in active])
    done = 0
    while done < sweeps:
        q = r_bar + np.bincount(o_pair_k, weights=o_weight * v[o_next], minlength=n_pairs)
        new = np.maximum.reduceat(q, np.asarray(starts))
        delta = float(np.max(np.abs(new - v)))
        v = new
        done += 1
        if delta < max_delta:
            break
    return dict(zip(active, v.tolist(), strict=True)), done


def solved(flat: FlatModel, slots: list[int], v0: np.ndarray, **kw: object):  # type: ignore[no-untyped-def]
    matrix, _, active, _ = flat.system(slots)
    return matrix, active, sweep(matrix, v0[: matrix.n_cols], 1e-9, 5000, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", range(12))
def test_values_are_the_exact_optimum_and_the_greedy_policy_value(seed: int) -> None:
    model = random_smdp(seed, n_states=30, gamma=0.9)
    flat, slots = flat_of(model)
    matrix, active, result = solved(flat, slots, np.zeros(len(slots)))
    assert result.converged
    ids = [flat.ids[i] for i in active.tolist()]
    v_star, _ = exact_solution(model, sorted(reachable(model, 0)))
    np.testing.assert_allclose(result.v, [v_star[s] for s in ids], atol=1e-7, rtol=0)
    # The greedy policy's own value, by a linear solve of (I - gamma^k P_pi) v = r.
    q = matrix.q(result.v)
    ends = np.append(matrix.starts[1:], matrix.n_pairs)
    pick = np.array(
        [lo + int(np.argmax(q[lo:hi])) for lo, hi in zip(matrix.starts, ends, strict=True)]
    )
    dense = np.zeros((matrix.n_pairs, matrix.n_cols))
    for j in range(matrix.n_pairs):
        for e in range(matrix.indptr[j], matrix.indptr[j + 1]):
            dense[j, matrix.indices[e]] += matrix.data[e]
    v_pi = np.linalg.solve(np.eye(matrix.n_cols) - dense[pick], matrix.reward[pick])
    np.testing.assert_allclose(result.v, v_pi, atol=1e-7, rtol=0)


def test_a_known_answer() -> None:
    # 0 -a-> 1 (reward 1, k 2) -a-> goal (reward 10); 0 -b-> goal (reward 5); gamma 0.9.
    model = TableModel(
        {
            0: {0: [Outcome(1.0, 1, 1.0, 2)], 1: [Outcome(1.0, 2, 5.0, 1)]},
            1: {0: [Outcome(0.5, 2, 10.0, 1), Outcome(0.5, IMAGINED, 10.0, 1)]},
        },
        terminal=[2],
        gamma=0.9,
    )
    flat, slots = flat_of(model)
    _, active, result = solved(flat, slots, np.zeros(3))
    values = dict(zip([flat.ids[i] for i in active.tolist()], result.v.tolist(), strict=True))
    assert values[1] == pytest.approx(10.0)
    assert values[0] == pytest.approx(1.0 + 0.81 * 10.0)


@pytest.mark.parametrize("seed", range(10))
def test_same_bits_and_sweeps_as_the_old_kernel(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    model = random_smdp(seed, n_states=400, n_terminal=20, gamma=0.97, n_unreachable=5)
    states = sorted(reachable(model, 0))
    rng = np.random.default_rng(seed)
    warm = {s: float(rng.normal()) for s in states}
    ref, ref_sweeps = old_kernel(model, states, warm, 1e-6, 1000)
    flat, slots = flat_of(model)
    matrix, _, active, _ = flat.system(slots)
    ids = [flat.ids[i] for i in active.tolist()]
    v0 = np.array([warm[s] for s in ids])
    want = [ref[s] for s in ids]
    runs = {
        "bincount, restricted": sweep(matrix, v0, 1e-6, 1000, restrict_min=1),
        "bincount, full": sweep(matrix, v0, 1e-6, 1000, restrict_min=10**9),
    }
    monkeypatch.setattr(kernel, "CSR_MIN_ENTRIES", 0)
    runs["csr, restricted"] = sweep(SweepMatrix(*_fields(matrix)), v0, 1e-6, 1000, restrict_min=1)
    for name, result in runs.items():
        assert result.v.tolist() == want, name  # bit for bit
        assert result.sweeps == ref_sweeps, name
    rows = [flat.python_row(x) for x in active.tolist()]
    col = {x: i for i, x in enumerate(active.tolist())}
    local = [
        tuple((a, r, tuple((col[y], w) for y, w in e if y in col)) for a, r, e in row)
        for row in rows
    ]
    v, sweeps, _, _ = sweep_small(local, v0.tolist(), 1e-6, 1000)
    assert v == want and sweeps == ref_sweeps


def _fields(m: SweepMatrix) -> tuple[np.ndarray, ...]:
    return m.indptr, m.indices, m.data, m.reward, m.starts


def test_restricted_sweeps_touch_only_what_can_move() -> None:
    # Two chains into one goal; only the first chain's end changes, so after the first sweep
    # only its states (and none of the second chain's) are swept again.
    n = 600
    table: dict[int, dict[int, list[Outcome]]] = {}
    for s in range(n):
        nxt = s + 1 if s % 300 != 299 else n
        table[s] = {0: [Outcome(1.0, nxt, 1.0 if nxt == n else 0.0, 1)]}
    model = TableModel(table, terminal=[n], gamma=0.9)
    flat = FlatModel()
    order = list(range(n + 1))
    slots = flat.slots(np.asarray(order)).tolist()
    acts = [model.actions(s) if s < n else () for s in order]
    flat.install(
        slots, arrays_from_outcomes(acts, [[table[s][0]] if s < n else [] for s in order], 0.9)
    )
    matrix, *_ = flat.system(slots)
    exact = sweep(matrix, np.zeros(matrix.n_cols), 1e-12, 5000)
    v0 = exact.v.copy()
    v0[0] += 1.0  # only state 0 is off its fixed point: nothing leads into it
    moved = kernel.ancestors(matrix, np.array([0]))
    assert moved.tolist() == [0]
    v0[400] += 1.0
    assert kernel.ancestors(matrix, np.array([0, 400])).tolist() == [0, *range(300, 401)]
    again = sweep(matrix, v0, 1e-12, 5000, restrict_min=1)
    np.testing.assert_array_equal(again.v, sweep(matrix, v0, 1e-12, 5000, restrict_min=10**9).v)


# --------------------------------------------------------------------------- kept rows


class _Plain:
    """A model with neither capability: what the planner reads through ``outcomes``."""

    def __init__(self, inner: LearnedModel) -> None:
        self._inner = inner
        self.gamma = inner.gamma

    @property
    def version(self) -> int:
        return self._inner.version

    def actions(self, state: int) -> Sequence[int]:
        return self._inner.actions(state)

    def outcomes(self, state: int, action: int) -> Sequence[Outcome]:
        return self._inner.outcomes(state, action)

    def is_terminal(self, state: int) -> bool:
        return self._inner.is_terminal(state)

    def reward_bounds(self) -> tuple[float, float]:
        return self._inner.reward_bounds()


@pytest.mark.parametrize(
    ("seed", "width", "refresh", "kind"),
    [
        (0, 4, "doubling", "rmax"),
        (1, 6, "always", "rmax"),
        (2, 9, "doubling", "rmax"),
        (3, 5, "never", "e3"),
        (4, 8, "never", "e3"),
    ],
)
def test_patched_rows_plan_exactly_as_rows_read_afresh(
    seed: int, width: int, refresh: str, kind: str
) -> None:
    settings = ValueIterationSettings()
    kept = ValueIteration(settings, np.random.default_rng(seed))
    fresh = ValueIteration(settings, np.random.default_rng(seed))
    plain = None
    checked = 0
    for model, s in grid_learning(seed, width, 1500, 2, refresh, kind):
        assert isinstance(model, HasOutcomeArrays) and isinstance(model, HasChangeLog)
        if plain is None:
            plain = _Plain(model)
        assert not isinstance(plain, HasOutcomeArrays) and not isinstance(plain, HasChangeLog)
        a = kept.plan(model, s)
        b = fresh.plan(plain, s)
        assert a == b
        assert kept.last_report == fresh.last_report  # the same sweeps, states and deltas
        checked += not kept.last_report.cached
    assert checked > 50
    states, values, q = kept.solve(model, 0)
    states2, values2, q2 = fresh.solve(plain, 0)
    assert sorted(states) == sorted(states2)
    assert dict(zip(states, values.tolist(), strict=True)) == dict(
        zip(states2, values2.tolist(), strict=True)
    )
    assert q == q2


def test_a_patched_store_holds_what_a_cold_read_holds() -> None:
    # Planned on after every transition, the kept rows are patched thousands of times (and
    # compacted); they still give the system a fresh store reads from the model at once.
    vi = ValueIteration(ValueIterationSettings(), np.random.default_rng(0))
    for model, s in grid_learning(3, 7, 3000, 1, "always"):
        vi.plan(model, s)
    entry = vi._models.get(model)
    assert entry is not None
    vi._catch_up(model, entry)
    flat = entry.flat
    assert flat.action.size < 3 * len(flat) * 4 + 1024  # garbage was dropped along the way
    slots = [x for x in range(len(flat)) if flat.fresh[x]]
    assert len(slots) > 30
    states = [flat.ids[x] for x in slots]
    cold = FlatModel()
    cold_slots = cold.slots(np.asarray(states)).tolist()
    cold._install_arrays(np.asarray(cold_slots), model.outcome_arrays(states))
    a, _, a_slots, a_actions = flat.system(slots)
    b, _, b_slots, b_actions = cold.system(cold_slots)
    assert [flat.ids[i] for i in a_slots.tolist()] == [cold.ids[i] for i in b_slots.tolist()]
    np.testing.assert_array_equal(a_actions, b_actions)
    for x, y in zip(_fields(a), _fields(b), strict=True):
        np.testing.assert_array_equal(x, y)


def test_a_bulk_read_that_meets_new_states_layer_by_layer() -> None:
    # A first read big enough to go to the arrays (over BULK_OUTCOMES outcomes) switches the
    # search to layers over the arrays; reading the next layer's rows then names states the
    # store has never seen, whose new slots grow the store's per-slot flags.  That growth
    # raised BufferError while the layer loop held a numpy view of those flags.
    width = 3000
    table: dict[int, list[list[Outcome]]] = {
        0: [[Outcome(1.0, 1 + i, 0.0, 1)] for i in range(width)]
    }
    for i in range(width):  # each of the 3000 leads on to a state of its own, then ends
        table[1 + i] = [[Outcome(1.0, 1 + width + i, 0.0, 1)]]
        table[1 + width + i] = [[Outcome(1.0, IMAGINED, 1.0, 1)]]
    flat = FlatModel()

    def refresh(slots: list[int]) -> None:
        states = [flat.ids[x] for x in slots]
        acts = [list(range(len(table[s]))) for s in states]
        flat.install(slots, arrays_from_outcomes(acts, [table[s] for s in states], 0.9))

    order = flat.reachable([flat.slot(0)], refresh)
    assert sorted(flat.ids[x] for x in order) == list(range(1 + 2 * width))
    assert flat.ids[order[0]] == 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rows_read_through_outcomes_are_the_rows_read_as_arrays(seed: int) -> None:
    # install_outcomes (a few rows, no numpy) must give the bits install gives from arrays
    model = random_smdp(seed, n_states=10, n_actions=3, max_k=4)
    states = sorted(reachable(model, 0))
    acts = [model.actions(s) if not model.is_terminal(s) else () for s in states]
    outs = [[model.outcomes(s, a) for a in a_s] for s, a_s in zip(states, acts, strict=True)]
    by_arrays, by_outcomes = FlatModel(), FlatModel()
    slots_a = by_arrays.slots(np.asarray(states)).tolist()
    slots_o = by_outcomes.slots(np.asarray(states)).tolist()
    by_arrays.install(slots_a, arrays_from_outcomes(acts, outs, model.gamma))
    rows = [list(zip(a_s, o_s, strict=True)) for a_s, o_s in zip(acts, outs, strict=True)]
    by_outcomes.install_outcomes(slots_o, rows, model.gamma)
    assert by_arrays.rows == by_outcomes.rows and by_arrays.succ == by_outcomes.succ
    a, *_ = by_arrays.system(slots_a)
    b, *_ = by_outcomes.system(slots_o)
    for x, y in zip(_fields(a), _fields(b), strict=True):
        np.testing.assert_array_equal(x, y)
