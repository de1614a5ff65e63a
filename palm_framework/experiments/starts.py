"""Fresh starts (``"starts": "sample"``) and the exact optimum of each start.

By default every episode of a trial starts from the task's ``initial_state()``.  With
``"starts": "sample"`` in an experiment file the runner draws a new start before each
episode by the rule of :mod:`palm_framework.analysis.starts`: the task's own
``sample_start(rng)`` where it has one (a Gymnasium env's ``reset``), else a state drawn
uniformly among the non-terminal states reachable from its start (a task with exact
transitions, such as the built-in Taxi and Cleanup).  The agent
sees the task through :class:`EpisodeStarts`, whose ``initial_state()`` is the episode's
start, so no agent kind needs to know.

Starts are drawn from ``SeedSequence([seed, trial, 7])`` (evaluation episodes: ``[seed,
trial, 8]``): every agent of a trial meets the same sequence of starts, so their returns
compare start by start.  :func:`optimal_returns` gives each start's optimal expected return
from the task's exact transitions, for the regret the summaries report.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from palm_framework.analysis.starts import StartError, draw_start, reachable_starts
from palm_framework.errors import RunError
from palm_framework.protocols import HasStartDistribution, HasTransitions, Task
from palm_framework.state import State

STARTS = ("task", "sample")
#: Seed-sequence keys of the start streams (learning and evaluation episodes).
START_STREAM, EVALUATION_START_STREAM = 7, 8
#: The exact optimum is skipped past this many reachable states (it is a yardstick only).
OPTIMUM_MAX_STATES = 200_000


class EpisodeStarts:
    """``task`` with ``initial_state()`` answering the start drawn for the current episode.

    Everything else is the task's own (its methods are bound once, so stepping costs no
    more than on the task itself).
    """

    def __init__(self, task: Task) -> None:
        self.task = task
        self.domain = task.domain
        self.layout = task.layout
        self.static_objects = task.static_objects
        self.step_cap = task.step_cap
        self.actions = task.actions
        self.step = task.step
        self.is_terminal = task.is_terminal
        self.render = task.render
        self.helper = task.helper
        self._start: State = task.initial_state()
        self._reachable: list[State] | None = None

    def __getattr__(self, name: str) -> Any:  # the task's optional capabilities
        return getattr(self.task, name)

    def __repr__(self) -> str:
        return f"EpisodeStarts({self.task!r})"

    def initial_state(self) -> State:
        return self._start

    def draw(self, rng: np.random.Generator) -> State:
        """Draw the next episode's start from ``rng`` and make it the initial state."""
        try:
            self._start = draw_start(self.task, rng, self._candidates)
        except StartError as err:
            raise RunError(f"'starts': 'sample': {err}") from None
        return self._start

    def _candidates(self, task: Task) -> list[State]:
        if self._reachable is None:
            self._reachable = reachable_starts(task)
        return self._reachable


def start_roots(task: Task) -> list[State]:
    """The states episodes may start from: the start distribution's, else the start."""
    if isinstance(task, HasStartDistribution):
        return [s for p, s in task.start_distribution() if p > 0.0]
    return [task.initial_state()]


def optimal_returns(
    task: Task, roots: Iterable[State], horizon: int | None = None
) -> dict[State, float] | None:
    """Each reachable state's optimal expected return (the task's own rewards, undiscounted)
    within ``horizon`` steps (default: the task's step cap), by value iteration over the
    task's exact transitions; None for a task without them or too many states."""
    if not isinstance(task, HasTransitions):
        return None
    states: list[State] = []
    index: dict[State, int] = {}
    for root in roots:
        if root not in index:
            index[root] = len(states)
            states.append(root)
    pair_state: list[int] = []
    o_pair: list[int] = []
    o_next: list[int] = []
    o_prob: list[float] = []
    o_reward: list[float] = []
    pos = 0
    while pos < len(states):
        state = states[pos]
        if not task.is_terminal(state):
            for action in task.actions(state):
                pair = len(pair_state)
                pair_state.append(pos)
                for p, nxt, reward in task.transitions(state, action):
                    if p <= 0.0:
                        continue
                    j = index.get(nxt)
                    if j is None:
                        j = index[nxt] = len(states)
                        states.append(nxt)
                        if len(states) > OPTIMUM_MAX_STATES:
                            return None
                    o_pair.append(pair)
                    o_next.append(j)
                    o_prob.append(p)
                    o_reward.append(reward)
        pos += 1
    n = len(states)
    terminal = np.array([task.is_terminal(s) for s in states])
    ps, op, on = np.array(pair_state, int), np.array(o_pair, int), np.array(o_next, int)
    weight, gain = np.array(o_prob), np.array(o_prob) * np.array(o_reward)
    live = ~terminal[on]
    order_starts = np.flatnonzero(np.r_[True, ps[1:] != ps[:-1]]) if len(ps) else ps
    owners = ps[order_starts] if len(ps) else ps
    values = np.zeros(n)
    sweeps = horizon if horizon is not None else int(task.step_cap)
    for _ in range(sweeps):
        q = np.bincount(op, weights=gain + weight * live * values[on], minlength=len(ps))
        new = np.zeros(n)
        if len(ps):
            new[owners] = np.maximum.reduceat(q, order_starts)
        if np.max(np.abs(new - values), initial=0.0) < 1e-10:
            values = new
            break
        values = new
    return {s: float(values[i]) for i, s in enumerate(states)}
