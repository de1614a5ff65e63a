"""Trials in worker processes: each unit of work is one (agent, trial).

The design is spawn-safe: nothing but plain data crosses into a worker.  Each worker rebuilds
the plugin registry from a :class:`RegistryRecipe` (the entry points that loaded in the parent,
plus direct plugins importable by name) and the experiment from its runnable spec (what
``experiment.json`` holds), once, in its initializer; then it runs trials with the same
:func:`~palm_framework.experiments.runner.run_trial` the in-process path uses.  Since every
random stream is keyed by (seed, trial, agent label), a trial's rows do not depend on which
process ran it, nor on how many there were.

Workers ignore Ctrl-C: the parent handles it and ends them, so an interrupt prints one
message, not one traceback per process.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import inspect
import multiprocessing
import os
import queue
import signal
import threading
import time
import types
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from palm_framework.errors import ProblemsError, RunError

Unit = tuple[str, int]  # (agent label, trial)
Row = dict[str, Any]

#: How often (seconds) a worker reports the episodes of its running trial.
REPORT_INTERVAL = 0.1
_DIRECT = "a direct plugin"  # PluginInfo.source of plugins given to load_plugins(extra=...)
_KINDS = ("domain", "planner", "learner", "hierarchy", "agent")


def default_jobs() -> int:
    """The cores this process may use (all of them unless restricted by affinity)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class RegistryRecipe:
    """How a worker loads the parent's plugins again: plain names only, so it pickles."""

    entry_points: tuple[str, ...]
    #: (plugin name, module, qualified name or "" for a module) of each direct plugin
    direct: tuple[tuple[str, str, str], ...]
    #: kind -> the names the parent's registry holds, to check the rebuilt one against
    names: tuple[tuple[str, tuple[str, ...]], ...]

    def build(self) -> Any:
        """The registry; raises RunError if it does not hold what the parent's held."""
        from palm_framework.plugins import load_plugins

        extra = []
        for name, module, qualname in self.direct:
            obj: Any = importlib.import_module(module)
            for part in qualname.split(".") if qualname else ():
                obj = getattr(obj, part)
            extra.append((name, obj))
        registry = load_plugins(only=self.entry_points, extra=extra)
        if _names(registry) != self.names:
            raise RunError("a worker process loaded other plugins than the main process")
        return registry


def _names(registry: Any) -> tuple[tuple[str, tuple[str, ...]], ...]:
    return tuple((kind, tuple(sorted(registry.table(kind)))) for kind in _KINDS)


def registry_recipe(registry: Any) -> RegistryRecipe | None:
    """The recipe of ``registry``, or None if a worker could not rebuild it (a direct plugin
    made at run time, or a registry not made by ``load_plugins``)."""
    plugins = getattr(registry, "plugins", None)
    manager = getattr(registry, "manager", None)
    if plugins is None or manager is None:
        return None
    entry_points: list[str] = []
    direct: list[tuple[str, str, str]] = []
    for name, info in plugins.items():
        if not info.loaded:
            continue
        if info.source != _DIRECT:
            entry_points.append(name)
            continue
        found = _importable(manager.get_plugin(name))
        if found is None:
            return None
        direct.append((name, *found))
    return RegistryRecipe(tuple(entry_points), tuple(direct), _names(registry))


def _importable(plugin: Any) -> tuple[str, str] | None:
    """(module, qualified name) under which a worker finds ``plugin`` (a module, a class, or
    an instance load_plugins made from a class); None if it has no such name."""
    if isinstance(plugin, types.ModuleType):
        target: Any = plugin
        module, qualname = plugin.__name__, ""
    else:
        target = plugin if inspect.isclass(plugin) else type(plugin)
        module, qualname = target.__module__, target.__qualname__
    if module in ("__main__", "__mp_main__") or "<" in qualname:
        return None
    try:
        obj: Any = importlib.import_module(module)
        for part in qualname.split(".") if qualname else ():
            obj = getattr(obj, part)
    except Exception:
        return None
    return (module, qualname) if obj is target else None


# --------------------------------------------------------------------------- the worker side

_STATE: dict[str, Any] = {}


