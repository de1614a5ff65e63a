"""The picture commands of ``palm``: ``draw``, ``report``, ``inspect``, and the options of
``plot``.  The command line registers them with :func:`add_commands`; the bodies import
matplotlib only when they run, so ``palm --help`` stays quick."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from palm_framework.errors import Problem, ProblemsError


def add_plot_options(parser: argparse.ArgumentParser) -> None:
    """``--view``, ``--median``, ``--log`` of ``palm plot``."""
    parser.add_argument(
        "--view",
        choices=["cumulative", "episode"],
        help="sum up to each episode, or each episode's own value (default: cumulative; "
        "per episode for seconds)",
    )
    parser.add_argument(
        "--median",
        type=int,
        default=1,
        metavar="N",
        help="per episode, through a trailing moving median of N episodes of each trial",
    )
    parser.add_argument("--log", action="store_true", help="a logarithmic y axis")


def plot_view(args: argparse.Namespace) -> tuple[Any, int]:
    """The view and median window the options ask for; a median implies the per-episode
    view, and contradicting it is an error."""
    if args.median < 1:
        raise ProblemsError(
            [Problem("command line", "--median", "must be at least 1", str(args.median))]
        )
    if args.median > 1 and args.view == "cumulative":
        raise ProblemsError(
            [
                Problem(
                    "command line",
                    "--median",
                    "a moving median applies to the per-episode view, not to --view cumulative",
                    str(args.median),
                )
            ]
        )
    return args.view, args.median


def add_commands(sub: Any) -> None:
    """Register ``draw``, ``report`` and ``inspect`` on the ``palm`` subparsers."""
    draw = sub.add_parser("draw", help="draw a hierarchy as the paper does (SVG, PNG or PDF)")
    draw.add_argument("hierarchy", help="hierarchy file or registered name")
    draw.add_argument("--out", type=Path, required=True, metavar="FILE", help="FILE.svg|.png|.pdf")
    draw.add_argument(
        "--grounded", action="store_true", help="draw it grounded on a task, not lifted"
    )
    draw.add_argument(
        "--task",
        metavar="EXPERIMENT",
        help="with --grounded: the task of trial 0 of this experiment (default: a task drawn "
        "with --option and --seed)",
    )
    draw.add_argument(
        "--layout",
        choices=["auto", "dot", "networkx"],
        default="auto",
        help="who places the boxes: Graphviz's dot where installed (auto), or networkx",
    )
    draw.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a domain option (JSON value) of the task drawn for --grounded",
    )
    draw.add_argument("--seed", type=int, default=0, help="seed of the task drawn")
    draw.set_defaults(handler=cmd_draw)

    report = sub.add_parser("report", help="write a run's report.html (several: side by side)")
    report.add_argument("folders", nargs="+", type=Path, metavar="DIR", help="run folders")
    report.add_argument(
        "--out",
        type=Path,
        metavar="FILE",
        help="the page (default DIR/report.html; with several runs, report.html here)",
    )
    report.add_argument(
        "--no-episodes",
        action="store_true",
        help="do not replay trial 0 to animate episodes that the folder lacks",
    )
    report.set_defaults(handler=cmd_report)

    inspect = sub.add_parser("inspect", help="what the models learned: known pairs, values")
    inspect.add_argument(
        "folder", type=Path, metavar="DIR", help="a run folder, or a folder of *.model.json"
    )
    inspect.add_argument("--agent", help="with a run folder: this agent only (default all)")
    inspect.add_argument(
        "--trial", type=int, default=0, help="with a run folder: whose models (default 0)"
    )
    inspect.add_argument(
        "--out", type=Path, metavar="DIR", help="where the pictures go (default DIR/inspect)"
    )
    inspect.set_defaults(handler=cmd_inspect)


def _registry(args: argparse.Namespace) -> Any:
    from palm_framework.cli import _registry as registry

    return registry(args)


def cmd_draw(args: argparse.Namespace) -> int:
    from palm_framework.hierarchy.loader import load_hierarchy
    from palm_framework.pictures.drawing import draw_hierarchy

    registry = _registry(args)
    hierarchy = load_hierarchy(args.hierarchy, registry)
    task = None
    if args.task is not None and not args.grounded:
        raise ProblemsError(
            [Problem("command line", "--task", "grounds the drawing: give --grounded too")]
        )
    if args.grounded:
        task = _task(args, registry, hierarchy)
    out = draw_hierarchy(hierarchy, args.out, task, args.layout)
    print(f"drawing: {out}")
    return 0


def _task(args: argparse.Namespace, registry: Any, hierarchy: Any) -> Any:
    from palm_framework.cli import _task_from_options

    if args.task is None:
        return _task_from_options(hierarchy.domain, args.option, args.seed)
    from palm_framework.experiments.config import load_experiment
    from palm_framework.experiments.runner import trial_task

    experiment = load_experiment(args.task, registry)
    if experiment.spec.domain != hierarchy.spec.domain:
        raise ProblemsError(
            [
                Problem(
                    "command line",
                    "--task",
                    f"experiment {experiment.spec.name!r} is on {experiment.spec.domain!r}, the "
                    f"hierarchy on {hierarchy.spec.domain!r}",
                    args.task,
                )
            ]
        )
    return trial_task(experiment, 0)


def cmd_report(args: argparse.Namespace) -> int:
    from palm_framework.pictures.report import write_report

    registry = _registry(args)
    out = args.out
    if out is None:
        out = args.folders[0] / "report.html" if len(args.folders) == 1 else Path("report.html")
    path = write_report(args.folders, out, registry, episodes=not args.no_episodes)
    print(f"report: {path}")
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    from palm_framework.pictures.inspect import inspect_folder

    registry = _registry(args)
    for line in inspect_folder(args.folder, registry, args.agent, args.trial, args.out):
        print(line)
    return 0
