"""Given models: a subtask's model computed from the task's exact transitions, not learned.

This is the paper's "ET given Nav": the agent starts with the true model of a subtask and
learns only the levels above it.  The model is built over the subtask's abstract states by
enumerating every ground state reachable in the task, projecting it, and averaging the exact
one-step outcome distribution of each applicable primitive child over the ground states that
share an abstract state (exact when the abstraction is safe, as navigation's (x, y) is).
Only subtasks whose children are all primitives can be given: a subtask child's outcome
would depend on that child's policy.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from pydantic import BaseModel

from palm_framework.abstract_space import AbstractSpace, Ending
from palm_framework.errors import RunError
from palm_framework.protocols import IMAGINED, HasTransitions, Outcome, PseudoRewards, Task
from palm_framework.state import State


class GivenSettings(BaseModel, extra="forbid"):
    """A given model has no settings."""


class GivenModel:
    """A :class:`~palm_framework.protocols.LearnedModel` whose outcomes never change."""

    def __init__(
        self,
        space: AbstractSpace,
        gamma: float,
        rewards: PseudoRewards,
        table: dict[tuple[int, int], tuple[Outcome, ...]],
    ) -> None:
        self.space = space
        self.gamma = gamma
        self.rewards = rewards
        self._table = table
        # A pair no ground state offered (never expected): optimistic, as R-MAX would be.
        self._unknown = (Outcome(1.0, IMAGINED, rewards.goal, 1),)
        seen = [o.reward for outs in table.values() for o in outs]
        self._bounds = (
            min([rewards.failure, rewards.step, 0.0, *seen]),
            max([rewards.goal, *seen]),
        )

    @property
    def version(self) -> int:
        return self.space.version

    def actions(self, state: int) -> Sequence[int]:
        return self.space.applicable[state]

    def outcomes(self, state: int, action: int) -> Sequence[Outcome]:
        return self._table.get((state, action), self._unknown)

    def is_terminal(self, state: int) -> bool:
        return self.space.is_terminal(state)

    def reward_bounds(self) -> tuple[float, float]:
        return self._bounds


class GivenLearner:
    """Stands where a learner would: it learns nothing and knows every pair it was given."""

    Settings = GivenSettings

    def __init__(self, model: GivenModel) -> None:
        self._model = model

    @property
    def model(self) -> GivenModel:
        return self._model

    def update(self, state: int, action: int, next_state: int, reward: float, k: int) -> bool:
        return self.is_known(state, action)

    def is_known(self, state: int, action: int) -> bool:
        return (state, action) in self._model._table


def given_factory(task: Task) -> Any:
    """What the runner hands an agent to build given models on ``task``
    (:data:`palm_framework.agent.palm.GivenFactory`): the task's reachable states are
    enumerated once, when the first given model is built.  RunError if the task has no
    exact transitions (:class:`~palm_framework.protocols.HasTransitions`)."""
    from palm_framework.analysis.optimal import reachable_states

    ground: list[State] = []

    def given(node: Any, space: AbstractSpace, gamma: float, rewards: PseudoRewards) -> Any:
        if not isinstance(task, HasTransitions):
            raise RunError(
                f"subtask {node.label}'s model cannot be given: the {task.domain} task has no "
                "exact transitions (HasTransitions); it is a simulator only"
            )
        if not ground:
            ground.extend(reachable_states(task))
        return given_learner(node, task, ground, space, gamma, rewards)

    return given


def given_learner(
    node: Any,
    task: Task,
    ground_states: Sequence[State],
    space: AbstractSpace,
    gamma: float,
    rewards: PseudoRewards,
) -> GivenLearner:
    """The exact model of grounded subtask ``node`` on ``task``, over ``space``.

    ``ground_states`` are the task's reachable ground states (the enumeration is shared by
    every given subtask of an agent).
    """
    assert isinstance(task, HasTransitions)  # the factory refuses a simulator-only task
    sums: dict[tuple[int, int], dict[int, list[float]]] = {}
    visits: dict[tuple[int, int], int] = {}
    for state in ground_states:
        if task.is_terminal(state) or node.ending(state) is not Ending.RUNNING:
            continue
        refs = node.children(state)
        sid = _observe(node, space, state, refs)
        for ref in refs:
            if ref.action is None:
                raise RunError(
                    f"subtask {node.label} cannot be given: its child {ref.label} is a "
                    "subtask, and a given model needs every child to be a primitive"
                )
            pair = (sid, space.action_id(ref.key))
            visits[pair] = visits.get(pair, 0) + 1
            cells = sums.setdefault(pair, {})
            for p, nxt, _ in task.transitions(state, ref.action):
                ending = node.ending(nxt)
                nid = _observe(node, space, nxt, None, ending)
                r = _pseudo(ending, rewards)
                cell = cells.setdefault(nid, [0.0, 0.0])
                cell[0] += p
                cell[1] += p * r
    table = {
        pair: tuple(
            Outcome(mass / visits[pair], nid, rsum / mass, 1)
            for nid, (mass, rsum) in sorted(cells.items())
            if mass > 0
        )
        for pair, cells in sums.items()
    }
    return GivenLearner(GivenModel(space, gamma, rewards, table))


def _observe(
    node: Any,
    space: AbstractSpace,
    state: State,
    refs: list[Any] | None,
    ending: Ending | None = None,
) -> int:
    ending = node.ending(state) if ending is None else ending
    if ending is Ending.RUNNING and refs is None:
        refs = node.children(state)
    actions = [space.action_id(r.key) for r in refs or ()] if ending is Ending.RUNNING else []
    return space.observe(node.abstract(state), ending, actions)


def _pseudo(ending: Ending, rewards: PseudoRewards) -> float:
    if ending is Ending.GOAL:
        return rewards.goal
    if ending is Ending.FAILURE:
        return rewards.failure
    return rewards.step
