"""Run an experiment: trials of every agent, one CSV row per episode, written as it goes.

Randomness flows from the experiment's seed alone: trial ``t`` draws its task from
``SeedSequence([seed, t])`` (the same task for every agent), and each agent's environment
and planner/learner generators from streams keyed by the trial and the agent's label, so
adding an agent or reordering them changes no one else's results.  For the same reason a
trial's rows do not depend on the process that ran it: :func:`run_experiment` may hand
(agent, trial) pairs to worker processes (:mod:`~palm_framework.experiments.parallel`) or
resume a stopped run (:mod:`~palm_framework.experiments.resume`) without changing them.

An agent may start from models: saved ones (``load_models``), ones learned first on other
tasks (``pretrain``: training task ``i`` of trial ``t`` is drawn from
``SeedSequence([seed, t, 3, agent, i])``, so it differs from every trial's task), and ones
computed exactly (``given_models``).
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from palm_framework.agent.episode import run_episode
from palm_framework.errors import PluginFault, RunError
from palm_framework.experiments.config import (
    Experiment,
    ResolvedAgent,
    agent_trials,
    runnable_spec,
)
from palm_framework.experiments.evaluation import (
    EVALUATION_ENV_STREAM,
    evaluation_rows,
    extra_columns,
    frozen_copy,
    learning_rows,
)
from palm_framework.experiments.executors import Executor
from palm_framework.experiments.folder_lock import hold
from palm_framework.experiments.inputs import inputs_of, write_inputs
from palm_framework.experiments.progress import Progress
from palm_framework.experiments.resume import Finished
from palm_framework.experiments.starts import (
    EVALUATION_START_STREAM,
    START_STREAM,
    EpisodeStarts,
    optimal_returns,
    start_roots,
)
from palm_framework.experiments.stats import MeanCI, mean_ci
from palm_framework.protocols import (
    Agent,
    AgentContext,
    EpisodeResult,
    FreezesLearning,
    HasSubtaskModels,
    Task,
)
from palm_framework.transfer.given import given_factory
from palm_framework.transfer.store import ModelRecord, export_model, install, task_problems
from palm_framework.transfer.store import save_models as save

COLUMNS = (
    "agent",
    "trial",
    "episode",
    "steps",
    "reward",
    "seconds",
    "plan_seconds",
    "decisions",
    "reached_goal",
)

#: Called after each episode with (agent label, trial, episode, its result).
EpisodeCallback = Callable[[str, int, int, EpisodeResult], None]


def _label_key(label: str) -> int:
    return zlib.crc32(label.encode("utf-8"))


def trial_task(experiment: Experiment, trial: int) -> Task:
    """The task of trial ``trial``: the same for every agent of the experiment."""
    rng = np.random.default_rng(np.random.SeedSequence([experiment.spec.seed, trial]))
    return experiment.domain.sample_task(experiment.options, rng)


def make_agent(
    experiment: Experiment, agent: ResolvedAgent, task: Task, trial: int, registry: Any
) -> tuple[Agent, np.random.Generator]:
    """A fresh agent for one trial, and the generator its environment steps draw from.

    Every kind is built alike, by its registered class (settings checked at load time);
    a kind that keeps subtask models then gets the models it starts from.
    """
    key = _label_key(agent.spec.label)
    seed = experiment.spec.seed
    env_rng = np.random.default_rng(np.random.SeedSequence([seed, trial, 1, key]))
    context = AgentContext(
        task,
        registry,
        np.random.SeedSequence([seed, trial, 2, key]),
        agent.hierarchy,
        given_factory(task) if agent.kind.keeps_models else None,
    )
    built: Agent = agent.kind.build(agent.spec, context)
    if not agent.kind.keeps_models:
        return built, env_rng
    if not isinstance(built, HasSubtaskModels) or agent.hierarchy is None:
        raise PluginFault(
            f"agent kind {agent.spec.kind!r} says it keeps subtask models (keeps_models), "
            "but its agents lack models, make_model or hierarchy (HasSubtaskModels)"
        )
    strangers = task_problems(agent.loaded, agent.hierarchy, task)
    if strangers:
        raise RunError(f"trial {trial}: " + "; ".join(str(p) for p in strangers))
    for record in [*agent.loaded, *pretrained_models(experiment, agent, trial, registry)]:
        install(built, record)
    return built, env_rng


def pretrained_models(
    experiment: Experiment, agent: ResolvedAgent, trial: int, registry: Any
) -> list[ModelRecord]:
    """The models of ``agent.spec.pretrain.subtasks`` after learning on its training tasks.

    Models carry from one training task to the next, so ``tasks`` x ``episodes`` episodes
    of experience go into them; they pass through the saved-model format, as files would.
    """
    pre = agent.pretrain
    if pre is None:
        return []
    key = _label_key(agent.spec.label)
    seed = experiment.spec.seed
    # the agent's own settings but its given models: a training task has its own
    settings = agent.spec.model_copy(update={"given_models": []})
    carried: list[ModelRecord] = []
    for i in range(pre.spec.tasks):
        task_rng = np.random.default_rng(np.random.SeedSequence([seed, trial, 3, key, i]))
        task = pre.domain.sample_task(pre.options, task_rng)
        context = AgentContext(
            task, registry, np.random.SeedSequence([seed, trial, 4, key, i]), pre.hierarchy
        )
        learner = agent.kind.build(settings, context)
        for record in carried:
            install(learner, record)
        env_rng = np.random.default_rng(np.random.SeedSequence([seed, trial, 5, key, i]))
        for _ in range(pre.spec.episodes):
            run_episode(learner, env_rng)
        carried = []
        for model in learner.models.values():
            if model.key[0] in pre.spec.subtasks:
                # counts only: the planner's choices belong to the pretraining task
                content = export_model(learner, model, choices=False)
                if content is not None:
                    source = f"pretraining task {i} of {agent.spec.label}"
                    carried.append(ModelRecord(content, source))
    return carried


def run_trial(
    experiment: Experiment,
    agent: ResolvedAgent,
    trial: int,
    registry: Any,
    progress: EpisodeCallback | None = None,
    save_models: Path | None = None,
) -> Iterator[dict[str, Any]]:
    """Yield one row per episode of ``agent`` in trial ``trial``; then, with ``save_models``,
    write its models to ``save_models/<agent>/trial-<trial>/``."""
    spec = experiment.spec
    task = trial_task(experiment, trial)
    starts = EpisodeStarts(task) if spec.starts == "sample" else None
    palm, env_rng = make_agent(experiment, agent, starts or task, trial, registry)
    plan = TrialPlan(experiment, agent, trial, task, starts)
    if plan.evaluates and not isinstance(palm, FreezesLearning):
        raise RunError(
            f"agent {agent.spec.label!r} (kind {agent.spec.kind}) cannot freeze its learning "
            "(it has no 'learning' attribute: palm_framework.protocols.FreezesLearning), so it "
            "cannot be evaluated: drop 'evaluate'"
        )
    label = agent.spec.label
    for episode in range(1, spec.episodes + 1):
        extra = plan.start(learning=True)
        result = _episode(palm, env_rng, label, trial, episode)
        if progress is not None:
            progress(label, trial, episode, result)
        yield episode_row(label, trial, episode, result, extra)
        if plan.evaluates_after(episode):
            frozen = frozen_copy(palm, [palm.task, registry, agent.hierarchy])
            for _ in range(plan.episodes):
                extra = plan.start(learning=False)
                result = _episode(frozen, plan.evaluation_rng, label, trial, episode)
                yield episode_row(label, trial, episode, result, extra)
    if save_models is not None and isinstance(palm, HasSubtaskModels):
        # Written beside, then renamed: a kill leaves a trial's models whole or absent.
        final = model_folder(save_models, agent.spec.label, trial)
        partial = final.with_name(final.name + ".partial")
        shutil.rmtree(partial, ignore_errors=True)
        save(palm, partial)
        try:
            os.replace(partial, final)
        except OSError as err:
            raise RunError(f"cannot write the models of trial {trial} to {final}: {err}") from None


def _episode(
    agent: Agent, rng: np.random.Generator, label: str, trial: int, episode: int
) -> EpisodeResult:
    """One episode through the shared loop; a plugin's fault names where it happened."""
    try:
        return run_episode(agent, rng)
    except PluginFault as fault:
        raise PluginFault(f"agent {label!r}, trial {trial}, episode {episode}: {fault}") from None


