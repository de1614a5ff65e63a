"""``palm run`` of a sweep: every point in turn, each a run folder under the sweep's folder.

The sweep's folder holds ``sweep.json`` (what was swept, each point's settings, seed and
folder), ``points/NAME.json`` (each point as an experiment file that runs on its own) and a
run folder per point, made by the same code as any ``palm run``: a point is run as
``palm run points/NAME.json --out NAME``, or, once its folder exists, resumed as
``palm run --resume NAME``.  So ``palm run --resume SWEEP`` resumes the sweep as a whole: it
keeps the finished trials of every point, finishes the point that was cut short and runs the
ones not started.  At the end the sweep's summary and plot are written
(:mod:`~palm_framework.experiments.sweep_summary`), and one report of all points.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from palm_framework.errors import Problem, ProblemsError
from palm_framework.experiments.sweeps import sweep_paths, value_text

SWEEP_FILE = "sweep.json"


def is_sweep(args: argparse.Namespace) -> bool:
    """Whether ``palm run`` was given a sweep file, or ``--resume`` a sweep's folder."""
    if args.resume is not None:
        return (Path(args.resume) / SWEEP_FILE).is_file()
    if not args.experiment:
        return False
    from palm_framework.experiments.config import resolve_experiment_path

    try:
        path = resolve_experiment_path(args.experiment)
        data = json.loads(path.read_text(encoding="utf-8"))
    except (ProblemsError, OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False  # the ordinary path reports it
    return isinstance(data, dict) and "sweep" in data


def read_sweep(folder: Path) -> dict[str, Any]:
    """``folder/sweep.json``; ProblemsError if it is missing or not a sweep's record."""
    path = folder / SWEEP_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ProblemsError([Problem(str(path), "", f"cannot read it: {err}")]) from None
    if not isinstance(data, dict) or not isinstance(data.get("points"), list):
        raise ProblemsError([Problem(str(path), "", "not the sweep.json of a palm run")])
    return data


def _checked_changes(args: argparse.Namespace) -> dict[str, int]:
    changes = {
        k: v
        for k, v in (("trials", args.trials), ("episodes", args.episodes), ("seed", args.seed))
        if v is not None
    }
    for key, value in changes.items():
        least = 0 if key == "seed" else 1
        if value < least:
            raise ProblemsError(
                [Problem("command line", f"--{key}", f"must be at least {least}", str(value))]
            )
    return changes


def checked_sweep(args: argparse.Namespace, registry: Any) -> tuple[Any, Path]:
    """The sweep file's experiment with the command line's changes, every point checked,
    and the file's path."""
    from palm_framework.experiments.config import check_experiment, resolve_experiment_path
    from palm_framework.hierarchy.loader import read_json

    path = resolve_experiment_path(args.experiment)
    data = read_json(path)
    if isinstance(data, dict):
        data.update(_checked_changes(args))
    agents = args.agents.split(",") if args.agents else None
    return check_experiment(data, str(path), registry, agents), path


def write_sweep(out: Path, experiment: Any, path: Path, registry: Any) -> None:
    """Write ``sweep.json`` and ``points/NAME.json`` into ``out``, which must be empty."""
    from palm_framework.experiments.config import check_experiment, runnable_spec
    from palm_framework.experiments.folder_lock import LOCK_NAME

    if any(f.name != LOCK_NAME for f in out.iterdir()):
        again = f"; palm run --resume {out} finishes it" if (out / SWEEP_FILE).exists() else ""
        raise ProblemsError(
            [Problem("command line", "--out", f"{out} is not empty{again}", str(out))]
        )
    (out / "points").mkdir(parents=True, exist_ok=True)
    points = []
    for point in experiment.points:
        checked = check_experiment(point.data, str(path), registry)
        file = out / "points" / f"{point.name}.json"
        file.write_text(json.dumps(runnable_spec(checked), indent=2) + "\n", encoding="utf-8")
        points.append({"name": point.name, "seed": point.seed, "settings": dict(point.settings)})
    spec = experiment.spec
    record = {
        "name": spec.name,
        "source": str(path),
        "seed": spec.seed,
        "paths": sweep_paths(spec.sweep or {}),
        "points": points,
    }
    (out / SWEEP_FILE).write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")


def _check_resume_args(args: argparse.Namespace) -> None:
    given = [
        ("EXPERIMENT", args.experiment),
        ("--trials", args.trials),
        ("--episodes", args.episodes),
        ("--seed", args.seed),
        ("--agents", args.agents),
        ("--load-models", args.load_models),
        ("--load-subtasks", args.load_subtasks),
    ]
    conflicts = [
        Problem(
            "command line",
            flag,
            f"conflicts with --resume {args.resume}: its sweep.json says what runs",
            str(value),
        )
        for flag, value in given
        if value is not None
    ]
    if args.out is not None and Path(args.out).resolve() != Path(args.resume).resolve():
        conflicts.append(
            Problem(
                "command line", "--out", f"conflicts with --resume {args.resume}", str(args.out)
            )
        )
    if conflicts:
        raise ProblemsError(conflicts)


def run_sweep(
    args: argparse.Namespace, registry: Any, run_one: Callable[[argparse.Namespace], int]
) -> int:
    """Run (or, with ``--resume``, finish) a sweep; ``run_one`` is ``palm run`` of one
    experiment.  The exit status is the first failing point's, else 0."""
    from palm_framework.experiments.executors import chosen_executor

    chosen_executor(args.executor, args.jobs, args.address)  # refused before anything is made
    from palm_framework.experiments.folder_lock import hold

    experiment = None
    if args.resume is not None:
        _check_resume_args(args)
        out = Path(args.resume)
    else:
        experiment, path = checked_sweep(args, registry)
        name = experiment.spec.name
        out = args.out or Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    with hold(out, "--resume" if experiment is None else "--out"):  # one run at a time
        if experiment is not None:
            write_sweep(out, experiment, path, registry)
        return _run_points(args, registry, out, run_one)


def _run_points(
    args: argparse.Namespace, registry: Any, out: Path, run_one: Callable[[argparse.Namespace], int]
) -> int:
    """Run or resume every point of the sweep in ``out``, then write the sweep's results."""
    record = read_sweep(out)
    points = record["points"]
    paths = record.get("paths", [])
    print(
        f"sweep {record.get('name')}: {len(points)} point(s) over {', '.join(paths)}, "
        f"seed {record.get('seed')} -> {out}"
    )
    for i, point in enumerate(points, 1):
        name = point["name"]
        folder = out / name
        one = argparse.Namespace(**vars(args))
        one.trials = one.episodes = one.seed = one.agents = None
        one.no_report = True
        if args.save_models is not None:
            one.save_models = Path(args.save_models) / name
        if (folder / "experiment.json").is_file():
            one.experiment, one.out, one.resume = None, None, folder
            one.load_models = one.load_subtasks = None
        else:
            one.experiment, one.out, one.resume = str(out / "points" / f"{name}.json"), folder, None
        settings = ", ".join(f"{p} = {value_text(v)}" for p, v in point["settings"].items())
        print(f"\npoint {i}/{len(points)}: {settings} (seed {point['seed']})")
        status = run_one(one)
        if status != 0:
            print(f"the sweep stopped; palm run --resume {out} finishes it")
            return status
    print()
    for line in write_sweep_results(out, plot=not args.no_plot):
        print(line)
    if not args.no_report and os.environ.get("PALM_REPORT", "1") != "0":
        from palm_framework.pictures.report import write_report

        folders = [out / p["name"] for p in points]
        print(f"report: {write_report(folders, out / 'report.html', registry)}")
    return 0


def write_sweep_results(out: Path, plot: bool, measures: list[str] | None = None) -> list[str]:
    """Write the sweep's summary (and plot); the lines saying where they went."""
    from palm_framework.experiments.sweep_summary import (
        format_sweep_markdown,
        plot_sweep,
        sweep_table,
        write_sweep_summary,
    )

    record = read_sweep(out)
    table = sweep_table(out, record)
    csv_path, md_path = write_sweep_summary(out, record, table)
    lines = [
        format_sweep_markdown(record, table),
        f"sweep summary: {md_path} (and {csv_path.name})",
    ]
    if plot:
        lines.append(f"sweep plot: {plot_sweep(out, record, table, measures)}")
    return lines