def _init_worker(
    spec: dict[str, Any],
    source: str,
    recipe: RegistryRecipe,
    reports: Any,
    save_models: str | None,
) -> None:
    """Rebuild the registry and the experiment once per process; errors wait for a trial,
    where they reach the parent as a RunError rather than a broken pool."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _watch_parent()
    from palm_framework.experiments.config import check_experiment

    _STATE.update(reports=reports, save_models=Path(save_models) if save_models else None)
    try:
        registry = recipe.build()
        experiment = check_experiment(spec, source, registry)
    except ProblemsError as err:
        _STATE["error"] = "; ".join(str(p) for p in err.problems)
    except Exception as err:
        _STATE["error"] = f"{type(err).__name__}: {err}"
    else:
        _STATE.update(registry=registry, experiment=experiment)


#: prctl's option asking the kernel to signal a process when its parent dies (Linux).
_PR_SET_PDEATHSIG = 1
#: How often (seconds) a worker checks that the main process is still its parent.
WATCH_INTERVAL = 0.25


def _watch_parent() -> None:
    """End this worker as soon as the main process is gone, however it ended.

    A main process killed with SIGKILL cannot end its workers, and orphans would run their
    trials on for nothing.  On Linux the kernel kills the worker at once (prctl's
    PDEATHSIG); everywhere, a daemon thread sees the parent change within WATCH_INTERVAL.
    """
    parent = multiprocessing.parent_process()
    expected = parent.pid if parent is not None else os.getppid()
    with contextlib.suppress(Exception):  # no prctl (not Linux): the thread suffices
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != expected:  # gone before the prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(WATCH_INTERVAL)
            if os.getppid() != expected:
                os._exit(1)

    threading.Thread(target=watch, name="palm-parent-watch", daemon=True).start()


def _run_unit(label: str, trial: int) -> list[Row]:
    """One trial of one agent, in a worker: its rows, in episode order."""
    from palm_framework.experiments.runner import run_trial

    if "error" in _STATE:
        raise RunError(f"a worker process could not rebuild the experiment: {_STATE['error']}")
    experiment = _STATE["experiment"]
    agent = next(a for a in experiment.agents if a.spec.label == label)
    reports = _STATE["reports"]
    last = 0.0

    def report(agent_label: str, trial_: int, episode: int, _result: Any) -> None:
        nonlocal last
        now = time.monotonic()
        if now - last >= REPORT_INTERVAL:
            last = now
            reports.put((agent_label, trial_, episode))

    progress = report if reports is not None else None
    return list(
        run_trial(experiment, agent, trial, _STATE["registry"], progress, _STATE["save_models"])
    )


# --------------------------------------------------------------------------- the parent side


def run_units(
    spec: dict[str, Any],
    source: str,
    recipe: RegistryRecipe,
    units: Sequence[Unit],
    workers: int,
    on_trial: Callable[[Unit, list[Row]], None],
    on_episode: Callable[[str, int, int], None] | None = None,
    save_models: Path | None = None,
) -> None:
    """Run ``units`` on ``workers`` processes, calling ``on_trial`` in the parent as each
    finishes (several finishing together: in the order of ``units``).

    After a trial fails, trials not yet started are cancelled, the running ones finish and
    are handed to ``on_trial``, and the first error is raised.  On Ctrl-C the workers are
    ended at once.  As always with the spawn start method, a script that gets here needs the
    ``if __name__ == "__main__":`` guard.
    """
    context = multiprocessing.get_context("spawn")
    reports = context.Queue() if on_episode is not None else None
    order = {unit: i for i, unit in enumerate(units)}
    executor = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=context,
        initializer=_init_worker,
        initargs=(spec, source, recipe, reports, str(save_models) if save_models else None),
    )
    error: BaseException | None = None
    try:
        pending: dict[Future[list[Row]], Unit] = {
            executor.submit(_run_unit, *unit): unit for unit in units
        }
        while pending:
            done, _ = wait(pending, timeout=REPORT_INTERVAL, return_when=FIRST_COMPLETED)
            _drain(reports, on_episode)
            for future in sorted(done, key=lambda f: order[pending[f]]):
                unit = pending.pop(future)
                if future.cancelled():
                    continue
                failure = future.exception()
                if isinstance(failure, BrokenProcessPool):
                    failure = RunError(f"a worker process ended abruptly (killed?): {failure}")
                if failure is None:
                    on_trial(unit, future.result())
                elif error is None:
                    error = failure
                    for other in pending:
                        other.cancel()
    except BaseException:
        _end(executor)
        raise
    finally:
        if reports is not None:
            reports.close()
            reports.cancel_join_thread()
    executor.shutdown(wait=True)
    if error is not None:
        raise error


def _drain(reports: Any, on_episode: Callable[[str, int, int], None] | None) -> None:
    if reports is None or on_episode is None:
        return
    while True:
        try:
            label, trial, episode = reports.get_nowait()
        except (queue.Empty, OSError, ValueError):
            return
        on_episode(label, trial, episode)


def _end(executor: ProcessPoolExecutor) -> None:
    """Stop every worker now (running trials are lost; finished ones were handed over)."""
    processes = list((getattr(executor, "_processes", None) or {}).values())
    executor.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(Exception):
            process.terminate()
    for process in processes:
        with contextlib.suppress(Exception):
            process.join(timeout=5)
