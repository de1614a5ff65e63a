"""Benchmark: what an episode costs without planning, the floor under any planner.

Runs trial 0's first episodes of an experiment (first agent) and records every choice its
planners make; then runs the same episodes again with a fresh agent (same seed) whose
planners replay those choices for free.  The replay walks the same states, steps the same
environment and updates the same models, so its time is everything but planning: the floor
no planner can go under.  Both runs take turns episode by episode in this one process, and
CPU time is measured around each episode (the machine is shared and noisy).

    python benchmarks/bench_step_floor.py                          # Cleanup 11 x 11, 10 episodes
    python benchmarks/bench_step_floor.py EXPERIMENT --episodes 20
    python benchmarks/bench_step_floor.py --skip-dominated         # the planner setting on

Seconds on a shared machine swing by a fifth between processes; instruction counts do not.
``--save-choices FILE`` keeps the recorded choices, and ``--replay-only FILE`` plays only the
replay, so that callgrind can count the floor's instructions (the same FILE serves any
version that plays the same episodes):

    python benchmarks/bench_step_floor.py --save-choices /tmp/c11.json
    valgrind --tool=callgrind --callgrind-out-file=/tmp/cg.10 \
        python benchmarks/bench_step_floor.py --replay-only /tmp/c11.json --episodes 10
    valgrind --tool=callgrind --callgrind-out-file=/tmp/cg.0 \
        python benchmarks/bench_step_floor.py --replay-only /tmp/c11.json --episodes 0

The difference of the two totals ("Collected"), over the steps printed, is the floor's
instructions per step.

Issue 14 asks for Cleanup 11 x 11's first 10 episodes under 100 ms each (median); most of
them run into the 10,000-step cap, so that leaves 10 us per primitive step for everything.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from collections import deque
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ROOT / "experiments" / "scaling" / "scaling-cleanup-11x11.json"


def experiment_file(path: Path, skip_dominated: bool, folder: Path) -> Path:
    """The experiment at ``path``, its first agent's planners given ``skip_dominated``."""
    if not skip_dominated:
        return path
    spec = json.loads(path.read_text())
    spec.pop("$schema", None)
    planner = {"name": "value_iteration", "params": {"skip_dominated": True}}
    spec["agents"][0]["overrides"] = {"defaults": {"planner": planner}}
    out = folder / path.name
    out.write_text(json.dumps(spec))
    return out


class Replay:
    """A planner that returns recorded choices in order (checking the state each was for)."""

    def __init__(self, choices: deque[tuple[int, int]]) -> None:
        self.choices = choices

    def plan(self, model: Any, state: int) -> int:
        recorded, action = self.choices.popleft()
        assert recorded == state, "the replay left the recorded episodes"
        return action


def replay_only(agent: Any, env_rng: Any, path: Path, episodes: int) -> int:
    """Play ``episodes`` episodes replaying the choices saved in ``path``: the floor alone."""
    choices: deque[tuple[int, int]] = deque(tuple(c) for c in json.loads(path.read_text()))
    make_model = agent.make_model

    def replaying_model(*a: Any, **kw: Any) -> Any:
        model = make_model(*a, **kw)
        model.planner = Replay(choices)
        return model

    agent.make_model = replaying_model
    began, steps = time.process_time(), 0
    for _ in range(episodes):
        steps += agent.run_episode(env_rng).steps
    cpu = time.process_time() - began
    print(f"replayed {episodes} episodes, {steps:,} steps, {cpu:.2f} s of CPU")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", nargs="?", default=str(DEFAULT))
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--skip-dominated", action="store_true")
    parser.add_argument("--save-choices", type=Path, help="write the recorded choices here")
    parser.add_argument("--replay-only", type=Path, help="replay the choices of this file only")
    args = parser.parse_args(argv)

    from palm_framework.agent.palm import PalmAgent
    from palm_framework.experiments.config import load_experiment
    from palm_framework.experiments.runner import make_agent, trial_task
    from palm_framework.plugins import default_registry

    registry = default_registry()
    with tempfile.TemporaryDirectory() as folder:
        path = experiment_file(Path(args.experiment), args.skip_dominated, Path(folder))
        experiment = load_experiment(str(path), registry)
    task = trial_task(experiment, 0)
    planned, env_planned = make_agent(experiment, experiment.agents[0], task, 0, registry)
    replayed, env_replayed = make_agent(experiment, experiment.agents[0], task, 0, registry)
    if not isinstance(planned, PalmAgent) or not isinstance(replayed, PalmAgent):
        print("the first agent is not a PALM agent", file=sys.stderr)
        return 2

    choices: deque[tuple[int, int]] = deque()
    if args.replay_only is not None:
        return replay_only(replayed, env_replayed, args.replay_only, args.episodes)
    made: list[tuple[int, int]] = []  # every choice, for --save-choices
    make_model = planned.make_model

    def recording_model(*a: Any, **kw: Any) -> Any:  # wrap each new model's planner
        model = make_model(*a, **kw)
        inner = model.planner

        class Recorder:
            def plan(self, learned: Any, state: int) -> int:
                action = inner.plan(learned, state)
                choices.append((state, action))
                made.append((state, action))
                return action

        model.planner = Recorder()  # type: ignore[assignment]
        return model

    replay_model = replayed.make_model

    def replaying_model(*a: Any, **kw: Any) -> Any:
        model = replay_model(*a, **kw)
        model.planner = Replay(choices)  # type: ignore[assignment]
        return model

    planned.make_model = recording_model  # type: ignore[method-assign]
    replayed.make_model = replaying_model  # type: ignore[method-assign]
    rows = []
    for _ in range(args.episodes):
        began = time.process_time()
        result = planned.run_episode(env_planned)
        full = time.process_time() - began
        began = time.process_time()
        again = replayed.run_episode(env_replayed)
        floor = time.process_time() - began
        assert again.steps == result.steps and not choices
        rows.append((result.steps, full * 1000, floor * 1000))

    if args.save_choices is not None:
        args.save_choices.write_text(json.dumps(made))
    print(f"{Path(args.experiment).stem}, trial 0, first {args.episodes} episodes", end="")
    print(", skip_dominated" if args.skip_dominated else "", "(CPU ms per episode):")
    print("| episode | steps | with planning | planning replayed (floor) | floor per step (us) |")
    print("|---:|---:|---:|---:|---:|")
    for i, (steps, full, floor) in enumerate(rows, 1):
        print(f"| {i} | {steps:,} | {full:.1f} | {floor:.1f} | {floor * 1000 / steps:.2f} |")
    steps_all = sum(r[0] for r in rows)
    print(
        f"median: {statistics.median(r[1] for r in rows):.1f} ms with planning, "
        f"{statistics.median(r[2] for r in rows):.1f} ms replayed; "
        f"floor {sum(r[2] for r in rows) * 1000 / steps_all:.2f} us per step over "
        f"{steps_all:,} steps"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
