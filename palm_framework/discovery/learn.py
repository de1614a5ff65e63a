"""Phases 1 and 2 end to end: demonstrations -> action models -> CATs -> task graph -> hierarchy.

:func:`learn_task_graph` is Phase 1; :func:`~palm_framework.discovery.phase2.to_hierarchy` is
Phase 2; :func:`learn_hierarchy` runs both.  Everything that is random (exploration around
the demonstrations) draws from one seeded generator, so the same file and seed give the same
hierarchy.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from palm_framework.analysis.optimal import reachable_states
from palm_framework.discovery.action_models import (
    ActionModels,
    Sample,
    demonstration_samples,
    exact_samples,
    exploration_samples,
    follower_pairs,
    learn_action_models,
)
from palm_framework.discovery.cat import trajectory
from palm_framework.discovery.decompose import Knowledge, decompose
from palm_framework.discovery.demos import Demonstration, DemonstrationSet
from palm_framework.discovery.goals import Classifier, Static, learn_classifier
from palm_framework.discovery.instances import Episode
from palm_framework.discovery.lifting import Lifter
from palm_framework.discovery.phase2 import to_hierarchy
from palm_framework.discovery.recording import resample_task
from palm_framework.discovery.task_graph import TaskGraph
from palm_framework.discovery.variables import Vocabulary, changed, vocabulary_of
from palm_framework.errors import Problem, ProblemsError
from palm_framework.protocols import Domain, HasTransitions, Task, reached_goal
from palm_framework.state import State

MODEL_SOURCES = ("explore", "demonstrations", "exact")


@dataclass(frozen=True)
class LearningSettings:
    """How Phase 1 learns.

    ``models``: ``explore`` (the demonstrations plus seeded exploration around them, the
    default), ``demonstrations`` (their transitions alone), or ``exact`` (every outcome of
    every action in every reachable state, from the task's transitions).
    """

    models: str = "explore"
    seed: int = 0
    walks: int = 3
    walk_length: int = 20
    name: str = "learned"
    gamma: float = 0.99


@dataclass
class Phase1Result:
    """What Phase 1 found, kept for inspection and the docs' worked example."""

    task_graph: TaskGraph
    models: ActionModels
    root_goal: Classifier | None
    root_failure: Classifier | None
    episodes: list[Episode]
    vocab: Vocabulary
    samples: int
    used: int
    notes: list[str] = field(default_factory=list)


def learn_task_graph(
    demos: DemonstrationSet | Sequence[Demonstration],
    domain: Domain,
    settings: LearningSettings | None = None,
    options: Mapping[str, Any] | None = None,
) -> Phase1Result:
    """Phase 1: the task graph of a set of demonstrations of ``domain``."""
    settings = settings or LearningSettings()
    file = demos.file if isinstance(demos, DemonstrationSet) else "demonstrations"
    if isinstance(demos, DemonstrationSet):
        options = options if options is not None else demos.header.get("options")
        demos = demos.demonstrations
    if settings.models not in MODEL_SOURCES:
        raise ValueError(f"models must be one of {', '.join(MODEL_SOURCES)}")
    good = [d for d in demos if d.success and d.steps > 0]
    if not good:
        raise ProblemsError([Problem(file, "", "no successful demonstration with any step")])
    notes: list[str] = []
    tasks = [_task(domain, options, d) for d in demos]
    if settings.models != "demonstrations" and not any(tasks):
        raise ProblemsError(
            [
                Problem(
                    file,
                    "",
                    f"models {settings.models!r} need the tasks the demonstrations were "
                    "recorded on (the header's options and each episode's task_seed); use "
                    "models 'demonstrations'",
                )
            ]
        )
    if settings.models == "exact" and not all(
        isinstance(t, HasTransitions) for t in tasks if t is not None
    ):
        raise ProblemsError(
            [
                Problem(
                    file,
                    "",
                    f"models 'exact' need the task's exact transitions, which domain "
                    f"{domain.name!r} does not offer; use models 'explore'",
                )
            ]
        )
    vocab = vocabulary_of(domain, [d.layout for d in demos])
    samples, labelled = _samples(demos, tasks, settings)
    models = learn_action_models(samples, vocab)
    known = Knowledge(models, frozenset(follower_pairs(samples)))
    good_tasks = [t for d, t in zip(demos, tasks, strict=True) if d.success and d.steps > 0]
    root_goal = _root_goal(good, good_tasks, labelled, vocab)
    if root_goal is None:
        notes.append(
            "no conjunction of literals separates the final states from the others: the "
            "root keeps the task's own goal, and its goal variables are what the last "
            "steps changed"
        )
    root_failure = _root_failure(demos, tasks, vocab)
    episodes = []
    for i, demo in enumerate(good):
        traj = trajectory(demo.states, demo.actions, models)
        final = demo.states[-1]
        if root_goal is not None:
            goal_vars = root_goal.variables(final)
        else:
            goal_vars = changed(demo.states[-2], final) if len(demo.states) > 1 else set()
        goal = {v: final.get(*v) for v in goal_vars}
        episodes.append(Episode(i, traj, demo.static_objects, decompose(traj, known, goal, i)))
    graph = Lifter(episodes, vocab, models, root_goal, settings.name, settings.gamma).build()
    if root_failure is not None:
        graph.nodes[graph.root].failure = root_failure.expression
    return Phase1Result(
        graph, models, root_goal, root_failure, episodes, vocab, len(samples), len(good), notes
    )


def learn_hierarchy(
    demos: DemonstrationSet | Sequence[Demonstration],
    domain: Domain,
    settings: LearningSettings | None = None,
    out: Path | None = None,
) -> tuple[Phase1Result, dict[str, Any]]:
    """Phases 1 and 2: the task graph and the hierarchy JSON."""
    result = learn_task_graph(demos, domain, settings)
    return result, to_hierarchy(result.task_graph, domain, out)


def _task(domain: Domain, options: Mapping[str, Any] | None, demo: Demonstration) -> Task | None:
    if options is None or demo.task_seed is None:
        return None
    try:
        return resample_task(domain, options, demo)
    except Exception:  # a task that cannot be rebuilt: its demonstration still counts
        return None


Labelled = list[tuple[State, Static, Task, bool]]


def _samples(
    demos: Sequence[Demonstration], tasks: Sequence[Task | None], settings: LearningSettings
) -> tuple[list[Sample], Labelled]:
    """The transitions models are learned from, and the states they reached labelled by
    the task's own goal test (more examples for the root's goal classifier)."""
    out = demonstration_samples((d.states, d.actions, d.rewards) for d in demos)
    labelled: Labelled = []
    rng = np.random.default_rng(settings.seed)
    covered: set[tuple[Any, ...]] = set()  # (static objects, state) already expanded exactly
    for demo, task in zip(demos, tasks, strict=True):
        if task is None or settings.models == "demonstrations":
            continue
        if settings.models == "explore":
            extra = exploration_samples(
                task, demo.states, rng, settings.walks, settings.walk_length
            )
        else:
            if (repr(demo.static_objects), demo.states[0]) in covered:
                continue
            states = reachable_states(task)
            key = repr(demo.static_objects)
            fresh = [s for s in states if (key, s) not in covered]
            covered.update((key, s) for s in states)
            extra = exact_samples(task, fresh)
        out += extra
        reached = dict.fromkeys(s.next_state for s in extra)
        labelled += [(s, demo.static_objects, task, _is_goal(task, s)) for s in reached]
    return out, labelled


def _is_goal(task: Task, state: State) -> bool:
    """The task's own goal: terminal and not a failure (:class:`HasFailure`)."""
    return reached_goal(task, state)


def _root_goal(
    demos: Sequence[Demonstration],
    tasks: Sequence[Task | None],
    labelled: Labelled,
    vocab: Vocabulary,
) -> Classifier | None:
    positives: list[tuple[State, Static, Task | None]] = [
        (d.states[-1], d.static_objects, t) for d, t in zip(demos, tasks, strict=True)
    ]
    negatives: list[tuple[State, Static, Task | None]] = [
        (s, d.static_objects, t) for d, t in zip(demos, tasks, strict=True) for s in d.states[:-1]
    ]
    positives += [(s, static, t) for s, static, t, goal in labelled if goal]
    negatives += [(s, static, t) for s, static, t, goal in labelled if not goal]
    return learn_classifier(vocab, positives, negatives)


def _root_failure(
    demos: Sequence[Demonstration], tasks: Sequence[Task | None], vocab: Vocabulary
) -> Classifier | None:
    """Final states of failed episodes against every state of the successful ones."""
    failed = [(d, t) for d, t in zip(demos, tasks, strict=True) if not d.success and d.steps]
    if not failed:
        return None
    positives = [(d.states[-1], d.static_objects, t) for d, t in failed]
    negatives = [
        (s, d.static_objects, t)
        for d, t in zip(demos, tasks, strict=True)
        for s in (d.states if d.success else d.states[:-1])
    ]
    return learn_classifier(vocab, positives, negatives)
