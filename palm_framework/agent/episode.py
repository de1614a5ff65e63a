"""The one episode loop every agent kind runs in.

:func:`run_episode` draws the start, hands it to the agent's ``play``
(:class:`~palm_framework.protocols.Agent`) and writes the
:class:`~palm_framework.protocols.EpisodeResult`.  The agent acts through an
:class:`Episode`, which takes the environment's steps and counts them, so steps, rewards,
decisions, planning time, the cap and the goal test mean the same for PALM, the baselines
and any plugin's kind.
"""

from __future__ import annotations

import time

import numpy as np

from palm_framework.protocols import Agent, EpisodeResult, StepObserver, Task, reached_goal
from palm_framework.state import Action, State


class Episode:
    """One episode in progress: the environment's steps and what they earned."""

    __slots__ = (
        "_task_step",
        "cap",
        "decisions",
        "on_step",
        "plan_seconds",
        "reward",
        "rng",
        "steps",
        "task",
    )

    def __init__(
        self, task: Task, cap: int, rng: np.random.Generator, on_step: StepObserver | None
    ) -> None:
        self.task = task
        self._task_step = task.step  # bound once: a lookup less at every step
        self.cap = cap
        self.rng = rng
        self.on_step = on_step
        self.steps = 0
        self.reward = 0.0
        self.decisions = 0
        self.plan_seconds = 0.0

    @property
    def capped(self) -> bool:
        """Whether the episode's step cap is reached."""
        return self.steps >= self.cap

    def step(self, state: State, action: Action, stack: list[str]) -> tuple[State, float, bool]:
        """Take ``action`` in the environment: ``(next state, reward, terminal)``.

        ``stack`` is what the agent was doing (subtask labels, outermost first), for the
        step observer.
        """
        nxt, reward, terminal = self._task_step(state, action, self.rng)
        self.steps += 1
        self.reward += reward
        if self.on_step is not None:
            self.on_step(stack, action, nxt, reward)
        return nxt, reward, terminal

    def decided(self, began: float) -> None:
        """Count one decision that started at ``time.perf_counter()`` value ``began``."""
        self.plan_seconds += time.perf_counter() - began
        self.decisions += 1


def run_episode(agent: Agent, env_rng: np.random.Generator) -> EpisodeResult:
    """One episode of ``agent`` from its task's start to the goal, a failure or the cap."""
    task = agent.task
    episode = Episode(task, agent.step_cap, env_rng, agent.on_step)
    start = time.perf_counter()
    state = task.initial_state()
    if not task.is_terminal(state):
        state = agent.play(state, episode)
    return EpisodeResult(
        episode.steps,
        episode.reward,
        time.perf_counter() - start,
        episode.plan_seconds,
        episode.decisions,
        reached_goal(task, state),
    )


class BaseAgent:
    """A convenience base for agent kinds: no observer yet, and ``run_episode`` as a method.

    Not required: the core runs any :class:`~palm_framework.protocols.Agent` through
    :func:`run_episode`.
    """

    task: Task
    step_cap: int
    on_step: StepObserver | None = None

    def play(self, state: State, episode: Episode) -> State:
        raise NotImplementedError

    def run_episode(self, env_rng: np.random.Generator) -> EpisodeResult:
        """One episode through the shared loop (:func:`run_episode`)."""
        return run_episode(self, env_rng)
