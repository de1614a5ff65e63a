"""Benchmark: PALM-EC on the paper's 7 x 5 three-room Cleanup task, per-episode wall time.

Runs every trial of ``cleanup-3rooms-7x5`` (each trial a new sampled task) for ``palm-ec`` in
this process and reports, over all trials, the median wall time of the first 10 episodes of a
trial (still learning) and of the last 50 (settled).  The authors' Java took about 100 ms
early and 10 ms settled on this machine (REFERENCE-RESULTS.md); the target is five times
better: 20 ms and 2 ms.

The machine is shared and noisy, so each figure is also printed as a ratio to a baseline
measured in this same process before and after: the time of 10,000 primitive Cleanup steps
under a fixed random policy (the environment alone, without any learning).

    python benchmarks/bench_cleanup.py            # print the figures
    python benchmarks/bench_cleanup.py --check    # also exit 1 if a target is missed
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from palm_framework.domains.cleanup import CleanupDomain, CleanupOptions
from palm_framework.experiments.config import load_experiment
from palm_framework.experiments.runner import make_agent, trial_task
from palm_framework.plugins import default_registry

PRESET = "cleanup-3rooms-7x5"
BASELINE_STEPS = 10_000
TARGET_EARLY_MS = 20.0
TARGET_SETTLED_MS = 2.0
JAVA_EARLY_MS, JAVA_SETTLED_MS = 100.0, 10.0


def baseline_seconds(repeats: int = 5) -> float:
    """Best-of-``repeats`` time of BASELINE_STEPS random primitive steps on Cleanup."""
    task = CleanupDomain().sample_task(CleanupOptions(), np.random.default_rng(0))
    actions = task.actions(task.initial_state())
    best = float("inf")
    for _ in range(repeats):
        rng = np.random.default_rng(1)
        picks = rng.integers(len(actions), size=BASELINE_STEPS).tolist()
        state = task.initial_state()
        began = time.perf_counter()
        for i in picks:
            state, _, done = task.step(state, actions[i], rng)
            if done:
                state = task.initial_state()
        best = min(best, time.perf_counter() - began)
    return best


def episode_times(agent_label: str, trials: int | None) -> tuple[list[float], list[float]]:
    """Seconds of the first 10 and of the last 50 episodes of every trial."""
    registry = default_registry()
    experiment = load_experiment(PRESET, registry, [agent_label])
    agent = experiment.agents[0]
    early: list[float] = []
    settled: list[float] = []
    episodes = experiment.spec.episodes
    for trial in range(trials or experiment.spec.trials):
        task = trial_task(experiment, trial)
        palm, env_rng = make_agent(experiment, agent, task, trial, registry)
        seconds = [palm.run_episode(env_rng).seconds for _ in range(episodes)]
        early += seconds[:10]
        settled += seconds[-50:]
    return early, settled


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if a target is missed")
    parser.add_argument("--agent", default="palm-ec", help="agent of the preset to time")
    parser.add_argument("--trials", type=int, default=None, help="default: the preset's")
    args = parser.parse_args()

    before = baseline_seconds()
    early, settled = episode_times(args.agent, args.trials)
    base_ms = min(before, baseline_seconds()) * 1000
    early_ms = statistics.median(early) * 1000
    settled_ms = statistics.median(settled) * 1000
    print(f"baseline: {BASELINE_STEPS} random Cleanup steps take {base_ms:.2f} ms (best of 5)")
    print(f"{args.agent} on {PRESET}, {len(early) // 10} trials:")
    for name, ms, target, java in (
        ("first 10 episodes", early_ms, TARGET_EARLY_MS, JAVA_EARLY_MS),
        ("last 50 episodes", settled_ms, TARGET_SETTLED_MS, JAVA_SETTLED_MS),
    ):
        print(
            f"  median ms per episode, {name}: {ms:.3f} (= {ms / base_ms:.4f} baselines; "
            f"target {target:g} ms; the authors' Java {java:g} ms, {java / ms:.0f}x ours)"
        )
    ok = early_ms <= TARGET_EARLY_MS and settled_ms <= TARGET_SETTLED_MS
    print(f"targets met: {ok}")
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
