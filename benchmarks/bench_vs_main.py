"""Benchmark: fickle classic Taxi PALM-ET, an older main against this one, side by side.

The older main is another installation of palm-framework (by default the frozen copy of
main from before issue 14, in /work/base-venv; ``--old-python`` or PALM_OLD_PYTHON names its
interpreter).  Each side runs in child processes of its own interpreter, taking turns
(old, new, old, new, ...) so that the machine's noise falls on both; each child runs trials
0..N-1 of ``taxi-classic-fickle`` for ``palm-et`` (300 episodes each) and reports every
episode's wall time and steps.  Per trial: the median of the first 10 episodes and of the
last 50 (settled); per side, the median of those over every trial and turn, of the wall
time the agent reports and of the process's CPU time around each episode (steadier when
the machine is loaded; the targets are checked on it).  The ratios are old / new (above 1:
this main is faster).  Both sides must play the same episodes (the same
steps, episode by episode), and the script says whether they did.

    python benchmarks/bench_vs_main.py              # 3 turns of 5 trials a side
    python benchmarks/bench_vs_main.py --check      # also exit 1 if a target is missed

Targets (issue 14): settled episodes at least 1.6x and the first 10 at least 1.5x faster
than the main of before.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

OLD_PYTHON = os.environ.get("PALM_OLD_PYTHON", "/work/base-venv/bin/python")
PRESET, AGENT = "taxi-classic-fickle", "palm-et"
TARGET_SETTLED, TARGET_FIRST = 1.6, 1.5


def run_trials(trials: int) -> dict[str, Any]:
    """In this process: every episode's (wall seconds, CPU seconds, steps) of trials
    0..trials-1."""
    import palm_framework
    from palm_framework.experiments.config import load_experiment
    from palm_framework.experiments.runner import make_agent, trial_task
    from palm_framework.plugins import default_registry

    registry = default_registry()
    experiment = load_experiment(PRESET, registry, [AGENT])
    out = []
    for trial in range(trials):
        task = trial_task(experiment, trial)
        agent, env_rng = make_agent(experiment, experiment.agents[0], task, trial, registry)
        episodes = []
        for _ in range(experiment.spec.episodes):
            cpu = time.process_time()
            result = agent.run_episode(env_rng)
            episodes.append((result.seconds, time.process_time() - cpu, result.steps))
        out.append(episodes)
    return {"package": str(Path(palm_framework.__file__).parent), "trials": out}


def child(python: str, trials: int, this_tree: bool) -> dict[str, Any]:
    """Run this script under ``python`` as a child; this main's side imports this tree."""
    env = dict(os.environ)
    if this_tree:
        root = str(Path(__file__).resolve().parent.parent)
        env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")])
    else:
        env.pop("PYTHONPATH", None)
    done = subprocess.run(
        [python, str(Path(__file__).resolve()), "--child", str(trials)],
        check=True,
        capture_output=True,
        text=True,
        env=env,
        cwd="/",  # not this repository, so the old interpreter imports its own package
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def figures(trials: list[list[list[float]]], column: int) -> tuple[float, float]:
    """Median over trials of (first-10 median, last-50 median) of ``column``, in ms."""
    first = [statistics.median(e[column] for e in t[:10]) for t in trials]
    settled = [statistics.median(e[column] for e in t[-50:]) for t in trials]
    return statistics.median(first) * 1000, statistics.median(settled) * 1000


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old-python", default=OLD_PYTHON, help="the older main's python")
    parser.add_argument("--turns", type=int, default=3, help="children per side (default 3)")
    parser.add_argument("--trials", type=int, default=5, help="trials per child (default 5)")
    parser.add_argument("--check", action="store_true", help="exit 1 if a target is missed")
    parser.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child is not None:
        print(json.dumps(run_trials(args.child)))
        return 0

    runs: dict[str, list[list[list[float]]]] = {"old": [], "new": []}
    packages = {}
    began = time.perf_counter()
    for _ in range(args.turns):
        for side, python in (("old", args.old_python), ("new", sys.executable)):
            found = child(python, args.trials, this_tree=side == "new")
            packages[side] = found["package"]
            runs[side] += found["trials"]
    old_first, old_settled = figures(runs["old"], 0)
    new_first, new_settled = figures(runs["new"], 0)
    old_first_cpu, old_settled_cpu = figures(runs["old"], 1)
    new_first_cpu, new_settled_cpu = figures(runs["new"], 1)
    same = [[e[2] for e in t] for t in runs["old"]] == [[e[2] for e in t] for t in runs["new"]]
    print(f"{PRESET} {AGENT}: {args.turns} turns x {args.trials} trials a side, 300 episodes")
    print(f"  old main: {packages['old']}")
    print(f"  this main: {packages['new']}")
    print("  median ms per episode          old      new    old/new")
    for name, old, new in (
        ("first 10 episodes, wall", old_first, new_first),
        ("last 50 (settled), wall", old_settled, new_settled),
        ("first 10 episodes, CPU", old_first_cpu, new_first_cpu),
        ("last 50 (settled), CPU", old_settled_cpu, new_settled_cpu),
    ):
        print(f"  {name:25} {old:8.3f} {new:8.3f} {old / new:8.2f}x")
    print(f"  same episodes (steps of every episode): {same}")
    print(f"  ({time.perf_counter() - began:.0f} s)")
    ok = (
        same
        and old_settled_cpu / new_settled_cpu >= TARGET_SETTLED
        and old_first_cpu / new_first_cpu >= TARGET_FIRST
    )
    print(
        f"targets (CPU: settled >= {TARGET_SETTLED}x, first 10 >= {TARGET_FIRST}x; same episodes) "
        f"met: {ok}"
    )
    return 0 if ok or not args.check else 1


if __name__ == "__main__":
    sys.exit(main())
