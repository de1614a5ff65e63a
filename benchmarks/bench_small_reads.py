"""Benchmark: value iteration reading a few rows through ``outcomes`` against as arrays.

Two agents of trial 0 (first agent of the experiment, same seed) play the same episodes,
episode about episode in this one process: one with ``SMALL_READ = 0`` (every row read as
arrays, as before) and one with the default (up to ``SMALL_READ`` rows at a time read
through ``outcomes``).  Both read the same rows, so they play the same episodes (checked);
CPU time is measured around each episode (the machine is shared and noisy).

    python benchmarks/bench_small_reads.py                          # Cleanup 11 x 11, 10 episodes
    python benchmarks/bench_small_reads.py taxi-classic-fickle --episodes 300
"""

from __future__ import annotations

import argparse
import statistics
import time

from bench_step_floor import DEFAULT


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", nargs="?", default=str(DEFAULT))
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args(argv)

    import palm_framework.planners.value_iteration as vi
    from palm_framework.experiments.config import load_experiment
    from palm_framework.experiments.runner import make_agent, trial_task
    from palm_framework.plugins import default_registry

    registry = default_registry()
    experiment = load_experiment(args.experiment, registry)
    task = trial_task(experiment, 0)
    default = vi.SMALL_READ
    sides = {0: make_agent(experiment, experiment.agents[0], task, 0, registry)}
    sides[default] = make_agent(experiment, experiment.agents[0], task, 0, registry)
    cpu: dict[int, list[float]] = {size: [] for size in sides}
    steps: dict[int, list[int]] = {size: [] for size in sides}
    try:
        for _ in range(args.episodes):
            for size, (agent, rng) in sides.items():
                vi.SMALL_READ = size
                began = time.process_time()
                result = agent.run_episode(rng)
                cpu[size].append(time.process_time() - began)
                steps[size].append(result.steps)
    finally:
        vi.SMALL_READ = default
    assert steps[0] == steps[default], "the two agents played different episodes"
    old, new = sum(cpu[0]), sum(cpu[default])
    print(f"{experiment.spec.name}, trial 0, {args.episodes} episodes, {sum(steps[0]):,} steps:")
    for size in sides:
        print(
            f"  SMALL_READ = {size}: {sum(cpu[size]):.2f} s of CPU, median episode "
            f"{statistics.median(cpu[size]) * 1000:.2f} ms"
        )
    print(f"  arrays only / default: {old / new:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
