"""Benchmark: PALM's scaling table (issue 14), Taxi small to large and 1-5 passengers, Cleanup
7 x 5 to 15 x 15 and 1-3 blocks.

Every row is an experiment file of ``experiments/scaling/`` (one domain, one PALM agent,
``palm run`` runs the same), run for one trial in a fresh child process of its own, so that
its peak memory is its own.  Per row: the median wall time of the first 10 episodes and of
the last 50 (settled; their maximum too), the share of the time spent planning, the whole
trial's seconds (wall, and CPU: on a loaded machine a row's wall time is far above its CPU
time, and its per-episode figures are slowed as much), the peak resident memory of the child
(interpreter and imports included: the ``imports only`` line), the ground states (reachable
from the start where the domain estimates at most a million; met: those the agent observed)
and the abstract states of its models.  A row stops after ``--budget`` seconds (between
episodes) and says how many episodes it ran.

The machine is shared and noisy, so a baseline is timed in this same process before and
after the rows: 10,000 random primitive steps of classic Taxi (the environment alone).

    python benchmarks/bench_scaling.py                  # every row
    python benchmarks/bench_scaling.py --rows taxi      # rows whose name contains "taxi"
    python benchmarks/bench_scaling.py --budget 60      # at most 60 s per row
    python benchmarks/bench_scaling.py --markdown       # the table as docs/performance.md has it
    python benchmarks/bench_scaling.py --check          # also exit 1 if a target is missed
    python benchmarks/bench_scaling.py --skip-dominated # value iteration's skip_dominated on

Targets (issue 14): Taxi with 4 and 5 passengers settled under 1 ms per episode; Cleanup
11 x 11 (one block) under 100 ms per early episode (median of the first 10) and its 300
episodes under a minute; Cleanup 7 x 7 with 2 targets and 9 x 9 with 2 blocks settled (each
of the last 50 of 300 episodes under 5 ms).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
FOLDER = ROOT / "experiments" / "scaling"
ROWS = (
    "scaling-taxi-small",
    "scaling-taxi-classic",
    "scaling-taxi-large",
    "scaling-taxi-classic-2p",
    "scaling-taxi-classic-3p",
    "scaling-taxi-classic-4p",
    "scaling-taxi-classic-5p",
    "scaling-cleanup-7x5",
    "scaling-cleanup-7x7",
    "scaling-cleanup-9x9",
    "scaling-cleanup-11x11",
    "scaling-cleanup-13x13",
    "scaling-cleanup-15x15",
    "scaling-cleanup-7x5-2blocks",
    "scaling-cleanup-7x5-3blocks",
    "scaling-cleanup-7x7-2targets",
    "scaling-cleanup-9x9-2blocks",
)
#: Count the reachable ground states only where the domain estimates at most this many.
REACHABLE_LIMIT = 1_000_000
BASELINE_STEPS = 10_000


def baseline_seconds(repeats: int = 5) -> float:
    """Best-of-``repeats`` time of BASELINE_STEPS random primitive steps on classic Taxi."""
    import numpy as np

    from palm_framework.domains.taxi import TaxiDomain, TaxiOptions

    task = TaxiDomain().sample_task(TaxiOptions(layout="classic"), np.random.default_rng(0))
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


def peak_mb() -> float:
    """This process's peak resident memory (Linux reports KB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run_row(
    path: Path, trial: int, episodes: int | None, budget: float, skip_dominated: bool = False
) -> dict[str, Any]:
    """One trial of the experiment at ``path`` in this process: the row's figures."""
    import tempfile

    from bench_step_floor import experiment_file

    from palm_framework.analysis.optimal import reachable_states
    from palm_framework.experiments.config import load_experiment
    from palm_framework.experiments.runner import make_agent, trial_task
    from palm_framework.plugins import default_registry

    registry = default_registry()
    with tempfile.TemporaryDirectory() as folder:
        chosen = experiment_file(path, skip_dominated, Path(folder))
        experiment = load_experiment(str(chosen), registry)
    task = trial_task(experiment, trial)
    agent, env_rng = make_agent(experiment, experiment.agents[0], task, trial, registry)
    wanted = episodes or experiment.spec.episodes
    seconds: list[float] = []
    planning = 0.0
    cpu = time.process_time()
    began = time.perf_counter()
    while len(seconds) < wanted and time.perf_counter() - began < budget:
        result = agent.run_episode(env_rng)
        seconds.append(result.seconds)
        planning += result.plan_seconds
    trial_s = time.perf_counter() - began
    cpu_s = time.process_time() - cpu
    memory = peak_mb()  # before the reachable states are counted
    grounder = agent.grounder  # type: ignore[attr-defined]
    estimate = experiment.domain.estimated_states(experiment.options)
    reachable = len(reachable_states(task)) if estimate <= REACHABLE_LIMIT else None
    last = seconds[-50:]
    return {
        "row": path.stem,
        "episodes": len(seconds),
        "wanted": wanted,
        "first10_ms": statistics.median(seconds[:10]) * 1000,
        "settled_ms": statistics.median(last) * 1000,
        "settled_max_ms": max(last) * 1000,
        "plan_share": planning / sum(seconds),
        "trial_s": trial_s,
        "cpu_s": cpu_s,
        "peak_mb": memory,
        "reachable": reachable,
        "estimated": estimate,
        "met": grounder.memoised_states(),
        "memo_full": grounder.memoised >= grounder.observation_cache,
        "abstract": sum(m.space.num_states for m in agent.models.values()),  # type: ignore[attr-defined]
    }


