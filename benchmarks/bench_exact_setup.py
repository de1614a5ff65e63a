"""Benchmark: the exact analysis's cold set-up, from a task to its flat problem ready to sweep.

``palm optimum`` (``palm_framework.analysis.optimal``) first enumerates the ground states
reachable from the task's start with each action's exact outcomes (``GroundModel``), then
builds the flat optimum's problem (``flat_values``: the states that can reach a goal, their
pairs and outcomes, and the sweep kernel's CSR system).  This script times that set-up, per
ground state, three ways in one process:

* **new**: ``GroundModel`` as it is (one ``OutcomeArrays`` filled from flat lists) and the
  flat problem built from its arrays, vectorised (``flat_problem``);
* **old**: the path before it, kept here as a reference only (:class:`OldGroundModel`, a
  dict and two ``np.fromiter`` arrays per pair, and :func:`old_flat_problem`, a Python loop
  over states and actions making arrays per pair, and a Python reach search);
* **floor**: the task's own work alone, the same breadth-first enumeration calling
  ``transitions`` for every pair and indexing the next states, building nothing: what no
  change to the analysis can save.

Both paths give the same problem (the script checks every array).  Times are CPU time of
this process (``time.process_time``), best of ``--repeats``; peak memory (``tracemalloc``)
is measured in a separate pass.

    python benchmarks/bench_exact_setup.py [--repeats 3] [--cleanup-size 19]

The tasks: taxi-large (1,601 states), Cleanup 15 x 15 (``scaling-cleanup-15x15``, 39,484)
and the same Cleanup at ``--cleanup-size`` (19: about 100,000 states; 0 leaves it out).
"""

from __future__ import annotations

import argparse
import time
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from palm_framework.analysis.optimal import GroundModel, _Problem, flat_problem
from palm_framework.discovery.recording import with_options
from palm_framework.experiments.config import load_experiment
from palm_framework.experiments.runner import trial_task
from palm_framework.plugins import default_registry
from palm_framework.protocols import Task

SCALING = Path(__file__).resolve().parents[1] / "experiments" / "scaling"


class OldGroundModel:
    """The ground model before the array hand-over (reference only): per pair a dict of
    merged outcomes turned into two arrays, kept in a dict keyed by (state, action)."""

    def __init__(self, task: Any) -> None:
        self.task = task
        start = task.initial_state()
        self.states = [start]
        self.index = {start: 0}
        self.actions: list[tuple[Any, ...]] = []
        self._rows: dict[tuple[int, Any], tuple[np.ndarray, np.ndarray]] = {}
        terminal = []
        pos = 0
        while pos < len(self.states):
            terminal.append(task.is_terminal(self.states[pos]))
            self.actions.append(() if terminal[-1] else tuple(task.actions(self.states[pos])))
            for action in self.actions[-1]:
                self._rows[(pos, action)] = self._outcomes(pos, action)
            pos += 1
        self.terminal = np.array(terminal, dtype=bool)

    def __len__(self) -> int:
        return len(self.states)

    def row(self, i: int, action: Any) -> tuple[np.ndarray, np.ndarray]:
        return self._rows[(i, action)]

    def _outcomes(self, i: int, action: Any) -> tuple[np.ndarray, np.ndarray]:
        merged: dict[int, float] = {}
        for p, nxt, _ in self.task.transitions(self.states[i], action):
            if p <= 0.0:
                continue
            j = self.index.get(nxt)
            if j is None:
                j = self.index[nxt] = len(self.states)
                self.states.append(nxt)
            merged[j] = merged.get(j, 0.0) + p
        return np.fromiter(merged, np.int64, len(merged)), np.fromiter(
            merged.values(), np.float64, len(merged)
        )


def old_can_reach(ground: OldGroundModel, goals: np.ndarray) -> np.ndarray:
    before: list[list[int]] = [[] for _ in range(len(ground))]
    for i in np.flatnonzero(~ground.terminal).tolist():
        for action in ground.actions[i]:
            for j in ground.row(i, action)[0].tolist():
                before[j].append(i)
    reach = goals.copy()
    todo = np.flatnonzero(goals).tolist()
    while todo:
        for i in before[todo.pop()]:
            if not reach[i]:
                reach[i] = True
                todo.append(i)
    return reach