def episode_row(
    label: str, trial: int, episode: int, result: EpisodeResult, extra: dict[str, Any]
) -> dict[str, Any]:
    """One row of episodes.csv; ``extra`` holds the columns only some runs have."""
    return {
        "agent": label,
        "trial": trial,
        "episode": episode,
        "steps": result.steps,
        "reward": round(result.reward, 10),
        "seconds": f"{result.seconds:.6f}",
        "plan_seconds": f"{result.plan_seconds:.6f}",
        "decisions": result.decisions,
        "reached_goal": int(result.reached_goal),
        **extra,
    }


class TrialPlan:
    """Where a trial's episodes start and when it evaluates (see
    :mod:`~palm_framework.experiments.starts` and
    :mod:`~palm_framework.experiments.evaluation`)."""

    def __init__(
        self,
        experiment: Experiment,
        agent: ResolvedAgent,
        trial: int,
        task: Task,
        starts: EpisodeStarts | None,
    ) -> None:
        spec = experiment.spec
        self.starts = starts
        self.evaluates = spec.evaluate is not None
        self.every = spec.evaluate.every if spec.evaluate is not None else 0
        self.episodes = spec.evaluate.episodes if spec.evaluate is not None else 0
        seed, key = spec.seed, _label_key(agent.spec.label)
        self.evaluation_rng = np.random.default_rng(
            np.random.SeedSequence([seed, trial, EVALUATION_ENV_STREAM, key])
        )
        self._start_rngs = {
            True: np.random.default_rng(np.random.SeedSequence([seed, trial, START_STREAM])),
            False: np.random.default_rng(
                np.random.SeedSequence([seed, trial, EVALUATION_START_STREAM])
            ),
        }
        self.optimum = optimal_returns(task, start_roots(task)) if starts is not None else None

    def start(self, learning: bool) -> dict[str, Any]:
        """Draw the next episode's start (with sampled starts); its extra columns."""
        extra: dict[str, Any] = {}
        if self.evaluates:
            extra["evaluation"] = 0 if learning else 1
        if self.starts is not None:
            start = self.starts.draw(self._start_rngs[learning])
            best = self.optimum.get(start) if self.optimum is not None else None
            extra["optimum"] = "" if best is None else round(best, 10)
        return extra

    def evaluates_after(self, episode: int) -> bool:
        return self.evaluates and episode % self.every == 0


