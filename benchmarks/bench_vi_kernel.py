"""Benchmark: the value-iteration sweep kernel against pymdptoolbox and a plain scipy loop.

One process, one random MDP per size (every state has ``--actions`` actions, each with
``--outcomes`` successors drawn uniformly, rewards N(0, 1), discount ``--gamma``), three
solvers from V = 0 for the same number of sweeps:

* **kernel**: PALM's (``palm_framework.planners.kernel.sweep``) on the system PALM's value
  iteration builds (``FlatModel``: the model's rows handed over as arrays, reachability,
  assembly); its sweeps run until no value moves by ``--max-delta``, and that count is
  given to the others;
* **pymdptoolbox**: ``mdptoolbox.mdp.ValueIteration`` on the same MDP as one scipy CSR
  matrix per action, with its O(S^2) set-up patched out as its README advises for large
  sparse problems (``util.check``, and ``_boundIter``, which builds an A x S dense matrix per
  state), and its stopping test disabled so it runs exactly the kernel's sweeps;
* **scipy loop**: ``q = W @ v + r; v = np.maximum.reduceat(q, starts)`` with ``W`` a
  ``scipy.sparse.csr_array``, the plain loop a user would write.

Times are CPU time of this process (``time.process_time``): on a shared machine wall time
mostly measures the other work.  Printed per size: set-up time per state (the kernel's: from
the model's arrays to a system ready to sweep), time per sweep of each, the ratios to the
kernel, the largest value difference and the sweep counts.

    python benchmarks/bench_vi_kernel.py [--sizes 2000,20000,200000] [--repeats 3]

Needs pymdptoolbox (``pip install pymdptoolbox``); without it the pymdptoolbox column is
left out.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy.sparse import csr_array, csr_matrix

from palm_framework.planners.flat_model import FlatModel
from palm_framework.planners.kernel import sweep
from palm_framework.protocols import OutcomeArrays, discounts


def random_mdp(n: int, actions: int, outcomes: int, gamma: float, seed: int) -> OutcomeArrays:
    """Every state's rows, as a model with :class:`HasOutcomeArrays` hands them over."""
    rng = np.random.default_rng(seed)
    pairs = n * actions
    nxt = rng.integers(0, n, size=pairs * outcomes)
    nxt[:: actions * outcomes] = (np.arange(n) + 1) % n  # a ring: every state reachable
    prob = rng.random(pairs * outcomes) + 0.05
    prob /= np.repeat(np.add.reduceat(prob, np.arange(0, pairs * outcomes, outcomes)), outcomes)
    reward = np.repeat(rng.normal(size=pairs), outcomes)
    return OutcomeArrays(
        np.arange(0, pairs + 1, actions, dtype=np.int64),
        np.tile(np.arange(actions, dtype=np.int64), n),
        np.arange(0, pairs * outcomes + 1, outcomes, dtype=np.int64),
        nxt.astype(np.int64),
        prob,
        reward,
        discounts(gamma, np.ones(pairs * outcomes)),
    )


class ArrayModel:
    """The model side of the hand-over: it returns the rows of the states asked."""

    def __init__(self, rows: OutcomeArrays) -> None:
        self.rows = rows

    def outcome_arrays(self, states: list[int]) -> OutcomeArrays:
        # The benchmark always asks for every state at once, in id order.
        assert states == list(range(len(self.rows.pair_start) - 1))
        return self.rows


def kernel_setup(model: ArrayModel, n: int):  # type: ignore[no-untyped-def]
    """What a cold solve of PALM's value iteration does before sweeping."""
    flat = FlatModel()
    root = flat.slot(0)
    order = flat.reachable([root], lambda slots: _read_all(flat, model, slots, n))
    matrix, _, slots, _ = flat.system(order)
    return flat, matrix, slots


def _read_all(flat: FlatModel, model: ArrayModel, slots: list[int], n: int) -> None:
    if len(flat) < n:  # the first read: every state, in one call
        ids = np.arange(n)
        flat.slots(ids)
        everything = list(range(n))
        flat.install(flat.slots(ids).tolist(), model.outcome_arrays(everything))
    else:  # pragma: no cover - every state is read the first time
        raise AssertionError("rows read twice")


