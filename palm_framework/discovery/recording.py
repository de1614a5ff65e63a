"""Record demonstrations of an experiment's domain: from the exact optimum or a trained agent.

Every demonstration is on a task of its own, freshly sampled from the experiment's domain and
options with ``np.random.default_rng(task_seed)``, where ``task_seed`` comes from the seed
and the episode's index (:func:`task_seed`) and is written with it, so the task can be drawn
again.  The same generator then draws a start (``starts="reachable"``), breaks ties between
optimal actions and samples the environment's outcomes, so one seed gives one file.

A start drawn from the reachable states is what makes classic Taxi useful here: its task
always starts the same way, and HierGen needs demonstrations that differ in start, passenger
position and goal.  Starts are drawn uniformly among the non-terminal states reachable from
the task's start from which the goal can surely be reached (with taxi-classic-fickle that
set has every goal; states doomed to fail, such as an empty tank far from the station, are
left out).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from palm_framework.agent.episode import run_episode
from palm_framework.analysis.optimal import GroundModel, flat_values
from palm_framework.discovery.demos import Demonstration, write_demonstrations
from palm_framework.errors import Problem, ProblemsError, RunError, problems_from_validation
from palm_framework.experiments.config import (
    Experiment,
    ResolvedAgent,
    load_experiment,
    step_cap_problems,
)
from palm_framework.experiments.runner import make_agent
from palm_framework.protocols import Domain, HasFailure, HasTransitions, Task, reached_goal
from palm_framework.state import Action, State
from palm_framework.util.ties import TIE_TOLERANCE

STARTS = ("task", "reachable")
SOURCES = ("optimal", "agent")


def task_seed(seed: int, episode: int) -> int:
    """The seed of demonstration ``episode``'s task under ``seed`` (from
    ``SeedSequence([seed, episode])``), small enough for any JSON reader."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1, np.uint32)[0])


class StartAt:
    """A task whose episodes start at ``start``; everything else is the wrapped task's.

    An agent runs from ``task.initial_state()``, so this is how it starts elsewhere.
    """

    def __init__(self, task: Task, start: State) -> None:
        self.task = task
        self.start = start

    def initial_state(self) -> State:
        return self.start

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["task"], name)

    def __repr__(self) -> str:
        return f"{self.task!r} from {self.start!r}"


def resample_task(domain: Domain, options: Mapping[str, Any], demo: Demonstration) -> Task:
    """The task ``demo`` was recorded on (its header's ``options``), starting where it did."""
    if demo.task_seed is None:
        raise ValueError("the demonstration does not say how its task was sampled")
    parsed = domain.Options.model_validate(dict(options))
    task = domain.sample_task(parsed, np.random.default_rng(demo.task_seed))
    start = demo.states[0]
    return task if task.initial_state() == start else StartAt(task, start)


# --------------------------------------------------------------------------- optimal


def record_optimal(
    experiment: Experiment, episodes: int, seed: int, starts: str = "task"
) -> list[Demonstration]:
    """Episodes of an exact optimal flat policy of the true model, one per fresh task.

    The policy takes the fewest expected steps to the goal (failures are dead ends); ties
    between optimal actions are broken at random.  An episode stops at a terminal state or
    at the task's step cap.
    """
    _check_starts(starts)
    out = []
    for i in range(episodes):
        ts = task_seed(seed, i)
        rng = np.random.default_rng(ts)
        task = experiment.domain.sample_task(experiment.options, rng)
        require_transitions(experiment, task, "--source optimal")
        ground, values = _solved(task)
        start = _start(ground, values, starts, rng)
        if not np.isfinite(values[start]):
            raise RunError(
                f"demonstration {i}: no policy surely reaches the goal of {task!r} from its "
                "start, so there is no optimal episode to record"
            )
        out.append(_follow(experiment, task, ground, values, start, rng, ts))
    return out


def _solved(task: Task) -> tuple[GroundModel, np.ndarray]:
    """The task's reachable states and each one's fewest expected steps to the goal."""
    ground = GroundModel(task)
    goals = ground.terminal.copy()
    if isinstance(task, HasFailure):
        goals &= ~np.array([bool(task.is_failure(s)) for s in ground.states], dtype=bool)
    return ground, flat_values(ground, goals)


def _start(ground: GroundModel, values: np.ndarray, starts: str, rng: np.random.Generator) -> int:
    """The ground index of the episode's start: the task's own, or a drawn one."""
    if starts == "task":
        return 0
    pool = np.flatnonzero(~ground.terminal & np.isfinite(values))
    if len(pool) == 0:
        raise RunError("no reachable state of the task can surely reach its goal")
    return int(pool[rng.integers(len(pool))])


