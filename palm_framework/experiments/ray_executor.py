"""Trials on a Ray cluster (the optional extra ``palm-framework[ray]``).

One actor per slot (one CPU each) loads the plugins once and builds each experiment once,
from the same plain data the process pool's workers get (the actors are kept for the next
run of the same process: a sweep's points); it runs batches of trials, as a
streaming generator that yields each trial's rows as the trial ends (and, between, where
its running trial is, for the progress bars).  Batches are handed out on demand and shrink
as the work runs out (each a share of what is left: half of it split over the slots), so a
long run costs few calls and none of the actors waits long at the end.

Without an address this starts a local Ray instance of ``jobs`` CPUs (default: every core);
with one (or with ``RAY_ADDRESS`` set, as inside ``ray job submit``) it joins that cluster.
Every node needs palm-framework and the same plugins installed (an image, or the job's
``runtime_env``), and the experiment's hierarchy files by path at the same path.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from palm_framework.errors import Problem, ProblemsError, RunError
from palm_framework.experiments.executors import (
    EpisodeCallback,
    Row,
    TrialCallback,
    TrialJob,
    Unit,
)

INSTALL = "pip install 'palm-framework[ray]'"


def _ray() -> Any:
    try:
        import ray
    except ImportError:
        raise ProblemsError(
            [
                Problem(
                    "command line",
                    "--executor",
                    f"the ray executor needs Ray, which is not installed; install it with: "
                    f"{INSTALL}",
                    "ray",
                )
            ]
        ) from None
    return ray


class TrialWorker:
    """A Ray actor's state: the plugins, built once, and the experiments it has run."""

    def __init__(self, recipe: Any) -> None:
        self.error: str | None = None
        try:
            self.registry = recipe.build()
        except Exception as err:
            self.error = f"{type(err).__name__}: {err}"
        self.experiments: dict[str, Any] = {}  # job key -> checked experiment

    def _experiment(self, key: str, spec: dict[str, Any], source: str) -> Any:
        from palm_framework.experiments.config import check_experiment

        if self.error is not None:
            raise RunError(f"a Ray worker could not load the plugins: {self.error}")
        if key not in self.experiments:
            try:
                experiment = check_experiment(spec, source, self.registry)
            except ProblemsError as err:
                problems = "; ".join(str(p) for p in err.problems)
                raise RunError(
                    f"a Ray worker could not rebuild the experiment: {problems}"
                ) from None
            self.experiments = {key: experiment}  # a sweep's points come one after another
        return self.experiments[key]

    def run_batch(
        self, key: str, spec: dict[str, Any], source: str, save: str | None, units: list[Unit],
        interval: float,
    ) -> Iterator[tuple[Any, ...]]:  # fmt: skip
        """Yield ``("episode", label, trial, episode)`` now and then and
        ``("trial", label, trial, rows)`` as each trial of ``units`` ends."""
        from palm_framework.experiments.runner import run_trial

        experiment = self._experiment(key, spec, source)
        agents = {a.spec.label: a for a in experiment.agents}
        save_models = Path(save) if save else None
        for label, trial in units:
            rows: list[Row] = []
            last = time.monotonic()
            for row in run_trial(experiment, agents[label], trial, self.registry, None,
                                 save_models):  # fmt: skip
                rows.append(row)
                now = time.monotonic()
                if now - last >= interval:
                    last = now
                    yield ("episode", label, trial, row["episode"])
            yield ("trial", label, trial, rows)


#: The actors of this process, kept from one run to the next (a sweep's points): the Ray
#: session they live in, the plugin recipe they loaded, and their handles.
_ACTORS: dict[str, Any] = {}


def _actors(ray: Any, recipe: Any, count: int) -> list[Any]:
    """``count`` actors that loaded ``recipe``'s plugins: the kept ones, and new ones."""
    context = ray.get_runtime_context()
    session = (context.get_job_id(), context.get_node_id())
    if _ACTORS.get("session") != session or _ACTORS.get("recipe") != recipe:
        _drop_actors(ray)
        _ACTORS.update(session=session, recipe=recipe, handles=[])
    handles = _ACTORS["handles"]
    actor = ray.remote(num_cpus=1)(TrialWorker)
    while len(handles) < count:
        handles.append(actor.remote(recipe))
    return handles[:count]


