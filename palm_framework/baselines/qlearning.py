"""Flat tabular Q-learning on ground states: the model-free baseline of the PALM paper.

It learns from the environment's reward (``task.step``), not from pseudo-rewards, and reads
no hierarchy.  The defaults are the authors' (learning rate 0.01, epsilon-greedy 0.1, Q
initialised to 0, gamma 0.99); every random choice (exploration and ties) comes from the
agent's seed.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from palm_framework.agent.palm import EpisodeResult, StepObserver
from palm_framework.protocols import Task
from palm_framework.state import Action, State


class QLearningSettings(BaseModel):
    """The learning rate, exploration, initial values and discount of Q-learning."""

    model_config = ConfigDict(extra="forbid")

    learning_rate: float = Field(0.01, gt=0.0, le=1.0, description="Step size alpha.")
    epsilon: float = Field(
        0.1, ge=0.0, le=1.0, description="Probability of a uniformly random action."
    )
    q_init: float = Field(0.0, description="Initial value of every (state, action) pair.")
    gamma: float = Field(0.99, gt=0.0, le=1.0, description="Discount per step.")


class QLearningAgent:
    """Epsilon-greedy Q-learning over a task's ground states; the table persists across
    episodes.  ``hierarchy`` and ``registry`` are accepted for a uniform constructor only."""

    def __init__(
        self,
        hierarchy: Any,
        task: Task,
        registry: Any,
        seed: np.random.SeedSequence | int,
        settings: QLearningSettings | None = None,
        *,
        step_cap: int | None = None,
    ) -> None:
        self.task = task
        self.settings = settings or QLearningSettings()
        self.rng = np.random.default_rng(seed)
        self._cap = step_cap or task.step_cap
        self._q: dict[State, np.ndarray] = {}
        self._actions: dict[State, tuple[Action, ...]] = {}
        #: called after every step with (["q-learning"], action, new state, reward)
        self.on_step: StepObserver | None = None
        #: no subtask models: what saving models would write (nothing)
        self.models: dict[Any, Any] = {}

    def q_values(self, state: State) -> np.ndarray:
        """The current Q-values of ``state``'s actions, in ``task.actions(state)`` order."""
        found = self._q.get(state)
        if found is None:
            actions = self._actions[state] = tuple(self.task.actions(state))
            found = self._q[state] = np.full(len(actions), self.settings.q_init)
        return found

    def actions(self, state: State) -> tuple[Action, ...]:
        self.q_values(state)
        return self._actions[state]

    def _choose(self, q: np.ndarray) -> int:
        """Epsilon-greedy, ties between greedy actions broken uniformly at random."""
        rng = self.rng
        if rng.random() < self.settings.epsilon:
            return int(rng.integers(len(q)))
        best = np.flatnonzero(q == q.max())
        return int(best[0] if len(best) == 1 else best[rng.integers(len(best))])

    def run_episode(self, env_rng: np.random.Generator) -> EpisodeResult:
        """One episode from the start to the goal or the step cap, learning at every step."""
        task, s = self.task, self.settings
        alpha, gamma = s.learning_rate, s.gamma
        start = time.perf_counter()
        plan = 0.0
        steps, total = 0, 0.0
        state = task.initial_state()
        while not task.is_terminal(state) and steps < self._cap:
            began = time.perf_counter()
            q = self.q_values(state)
            if len(q) == 0:
                break
            a = self._choose(q)
            plan += time.perf_counter() - began
            action = self._actions[state][a]
            nxt, reward, terminal = task.step(state, action, env_rng)
            steps += 1
            total += reward
            after = None if terminal else self.q_values(nxt)
            ahead = float(after.max()) if after is not None and len(after) else 0.0
            q[a] += alpha * (reward + gamma * ahead - q[a])
            if self.on_step is not None:
                self.on_step(["q-learning"], action, nxt, reward)
            state = nxt
        failed = getattr(task, "is_failure", None)
        return EpisodeResult(
            steps,
            total,
            time.perf_counter() - start,
            plan,
            steps,
            task.is_terminal(state) and not (failed is not None and failed(state)),
        )
