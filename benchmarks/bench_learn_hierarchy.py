"""Benchmark: learning the Taxi hierarchy from demonstrations (Phases 1 and 2).

Records optimal demonstrations of ``taxi-classic-fickle`` with reachable starts into a
temporary folder, as ``palm demos taxi-classic-fickle --episodes N --seed 0 --starts
reachable`` does (episode i's task depends on the seed and i alone, so the first 20 of 80 are
the 20-demonstration file), reads them back like ``palm learn-hierarchy`` and times
``learn_task_graph`` + ``to_hierarchy`` (median of ``--repeats``) with the default models
(``explore``) and with ``exact``:

- by number: 5, 10, 20, 40 and 80 demonstrations of the classic 5 x 5 layout;
- by length: 20 demonstrations of the same task on the 20 x 20 ``large`` layout
  (``--option layout=large``: fickle too, about five times longer episodes).

Each row gives the time per demonstration and per demonstrated step, and ratios to the
20-demonstration classic case of the same models; then a cProfile of that case (top 5 by
cumulative and by own time), to show where the time goes.  Recording is not timed.

The machine is shared and noisy, so times are also printed as a ratio to a baseline measured
in this same process before and after: 10,000 primitive steps of fickle Taxi under a fixed
random policy.

    python benchmarks/bench_learn_hierarchy.py            # print the figures
    python benchmarks/bench_learn_hierarchy.py --check    # also exit 1 if the target is missed

Target (issue 10): 20 demonstrations well under 10 s (checked on the default models).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from palm_framework.discovery.demos import Demonstration, read_demonstrations
from palm_framework.discovery.learn import LearningSettings, learn_task_graph
from palm_framework.discovery.phase2 import to_hierarchy
from palm_framework.discovery.recording import demos_command
from palm_framework.domains.taxi import TaxiDomain, TaxiOptions
from palm_framework.plugins import default_registry

PRESET = "taxi-classic-fickle"
SEED = 0
COUNTS = (5, 10, 20, 40, 80)
REFERENCE = 20
LONG_LAYOUT = "large"
MODELS = ("explore", "exact")
BASELINE_STEPS = 10_000
TARGET_S = 10.0


@dataclass(frozen=True)
class Case:
    """One set of demonstrations to learn from."""

    layout: str
    demos: Sequence[Demonstration]
    options: dict[str, Any]

    @property
    def steps(self) -> int:
        return sum(d.steps for d in self.demos)


def baseline_seconds(repeats: int = 5) -> float:
    """Best-of-``repeats`` time of BASELINE_STEPS random primitive steps on fickle Taxi."""
    task = TaxiDomain().sample_task(
        TaxiOptions(layout="classic", fickle_probability=0.05), np.random.default_rng(0)
    )
    actions = task.actions(task.initial_state())
    best = float("inf")
    for _ in range(repeats):
        rng = np.random.default_rng(1)
        picks = rng.integers(len(actions), size=BASELINE_STEPS).tolist()
        state = task.initial_state()
        began = time.perf_counter()
        for i in picks:
            state, _, _ = task.step(state, actions[i], rng)
            if task.is_terminal(state):
                state = task.initial_state()
        best = min(best, time.perf_counter() - began)
    return best


def record(folder: Path, episodes: int, layout: str) -> tuple[list[Demonstration], dict]:
    """``palm demos`` into ``folder``, read back as ``palm learn-hierarchy`` reads it."""
    registry = default_registry()
    out = folder / f"{layout}-{episodes}.jsonl"
    options = {} if layout == "classic" else {"layout": layout}
    print(
        demos_command(
            PRESET,
            registry,
            episodes=episodes,
            seed=SEED,
            out=out,
            starts="reachable",
            options=options,
        )
    )
    demos = read_demonstrations(out, registry=registry)
    return list(demos.demonstrations), dict(demos.header["options"])


def learn(case: Case, models: str) -> tuple[int, int]:
    """Phase 1 then Phase 2, as ``palm learn-hierarchy`` runs them; (subtasks, transitions)."""
    domain = TaxiDomain()
    result = learn_task_graph(
        case.demos, domain, LearningSettings(models=models, seed=SEED), options=case.options
    )
    data = to_hierarchy(result.task_graph, domain, None)
    return len(data["subtasks"]), result.samples


def timed(
    jobs: list[tuple[str, Case]], repeats: int, long_exact_repeats: int
) -> tuple[list[list[float]], list[tuple[int, int]]]:
    """Seconds of every run of :func:`learn` per job, and each job's (subtasks, samples).

    The repeats go round all jobs in turn, so a burst of load on the shared machine falls
    on every case alike rather than on whichever ran during it.
    """
    seconds: list[list[float]] = [[] for _ in jobs]
    found: list[tuple[int, int]] = [(0, 0)] * len(jobs)
    for r in range(repeats):
        for i, (models, case) in enumerate(jobs):
            long_exact = case.layout == LONG_LAYOUT and models == "exact"
            if long_exact and r >= long_exact_repeats:
                continue
            began = time.perf_counter()
            found[i] = learn(case, models)
            seconds[i].append(time.perf_counter() - began)
    return seconds, found


def profile(case: Case, models: str, top: int = 5) -> str:
    """cProfile of one :func:`learn`: the top functions by cumulative and by own time."""
    profiler = cProfile.Profile()
    profiler.runcall(learn, case, models)
    text = io.StringIO()
    stats = pstats.Stats(profiler, stream=text).strip_dirs()
    print(f"{stats.total_tt:.3f} s profiled; by cumulative time:", file=text)
    stats.sort_stats("cumulative").print_stats(top + 2)  # +2: learn() and learn_task_graph
    print("by own time:", file=text)
    stats.sort_stats("tottime").print_stats(top)
    skip = ("Ordered by", "List reduced")
    lines = [line for line in text.getvalue().splitlines() if line.strip()]
    return "\n".join(
        line
        for line in lines
        if not line.lstrip().startswith(skip) and "function calls" not in line
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the target is missed")
    parser.add_argument("--repeats", type=int, default=3, help="runs per case (median)")
    parser.add_argument(
        "--long-exact-repeats",
        type=int,
        default=1,
        help="runs of the large layout with exact models (tens of seconds each)",
    )
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        classic, options = record(Path(tmp), max(COUNTS), "classic")
        long_demos, long_options = record(Path(tmp), REFERENCE, LONG_LAYOUT)
    cases = [Case("classic", classic[:n], options) for n in COUNTS]
    cases.append(Case(LONG_LAYOUT, long_demos, long_options))
    reference = cases[COUNTS.index(REFERENCE)]

    jobs = [(m, c) for m in MODELS for c in cases]
    before = baseline_seconds()
    seconds, found = timed(jobs, args.repeats, args.long_exact_repeats)
    after = baseline_seconds()
    base = min(before, after)

    print(
        f"\nbaseline: {BASELINE_STEPS} random fickle Taxi steps take {base * 1000:.2f} ms "
        f"(best of 10; before {before * 1000:.2f}, after {after * 1000:.2f})"
    )
    print(
        f"learn_task_graph + to_hierarchy, {PRESET} demonstrations (optimal, starts "
        f"reachable, seed {SEED}); median of the runs; ratios to {REFERENCE} classic "
        "demonstrations with the same models"
    )
    header = (
        f"{'models':<8} {'layout':<8} {'demos':>5} {'steps':>6} {'runs':>4} {'time s':>7} "
        f"{'/base':>6} {'ms/demo':>8} {'ms/step':>8} {'x time':>7} {'x demos':>7} "
        f"{'x steps':>7} {'subtasks':>8} {'samples':>8}"
    )
    print(header)
    median = [statistics.median(s) for s in seconds]
    ref_s = {m: t for (m, c), t in zip(jobs, median, strict=True) if c is reference}
    for (models, case), runs, t, (subtasks, samples) in zip(
        jobs, seconds, median, found, strict=True
    ):
        n = len(case.demos)
        print(
            f"{models:<8} {case.layout:<8} {n:>5} {case.steps:>6} {len(runs):>4} "
            f"{t:>7.3f} {t / base:>6.1f} {t / n * 1000:>8.1f} "
            f"{t / case.steps * 1000:>8.2f} {t / ref_s[models]:>7.2f} "
            f"{n / REFERENCE:>7.2f} {case.steps / reference.steps:>7.2f} "
            f"{subtasks:>8} {samples:>8}"
        )
    for models in MODELS:
        print(f"\nprofile: {REFERENCE} classic demonstrations, models {models!r}")
        print(profile(reference, models))
    ok = ref_s["explore"] < TARGET_S
    print(
        f"\ntarget met: {ok} ({REFERENCE} demonstrations, default models, "
        f"{ref_s['explore']:.2f} s < {TARGET_S:.0f} s)"
    )
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
