"""Benchmark: BRTDP with and without the model's change log, in one process.

PALM with ET and bounded RTDP everywhere on fickle classic Taxi (fickle probability 0.3),
``--episodes`` episodes, twice under the same seeds: with R-MAX's change log (BRTDP reads
again only the states logged since its mark at a new version) and with the log hidden (it
reads every remembered row, as a model without the capability makes it).  Prints the rows
read and the CPU time of each, and checks that both played the same episodes.

    python benchmarks/bench_brtdp_reads.py [--episodes 100]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from palm_framework.agent.palm import PalmAgent
from palm_framework.domains.taxi import TaxiDomain, TaxiOptions
from palm_framework.hierarchy.loader import check_hierarchy, read_json
from palm_framework.planners import brtdp
from palm_framework.plugins import default_registry

HIERARCHY = Path(__file__).resolve().parents[1] / "hierarchies" / "taxi-expert.json"


class _NoModelHasIt:
    """Stands in for HasChangeLog: no model has it, so BRTDP reads every row."""


def run(episodes: int) -> tuple[list[int], int, float]:
    registry = default_registry()
    data = read_json(HIERARCHY)
    data["defaults"]["planner"] = {"name": "brtdp"}
    hierarchy = check_hierarchy(data, str(HIERARCHY), registry)
    options = TaxiOptions(layout="classic", fickle_probability=0.3)
    task = TaxiDomain().sample_task(options, np.random.default_rng(0))
    agent = PalmAgent(hierarchy, task, registry, 0)
    reads = [0]
    original = brtdp.BRTDP._read

    def counted(self, model, state):
        reads[0] += 1
        return original(self, model, state)

    brtdp.BRTDP._read = counted
    try:
        env = np.random.default_rng(0)
        began = time.process_time()
        steps = [agent.run_episode(env).steps for _ in range(episodes)]
        return steps, reads[0], time.process_time() - began
    finally:
        brtdp.BRTDP._read = original


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    args = parser.parse_args()
    with_log = run(args.episodes)
    kept = brtdp.HasChangeLog
    brtdp.HasChangeLog = _NoModelHasIt
    try:
        without = run(args.episodes)
    finally:
        brtdp.HasChangeLog = kept
    if with_log[0] != without[0]:
        raise SystemExit("the two runs played different episodes")
    print(f"{args.episodes} episodes, {sum(with_log[0])} steps, the same in both runs")
    print(f"with the change log:    {with_log[1]:>7,} rows read, {with_log[2]:.3f} s CPU")
    print(f"without the change log: {without[1]:>7,} rows read, {without[2]:.3f} s CPU")
    print(
        f"ratio: {without[1] / with_log[1]:.1f}x fewer reads, {without[2] / with_log[2]:.2f}x CPU"
    )


if __name__ == "__main__":
    main()
