"""SARSA: an agent kind of this plugin, model-free and flat, beside palm-framework's own.

It shows what an agent kind is (``palm_framework.protocols.AgentKind``): a class that
declares ``Settings`` (the pydantic model of its entry in an experiment's ``agents``; its
own knobs under ``params``), ``uses_hierarchy`` and ``keeps_models``, and builds one agent
per trial with ``build(settings, context)``.  The agent sets ``task``, ``step_cap`` and
``on_step`` and implements ``play(state, episode)``; palm-framework's one episode loop does
the rest (start, counting, the cap, the goal test, the episodes.csv row).  Nothing in the
core names this kind: an experiment file says ``"kind": "sarsa"``.

On-policy TD control (Sutton & Barto, section 6.4): ``Q(s, a) += alpha * (r + gamma *
Q(s', a') - Q(s, a))`` with ``a'`` the epsilon-greedy action actually taken next.  Every
random choice (exploration, ties) comes from the agent's own seed.
"""

from __future__ import annotations

import time
from typing import Any, ClassVar

import numpy as np
from palm_framework.agent.episode import BaseAgent, Episode
from palm_framework.agent.spec import AgentSpec
from palm_framework.hookspecs import Register, hookimpl
from palm_framework.protocols import AgentContext, StepObserver, Task
from palm_framework.state import Action, State
from pydantic import BaseModel, ConfigDict, Field

#: What SARSA was doing at a step, for a step observer (``palm play``, pictures).
_STACK = ["sarsa"]


class SarsaSettings(BaseModel):
    """SARSA's step size, exploration, initial values and discount."""

    model_config = ConfigDict(extra="forbid", strict=True)

    alpha: float = Field(0.1, gt=0.0, le=1.0, description="Step size.")
    epsilon: float = Field(0.1, ge=0.0, le=1.0, description="Probability of a random action.")
    q_init: float = Field(0.0, description="Initial value of every (state, action) pair.")
    gamma: float = Field(0.99, gt=0.0, le=1.0, description="Discount per step.")


class SarsaSpec(AgentSpec):
    """A SARSA agent's entry in an experiment file: flat (no hierarchy), settings under
    ``params``."""

    params: SarsaSettings = Field(default_factory=SarsaSettings, description="SARSA's settings.")


class SarsaAgent(BaseAgent):
    """Epsilon-greedy SARSA over a task's ground states; Q persists across episodes."""

    Settings: ClassVar[type[SarsaSpec]] = SarsaSpec
    uses_hierarchy: ClassVar[bool] = False
    keeps_models: ClassVar[bool] = False

    @classmethod
    def build(cls, settings: SarsaSpec, context: AgentContext) -> SarsaAgent:
        return cls(context.task, settings.params, context.seed, settings.step_cap)

    def __init__(
        self,
        task: Task,
        settings: SarsaSettings,
        seed: np.random.SeedSequence | int,
        step_cap: int | None = None,
    ) -> None:
        self.task = task
        self.settings = settings
        self.step_cap = step_cap or task.step_cap
        self.on_step: StepObserver | None = None
        self._rng = np.random.default_rng(seed)
        self._q: dict[State, tuple[tuple[Action, ...], np.ndarray]] = {}

    def q_values(self, state: State) -> tuple[tuple[Action, ...], np.ndarray]:
        """``state``'s actions (``task.actions`` order) and their current Q-values."""
        found = self._q.get(state)
        if found is None:
            actions = tuple(self.task.actions(state))
            found = self._q[state] = (actions, np.full(len(actions), self.settings.q_init))
        return found

    def _choose(self, q: np.ndarray) -> int:
        rng = self._rng
        if rng.random() < self.settings.epsilon:
            return int(rng.integers(len(q)))
        best = np.flatnonzero(q == q.max())
        return int(best[0] if len(best) == 1 else best[rng.integers(len(best))])

    def play(self, state: State, episode: Episode) -> State:
        """One episode from ``state``: act, observe, update toward the next action taken."""
        s = self.settings
        actions, q = self.q_values(state)
        if not actions:
            return state
        began = time.perf_counter()
        a = self._choose(q)
        episode.decided(began)
        while True:
            nxt, reward, terminal = episode.step(state, actions[a], _STACK)
            target = reward
            following: Any = None
            if not terminal and not self.task.is_terminal(nxt) and not episode.capped:
                next_actions, next_q = self.q_values(nxt)
                if next_actions:
                    began = time.perf_counter()
                    following = (next_actions, next_q, self._choose(next_q))
                    episode.decided(began)
                    target += s.gamma * next_q[following[2]]
            q[a] += s.alpha * (target - q[a])
            state = nxt
            if following is None:
                return state
            actions, q, a = following


@hookimpl
def register_agents(register: Register) -> None:
    """Call ``register`` for this plugin's agent kind: ``"kind": "sarsa"`` in experiments."""
    register("sarsa", SarsaAgent)
