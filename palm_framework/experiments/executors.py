"""Where trials run: one small interface, a process pool and Ray behind it, more as plugins.

An :class:`Executor` is handed a :class:`TrialJob` (plain data: the runnable experiment, the
plugin recipe) and the (agent, trial) units still to run.  It runs each unit with
:func:`~palm_framework.experiments.runner.run_trial` wherever it likes, and calls
``on_trial`` in the calling thread as each unit finishes, so the runner writes each trial's
rows at once (resume works the same for every executor); ``on_episode`` feeds the progress
bars.  Every random stream is keyed by (seed, trial, agent), so the rows are the same
whichever executor ran them.

Executors are found by name: ``process`` and ``ray`` are built in; a package adds one through
the entry-point group ``palm_framework.executors``, naming a factory
``factory(jobs: int | None, address: str | None) -> Executor`` (see docs/experiments.md).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Protocol

from palm_framework.errors import Problem, ProblemsError

Unit = tuple[str, int]  # (agent label, trial)
Row = dict[str, Any]
TrialCallback = Callable[[Unit, list[Row]], None]
EpisodeCallback = Callable[[str, int, int], None]

ENTRY_POINT_GROUP = "palm_framework.executors"


@dataclass(frozen=True)
class TrialJob:
    """What a worker anywhere needs to run trials of one experiment: plain data only."""

    spec: dict[str, Any]  # the runnable experiment (experiment.json)
    source: str  # the file it came from, for messages
    recipe: Any  # a parallel.RegistryRecipe: how a worker loads the same plugins
    save_models: Path | None  # where each trial's models go (a path every worker can write)


class Executor(Protocol):
    """Runs trials somewhere else than the calling process."""

    #: a short name for messages (``process``, ``ray``)
    name: str

    def slots(self, units: int) -> int:
        """How many of ``units`` trials run at once (the progress display's bars)."""

    def run(
        self,
        job: TrialJob,
        units: Sequence[Unit],
        on_trial: TrialCallback,
        on_episode: EpisodeCallback | None = None,
    ) -> None:
        """Run ``units``, calling ``on_trial(unit, rows)`` here as each finishes (rows in
        episode order).  After a failure, finish or drop the running units (handing over
        the finished ones) and raise a RunError; on KeyboardInterrupt stop at once and
        re-raise."""


class ProcessExecutor:
    """Worker processes of this machine (:mod:`~palm_framework.experiments.parallel`)."""

    name = "process"

    def __init__(self, jobs: int | None = None) -> None:
        from palm_framework.experiments.parallel import default_jobs

        self.jobs = default_jobs() if jobs is None else max(1, jobs)

    def slots(self, units: int) -> int:
        return max(1, min(self.jobs, units))

    def run(
        self,
        job: TrialJob,
        units: Sequence[Unit],
        on_trial: TrialCallback,
        on_episode: EpisodeCallback | None = None,
    ) -> None:
        from palm_framework.experiments.parallel import run_units

        run_units(
            job.spec,
            job.source,
            job.recipe,
            units,
            self.slots(len(units)),
            on_trial,
            on_episode=on_episode,
            save_models=job.save_models,
        )


def _process(jobs: int | None, address: str | None) -> Executor:
    if address is not None:
        raise ProblemsError(
            [Problem("command line", "--address", "is for --executor ray (a cluster)", address)]
        )
    return ProcessExecutor(jobs)


def _ray(jobs: int | None, address: str | None) -> Executor:
    from palm_framework.experiments.ray_executor import RayExecutor

    return RayExecutor(jobs, address)


BUILT_IN: dict[str, Callable[[int | None, str | None], Executor]] = {
    "process": _process,
    "ray": _ray,
}


def executor_factories() -> dict[str, Any]:
    """Name -> factory, or the entry point to load it from: the built-ins, then plugins."""
    found: dict[str, Any] = dict(BUILT_IN)
    for entry in metadata.entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(entry.name, entry)
    return found


def make_executor(name: str, jobs: int | None = None, address: str | None = None) -> Executor:
    """The executor ``name`` for ``jobs`` trials at once (None: what it has) at ``address``;
    ProblemsError (exit 2) for an unknown name or one that cannot start here."""
    factories = executor_factories()
    if name not in factories:
        raise ProblemsError(
            [
                Problem(
                    "command line",
                    "--executor",
                    f"unknown executor {name!r}; known: {', '.join(sorted(factories))}",
                    name,
                )
            ]
        )
    factory = factories[name]
    if isinstance(factory, metadata.EntryPoint):
        try:
            factory = factory.load()
        except Exception as err:  # a plugin's import is outside our control
            raise ProblemsError(
                [
                    Problem(
                        "command line",
                        "--executor",
                        f"the executor plugin {name!r} ({factory.value}) failed to load: "
                        f"{type(err).__name__}: {err}",
                        name,
                    )
                ]
            ) from None
    return factory(jobs, address)


def chosen_executor(name: str | None, jobs: int | None, address: str | None) -> Executor | None:
    """``--executor NAME [--address ADDRESS]``: None (the process pool as ``--jobs`` says)
    without a name; ProblemsError for an address without one."""
    if name is None and address is not None:
        raise ProblemsError(
            [Problem("command line", "--address", "needs --executor (e.g. ray)", address)]
        )
    return None if name is None else make_executor(name, jobs, address)
