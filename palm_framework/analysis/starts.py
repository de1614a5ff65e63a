"""Where a fresh episode starts: the one rule behind ``"starts": "sample"``.

Both the runner (an experiment's ``"starts": "sample"``) and the Gymnasium bridge
(``PalmEnv(starts="sample")``) draw starts the same way: the task's own
``sample_start(rng)`` where it has one (:class:`~palm_framework.protocols.SamplesStarts`,
e.g. a Gymnasium env's ``reset``), else a state drawn uniformly among the non-terminal states
reachable from its initial state, which needs the task's exact transitions
(:class:`~palm_framework.protocols.HasTransitions`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from palm_framework.protocols import HasTransitions, SamplesStarts, Task
from palm_framework.state import State


class StartError(ValueError):
    """The task cannot give a fresh start (no ``sample_start``, no exact transitions, or no
    non-terminal reachable state)."""


def can_sample_starts(task: Task) -> bool:
    """Whether :func:`draw_start` can draw a start in ``task``."""
    return isinstance(task, (SamplesStarts, HasTransitions))


def reachable_starts(task: Task) -> list[State]:
    """The non-terminal states reachable from ``task``'s initial state, in search order."""
    if not isinstance(task, HasTransitions):
        raise StartError(
            f"a fresh start needs a task that samples its starts or has exact transitions; "
            f"{task.domain}'s has neither"
        )
    from palm_framework.analysis.optimal import reachable_states

    found = [s for s in reachable_states(task) if not task.is_terminal(s)]
    if not found:
        raise StartError(f"{task.domain}: no non-terminal state to start from")
    return found


def draw_start(
    task: Task,
    rng: np.random.Generator,
    candidates: Callable[[Task], list[State]] = reachable_starts,
) -> State:
    """A fresh start for ``task`` from ``rng``: its ``sample_start`` where it has one, else a
    uniform draw among ``candidates(task)`` (callers pass a remembering version of
    :func:`reachable_starts`, since enumerating the states is the costly part)."""
    if isinstance(task, SamplesStarts):
        return task.sample_start(rng)
    states = candidates(task)
    return states[int(rng.integers(len(states)))]