def mdptoolbox_run(rows: OutcomeArrays, n: int, actions: int, gamma: float, sweeps: int):  # type: ignore[no-untyped-def]
    """pymdptoolbox's ValueIteration for exactly ``sweeps`` sweeps, set-up checks patched."""
    import mdptoolbox.mdp as mdp
    import mdptoolbox.util as util

    per_pair = np.diff(rows.outcome_start)
    pair = np.repeat(np.arange(n * actions), per_pair)
    state, action = pair // actions, pair % actions
    transitions = [
        csr_matrix(
            (rows.probability[action == a], (state[action == a], rows.next_state[action == a])),
            shape=(n, n),
        )
        for a in range(actions)
    ]
    reward = np.bincount(pair, weights=rows.probability * rows.reward).reshape(n, actions)
    check, bound = util.check, mdp.ValueIteration._boundIter
    util.check = lambda *args: None  # O(S^2): densifies to test stochasticity
    mdp.ValueIteration._boundIter = lambda self, epsilon: None  # O(S^2): dense A x S per state
    try:
        vi = mdp.ValueIteration(transitions, reward, gamma, epsilon=0.01, max_iter=sweeps)
    finally:
        util.check, mdp.ValueIteration._boundIter = check, bound
    vi.max_iter, vi.thresh = sweeps, -1.0  # exactly ``sweeps`` sweeps
    t = time.process_time()
    vi.run()
    elapsed = time.process_time() - t
    assert vi.iter == sweeps
    return np.asarray(vi.V), elapsed


def scipy_loop(matrix, sweeps: int):  # type: ignore[no-untyped-def]
    """The plain loop: a csr_array product, the reward, a per-state max."""
    w = csr_array(
        (matrix.data, matrix.indices, matrix.indptr), shape=(matrix.n_pairs, matrix.n_cols)
    )
    r, starts = matrix.reward, matrix.starts
    v = np.zeros(matrix.n_cols)
    t = time.process_time()
    for _ in range(sweeps):
        new = np.maximum.reduceat(w @ v + r, starts)
        _ = float(np.max(np.abs(new - v)))
        v = new
    return v, time.process_time() - t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default="2000,20000,200000")
    parser.add_argument("--actions", type=int, default=4)
    parser.add_argument("--outcomes", type=int, default=3)
    parser.add_argument("--gamma", type=float, default=0.95)
    parser.add_argument("--max-delta", type=float, default=1e-6)
    parser.add_argument("--repeats", type=int, default=3, help="best of this many runs each")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    try:
        import mdptoolbox.mdp  # noqa: F401

        have_toolbox = True
    except ImportError:
        have_toolbox = False
        print("pymdptoolbox is not installed (pip install pymdptoolbox): its column is left out")
    header = (
        f"{'states':>8} {'sweeps':>6} {'set-up us/state':>15} {'kernel ms/sweep':>15} "
        f"{'pymdptoolbox':>12} {'ratio':>6} {'scipy loop':>10} {'ratio':>6} {'max |dV|':>9}"
    )
    print(header)
    for n in [int(x) for x in args.sizes.split(",")]:
        rows = random_mdp(n, args.actions, args.outcomes, args.gamma, args.seed)
        model = ArrayModel(rows)
        setups, kernel_times = [], []
        for _ in range(args.repeats):
            t = time.process_time()
            flat, matrix, slots = kernel_setup(model, n)
            setups.append(time.process_time() - t)
            t = time.process_time()
            result = sweep(matrix, np.zeros(matrix.n_cols), args.max_delta, 100_000)
            kernel_times.append(time.process_time() - t)
        sweeps = result.sweeps
        v = np.zeros(n)
        v[np.asarray([flat.ids[i] for i in slots.tolist()])] = result.v
        line = (
            f"{n:>8} {sweeps:>6} {min(setups) / n * 1e6:>15.2f} "
            f"{min(kernel_times) / sweeps * 1e3:>15.3f} "
        )
        diffs = []
        if have_toolbox:
            best = []
            for _ in range(args.repeats):
                v_tb, elapsed = mdptoolbox_run(rows, n, args.actions, args.gamma, sweeps)
                best.append(elapsed)
            diffs.append(float(np.max(np.abs(v_tb - v))))
            line += f"{min(best) / sweeps * 1e3:>12.3f} {min(best) / min(kernel_times):>6.2f} "
        else:
            line += f"{'-':>12} {'-':>6} "
        loops = []
        for _ in range(args.repeats):
            v_sp, elapsed = scipy_loop(matrix, sweeps)
            loops.append(elapsed)
        diffs.append(float(np.max(np.abs(v_sp - result.v))))
        line += f"{min(loops) / sweeps * 1e3:>10.3f} {min(loops) / min(kernel_times):>6.2f} "
        line += f"{max(diffs):>9.1e}"
        print(line, flush=True)
        assert max(diffs) < 1e-9, "the solvers disagree"
    print(
        "ratio: the other's time per sweep over the kernel's (above 1: the kernel is faster); "
        f"best of {args.repeats}; median set-up {statistics.median(setups) / n * 1e6:.2f} us/state"
        " at the largest size"
    )


if __name__ == "__main__":
    main()
