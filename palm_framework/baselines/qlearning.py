"""Flat tabular Q-learning on ground states: the model-free baseline of the PALM paper.

It learns from the environment's reward (``task.step``), not from pseudo-rewards, and reads
no hierarchy.  The defaults are the authors' (learning rate 0.01, epsilon-greedy 0.1, Q
initialised to 0, gamma 0.99); every random choice (exploration and ties) comes from the
agent's seed.
"""

from __future__ import annotations

import time
from typing import Any, ClassVar

import numpy as np
from pydantic import ConfigDict, Field

from palm_framework.agent.episode import BaseAgent, Episode
from palm_framework.agent.spec import AgentSpec
from palm_framework.hookspecs import Register, hookimpl
from palm_framework.protocols import AgentContext, StepObserver, Task
from palm_framework.state import Action, State
from palm_framework.util.strict import StrictModel

#: What Q-learning was doing at a step, for a step observer.
_STACK = ["q-learning"]


class QLearningSettings(StrictModel):
    """The learning rate, exploration, initial values and discount of Q-learning."""

    model_config = ConfigDict(strict=True)

    learning_rate: float = Field(0.01, gt=0.0, le=1.0, description="Step size alpha.")
    epsilon: float = Field(
        0.1, ge=0.0, le=1.0, description="Probability of a uniformly random action."
    )
    q_init: float = Field(0.0, description="Initial value of every (state, action) pair.")
    gamma: float = Field(0.99, gt=0.0, le=1.0, description="Discount per step.")


class QLearningSpec(AgentSpec):
    """A Q-learning agent's entry in an experiment file (kind ``qlearning``): no hierarchy;
    its settings under ``params``."""

    params: QLearningSettings = Field(
        default_factory=QLearningSettings, description="Q-learning's settings."
    )


class QLearningAgent(BaseAgent):
    """Epsilon-greedy Q-learning over a task's ground states; the table persists across
    episodes.  ``hierarchy`` and ``registry`` are accepted for a uniform constructor only.

    Registered as the agent kind ``qlearning``: flat, it reads no hierarchy and keeps no
    subtask models.
    """

    Settings: ClassVar[type[QLearningSpec]] = QLearningSpec
    uses_hierarchy: ClassVar[bool] = False
    keeps_models: ClassVar[bool] = False

    @classmethod
    def build(cls, settings: QLearningSpec, context: AgentContext) -> QLearningAgent:
        """The agent of one trial, from its checked entry."""
        return cls(
            None,
            context.task,
            context.registry,
            context.seed,
            settings.params,
            step_cap=settings.step_cap,
        )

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
        self.step_cap = step_cap or task.step_cap
        self._q: dict[State, np.ndarray] = {}
        self._actions: dict[State, tuple[Action, ...]] = {}
        #: called after every step with (["q-learning"], action, new state, reward)
        self.on_step: StepObserver | None = None
        #: False in evaluation episodes: greedy, and the table is left as it is
        self.learning = True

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

    def play(self, state: State, episode: Episode) -> State:
        """Act from ``state`` to the goal or the step cap, learning at every step."""
        task, s = self.task, self.settings
        alpha, gamma = s.learning_rate, s.gamma
        while not task.is_terminal(state) and not episode.capped:
            began = time.perf_counter()
            q = self.q_values(state)
            if len(q) == 0:
                break
            # greedy in an evaluation episode, the first of ties: it draws nothing from the
            # agent's generator, so learning goes on as if it had not happened
            a = self._choose(q) if self.learning else int(np.argmax(q))
            episode.decided(began)
            action = self._actions[state][a]
            nxt, reward, terminal = episode.step(state, action, _STACK)
            after = None if terminal else self.q_values(nxt)
            ahead = float(after.max()) if after is not None and len(after) else 0.0
            if self.learning:
                q[a] += alpha * (reward + gamma * ahead - q[a])
            state = nxt
        return state


@hookimpl
def register_agents(register: Register) -> None:
    """Flat Q-learning, the model-free baseline: ``kind: "qlearning"``."""
    register("qlearning", QLearningAgent)
