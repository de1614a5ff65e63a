"""Claiming the folders of a run: never writing over what the run did not write.

``--out`` into a folder that already holds results replaced them; ``--save-models`` into a
folder of another run's models mixed the two.  Before a run starts, its run folder must be
empty (or new), unless it holds a run of the same experiment (then ``--resume`` is the way
on) or ``--force`` is given, and even then no file the run writes may exist already; and
no (agent, trial) it runs may have models in the ``--save-models`` folder.  The checks run
while the folders are locked (:mod:`~palm_framework.experiments.folder_lock`), so no other
run can slip in between the check and the writing.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from palm_framework.errors import Problem, ProblemsError
from palm_framework.experiments.config import Experiment, agent_trials, runnable_spec
from palm_framework.experiments.folder_lock import LOCK_NAME, hold
from palm_framework.experiments.inputs import FILE as INPUTS
from palm_framework.experiments.inputs import check_inputs, inputs_of
from palm_framework.experiments.resume import Finished, finished_trials
from palm_framework.limits import too_many_episodes

#: What ``palm run`` writes into its run folder.
RUN_FILES = (
    "experiment.json",
    INPUTS,
    "episodes.csv",
    "episodes.csv.partial",
    "summary.csv",
    "summary.md",
    "plot.png",
    "report.html",
    "pictures",
)


def check_new_run_folder(out: Path, spec: dict, force: bool) -> None:
    """Refuse ``out`` unless it is empty, or ``force`` and it holds none of RUN_FILES."""
    names = sorted(p.name for p in out.iterdir() if p.name != LOCK_NAME)
    if not names:
        return
    if _same_experiment(out, spec):
        raise _problem(
            f"{out} holds a run of this experiment: palm run --resume {out} finishes it "
            "(or choose another --out)",
            out,
        )
    if not force:
        raise _problem(
            f"{out} already holds files ({_listed(names)}); a run writes into an empty or new "
            "folder: choose another --out, or give --force to write beside them (no file is "
            "replaced)",
            out,
        )
    clash = [n for n in names if n in RUN_FILES]
    if clash:
        raise _problem(
            f"--force never replaces a file: {out} holds {_listed(clash)}, which this run "
            "would replace; remove them or choose another --out",
            out,
        )


def check_models_folder(root: Path, folders: Iterable[Path]) -> None:
    """Refuse if any of ``folders`` (each trial's, under ``root``) already holds files."""
    taken = [f for f in folders if f.is_dir() and any(f.iterdir())]
    if taken:
        shown = ", ".join(str(f.relative_to(root)) for f in taken[:5])
        more = f" and {len(taken) - 5} more" if len(taken) > 5 else ""
        raise ProblemsError(
            [
                Problem(
                    "command line",
                    "--save-models",
                    f"{root} already holds the models of {shown}{more}, which this run would "
                    "replace; choose another --save-models folder",
                    str(root),
                )
            ]
        )


def _same_experiment(out: Path, spec: dict) -> bool:
    path = out / "experiment.json"
    try:
        if not path.is_file() or path.stat().st_size > 1 << 24:
            return False
        return json.loads(path.read_text(encoding="utf-8")) == spec
    except (OSError, ValueError):
        return False


def _listed(names: list[str]) -> str:
    return ", ".join(names[:6]) + (f" and {len(names) - 6} more" if len(names) > 6 else "")


def _problem(message: str, out: Path) -> ProblemsError:
    return ProblemsError([Problem("command line", "--out", message, str(out))])


def check_run_size(experiment: Experiment) -> None:
    """Refuse a run of more episodes than :data:`palm_framework.limits.MAX_EPISODES` (or
    ``--max-episodes``) before anything is built: rows of episodes.csv plus pretraining."""
    spec = experiment.spec
    rows = sum(agent_trials(experiment, a) for a in experiment.agents) * spec.episodes
    pretraining = sum(
        agent_trials(experiment, a) * a.pretrain.spec.tasks * a.pretrain.spec.episodes
        for a in experiment.agents
        if a.pretrain is not None
    )
    detail = f"{len(experiment.agents)} agent(s) x {spec.trials} trial(s) x {spec.episodes}"
    if pretraining:
        detail += f", and {pretraining} of pretraining"
    refused = too_many_episodes(rows + pretraining, detail)
    if refused is not None:
        raise ProblemsError([Problem(experiment.source, "", refused)])


def check_model_objects(experiment: Experiment) -> None:
    """Refuse saved models whose arguments name objects trial 0's task does not have (every
    trial checks its own again when it starts)."""
    loading = [
        (a.loaded, a.hierarchy) for a in experiment.agents if a.loaded and a.hierarchy is not None
    ]
    if not loading:
        return
    from palm_framework.experiments.runner import trial_task
    from palm_framework.transfer.store import task_problems

    task = trial_task(experiment, 0)
    problems = [p for models, h in loading for p in task_problems(models, h, task)]
    if problems:
        raise ProblemsError(list(dict.fromkeys(problems)))


@contextlib.contextmanager
def claimed_run(
    experiment: Experiment,
    registry: Any,
    out: Path,
    *,
    resume: bool,
    save_models: Path | None,
    force: bool,
    warn: Callable[[str], None],
) -> Iterator[Finished | None]:
    """Check and hold the folders of a run for as long as it runs; yields the trials a
    resumed run keeps (None for a new run).

    Refused, before anything is written: a run past the limits, saved models that do not fit
    the task, a folder another run holds, a new run into a folder that holds files, a resume
    whose inputs changed, and models that would replace a trial's models.
    """
    from palm_framework.experiments.runner import columns_of, model_folder, units_of

    check_run_size(experiment)
    check_model_objects(experiment)
    models = hold(save_models, "--save-models") if save_models else contextlib.nullcontext()
    with hold(out, "--resume" if resume else "--out"), models:
        finished = None
        if resume:
            note = check_inputs(out, inputs_of(experiment, registry, out))
            if note is not None:
                warn(note)
            finished = finished_trials(out / "episodes.csv", experiment, columns_of(experiment))
        else:
            check_new_run_folder(out, runnable_spec(experiment), force)
        if save_models is not None:
            done = finished.units if finished is not None else set()
            check_models_folder(
                save_models,
                [model_folder(save_models, *u) for u in units_of(experiment) if u not in done],
            )
        yield finished