def _follow(
    experiment: Experiment,
    task: Task,
    ground: GroundModel,
    values: np.ndarray,
    i: int,
    rng: np.random.Generator,
    seed: int,
) -> Demonstration:
    """One episode of a policy greedy in ``values`` (optimal), from ground state ``i``."""
    state = ground.states[i]
    states = [state]
    actions: list[Action] = []
    rewards: list[float] = []
    while not ground.terminal[i] and len(actions) < task.step_cap:
        q = []
        for action in ground.actions[i]:
            idx, prob = ground.row(i, action)
            q.append(1.0 + float(prob @ values[idx]))
        best = min(q)
        tied = [a for a, x in zip(ground.actions[i], q, strict=True) if x <= best + _slack(best)]
        action = tied[int(rng.integers(len(tied)))]
        state, reward, _ = task.step(state, action, rng)
        found = ground.index.get(state)
        if found is None:
            raise RunError(f"{task!r}: step({action}) led to a state its transitions do not offer")
        i = found
        states.append(state)
        actions.append(action)
        rewards.append(float(reward))
    return _demonstration(experiment, task, states, actions, rewards, _succeeded(task, state), seed)


def _slack(value: float) -> float:
    return TIE_TOLERANCE * max(1.0, abs(value))


def _succeeded(task: Task, state: State) -> bool:
    return bool(reached_goal(task, state))


def _demonstration(
    experiment: Experiment,
    task: Task,
    states: list[State],
    actions: list[Action],
    rewards: list[float],
    success: bool,
    seed: int,
) -> Demonstration:
    static = {c: {o: dict(a) for o, a in objs.items()} for c, objs in task.static_objects.items()}
    return Demonstration(
        experiment.spec.domain,
        task.layout,
        static,
        tuple(states),
        tuple(actions),
        tuple(rewards),
        success,
        seed,
    )


def require_transitions(experiment: Experiment, task: Task, why: str) -> None:
    """ProblemsError unless ``task`` offers its exact transitions (:class:`HasTransitions`)."""
    start = task.initial_state()
    ok = False
    try:
        if isinstance(task, HasTransitions):  # declared; and not a stub that raises
            offered = task.actions(start)
            found = task.transitions(start, offered[0]) if offered else [(1.0, start, 0.0)]
            ok = sum(p for p, _, _ in found) > 0.0
    except (NotImplementedError, AttributeError, TypeError):
        ok = False
    if not ok:
        raise ProblemsError(
            [
                Problem(
                    experiment.source,
                    "domain",
                    f"the tasks of domain {experiment.spec.domain!r} offer no exact transitions "
                    f"(task.transitions); {why} needs them",
                    experiment.spec.domain,
                )
            ]
        )


def _check_starts(starts: str) -> None:
    if starts not in STARTS:
        raise ValueError(f"starts must be one of {', '.join(STARTS)}, not {starts!r}")


# --------------------------------------------------------------------------- agent


def record_agent(
    experiment: Experiment,
    label: str | None,
    registry: Any,
    episodes: int,
    seed: int,
    starts: str = "task",
    train_episodes: int | None = None,
) -> list[Demonstration]:
    """For each demonstration, train a fresh agent ``label`` (default the experiment's first
    PALM agent) on a fresh task for ``train_episodes`` episodes (default the experiment's),
    then record the episode after.

    The agent is built as a run builds trial ``i``'s agent, under ``seed``; episodes that
    miss the goal are kept with ``success`` false.
    """
    _check_starts(starts)
    agent = agent_to_record(experiment, label)
    train = experiment.spec.episodes if train_episodes is None else train_episodes
    seeded = dataclasses.replace(experiment, spec=experiment.spec.model_copy(update={"seed": seed}))
    out = []
    for i in range(episodes):
        ts = task_seed(seed, i)
        rng = np.random.default_rng(ts)
        task: Task = experiment.domain.sample_task(experiment.options, rng)
        if starts == "reachable":
            require_transitions(experiment, task, "--starts reachable")
            ground, values = _solved(task)
            task = StartAt(task, ground.states[_start(ground, values, starts, rng)])
        learner, env_rng = make_agent(seeded, agent, task, i, registry)
        for _ in range(train):
            run_episode(learner, env_rng)
        states: list[State] = [task.initial_state()]
        actions: list[Action] = []
        rewards: list[float] = []
        learner.on_step = _recorder(states, actions, rewards)
        result = run_episode(learner, env_rng)
        out.append(
            _demonstration(experiment, task, states, actions, rewards, result.reached_goal, ts)
        )
    return out