def columns_of(experiment: Experiment) -> tuple[str, ...]:
    """episodes.csv's columns for ``experiment``: :data:`COLUMNS` and the extra ones."""
    return COLUMNS + extra_columns(experiment.spec)


def model_folder(root: Path, label: str, trial: int) -> Path:
    """Where ``--save-models root`` puts the models of one agent's trial; ValueError if a
    label would lead outside ``root``."""
    folder = root / label / f"trial-{trial}"
    if folder.resolve().parent.parent != root.resolve():
        raise ValueError(f"the models of agent {label!r} would go outside {root}")
    return folder


def units_of(experiment: Experiment) -> list[tuple[str, int]]:
    """Every (agent label, trial) of the experiment, in the canonical order: agents as the
    experiment lists them, then trials."""
    return [
        (a.spec.label, t) for a in experiment.agents for t in range(agent_trials(experiment, a))
    ]


def run_experiment(
    experiment: Experiment,
    registry: Any,
    out: Path,
    progress: Progress | None = None,
    save_models: Path | None = None,
    **options: Any,
) -> Path:
    """:func:`run_locked` while this process holds ``out`` and ``save_models``
    (:mod:`~palm_framework.experiments.folder_lock`), once the run's size is within the
    limits (:mod:`palm_framework.limits`)."""
    from palm_framework.experiments.claim import check_run_size

    check_run_size(experiment)
    models = hold(save_models, "--save-models") if save_models else contextlib.nullcontext()
    with hold(out), models:
        return run_locked(experiment, registry, out, progress, save_models, **options)