def _drop_actors(ray: Any) -> None:
    for handle in _ACTORS.get("handles", []):
        with contextlib.suppress(Exception):
            ray.kill(handle)
    _ACTORS.clear()


def batch_size(left: int, slots: int) -> int:
    """How many of ``left`` trials the next batch takes: guided, shrinking to one."""
    return max(1, math.ceil(left / (2 * slots)))


class RayExecutor:
    """Trials as batches on Ray actors; see the module's docstring."""

    name = "ray"

    def __init__(self, jobs: int | None = None, address: str | None = None) -> None:
        self.ray = _ray()
        self.jobs = jobs
        self.address = address or os.environ.get("RAY_ADDRESS") or None

    def _connect(self) -> None:
        ray = self.ray
        if ray.is_initialized():
            return
        quiet = {"logging_level": logging.WARNING, "log_to_driver": False}
        try:
            if self.address is None:
                from palm_framework.experiments.parallel import default_jobs

                cpus = self.jobs or default_jobs()
                ray.init(address="local", num_cpus=cpus, include_dashboard=False, **quiet)
            else:
                ray.init(address=self.address, **quiet)
        except (ConnectionError, ValueError, RuntimeError) as err:
            where = self.address or "a new local instance"
            raise ProblemsError(
                [Problem("command line", "--address", f"cannot start Ray at {where}: {err}")]
            ) from None

    def slots(self, units: int) -> int:
        self._connect()
        cpus = int(self.ray.cluster_resources().get("CPU", 1))
        return max(1, min(self.jobs or cpus, cpus, units))

    def run(
        self,
        job: TrialJob,
        units: Sequence[Unit],
        on_trial: TrialCallback,
        on_episode: EpisodeCallback | None = None,
    ) -> None:
        from palm_framework.experiments.parallel import REPORT_INTERVAL

        ray = self.ray
        slots = self.slots(len(units))
        save = str(job.save_models) if job.save_models else None
        workers = _actors(ray, job.recipe, slots)
        key = json.dumps([job.spec, job.source], sort_keys=True)
        spec = ray.put(job.spec)
        interval = REPORT_INTERVAL if on_episode is not None else math.inf
        todo = list(units)
        running: dict[Any, Any] = {}  # generator -> its worker

        def hand_out(worker: Any) -> None:
            if todo:
                size = batch_size(len(todo), slots)
                batch, todo[:] = todo[:size], todo[size:]
                call = worker.run_batch.options(num_returns="streaming")
                running[call.remote(key, spec, job.source, save, batch, interval)] = worker

        error: RunError | None = None
        try:
            for worker in workers:
                hand_out(worker)
            while running:
                ready, _ = ray.wait(list(running), num_returns=1, timeout=REPORT_INTERVAL)
                for generator in ready:
                    try:
                        item = ray.get(next(generator))
                    except StopIteration:
                        worker = running.pop(generator)
                        if error is None:
                            hand_out(worker)
                        continue
                    except (ray.exceptions.RayTaskError, ray.exceptions.RayActorError) as err:
                        running.pop(generator)
                        error = error or _run_error(ray, err)
                        continue
                    if item[0] == "trial":
                        on_trial((item[1], item[2]), item[3])
                        if error is not None:  # its running trial has ended: stop there
                            running.pop(generator)
                    elif on_episode is not None:
                        on_episode(item[1], item[2], item[3])
        except BaseException:
            _drop_actors(ray)  # interrupted: what they run now is lost anyway
            raise
        if error is not None:
            _drop_actors(ray)  # the trials they were running are not wanted
            raise error


def _run_error(ray: Any, err: Exception) -> RunError:
    """The RunError a failed batch stands for (a worker's own, or one that says what)."""
    if isinstance(err, ray.exceptions.RayActorError):
        return RunError(f"a Ray worker ended abruptly (killed?): {err}")
    cause = getattr(err, "cause", None)
    if isinstance(cause, RunError):
        return RunError(str(cause))
    return RunError(f"a trial failed on Ray: {cause or err}")