def _recorder(
    states: list[State], actions: list[Action], rewards: list[float]
) -> Callable[[list[str], Action, State, float], None]:
    """An ``on_step`` observer that appends each step to the three lists."""

    def seen(stack: list[str], action: Action, state: State, reward: float) -> None:
        actions.append(action)
        states.append(state)
        rewards.append(float(reward))

    return seen


def agent_to_record(experiment: Experiment, label: str | None) -> ResolvedAgent:
    """The agent labelled ``label``, or the first that keeps subtask models (PALM's sort)."""
    agents = experiment.agents
    if label is None:
        palm = [a for a in agents if a.kind.keeps_models]
        if not palm:
            raise ProblemsError(
                [
                    Problem(
                        experiment.source,
                        "agents",
                        "no agent of a kind that keeps subtask models (palm); name one with "
                        "--agent",
                    )
                ]
            )
        return palm[0]
    for agent in agents:
        if agent.spec.label == label:
            return agent
    labels = ", ".join(a.spec.label for a in agents)
    raise ProblemsError(
        [Problem("command line", "--agent", f"no agent labelled so; labels: {labels}", label)]
    )


# --------------------------------------------------------------------------- command


def with_options(experiment: Experiment, values: Mapping[str, Any]) -> Experiment:
    """The experiment with domain options ``values`` (from ``--option``) over its own."""
    if not values:
        return experiment
    merged = {**experiment.spec.options, **values}
    model = experiment.domain.Options
    try:
        options = model.model_validate(merged)
    except ValidationError as err:
        raise ProblemsError(
            problems_from_validation(err, "command line", ["--option"], data=merged, model=model)
        ) from None
    spec = experiment.spec.model_copy(update={"options": merged})
    # the new options may lower a domain's own episode limit below an agent's step cap
    refused = step_cap_problems(
        experiment.agents, experiment.source, experiment.domain, options, spec
    )
    if refused:
        raise ProblemsError(refused)
    return dataclasses.replace(experiment, spec=spec, options=options)


def demos_command(
    name: str,
    registry: Any,
    *,
    episodes: int,
    seed: int,
    out: Path,
    source: str = "optimal",
    agent: str | None = None,
    starts: str = "task",
    options: Mapping[str, Any] | None = None,
    train_episodes: int | None = None,
) -> str:
    """``palm demos``: record, write ``out`` atomically, and return the summary line."""
    problems = []
    for flag, value, least in (("--episodes", episodes, 1), ("--seed", seed, 0)):
        if value < least:
            problems.append(Problem("command line", flag, f"must be at least {least}", str(value)))
    if train_episodes is not None and train_episodes < 0:
        problems.append(
            Problem("command line", "--train-episodes", "must be at least 0", str(train_episodes))
        )
    if source != "agent":
        for flag, given in (("--agent", agent), ("--train-episodes", train_episodes)):
            if given is not None:
                problems.append(Problem("command line", flag, "needs --source agent", str(given)))
    if problems:
        raise ProblemsError(problems)
    experiment = with_options(load_experiment(name, registry), options or {})
    label = None if source == "optimal" else agent_to_record(experiment, agent).spec.label
    try:
        if label is None:
            demos = record_optimal(experiment, episodes, seed, starts)
        else:
            demos = record_agent(
                experiment, label, registry, episodes, seed, starts, train_episodes
            )
    except RunError as err:  # e.g. a sampler that gives up, a goal that cannot be reached
        raise ProblemsError([Problem(name, "", f"{err}; nothing was written")]) from None
    wins = sum(d.success for d in demos)
    if wins == 0:
        raise ProblemsError(
            [
                Problem(
                    str(out),
                    "",
                    f"none of the {len(demos)} episode(s) reached the goal, so there is nothing "
                    "to learn from; nothing was written"
                    + (" (train longer: --train-episodes)" if source == "agent" else ""),
                )
            ]
        )
    source_info: dict[str, Any] = {
        "kind": source,
        "experiment": experiment.spec.name,
        "agent": label,
        "seed": seed,
        "starts": starts,
    }
    if source == "agent":
        source_info["train_episodes"] = (
            experiment.spec.episodes if train_episodes is None else train_episodes
        )
    header = {
        "domain": experiment.spec.domain,
        "options": experiment.options.model_dump(mode="json"),
        "source": source_info,
    }
    write_demonstrations(out, demos, header)
    mean = sum(d.steps for d in demos) / len(demos)
    return (
        f"{len(demos)} demonstration(s) of {experiment.spec.name} ({source}, starts {starts}), "
        f"mean length {mean:.2f} steps, {wins} reached the goal -> {out}"
    )
