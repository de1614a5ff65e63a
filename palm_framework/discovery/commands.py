"""The hierarchy-learning commands of ``palm``: ``learn-hierarchy`` (Phases 1 and 2) and
``convert`` (Phase 2 on an expert's task graph).  ``palm demos`` records what they read."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

from palm_framework.errors import Problem, ProblemsError


def add_commands(sub: Any) -> None:
    """Register ``learn-hierarchy`` and ``convert`` on the ``palm`` subparsers."""
    learn = sub.add_parser(
        "learn-hierarchy",
        help="learn a hierarchy from demonstrations (Phase 1: task graph; Phase 2: L-AMDPs)",
    )
    learn.add_argument("demos", type=Path, help="a demonstrations file (palm demos writes one)")
    learn.add_argument("--out", type=Path, required=True, metavar="FILE", help="hierarchy file")
    learn.add_argument(
        "--graph-out", type=Path, metavar="FILE", help="also write the learned task graph"
    )
    learn.add_argument(
        "--models",
        choices=["explore", "demonstrations", "exact"],
        default="explore",
        help="where action models come from: the demonstrations and seeded exploration "
        "around them (default), the demonstrations alone, or the task's exact transitions",
    )
    learn.add_argument("--seed", type=int, default=0, help="seed of the exploration")
    learn.add_argument("--name", help="the hierarchy's name (default: the output file's stem)")
    learn.add_argument("--gamma", type=float, default=0.99, help="the task's discount")
    learn.add_argument(
        "--show-models", action="store_true", help="also print the learned action models"
    )
    learn.set_defaults(handler=cmd_learn_hierarchy)

    convert = sub.add_parser(
        "convert", help="turn a task graph (an expert's or a learned one) into a hierarchy"
    )
    convert.add_argument("graph", type=Path, help="a task graph file (docs/hierarchy-learning.md)")
    convert.add_argument("--out", type=Path, required=True, metavar="FILE", help="hierarchy file")
    convert.set_defaults(handler=cmd_convert)


def _registry(args: argparse.Namespace) -> Any:
    from palm_framework.cli import _registry as registry

    return registry(args)


def _check_out(out: Path) -> None:
    if out.is_dir():
        raise ProblemsError([Problem("command line", "--out", "is a folder", str(out))])
    if not out.parent.is_dir():
        raise ProblemsError(
            [Problem("command line", "--out", "its folder does not exist", str(out))]
        )


def cmd_learn_hierarchy(args: argparse.Namespace) -> int:
    from palm_framework.discovery.action_models import describe
    from palm_framework.discovery.demos import read_demonstrations
    from palm_framework.discovery.learn import LearningSettings, learn_task_graph
    from palm_framework.discovery.phase2 import to_hierarchy
    from palm_framework.discovery.task_graph import write_json

    _check_out(args.out)
    if args.graph_out is not None:
        _check_out(args.graph_out)
    if not 0.0 < args.gamma <= 1.0:
        raise ProblemsError(
            [Problem("command line", "--gamma", "must be in (0, 1]", str(args.gamma))]
        )
    registry = _registry(args)
    demos = read_demonstrations(args.demos, registry=registry)
    domain = _domain(registry, demos.domain, str(args.demos))
    settings = LearningSettings(
        models=args.models, seed=args.seed, name=args.name or args.out.stem, gamma=args.gamma
    )
    result = learn_task_graph(demos, domain, settings)
    data = to_hierarchy(result.task_graph, domain, args.out)
    _validate(data, str(args.out), registry, learned=True)
    if args.show_models:
        print(describe(result.models))
    print(result.task_graph.describe())
    for note in result.notes:
        print(f"note: {note}")
    if args.graph_out is not None:
        write_json(args.graph_out, result.task_graph.to_json())
        print(f"task graph: {args.graph_out}")
    write_json(args.out, data)
    print(
        f"hierarchy: {args.out} ({len(data['subtasks'])} subtasks, from {result.used} "
        f"demonstrations and {result.samples} transitions)"
    )
    return 0


def cmd_convert(args: argparse.Namespace) -> int:
    from palm_framework.discovery.phase2 import to_hierarchy
    from palm_framework.discovery.task_graph import check_structure, read_task_graph, write_json

    _check_out(args.out)
    registry = _registry(args)
    graph, _ = read_task_graph(args.graph)
    domain = _domain(registry, graph.domain, str(args.graph), path="domain")
    check_structure(graph, domain.primitives, str(args.graph))
    data = to_hierarchy(graph, domain, args.out)
    _validate(data, str(args.graph), registry, learned=False)
    write_json(args.out, data)
    print(f"hierarchy: {args.out} ({len(data['subtasks'])} subtasks)")
    return 0


def _domain(registry: Any, name: str, file: str, path: str = "") -> Any:
    from palm_framework.plugins import UnknownPluginError

    try:
        return registry.domain(name)()
    except UnknownPluginError as err:
        raise ProblemsError([Problem(file, path, str(err))]) from None


def _validate(data: dict[str, Any], file: str, registry: Any, learned: bool) -> None:
    """Check the hierarchy before anything is written; a problem of a converted graph is
    reported at the graph's own JSON path (``nodes.get.goal``)."""
    from palm_framework.hierarchy.loader import check_hierarchy

    try:
        check_hierarchy(json.loads(json.dumps(data)), file, registry)
    except ProblemsError as err:
        if learned:
            raise ProblemsError(
                [
                    dataclasses.replace(p, message=f"the learned hierarchy is invalid: {p.message}")
                    for p in err.problems
                ]
            ) from None
        raise ProblemsError([_graph_problem(p) for p in err.problems]) from None


def _graph_problem(problem: Problem) -> Problem:
    path = problem.path
    if path.startswith("subtasks."):
        path = "nodes." + path.removeprefix("subtasks.")
        head, _, rest = path.partition(".state.")
        if rest:
            path = f"{head}.relevant (or its goal or failure)"
    return dataclasses.replace(problem, path=path)
