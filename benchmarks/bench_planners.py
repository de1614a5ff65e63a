"""Benchmark: the planners inside PALM-ET, as ratios to value iteration, in one process.

For each planner, PALM-ET (hierarchies/taxi-expert.json with that planner in every subtask,
default settings) learns one trial of classic fickle Taxi; the figures are the planning time
per decision and the total time per episode, early (median of the first 10 episodes) and
settled (median of the last 50), each also as a ratio to value iteration's figure measured
in this same run (the machine is shared and noisy; ratios travel better than milliseconds).

    python benchmarks/bench_planners.py [--episodes 300] [--planners value_iteration,uct,brtdp]
                                        [--preset taxi-classic-fickle]

A planner may carry settings, ``NAME:KEY=VALUE:...`` (values are JSON, else strings), such as
``uct:backup=bellman``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

from palm_framework.experiments.config import (
    AgentSpec,
    Overrides,
    ResolvedAgent,
    SubtaskOverride,
    check_experiment,
    load_experiment,
)
from palm_framework.experiments.runner import read_rows, run_experiment
from palm_framework.hierarchy.schema import PluginChoice
from palm_framework.plugins import default_registry

BASELINE = "value_iteration"


def planner_choice(planner: str) -> PluginChoice:
    """``NAME`` or ``NAME:KEY=VALUE:...`` as a plugin choice."""
    name, *pairs = planner.split(":")
    params = {}
    for pair in pairs:
        key, _, text = pair.partition("=")
        try:
            params[key] = json.loads(text)
        except json.JSONDecodeError:
            params[key] = text
    return PluginChoice(name=name, params=params)


def planner_agent(experiment, registry, planner: str) -> ResolvedAgent:
    """PALM-ET with ``planner`` in every subtask, resolved like an experiment file's agent."""
    spec = AgentSpec(
        label=f"et-{planner.replace(':', '-').replace('=', '-')}",
        hierarchy="taxi-expert",
        overrides=Overrides(defaults=SubtaskOverride(planner=planner_choice(planner))),
    )
    data = experiment.spec.model_dump(mode="json", by_alias=True, exclude_none=True)
    data["agents"] = [spec.model_dump(mode="json", exclude_none=True)]
    return check_experiment(data, experiment.source, registry).agents[0]


def measure(preset: str, planners: list[str], episodes: int) -> dict[str, dict[str, float]]:
    registry = default_registry()
    experiment = load_experiment(preset, registry)
    experiment.spec.trials, experiment.spec.episodes = 1, episodes
    experiment.agents = [planner_agent(experiment, registry, p) for p in planners]
    with tempfile.TemporaryDirectory() as tmp:
        rows = read_rows(run_experiment(experiment, registry, Path(tmp)))
    out = {}
    for planner in planners:
        label = f"et-{planner.replace(':', '-').replace('=', '-')}"
        mine = [r for r in rows if r["agent"] == label]
        mine.sort(key=lambda r: int(r["episode"]))

        def per_decision(part: list[dict[str, str]]) -> float:
            decisions = sum(int(r["decisions"]) for r in part)
            return sum(float(r["plan_seconds"]) for r in part) / max(decisions, 1) * 1e6

        out[planner] = {
            "early_us": per_decision(mine[:10]),
            "settled_us": per_decision(mine[-50:]),
            "early_ms": statistics.median(float(r["seconds"]) for r in mine[:10]) * 1000,
            "settled_ms": statistics.median(float(r["seconds"]) for r in mine[-50:]) * 1000,
            "total_s": sum(float(r["seconds"]) for r in mine),
            "steps": statistics.mean(int(r["steps"]) for r in mine[-50:]),
        }
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="taxi-classic-fickle")
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--planners", default="value_iteration,uct,brtdp")
    args = parser.parse_args()
    planners = args.planners.split(",")
    if BASELINE not in planners:
        planners.insert(0, BASELINE)
    stats = measure(args.preset, planners, args.episodes)
    base = stats[BASELINE]
    print(f"PALM-ET on {args.preset}, 1 trial x {args.episodes} episodes")
    print("early: first 10 episodes; settled: last 50; (xVI): ratio to value iteration")
    columns = [
        ("settled_us", "plan us/decision"),
        ("early_us", "early"),
        ("settled_ms", "episode ms"),
        ("early_ms", "early"),
        ("total_s", "run s"),
    ]
    width = max(16, *(len(p) + 1 for p in stats))
    print(f"{'planner':<{width}}" + "".join(f"{t:>22}" for _, t in columns) + "  last-50 steps")
    for planner, s in stats.items():
        cells = "".join(f"{s[key]:>13.3f} ({s[key] / base[key]:>5.1f}x)" for key, _ in columns)
        print(f"{planner:<{width}}{cells}  {s['steps']:>13.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