def run_locked(
    experiment: Experiment,
    registry: Any,
    out: Path,
    progress: Progress | None = None,
    save_models: Path | None = None,
    *,
    jobs: int | None = 1,
    resume: Finished | None = None,
    executor: Executor | None = None,
) -> Path:
    """Run every agent's trials (but those ``resume`` holds), writing ``out/episodes.csv``.

    With one job, trials run in this process and each row is flushed as its episode ends.
    With ``jobs`` > 1 (``None``: every core), trials run in that many worker processes and
    each trial's rows are appended, flushed, as it ends; a registry that workers cannot
    rebuild (see :func:`~palm_framework.experiments.parallel.registry_recipe`) runs
    in-process.  Either way an interrupted run keeps every finished trial, and when the run
    ends or stops the file is put in canonical order (:func:`units_of`, then episodes), so
    its rows do not depend on ``jobs``.  ``resume`` (from
    :func:`~palm_framework.experiments.resume.finished_trials`) keeps its rows and runs only
    the other trials.  With ``save_models``, each trial's models are written there as it ends.
    An ``executor`` (:mod:`~palm_framework.experiments.executors`) runs the trials instead,
    ``jobs`` aside.
    """
    from palm_framework.experiments.executors import ProcessExecutor, TrialJob
    from palm_framework.experiments.parallel import default_jobs, registry_recipe

    out.mkdir(parents=True, exist_ok=True)
    path = out / "episodes.csv"
    if resume is None:
        (out / "experiment.json").write_text(
            json.dumps(runnable_spec(experiment), indent=2) + "\n", encoding="utf-8"
        )
        write_inputs(out, inputs_of(experiment, registry, out))
        resume = Finished()
    columns = columns_of(experiment)
    write_rows(path, resume.rows, columns)
    units = units_of(experiment)
    todo = [u for u in units if u not in resume.units]
    workers = min(default_jobs() if jobs is None else max(1, jobs), len(todo))
    recipe = registry_recipe(registry) if workers > 1 or (executor and todo) else None
    if executor is not None and todo:
        if recipe is None:
            raise RunError(
                f"the {executor.name} executor's workers cannot load a plugin made at run time"
            )
        workers = executor.slots(len(todo))
    elif recipe is None:
        workers, executor = min(1, workers), None
    else:
        executor = ProcessExecutor(workers)
    save_models = save_models.resolve() if save_models is not None else None
    agents = {a.spec.label: a for a in experiment.agents}
    if progress is not None:
        progress.start(len(units), len(units) - len(todo), experiment.spec.episodes, workers)
    try:
        with path.open("a", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=columns)

            def trial_done(unit: tuple[str, int], rows: list[dict[str, Any]]) -> None:
                writer.writerows(rows)
                handle.flush()
                if progress is not None:
                    progress.trial_done(*unit, rows)

            if executor is not None and todo:
                on_episode = progress.episode if progress is not None else None
                job = TrialJob(runnable_spec(experiment), experiment.source, recipe, save_models)
                executor.run(job, todo, trial_done, on_episode)
            else:
                for label, trial in todo:
                    # Only the last row is kept: a trial of any length runs in flat memory
                    # (the rows are in the file).
                    rows: list[dict[str, Any]] = []
                    each = _episode_reporter(progress)
                    for row in run_trial(
                        experiment, agents[label], trial, registry, each, save_models
                    ):
                        writer.writerow(row)
                        handle.flush()
                        rows = [row]
                    if progress is not None:
                        progress.trial_done(label, trial, rows)
    finally:
        if progress is not None:
            progress.close()
        sort_rows(path, [a.spec.label for a in experiment.agents], columns)
    return path