def child(args: list[str]) -> dict[str, Any]:
    """Run this script as a child on one row (or ``imports`` only) and read its JSON."""
    import palm_framework

    # the child imports the palm_framework this process did
    tree = str(Path(palm_framework.__file__).resolve().parent.parent)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([tree, os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), *args],
        check=True,
        capture_output=True,
        text=True,
        env=env,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def targets(rows: dict[str, dict[str, Any]]) -> list[tuple[str, bool]]:
    """Each target of issue 14 this table shows, and whether it is met (rows run only)."""
    out = []
    for name in ("scaling-taxi-classic-4p", "scaling-taxi-classic-5p"):
        if name in rows:
            r = rows[name]
            out.append((f"{name}: settled {r['settled_ms']:.2f} ms < 1 ms", r["settled_ms"] < 1))
    r = rows.get("scaling-cleanup-11x11")
    if r is not None:
        out.append(
            (
                f"scaling-cleanup-11x11: first 10 {r['first10_ms']:.0f} ms < 100 ms",
                r["first10_ms"] < 100,
            )
        )
        whole = r["episodes"] == r["wanted"] and r["trial_s"] < 60
        out.append(
            (
                f"scaling-cleanup-11x11: {r['episodes']} of {r['wanted']} episodes in "
                f"{r['trial_s']:.0f} s (all, < 60 s)",
                whole,
            )
        )
    for name in ("scaling-cleanup-7x7-2targets", "scaling-cleanup-9x9-2blocks"):
        r = rows.get(name)
        if r is not None:
            settled = r["episodes"] == r["wanted"] and r["settled_max_ms"] < 5
            out.append(
                (
                    f"{name}: {r['episodes']} of {r['wanted']} episodes, the last 50 at most "
                    f"{r['settled_max_ms']:.1f} ms (< 5 ms each)",
                    settled,
                )
            )
    return out


def _states(r: dict[str, Any]) -> str:
    ground = f"{r['reachable']:,}" if r["reachable"] is not None else f"~{r['estimated']:.1e}"
    met = f"{r['met']:,}{'+' if r['memo_full'] else ''}"
    return f"{ground} | {met} | {r['abstract']:,}"


def table(rows: list[dict[str, Any]]) -> str:
    """The rows as a Markdown table."""
    lines = [
        "| row | ground states | met | abstract states | episodes | first 10 (ms) "
        "| settled (ms) | last 50 max (ms) | planning | trial (s) | CPU (s) | peak MB |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        episodes = f"{r['episodes']}" + (
            "" if r["episodes"] == r["wanted"] else f" of {r['wanted']}"
        )
        if r["episodes"] >= 60:  # the last 50 come after the first 10
            settled = f"{r['settled_ms']:.3f} | {r['settled_max_ms']:.2f}"
        else:
            settled = "- | -"
        lines.append(
            f"| {r['row'].removeprefix('scaling-')} | {_states(r)} | {episodes} "
            f"| {r['first10_ms']:.2f} | {settled} "
            f"| {r['plan_share']:.0%} | {r['trial_s']:.1f} | {r['cpu_s']:.1f} "
            f"| {r['peak_mb']:.0f} |"
        )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", default="", help="only rows whose name contains this")
    parser.add_argument("--budget", type=float, default=120.0, help="seconds per row at most")
    parser.add_argument("--episodes", type=int, default=None, help="default: the file's (300)")
    parser.add_argument("--trial", type=int, default=0, help="which trial's task (default 0)")
    parser.add_argument("--markdown", action="store_true", help="print the Markdown table only")
    parser.add_argument("--check", action="store_true", help="exit 1 if a target is missed")
    parser.add_argument(
        "--skip-dominated",
        action="store_true",
        help="run the rows with value iteration's skip_dominated setting on",
    )
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()

    if args.child == "imports":  # what the interpreter and the imports alone take
        import palm_framework.agent.palm
        import palm_framework.experiments.runner  # noqa: F401

        print(json.dumps({"peak_mb": peak_mb()}))
        return 0
    if args.child is not None:
        row = run_row(Path(args.child), args.trial, args.episodes, args.budget, args.skip_dominated)
        print(json.dumps(row))
        return 0

    names = [n for n in ROWS if args.rows in n]
    extra = ["--budget", str(args.budget), "--trial", str(args.trial)]
    if args.skip_dominated:
        extra.append("--skip-dominated")
    if args.episodes is not None:
        extra += ["--episodes", str(args.episodes)]
    before = baseline_seconds()
    imports = child(["--child", "imports"])["peak_mb"]
    rows = []
    for name in names:
        row = child(["--child", str(FOLDER / f"{name}.json"), *extra])
        rows.append(row)
        if not args.markdown:
            print(table([row]).splitlines()[-1], flush=True)
    base_ms = min(before, baseline_seconds()) * 1000
    print(
        f"baseline: {BASELINE_STEPS:,} random classic Taxi steps take {base_ms:.1f} ms (best of "
        f"5, before and after); imports only: {imports:.0f} MB peak"
    )
    setting = ", skip_dominated on" if args.skip_dominated else ""
    print(f"trial {args.trial}, at most {args.budget:g} s per row{setting}:")
    print(table(rows))
    results = targets({r["row"]: r for r in rows})
    for text, ok in results:
        print(f"  {'met   ' if ok else 'MISSED'} {text}")
    return 0 if not args.check or all(ok for _, ok in results) else 1


if __name__ == "__main__":
    sys.exit(main())