def _locals(n: int, hopeful: np.ndarray, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    live = np.flatnonzero(hopeful)
    dead = np.flatnonzero(~hopeful & ~goals)
    local = np.full(n, -1, dtype=np.int64)
    local[live] = np.arange(len(live))
    local[dead] = len(live) + np.arange(len(dead))
    return live, local


def old_flat_problem(ground: OldGroundModel) -> _Problem:
    """``flat_values``' problem as the old path built it (its Python loop, verbatim)."""
    goals = ground.terminal
    hopeful = old_can_reach(ground, goals) & ~ground.terminal
    live, local = _locals(len(ground), hopeful, goals)
    pair_state: list[int] = []
    o_pair: list[np.ndarray] = []
    o_next: list[np.ndarray] = []
    o_weight: list[np.ndarray] = []
    for p, i in enumerate(live.tolist()):
        for action in ground.actions[i]:
            idx, prob = ground.row(i, action)
            nxt = local[idx]
            keep = nxt >= 0
            o_pair.append(np.full(int(keep.sum()), len(pair_state)))
            o_next.append(nxt[keep])
            o_weight.append(prob[keep])
            pair_state.append(p)
    return _Problem(
        len(local[local >= 0]),
        np.array(pair_state, dtype=np.int64),
        -np.ones(len(pair_state)),
        np.concatenate(o_pair),
        np.concatenate(o_next),
        np.concatenate(o_weight),
        stuck=-np.inf,
    )


def floor(task: Any) -> int:
    """The task's own work: enumerate, call ``transitions`` for every pair, index states."""
    start = task.initial_state()
    states, index = [start], {start: 0}
    pos = 0
    while pos < len(states):
        state = states[pos]
        if not task.is_terminal(state):
            for action in task.actions(state):
                for p, nxt, _ in task.transitions(state, action):
                    if p > 0.0 and nxt not in index:
                        index[nxt] = len(states)
                        states.append(nxt)
        pos += 1
    return len(states)


def old_setup(task: Task) -> _Problem:
    return old_flat_problem(OldGroundModel(task))


def new_setup(task: Task) -> _Problem | None:
    ground = GroundModel(task)
    return flat_problem(ground, ground.terminal)[1]


def best_cpu(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeats):
        began = time.process_time()
        out = fn()
        times.append(time.process_time() - began)
    return min(times), out


def peak_mb(fn: Callable[[], Any]) -> float:
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def same_problem(a: _Problem, b: _Problem | None) -> bool:
    if b is None:
        return False
    fields = ("pair_state", "reward", "o_pair", "o_next", "o_weight")
    return a.n == b.n and all(
        np.array_equal(getattr(a, f), getattr(b, f)) and getattr(a, f).dtype == getattr(b, f).dtype
        for f in fields
    )


def tasks(cleanup_size: int) -> list[tuple[str, Task]]:
    registry = default_registry()
    out = [("taxi-large", trial_task(load_experiment("taxi-large", registry), 0))]
    cleanup = load_experiment(SCALING / "scaling-cleanup-15x15.json", registry)
    out.append(("cleanup-15x15", trial_task(cleanup, 0)))
    if cleanup_size:
        size = {"width": cleanup_size, "height": cleanup_size}
        name = f"cleanup-{cleanup_size}x{cleanup_size}"
        out.append((name, trial_task(with_options(cleanup, size), 0)))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--cleanup-size", type=int, default=19)
    args = parser.parse_args()
    print(
        f"{'task':<16} {'states':>8} {'old us/state':>13} {'new us/state':>13} {'old/new':>8} "
        f"{'floor us/state':>15} {'old MB':>7} {'new MB':>7}"
    )
    for name, task in tasks(args.cleanup_size):
        repeats = args.repeats if name == "taxi-large" else 1
        t_floor, n = best_cpu(lambda task=task: floor(task), repeats)
        t_old, p_old = best_cpu(lambda task=task: old_setup(task), repeats)
        t_new, p_new = best_cpu(lambda task=task: new_setup(task), repeats)
        if not same_problem(p_old, p_new):
            raise SystemExit(f"{name}: the two paths built different problems")
        mb_old = peak_mb(lambda task=task: old_setup(task))
        mb_new = peak_mb(lambda task=task: new_setup(task))
        per = 1e6 / n
        print(
            f"{name:<16} {n:>8,} {t_old * per:>13.1f} {t_new * per:>13.1f} "
            f"{t_old / t_new:>7.2f}x {t_floor * per:>15.1f} {mb_old:>7.1f} {mb_new:>7.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
