"""Benchmark: PALM on classic fickle Taxi, as ``palm run`` runs it.

Runs ``palm run taxi-classic-fickle --trials 1 --episodes 300`` as a subprocess (the whole
command, start-up included), then reads its ``episodes.csv`` for per-episode costs: median
wall time of the first 10 and of the last 50 episodes, and the share of time spent planning.

The machine is shared and noisy, so every figure is also printed as a ratio to a baseline
measured in this same process just before and after: the time of 10,000 primitive Taxi steps
under a fixed random policy (the cost of the environment alone, without any learning).

    python benchmarks/bench_taxi.py            # print the figures
    python benchmarks/bench_taxi.py --check    # also exit 1 if a target is missed

Targets (issue "Core framework and PALM learning Taxi"): the whole command well under 30 s;
settled episodes (median of the last 50) under 2 ms each.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from palm_framework.domains.taxi import TaxiDomain, TaxiOptions

COMMAND = ["-m", "palm_framework.cli", "run", "taxi-classic-fickle", "--trials", "1"]
EPISODES = 300
BASELINE_STEPS = 10_000
TARGET_TOTAL_S = 30.0
TARGET_SETTLED_MS = 2.0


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


def run_command(out: Path) -> float:
    began = time.perf_counter()
    subprocess.run(
        # the report written at the end is measured apart, by benchmarks/bench_report.py
        [
            sys.executable,
            *COMMAND,
            "--episodes",
            str(EPISODES),
            "--out",
            str(out),
            "--quiet",
            "--no-report",
        ],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return time.perf_counter() - began


def per_agent(path: Path) -> dict[str, dict[str, float]]:
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    out: dict[str, dict[str, float]] = {}
    for agent in dict.fromkeys(r["agent"] for r in rows):
        mine = sorted((r for r in rows if r["agent"] == agent), key=lambda r: int(r["episode"]))
        seconds = [float(r["seconds"]) for r in mine]
        planning = sum(float(r["plan_seconds"]) for r in mine)
        out[agent] = {
            "first10_ms": statistics.median(seconds[:10]) * 1000,
            "last50_ms": statistics.median(seconds[-50:]) * 1000,
            "total_s": sum(seconds),
            "plan_share": planning / sum(seconds),
            "last50_steps": statistics.mean(int(r["steps"]) for r in mine[-50:]),
        }
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if a target is missed")
    args = parser.parse_args()

    before = baseline_seconds()
    with tempfile.TemporaryDirectory() as tmp:
        total = run_command(Path(tmp))
        stats = per_agent(Path(tmp) / "episodes.csv")
    after = baseline_seconds()
    base = min(before, after)
    base_ms = base * 1000

    print(f"baseline: {BASELINE_STEPS} random Taxi steps take {base_ms:.2f} ms (best of 10)")
    print(
        f"`palm run taxi-classic-fickle --trials 1 --episodes {EPISODES}`: {total:.2f} s "
        f"(= {total / base:.0f} baselines; target < {TARGET_TOTAL_S:.0f} s)"
    )
    header = (
        f"{'agent':<12} {'first 10 ms':>12} {'last 50 ms':>11} {'last50/base':>12} "
        f"{'episodes s':>11} {'planning':>9} {'last-50 steps':>14}"
    )
    print(header)
    ok = total < TARGET_TOTAL_S
    for agent, s in stats.items():
        print(
            f"{agent:<12} {s['first10_ms']:>12.2f} {s['last50_ms']:>11.3f} "
            f"{s['last50_ms'] / base_ms:>12.4f} {s['total_s']:>11.2f} "
            f"{s['plan_share']:>8.0%} {s['last50_steps']:>14.2f}"
        )
        ok = ok and s["last50_ms"] < TARGET_SETTLED_MS
    print(f"targets met: {ok} (settled episodes < {TARGET_SETTLED_MS} ms)")
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
