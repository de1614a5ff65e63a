"""Benchmark: the Ray executor against the process pool on the 20 x 300 fickle Taxi run.

Times, as a user runs them (a subprocess each, start-up included), alternating:

- the baseline: ``palm run taxi-classic-fickle --jobs 2 --quiet --no-plot --no-report``
  (the process pool, two workers);
- the same with ``--executor ray``: a local Ray instance of 2 CPUs, started by the run
  (starting Ray and the actors is inside the time);
- the same with ``--executor ray --address ...`` on a Ray instance of 2 CPUs that is already
  running (started by this script, as ``ray start`` starts a cluster before its runs): the
  cost of running the trials on Ray, the actors' start-up included.

It prints each wall time, the ratios to the pool for the best of ``--repeats`` of each, and
checks that all wrote the same episodes.csv, the timing columns aside.  The machine is
shared and noisy: the ratios, measured in one script run, are the figures to read.

    python benchmarks/bench_ray.py [--repeats N] [--trials N] [--episodes N] [--check]

Target (issue "Sweeps ... and trials on a Ray cluster"): Ray's overhead under 20%
(ratio < 1.20).  Needs the ``ray`` extra: ``pip install 'palm-framework[ray]'``.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PALM = [sys.executable, "-m", "palm_framework.cli"]
TARGET = 1.20
TIMING = ("seconds", "plan_seconds")


def timed(out: Path, trials: int, episodes: int, *extra: str) -> float:
    command = [*PALM, "run", "taxi-classic-fickle", "--jobs", "2", "--quiet", "--no-plot",
               "--no-report", "--trials", str(trials), "--episodes", str(episodes),
               "--out", str(out), *extra]  # fmt: skip
    began = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, env={**os.environ})
    return time.perf_counter() - began


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(handle)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--check", action="store_true", help="exit 1 if the target is missed")
    args = parser.parse_args()
    import ray as ray_module

    times: dict[str, list[float]] = {"pool": [], "ray, new local": [], "ray, running": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            times["pool"].append(timed(Path(tmp) / f"pool-{i}", args.trials, args.episodes))
            print(f"process pool, 2 workers:          {times['pool'][-1]:.1f} s", flush=True)
            times["ray, new local"].append(
                timed(Path(tmp) / f"new-{i}", args.trials, args.episodes, "--executor", "ray")
            )
            print(f"ray, a new local instance:        {times['ray, new local'][-1]:.1f} s")
            ray_module.init(num_cpus=2, include_dashboard=False, logging_level="warning")
            address = ray_module.get_runtime_context().gcs_address
            on_it = ("--executor", "ray", "--address", address)
            times["ray, running"].append(
                timed(Path(tmp) / f"running-{i}", args.trials, args.episodes, *on_it)
            )
            ray_module.shutdown()
            print(f"ray, a running instance:          {times['ray, running'][-1]:.1f} s")
        base = rows(Path(tmp) / "pool-0" / "episodes.csv")
        same = all(
            rows(Path(tmp) / f"{kind}-{i}" / "episodes.csv") == base
            for kind in ("pool", "new", "running")
            for i in range(args.repeats)
        )
    best = {kind: min(values) for kind, values in times.items()}
    print(f"taxi-classic-fickle, 3 agents x {args.trials} trials x {args.episodes} episodes")
    for kind in ("ray, running", "ray, new local"):
        ratio = best[kind] / best["pool"]
        print(f"{kind} / process pool (best of {args.repeats} each): {ratio:.3f}")
    print(f"target: ray, running / process pool < {TARGET}")
    print(f"same episodes.csv, timing columns aside: {same}")
    missed = best["ray, running"] / best["pool"] >= TARGET or not same
    return 1 if args.check and missed else 0


if __name__ == "__main__":
    sys.exit(main())
