"""The ``palm`` command: run experiments, validate and show hierarchies, list plugins.

Bad input (a malformed file, an unknown name, a broken plugin under ``--strict``) is
reported as one clear message per problem and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from palm_framework.errors import Problem, ProblemsError, RunError

EXIT_BAD_INPUT = 2
EXIT_TERMINATED = 143  # 128 + SIGTERM, as a shell reports a process SIGTERM ended
DEFAULT_EXPERIMENT = "taxi-classic"


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled as Ctrl-C is: finished trials kept, an exit status that says so."""


def _terminate(signum: int, frame: Any) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    from palm_framework.limits import set_limits

    bounds = set_limits(getattr(args, "max_states", None), getattr(args, "max_episodes", None))
    on_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if on_main_thread else None
    try:
        return int(args.handler(args) or 0)
    except Terminated:
        print("terminated; the rows of finished episodes are kept", file=sys.stderr)
        return EXIT_TERMINATED
    except BrokenPipeError:  # e.g. `palm schema | head`: the reader left, nothing to say
        sys.stderr.close()
        return 0
    except OSError as err:  # a full disk, a folder that became unwritable...
        target = err.filename or "a file"
        print(f"error: cannot write or read {target}: {err.strerror or err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ProblemsError as err:
        for problem in err.problems:
            print(f"error: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RunError as err:
        print(f"error: {err}; the rows of finished episodes are kept", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print("interrupted; the rows of finished episodes are kept", file=sys.stderr)
        return 130
    finally:
        set_limits(bounds.states, bounds.episodes)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="palm", description="Planning with Abstract Learned Models (PALM)."
    )
    parser.add_argument(
        "--strict", action="store_true", help="treat a plugin that fails to load as an error"
    )
    from palm_framework import PLUGIN_API, __version__

    parser.add_argument(
        "--version",
        action="version",
        version=f"palm {__version__} (plugin API {PLUGIN_API[0]}.{PLUGIN_API[1]})",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run experiment files or built-in presets")
    run.add_argument(
        "experiment",
        nargs="*",
        help=f"experiment files, preset names or folders of experiment files (default "
        f"{DEFAULT_EXPERIMENT}); with several, --out is the folder that gets one run folder each",
    )
    run.add_argument("--trials", type=int, help="override the number of trials")
    run.add_argument("--episodes", type=int, help="override the episodes per trial")
    run.add_argument("--seed", type=int, help="override the seed")
    _option_argument(run, "over the experiment's (its trials' tasks; pretraining keeps its own)")
    run.add_argument("--agents", help="comma-separated agent labels to run (default all)")
    run.add_argument("--out", type=Path, help="results folder (default runs/NAME-TIME)")
    run.add_argument("--quiet", action="store_true", help="no progress bars or lines")
    run.add_argument(
        "--jobs",
        type=int,
        metavar="N",
        help="worker processes, each running one trial at a time (default: every core; "
        "1: in this process)",
    )
    run.add_argument(
        "--resume",
        type=Path,
        metavar="DIR",
        help="finish the run in DIR: keep its complete trials, run the others",
    )
    run.add_argument(
        "--executor",
        metavar="NAME",
        help="where trials run: 'process' (worker processes, the default), 'ray' (a Ray "
        "cluster; pip install 'palm-framework[ray]'), or an executor plugin's name",
    )
    run.add_argument(
        "--address",
        metavar="ADDRESS",
        help="with --executor ray: the cluster to join (default: a local Ray instance)",
    )
    run.add_argument(
        "--force",
        action="store_true",
        help="run into an --out folder that holds other files (none is ever replaced)",
    )
    _limit_arguments(run, episodes=True)
    run.add_argument("--no-plot", action="store_true", help="do not draw plot.png at the end")
    run.add_argument(
        "--no-report",
        action="store_true",
        help="do not write report.html at the end (which replays trial 0 for its episodes; "
        "the environment variable PALM_REPORT=0 does the same)",
    )
    run.add_argument(
        "--save-models",
        type=Path,
        metavar="DIR",
        help="after each trial, write its learned models to DIR/AGENT/trial-N/",
    )
    run.add_argument(
        "--load-models",
        type=Path,
        metavar="DIR",
        help="start every agent from the saved models in DIR (a folder of *.model.json)",
    )
    run.add_argument(
        "--load-subtasks",
        metavar="NAMES",
        help="with --load-models: load only these subtasks' models (comma-separated)",
    )
    run.set_defaults(handler=_cmd_run_many)

    validate = sub.add_parser(
        "validate", help="check hierarchy, experiment or demonstrations (*.jsonl) files"
    )
    validate.add_argument("files", nargs="+")
    _limit_arguments(validate)
    validate.set_defaults(handler=_cmd_validate)

    schema = sub.add_parser("schema", help="print the JSON Schema of a file kind")
    schema.add_argument("kind", nargs="?", default="hierarchy", choices=["hierarchy", "experiment"])
    schema.set_defaults(handler=_cmd_schema)

    plugins = sub.add_parser("plugins", help="list plugins, what they register, settings")
    plugins.set_defaults(handler=_cmd_plugins)

    presets = sub.add_parser("presets", help="list the built-in experiment presets")
    presets.set_defaults(handler=_cmd_presets)

    show = sub.add_parser("show", help="print a hierarchy as grounded on a task")
    show.add_argument("hierarchy", help="hierarchy file or registered name")
    _task_arguments(show)
    show.set_defaults(handler=_cmd_show)

    play = sub.add_parser("play", help="render one episode of an agent step by step")
    play.add_argument("experiment", nargs="?", default=DEFAULT_EXPERIMENT)
    play.add_argument("--agent", help="agent label (default the first)")
    play.add_argument(
        "--train", type=int, default=0, help="episodes to learn silently before the one shown"
    )
    play.add_argument("--seed", type=_natural, help="override the seed")
    play.add_argument("--max-steps", type=int, default=200, help="steps shown at most")
    play.add_argument(
        "--out", type=Path, metavar="FILE", help="draw the episode: FILE.gif animated, .png a sheet"
    )
    play.set_defaults(handler=_cmd_play)

    optimum = sub.add_parser("optimum", help="exact optimal expected steps: flat and per hierarchy")
    optimum.add_argument("experiment", nargs="?", default=DEFAULT_EXPERIMENT)
    optimum.add_argument("--trial", type=_natural, default=0, help="whose task (default 0)")
    _option_argument(optimum, "over the experiment's")
    _limit_arguments(optimum)
    optimum.set_defaults(handler=_cmd_optimum)

    demos = sub.add_parser(
        "demos", help="record demonstrations (JSON Lines) to learn a hierarchy from"
    )
    demos.add_argument("experiment", help="experiment file or preset: its domain and options")
    demos.add_argument("--episodes", type=int, default=20, help="how many (default 20)")
    demos.add_argument(
        "--seed", type=_natural, default=0, help="seed of tasks, starts and episodes"
    )
    demos.add_argument("--out", type=Path, required=True, metavar="FILE", help="the file written")
    demos.add_argument(
        "--source",
        choices=["optimal", "agent"],
        default="optimal",
        help="optimal: the exact optimal flat policy; agent: a trained agent (default optimal)",
    )
    demos.add_argument("--agent", metavar="LABEL", help="with --source agent (default first palm)")
    demos.add_argument(
        "--train-episodes",
        type=int,
        metavar="N",
        help="with --source agent: episodes of training first (default the experiment's)",
    )
    demos.add_argument(
        "--starts",
        choices=["task", "reachable"],
        default="task",
        help="task: each task's own start; reachable: a random state reachable from it",
    )
    _option_argument(demos, "over the experiment's")
    demos.set_defaults(handler=_cmd_demos)

    plot = sub.add_parser("plot", help="draw a run's learning curves; write its summary table")
    plot.add_argument("folder", type=Path, metavar="DIR", help="a folder palm run wrote")
    plot.add_argument(
        "--metric",
        choices=["reward", "steps", "seconds"],
        help="what is drawn (default: reward for Taxi, steps otherwise; seconds: time per "
        "episode, in ms)",
    )
    plot.add_argument("--out", type=Path, metavar="FILE", help="the image (default DIR/plot.png)")
    plot.add_argument(
        "--measure",
        action="append",
        metavar="NAME",
        help="for a sweep's folder: what is drawn against each swept setting (repeatable; "
        "cumulative_steps, cumulative_reward, last_steps, last_reward; default "
        "cumulative_steps and last_steps)",
    )
    from palm_framework.pictures.commands import add_plot_options

    add_plot_options(plot)
    plot.set_defaults(handler=_cmd_plot)

    summary = sub.add_parser("summary", help="write and print a run's summary table")
    summary.add_argument("folder", type=Path, metavar="DIR", help="a folder palm run wrote")
    summary.set_defaults(handler=_cmd_summary)

    from palm_framework.pictures.commands import add_commands

    add_commands(sub)  # draw, report, inspect
    from palm_framework.discovery.commands import add_commands as add_discovery_commands

    add_discovery_commands(sub)  # learn-hierarchy, convert
    from palm_framework.testing.command import add_commands as add_check_commands

    add_check_commands(sub)  # check
    return parser


def _task_arguments(parser: argparse.ArgumentParser) -> None:
    _option_argument(parser)
    parser.add_argument("--seed", type=_natural, default=0, help="seed of the task drawn")


def _option_argument(parser: argparse.ArgumentParser, over: str = "") -> None:
    """``--option KEY=VALUE`` (repeatable), read by :func:`_option_values`: one definition
    for every command that takes domain options."""
    parser.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"a domain option (JSON value){' ' + over if over else ''}, "
        "e.g. --option passengers=2",
    )


def _natural(text: str) -> int:
    """An argparse type: an integer of at least 0 (seeds, trial numbers)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be at least 0, got {value}")
    return value


def _limit_arguments(parser: argparse.ArgumentParser, episodes: bool = False) -> None:
    """``--max-states`` (and ``--max-episodes``): the bounds of palm_framework.limits."""
    from palm_framework.limits import MAX_EPISODES, MAX_STATES

    parser.add_argument(
        "--max-states",
        type=_natural,
        metavar="N",
        help=f"refuse tasks estimated to have more ground states (default {MAX_STATES:,})",
    )
    if episodes:
        parser.add_argument(
            "--max-episodes",
            type=_natural,
            metavar="N",
            help=f"refuse runs of more episodes, pretraining included (default {MAX_EPISODES:,})",
        )


def _registry(args: argparse.Namespace) -> Any:
    from palm_framework.plugins import PluginLoadError, default_registry, load_plugins

    if not args.strict:
        registry = default_registry()
        for problem in registry.problems:
            print(f"warning: plugin {problem}", file=sys.stderr)
        return registry
    try:
        return load_plugins(strict=True)
    except PluginLoadError as err:
        raise ProblemsError(
            [Problem(f"plugin {p.plugin} ({p.package})", "", p.message) for p in err.problems]
        ) from None


# --------------------------------------------------------------------------- commands


def _cmd_run_many(args: argparse.Namespace) -> int:
    """``palm run`` of zero, one or several experiments; a folder stands for its files."""
    names: list[str] = []
    many = len(args.experiment) > 1
    for item in args.experiment:
        folder = Path(item)
        if folder.is_dir():
            files = sorted(str(f) for f in folder.glob("*.json"))
            if not files:
                raise ProblemsError([Problem(item, "", "a folder without experiment files")])
            names += files
            many = True
        else:
            names.append(item)
    if not many:
        args.experiment = names[0] if names else None
        return _cmd_run(args)
    if args.resume is not None:
        raise ProblemsError(
            [Problem("command line", "--resume", "resumes one run folder; give no EXPERIMENT")]
        )
    _check_all(names, args)
    parent = args.out or Path("runs") / f"all-{time.strftime('%Y%m%d-%H%M%S')}"
    status = 0
    for name in names:
        one = argparse.Namespace(**vars(args))
        one.experiment = name
        one.out = parent / Path(name).stem
        status = max(status, _cmd_run(one))
    print(f"{len(names)} experiment(s) -> {parent}")
    return status


def _check_all(names: list[str], args: argparse.Namespace) -> None:
    """Before a batch runs anything: every experiment checks, and no two would write into
    the same run folder (named after the file)."""
    from palm_framework.experiments.config import load_experiment

    registry = _registry(args)
    agents = args.agents.split(",") if args.agents else None
    problems: list[Problem] = []
    folders: dict[str, str] = {}
    for name in names:
        stem = Path(name).stem
        if stem in folders:
            problems.append(
                Problem(
                    name,
                    "",
                    f"its run folder {stem!r} would be the one of {folders[stem]}; "
                    "run them separately, with different --out",
                )
            )
        folders.setdefault(stem, name)
        try:
            load_experiment(name, registry, agents)
        except ProblemsError as err:
            problems.extend(err.problems)
    if problems:
        raise ProblemsError(problems)


def _cmd_run(args: argparse.Namespace) -> int:
    from palm_framework.experiments.sweep_run import is_sweep, run_sweep

    if is_sweep(args):
        return run_sweep(args, _registry(args), _cmd_run)
    from palm_framework.experiments.claim import claimed_run

    if args.jobs is not None and args.jobs < 1:
        raise ProblemsError(
            [Problem("command line", "--jobs", "must be at least 1", str(args.jobs))]
        )
    _executor(args)  # a bad --executor or --address is refused before any folder is made
    registry = _registry(args)
    if args.resume is not None:
        experiment = _resumed_experiment(args, registry)
        out = args.resume
    else:
        experiment = _experiment_to_run(args, registry)
        spec = experiment.spec
        out = args.out or Path("runs") / f"{spec.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    with claimed_run(
        experiment,
        registry,
        out,
        resume=args.resume is not None,
        save_models=args.save_models,
        force=getattr(args, "force", False),
        warn=lambda note: print(f"warning: {note}", file=sys.stderr),
    ) as finished:
        return _run_claimed(args, registry, experiment, out, finished)


def _run_claimed(
    args: argparse.Namespace, registry: Any, experiment: Any, out: Path, finished: Any
) -> int:
    """The run, its folders checked and held (see :func:`claimed_run`)."""
    from palm_framework.experiments.config import agent_trials, load_notes
    from palm_framework.experiments.parallel import default_jobs
    from palm_framework.experiments.progress import make_progress
    from palm_framework.experiments.runner import (
        format_summary,
        read_rows,
        run_experiment,
        summarize,
        summarize_evaluation,
        units_of,
    )

    for note in load_notes(experiment):
        print(f"warning: {note}", file=sys.stderr)
    executor = _executor(args)
    spec = experiment.spec
    total = len(units_of(experiment))
    todo = total - (len(finished.units) if finished else 0)
    jobs = args.jobs or default_jobs()
    fewer = [
        f"{a.spec.label} {agent_trials(experiment, a)}"
        for a in experiment.agents
        if agent_trials(experiment, a) < spec.trials
    ]
    only = f" (fewer for {', '.join(fewer)})" if fewer else ""
    slots = executor.slots(todo) if executor is not None and todo else max(1, min(jobs, todo))
    where = f" on {executor.name}" if executor is not None else ""
    print(
        f"{spec.name}: {len(experiment.agents)} agent(s) x {spec.trials} trial(s){only} x "
        f"{spec.episodes} episodes, seed {spec.seed}, {slots} job(s){where} -> {out}"
    )
    if finished is not None:
        dropped = (
            f", {finished.dropped_rows} row(s) of unfinished trials dropped"
            if finished.dropped_rows
            else ""
        )
        print(f"resuming: {total - todo} of {total} trial(s) complete{dropped}; {todo} to run")
    try:
        path = run_experiment(
            experiment,
            registry,
            out,
            make_progress(args.quiet),
            args.save_models,
            jobs=jobs,
            resume=finished,
            executor=executor,
        )
    except Terminated:
        print(f"terminated; {_kept(out)}", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print(f"interrupted; {_kept(out)}", file=sys.stderr)
        return 130
    except RunError as err:
        print(f"error: {err}; {_kept(out)}", file=sys.stderr)
        return err.exit_code
    last = min(spec.summary_episodes, spec.episodes)
    rows = read_rows(path)
    print(format_summary(summarize(rows, last), last))
    if spec.evaluate is not None:
        title = (
            "evaluation episodes (learning frozen, greedy) after the final "
            f"{last} learning episodes, 95% confidence intervals"
        )
        print(format_summary(summarize_evaluation(rows, spec.episodes, last), last, title))
    print(f"episodes: {path}")
    for line in _write_results(out, plot=not args.no_plot, experiment=experiment):
        print(line)
    if not args.no_report and os.environ.get("PALM_REPORT", "1") != "0":
        from palm_framework.pictures.report import write_report

        print(f"report: {write_report([out], out / 'report.html', registry)}")
    if args.save_models is not None:
        print(f"models: {args.save_models}")
    return 0


def _executor(args: argparse.Namespace) -> Any:
    """The executor ``--executor`` names; None (the process pool as ``--jobs`` says) if none."""
    from palm_framework.experiments.executors import chosen_executor

    return chosen_executor(
        getattr(args, "executor", None), args.jobs, getattr(args, "address", None)
    )


def _kept(out: Path) -> str:
    return (
        f"the rows of finished trials are kept in {out / 'episodes.csv'}; "
        f"palm run --resume {out} runs the others"
    )


def _experiment_to_run(args: argparse.Namespace, registry: Any) -> Any:
    """The experiment named on the command line, with the command line's changes."""
    from palm_framework.discovery.recording import with_options
    from palm_framework.experiments.config import LoadModels, attach_models, load_experiment

    agents = args.agents.split(",") if args.agents else None
    experiment = load_experiment(args.experiment or DEFAULT_EXPERIMENT, registry, agents)
    experiment = with_options(experiment, _option_values(getattr(args, "option", [])))
    if args.load_subtasks and args.load_models is None:
        raise ProblemsError(
            [
                Problem(
                    "command line", "--load-subtasks", "needs --load-models DIR", args.load_subtasks
                )
            ]
        )
    if args.load_models is not None:
        names = [n for n in (args.load_subtasks or "").split(",") if n] or None
        load = LoadModels(folder=str(args.load_models), subtasks=names)
        attach_models(experiment, load, "command line", "--load-models", registry)
    changes = {
        k: v
        for k, v in (("trials", args.trials), ("episodes", args.episodes), ("seed", args.seed))
        if v is not None
    }
    for key, value in changes.items():
        if value < (0 if key == "seed" else 1):
            raise ProblemsError(
                [
                    Problem(
                        "command line",
                        f"--{key}",
                        "must be at least " + ("0" if key == "seed" else "1"),
                        str(value),
                    )
                ]
            )
    experiment.spec = experiment.spec.model_copy(update=changes)
    return experiment


def _resumed_experiment(args: argparse.Namespace, registry: Any) -> Any:
    """The experiment of the run folder ``--resume`` names; what the command line says
    besides must agree with it."""
    from palm_framework.experiments.config import load_experiment
    from palm_framework.experiments.run_folder import experiment_json

    folder = args.resume
    experiment_json(folder, "--resume")
    experiment = load_experiment(str(folder / "experiment.json"), registry)
    spec = experiment.spec
    labels = [a.spec.label for a in experiment.agents]
    given: list[tuple[str, str, bool]] = [
        ("EXPERIMENT", str(args.experiment), args.experiment is None),
        ("--trials", str(args.trials), args.trials in (None, spec.trials)),
        ("--episodes", str(args.episodes), args.episodes in (None, spec.episodes)),
        ("--seed", str(args.seed), args.seed in (None, spec.seed)),
        ("--agents", str(args.agents), args.agents is None or
         sorted(args.agents.split(",")) == sorted(labels)),
        ("--out", str(args.out), args.out is None or args.out.resolve() == folder.resolve()),
        ("--load-models", str(args.load_models), args.load_models is None),
        ("--load-subtasks", str(args.load_subtasks), args.load_subtasks is None),
        ("--option", " ".join(getattr(args, "option", [])), not getattr(args, "option", [])),
    ]  # fmt: skip
    conflicts = [
        Problem(
            "command line",
            flag,
            f"conflicts with --resume {folder}: its experiment.json says what runs",
            text,
        )
        for flag, text, agrees in given
        if not agrees
    ]
    if conflicts:
        raise ProblemsError(conflicts)
    return experiment


def _write_results(folder: Path, plot: bool, experiment: Any = None) -> list[str]:
    """Write the run's summary table (and plot); the lines saying where they went.  Warn of
    agents that never reached the goal, naming the subtasks that can never reach theirs
    where the exact analysis of ``experiment``'s task finds them."""
    from palm_framework.experiments.diagnosis import subtasks_never_done
    from palm_framework.experiments.plot import plot_run
    from palm_framework.experiments.run_folder import read_run
    from palm_framework.experiments.summary import (
        agents_never_at_goal,
        goal_warnings,
        run_summary,
        write_summary,
    )

    run = read_run(folder)
    csv_path, md_path = write_summary(run, run_summary(run))
    for warning in goal_warnings(run.rows, run.labels):
        print(f"warning: {warning}", file=sys.stderr)
    never = agents_never_at_goal(run.rows, run.labels)
    if never and experiment is not None:
        for agent, names in subtasks_never_done(experiment, never).items():
            print(
                f"warning: agent {agent}: the exact analysis of trial 0's task finds that "
                f"{', '.join(names)} can never reach "
                f"{'its goal' if len(names) == 1 else 'their goals'} (a goal true at none of "
                "the reachable states)",
                file=sys.stderr,
            )
    lines = [f"summary: {md_path} (and {csv_path.name})"]
    if plot:
        lines.append(f"plot: {plot_run(run)}")
    return lines


def _cmd_validate(args: argparse.Namespace) -> int:
    from palm_framework.discovery.demos import is_demonstrations_file, read_demonstrations
    from palm_framework.experiments.config import check_experiment, load_notes
    from palm_framework.hierarchy.loader import check_hierarchy, read_json

    registry = _registry(args)
    failed = False
    for name in args.files:
        try:
            if is_demonstrations_file(name):
                found = read_demonstrations(name, registry=registry)
                wins = len(found.successful())
                total = len(found.demonstrations)
                print(f"ok: {name} (demonstrations: {total} of {found.domain}, {wins} successful)")
                continue
            data = read_json(Path(name))
            if isinstance(data, dict) and "agents" in data:
                notes = load_notes(check_experiment(data, name, registry))
                kind = "experiment"
            else:
                notes = check_hierarchy(data, name, registry).notes
                kind = "hierarchy"
            for note in notes:
                print(f"warning: {note}", file=sys.stderr)
            print(f"ok: {name} ({kind})")
        except ProblemsError as err:
            failed = True
            for problem in err.problems:
                print(f"error: {problem}", file=sys.stderr)
        except Exception as err:  # a checker bug must not hide the other files' results
            failed = True
            print(
                f"error: {name}: internal error while checking it ({type(err).__name__}: "
                f"{err}); please report this",
                file=sys.stderr,
            )
    return EXIT_BAD_INPUT if failed else 0


def _cmd_schema(args: argparse.Namespace) -> int:
    from palm_framework.experiments.config import experiment_model
    from palm_framework.hierarchy.schema import HierarchySpec

    # an experiment's agents: one entry shape per agent kind the plugins register
    model = HierarchySpec if args.kind == "hierarchy" else experiment_model(_registry(args))
    print(json.dumps(model.model_json_schema(by_alias=True), indent=2))
    return 0


def _cmd_plugins(args: argparse.Namespace) -> int:
    from palm_framework.plugins import describe

    print(describe(_registry(args)))
    return 0


def _cmd_presets(args: argparse.Namespace) -> int:
    from palm_framework.experiments.config import PRESET_FOLDER, preset_names

    for name in preset_names():
        data = json.loads((PRESET_FOLDER / f"{name}.json").read_text(encoding="utf-8"))
        agents = ", ".join(a["label"] for a in data["agents"])
        print(f"{name:<24} {data['description']}\n{'':<24} agents: {agents}")
    return 0


def _option_values(options: list[str]) -> dict[str, Any]:
    """``--option KEY=VALUE`` items as a dict; a VALUE that is not JSON is a string."""
    values: dict[str, Any] = {}
    for item in options:
        key, sep, raw = item.partition("=")
        if not sep:
            raise ProblemsError([Problem("command line", "--option", "expected KEY=VALUE", item)])
        try:
            values[key] = json.loads(raw)
        except json.JSONDecodeError:
            values[key] = raw
    from palm_framework.hierarchy.loader import MAX_MAGNITUDE, number_problems

    problems = number_problems(values, "command line", ["--option"], MAX_MAGNITUDE)
    if problems:
        raise ProblemsError(problems)
    return values


def _task_from_options(domain: Any, options: list[str], seed: int) -> Any:
    import numpy as np
    from pydantic import ValidationError

    from palm_framework.errors import problems_from_validation

    values = _option_values(options)
    try:
        parsed = domain.Options.model_validate(values)
    except ValidationError as err:
        raise ProblemsError(
            problems_from_validation(
                err, "command line", ["--option"], data=values, model=domain.Options
            )
        ) from None
    return domain.sample_task(parsed, np.random.default_rng(seed))


def _cmd_show(args: argparse.Namespace) -> int:
    from palm_framework.hierarchy.loader import load_hierarchy
    from palm_framework.hierarchy.show import describe_grounded

    registry = _registry(args)
    hierarchy = load_hierarchy(args.hierarchy, registry)
    task = _task_from_options(hierarchy.domain, args.option, args.seed)
    print(describe_grounded(hierarchy, task))
    return 0


def _cmd_play(args: argparse.Namespace) -> int:
    from palm_framework.agent.episode import run_episode
    from palm_framework.experiments.config import load_experiment
    from palm_framework.experiments.runner import make_agent, trial_task

    registry = _registry(args)
    experiment = load_experiment(args.experiment, registry, [args.agent] if args.agent else None)
    if args.seed is not None:
        experiment.spec = experiment.spec.model_copy(update={"seed": args.seed})
    agent = experiment.agents[0]
    task = trial_task(experiment, 0)
    palm, env_rng = make_agent(experiment, agent, task, 0, registry)
    if args.out is not None:  # checks the task can draw itself, then trains and records
        from palm_framework.pictures.frames import play_to_file

        print(play_to_file(palm, task, env_rng, args.out, args.max_steps, agent.spec.label,
                           args.train))  # fmt: skip
        return 0
    for _ in range(args.train):
        run_episode(palm, env_rng)
    shown = 0

    def show(stack: list[str], action: Any, state: Any, reward: float) -> None:
        nonlocal shown
        shown += 1
        if shown <= args.max_steps:
            print(f"step {shown}: {' > '.join(stack)} > {action}   reward {reward:+g}")
            print(task.render(state))

    print(f"{agent.spec.label} after {args.train} training episode(s); start:")
    print(task.render(task.initial_state()))
    palm.on_step = show
    result = run_episode(palm, env_rng)
    if shown > args.max_steps:
        print(f"... {shown - args.max_steps} more steps not shown")
    print(
        f"episode: {result.steps} steps, reward {result.reward:+.3f}, "
        f"{'goal reached' if result.reached_goal else 'goal not reached'}"
    )
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from palm_framework.experiments.sweep_run import SWEEP_FILE, write_sweep_results

    if (args.folder / SWEEP_FILE).is_file():
        from palm_framework.experiments.sweep_run import read_sweep
        from palm_framework.experiments.sweep_summary import plot_sweep, sweep_table

        record = read_sweep(args.folder)
        table = sweep_table(args.folder, record)
        print(f"sweep plot: {plot_sweep(args.folder, record, table, args.measure, args.out)}")
        print(write_sweep_results(args.folder, plot=False)[-1])
        return 0
    from palm_framework.experiments.plot import plot_run
    from palm_framework.experiments.run_folder import read_run
    from palm_framework.experiments.summary import run_summary, write_summary

    run = read_run(args.folder)
    from palm_framework.pictures.commands import plot_view

    view, window = plot_view(args)
    print(f"plot: {plot_run(run, args.metric, args.out, view, window, args.log)}")
    csv_path, md_path = write_summary(run, run_summary(run))
    print(f"summary: {md_path} (and {csv_path.name})")
    return 0


def _cmd_summary(args: argparse.Namespace) -> int:
    from palm_framework.experiments.sweep_run import SWEEP_FILE, write_sweep_results

    if (args.folder / SWEEP_FILE).is_file():
        print("\n".join(write_sweep_results(args.folder, plot=False)))
        return 0
    from palm_framework.experiments.run_folder import read_run
    from palm_framework.experiments.summary import (
        format_markdown,
        goal_warnings,
        run_summary,
        write_summary,
    )

    run = read_run(args.folder)
    table = run_summary(run)
    csv_path, md_path = write_summary(run, table)
    print(format_markdown(run.name, table, goal_warnings(run.rows, run.labels)), end="")
    print(f"\nsummary: {md_path} (and {csv_path.name})")
    return 0


def _cmd_demos(args: argparse.Namespace) -> int:
    from palm_framework.discovery.recording import demos_command

    print(
        demos_command(
            args.experiment,
            _registry(args),
            episodes=args.episodes,
            seed=args.seed,
            out=args.out,
            source=args.source,
            agent=args.agent,
            starts=args.starts,
            options=_option_values(args.option),
            train_episodes=args.train_episodes,
        )
    )
    return 0


def _cmd_optimum(args: argparse.Namespace) -> int:
    from palm_framework.analysis.optimal import optimum_report
    from palm_framework.discovery.recording import with_options
    from palm_framework.experiments.config import load_experiment
    from palm_framework.experiments.runner import trial_task

    registry = _registry(args)
    experiment = load_experiment(args.experiment, registry)
    experiment = with_options(experiment, _option_values(args.option))
    _check_states(experiment, args.trial)
    task = trial_task(experiment, args.trial)
    _require_transitions(experiment, task, "palm optimum")
    hierarchies = {a.spec.label: a.hierarchy for a in experiment.agents if a.hierarchy is not None}
    print(optimum_report(hierarchies, task))
    return 0


def _require_transitions(experiment: Any, task: Any, command: str) -> None:
    """Refuse, by name, a task that is a simulator only (no exact transitions)."""
    from palm_framework.protocols import HasTransitions

    if not isinstance(task, HasTransitions):
        domain = experiment.spec.domain
        raise ProblemsError(
            [
                Problem(
                    experiment.source,
                    "domain",
                    f"{command} needs the task's exact transitions, and the {domain} task has "
                    "none: it lacks the HasTransitions capability (transitions(state, action)) "
                    "and is a simulator only",
                    domain,
                )
            ]
        )


def _check_states(experiment: Any, trial: int) -> None:
    """Refuse, before building it, a task estimated past ``--max-states`` ground states."""
    from palm_framework.limits import too_many_states
    from palm_framework.protocols import EstimatesStates

    if isinstance(experiment.domain, EstimatesStates):
        estimate = experiment.domain.estimated_states(experiment.options)
        refused = too_many_states(estimate, f"the task of trial {trial} has")
        if refused is not None:
            raise ProblemsError([Problem(experiment.source, "options", refused)])


if __name__ == "__main__":
    sys.exit(main())