def _episode_reporter(progress: Progress | None) -> EpisodeCallback | None:
    if progress is None:
        return None
    return lambda agent, trial, episode, _result: progress.episode(agent, trial, episode)


def write_rows(path: Path, rows: list[dict[str, Any]], columns: tuple[str, ...] = COLUMNS) -> None:
    """Write ``path`` anew with the header and ``rows``; atomically, so a kill leaves the old
    file or the new one, never half of one."""
    partial = path.with_name(path.name + ".partial")
    try:
        with partial.open("w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=columns)
            writer.writeheader()
            writer.writerows(rows)
        os.replace(partial, path)
    except BaseException:  # a full disk, a kill: never leave the half-written file
        with contextlib.suppress(OSError):
            partial.unlink()
        raise


def sort_rows(path: Path, labels: list[str], columns: tuple[str, ...] = COLUMNS) -> None:
    """Put ``path``'s rows in canonical order (agents in ``labels`` order, trials,
    episodes), rewriting it only if they are not."""
    rows = read_rows(path)
    rank = {label: i for i, label in enumerate(labels)}

    def key(row: dict[str, str]) -> tuple[int, str, int, int, int]:
        try:
            return (rank.get(row["agent"], len(rank)), row["agent"], int(row["trial"]),
                    int(row["episode"]), int(row.get("evaluation") or 0))  # fmt: skip
        except (TypeError, ValueError):
            return (len(rank) + 1, "", 0, 0, 0)

    ordered = sorted(rows, key=key)
    if ordered != rows:
        write_rows(path, ordered, columns)


@dataclass(frozen=True)
class AgentSummary:
    """An agent's final-episode performance, over trials."""

    agent: str
    trials: int
    episodes: int
    steps: MeanCI
    reward: MeanCI
    settled_ms: float  # median wall time per episode over the final episodes
    #: with sampled starts and an exact model: the starts' mean optimal return, and the
    #: mean regret (optimum minus return)
    optimum: MeanCI | None = None
    regret: MeanCI | None = None


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def summarize(rows: list[dict[str, str]], last: int) -> list[AgentSummary]:
    """Per agent: mean steps and reward over each trial's final ``last`` learning episodes,
    with a 95% confidence interval over trials (over episodes when there is one trial);
    with an ``optimum`` column, the regret too."""
    return _summaries(learning_rows(rows), last)


def summarize_evaluation(
    rows: list[dict[str, str]], episodes: int, last: int
) -> list[AgentSummary]:
    """:func:`summarize` of the evaluation episodes that follow the final ``last`` of
    ``episodes`` learning episodes."""
    final = [r for r in evaluation_rows(rows) if int(r["episode"]) > episodes - last]
    return _summaries(final, len(final) or 1)


def _summaries(rows: list[dict[str, str]], last: int) -> list[AgentSummary]:
    by_agent: dict[str, dict[int, list[dict[str, str]]]] = {}
    for row in rows:
        by_agent.setdefault(row["agent"], {}).setdefault(int(row["trial"]), []).append(row)
    out = []
    for agent, trials in by_agent.items():
        finals = {t: sorted(r, key=lambda x: int(x["episode"]))[-last:] for t, r in trials.items()}
        flat = [r for rs in finals.values() for r in rs]
        if len(finals) > 1:
            steps = mean_ci(
                [float(np.mean([float(r["steps"]) for r in rs])) for rs in finals.values()]
            )
            reward = mean_ci(
                [float(np.mean([float(r["reward"]) for r in rs])) for rs in finals.values()]
            )
        else:
            steps = mean_ci([float(r["steps"]) for r in flat])
            reward = mean_ci([float(r["reward"]) for r in flat])
        settled = float(np.median([float(r["seconds"]) for r in flat])) * 1000
        optimum = regret = None
        if flat and all(r.get("optimum") not in (None, "") for r in flat):
            optimum = _over_trials(finals, lambda r: float(r["optimum"]))
            regret = _over_trials(finals, lambda r: float(r["optimum"]) - float(r["reward"]))
        summary = AgentSummary(
            agent, len(finals), min(last, len(flat)), steps, reward, settled, optimum, regret
        )
        out.append(summary)
    return out


def _over_trials(
    finals: dict[int, list[dict[str, str]]], value: Callable[[dict[str, str]], float]
) -> MeanCI:
    """The mean of ``value`` per trial, with its interval over trials (over episodes when
    there is one trial)."""
    if len(finals) > 1:
        return mean_ci([float(np.mean([value(r) for r in rs])) for rs in finals.values()])
    return mean_ci([value(r) for rs in finals.values() for r in rs])


def settled_episode(rows: list[dict[str, str]]) -> int:
    """The episode from which a trial's episodes all take as many steps as its last one and
    reach the goal (1 if it never changes); ``rows`` are one trial's episodes."""
    ordered = sorted(rows, key=lambda r: int(r["episode"]))
    final = ordered[-1]["steps"]
    settled = len(ordered) + 1
    for row in reversed(ordered):
        if str(row["steps"]) != str(final) or str(row["reached_goal"]) != "1":
            break
        settled = int(row["episode"])
    return settled


def settled_episodes(rows: list[dict[str, str]]) -> dict[str, list[int]]:
    """Per agent, each trial's :func:`settled_episode`, in trial order."""
    by: dict[str, dict[int, list[dict[str, str]]]] = {}
    for row in rows:
        by.setdefault(row["agent"], {}).setdefault(int(row["trial"]), []).append(row)
    return {a: [settled_episode(t[k]) for k in sorted(t)] for a, t in by.items()}


def early_and_cumulative(
    rows: list[dict[str, str]], first: int
) -> dict[str, tuple[MeanCI, MeanCI]]:
    """Per agent, over trials: the mean reward of the first ``first`` episodes and the
    cumulative reward at the last episode, each with a 95% confidence interval (the
    jumpstart that transferred models give)."""
    by: dict[str, dict[int, list[dict[str, str]]]] = {}
    for row in rows:
        by.setdefault(row["agent"], {}).setdefault(int(row["trial"]), []).append(row)
    out = {}
    for agent, trials in by.items():
        early = [
            float(np.mean([float(r["reward"]) for r in t if int(r["episode"]) <= first]))
            for t in trials.values()
        ]
        total = [sum(float(r["reward"]) for r in t) for t in trials.values()]
        out[agent] = (mean_ci(early), mean_ci(total))
    return out


def format_summary(summaries: list[AgentSummary], last: int, title: str | None = None) -> str:
    """The table ``palm run`` prints; the optimum and regret columns only where known."""
    regret = any(s.regret is not None for s in summaries)
    head = f"{'agent':<28} {'trials':>6} {'steps':>22} {'reward':>22} {'ms/episode':>11}"
    lines = [
        title or f"mean over the final {last} episodes of each trial, 95% confidence intervals",
        head + (f" {'optimum':>22} {'regret':>22}" if regret else ""),
    ]
    for s in summaries:
        line = f"{s.agent:<28} {s.trials:>6} {s.steps!s:>22} {s.reward!s:>22} {s.settled_ms:>11.3f}"
        if regret:
            line += f" {_shown(s.optimum):>22} {_shown(s.regret):>22}"
        lines.append(line)
    return "\n".join(lines)


def _shown(value: MeanCI | None) -> str:
    return "" if value is None else str(value)
