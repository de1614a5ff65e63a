"""Benchmark: value iteration with ``skip_dominated`` on against off, in one process.

Trial 0's first episodes of an experiment (first agent), once with the planner setting off
(the default) and once with it on, episode about episode in this one process, CPU time
around each (the machine is shared and noisy).  The two agents play different episodes (the
setting changes when ties are drawn, not among what), so the script prints each one's steps
too, and the plans each computed and skipped.

    python benchmarks/bench_skip_dominated.py                      # Cleanup 11 x 11, 10 episodes
    python benchmarks/bench_skip_dominated.py taxi-classic-fickle --episodes 300
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from bench_step_floor import DEFAULT, experiment_file


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", nargs="?", default=str(DEFAULT))
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args(argv)

    from palm_framework.experiments.config import load_experiment, resolve_experiment_path
    from palm_framework.experiments.runner import make_agent, trial_task
    from palm_framework.plugins import default_registry

    registry = default_registry()
    path = Path(resolve_experiment_path(args.experiment))
    runs = {}
    with tempfile.TemporaryDirectory() as folder:
        for skip in (False, True):
            experiment = load_experiment(str(experiment_file(path, skip, Path(folder))), registry)
            task = trial_task(experiment, 0)
            runs[skip] = make_agent(experiment, experiment.agents[0], task, 0, registry)
    cpu: dict[bool, list[float]] = {False: [], True: []}
    steps: dict[bool, list[int]] = {False: [], True: []}
    for _ in range(args.episodes):
        for skip, (agent, rng) in runs.items():
            began = time.process_time()
            result = agent.run_episode(rng)
            cpu[skip].append(time.process_time() - began)
            steps[skip].append(result.steps)
    print(f"{path.stem}, trial 0, first {args.episodes} episodes (CPU time):")
    print(
        "| skip_dominated | median ms, first 10 | total s | steps | us per step | plans "
        "computed | decisions skipped |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for skip, (agent, _) in runs.items():
        planners = [m.planner for m in agent.models.values()]  # type: ignore[attr-defined]
        computed = sum(p.plans_computed for p in planners)
        skipped = sum(getattr(p, "plans_skipped", 0) for p in planners)
        total = sum(cpu[skip])
        print(
            f"| {'on' if skip else 'off'} | {statistics.median(cpu[skip][:10]) * 1000:.1f} "
            f"| {total:.2f} | {sum(steps[skip]):,} | {total * 1e6 / sum(steps[skip]):.1f} "
            f"| {computed:,} | {skipped:,} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
