"""Benchmark: ``palm report`` on the 20 x 300 run of classic fickle Taxi.

Uses the run folder given, or first makes one with ``palm run taxi-classic-fickle --quiet
--no-report`` (20 trials of 300 episodes, about a minute on two cores).  Then it times, as
a user runs it (a subprocess, start-up included):

- ``palm summary DIR``, the baseline: reading the run and writing its table;
- ``palm report DIR`` from scratch: trial 0 of each agent replayed for the episode pictures,
  the exact optimum computed, curves and hierarchies drawn;
- ``palm report DIR`` again, as ``palm report`` runs on a folder ``palm run`` wrote (the
  episodes and optimum cached in ``DIR/pictures/``).

The machine is shared and noisy, so each figure is also printed as a ratio to the baseline,
and the best of ``--repeats`` runs is kept.

    python benchmarks/bench_report.py [DIR] [--repeats N] [--check]

Target (issue "Pictures"): ``palm report`` on this run under 5 s.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PALM = [sys.executable, "-m", "palm_framework.cli"]
TARGET_S = 5.0


def timed(*args: str) -> float:
    began = time.perf_counter()
    subprocess.run([*PALM, *args], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - began


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", nargs="?", type=Path, help="a run of taxi-classic-fickle")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--check", action="store_true", help="exit 1 if the target is missed")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.folder
        if folder is None:
            folder = Path(tmp) / "fickle"
            print("making the run: palm run taxi-classic-fickle --quiet --no-report ...")
            made = timed("run", "taxi-classic-fickle", "--quiet", "--no-report", "--out",
                         str(folder))  # fmt: skip
            print(f"  {made:.1f} s")
        work = Path(tmp) / "copy"
        baseline = min(timed("summary", str(folder)) for _ in range(args.repeats))
        fresh = []
        for _ in range(args.repeats):
            shutil.rmtree(work, ignore_errors=True)
            shutil.copytree(folder, work)
            shutil.rmtree(work / "pictures", ignore_errors=True)
            fresh.append(timed("report", str(work)))
        cached = min(timed("report", str(work)) for _ in range(args.repeats))
        size = (work / "report.html").stat().st_size
    scratch = min(fresh)
    print(f"baseline `palm summary`: {baseline:.2f} s")
    print(f"`palm report` from scratch (replays, optimum): {scratch:.2f} s "
          f"(= {scratch / baseline:.1f} baselines)")  # fmt: skip
    print(f"`palm report` on a folder palm run wrote:     {cached:.2f} s "
          f"(= {cached / baseline:.1f} baselines; target < {TARGET_S:.0f} s)")  # fmt: skip
    print(f"report.html: {size / 1e6:.2f} MB")
    met = cached < TARGET_S
    print(f"target met: {met}")
    return 0 if met or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
