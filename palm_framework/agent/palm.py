"""PALM Phase 3: recursive planning and learning over a grounded hierarchy (Algorithm 1).

Each grounded subtask projects the ground state through its abstraction, asks its planner
for a child under its learned model, runs the child (a primitive step in the environment, or
a recursive call), and updates its model with the multi-time transition it observed.  With
``wait_for_children`` a parent ignores transitions made while its child was still learning
(the KWIK signal), so models settle from the bottom up.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, ClassVar

import numpy as np
from pydantic import Field

from palm_framework.abstract_space import AbstractSpace, Ending
from palm_framework.agent.episode import BaseAgent, Episode
from palm_framework.agent.faults import planner_fault
from palm_framework.agent.spec import ModelAgentSpec
from palm_framework.errors import RunError
from palm_framework.hierarchy.grounding import (
    OBSERVATION_CACHE_SIZE,
    ChildRef,
    GroundedSubtask,
    Grounder,
    ModelKey,
    model_label,
)
from palm_framework.hierarchy.loader import CheckedSubtask, Hierarchy
from palm_framework.hookspecs import Register, hookimpl
from palm_framework.protocols import (
    AgentContext,
    EpisodeResult,
    LearnerContext,
    ModelLearner,
    Planner,
    StepObserver,
    Task,
)
from palm_framework.state import State

__all__ = [
    "EpisodeResult",
    "Exit",
    "GivenFactory",
    "PalmAgent",
    "PalmSettings",
    "PalmSpec",
    "StepObserver",
    "SubtaskModel",
]

#: Builds the given (exact) model of a grounded subtask: ``(node, space, gamma, rewards)``
#: -> a learner that knows it.  The runner passes one in
#: (:func:`palm_framework.transfer.given.given_factory`), so the agent imports no analysis.
GivenFactory = Callable[[GroundedSubtask, AbstractSpace, float, Any], ModelLearner]


class Exit(Enum):
    """How a call of a subtask ended."""

    GOAL = "goal"
    FAILURE = "failure"
    TASK_DONE = "task done"  # the task's own goal was reached inside a child
    CAPPED = "capped"  # the episode's step cap was reached


_EXITS = {Ending.GOAL: Exit.GOAL, Ending.FAILURE: Exit.FAILURE}

# Read at every step, so kept as module globals: on Python 3.11 an enum member read as
# ``Ending.RUNNING`` costs some 0.17 us (EnumType's ``__getattr__`` slows every attribute
# read of the class), a global some 0.02 us; and ``time.perf_counter`` is a lookup more.
_RUNNING, _GOAL, _FAILURE = Ending.RUNNING, Ending.GOAL, Ending.FAILURE
_CAPPED, _TASK_DONE = Exit.CAPPED, Exit.TASK_DONE
_clock = time.perf_counter

#: Tuples of children a model keeps the action ids of before starting afresh (a hierarchy's
#: ``when`` conditions make a handful per subtask)
_MAX_OFFERS = 10_000


@dataclass
class SubtaskModel:
    """What one (possibly shared) lifted-subtask model owns: states, learner, planner."""

    key: ModelKey
    space: AbstractSpace
    learner: ModelLearner
    planner: Planner
    gamma: float
    rewards: Any
    groundings: set[str] = field(default_factory=set)
    #: id of a tuple of children (interned by its grounded subtask) -> (that tuple, the
    #: children by action id of this space, their ids): see ``PalmAgent._observe``
    offers: dict[int, tuple[Any, dict[int, ChildRef], tuple[int, ...]]] = field(
        default_factory=dict
    )


@dataclass
class PalmSettings:
    """Switches of the agent itself (the planners and learners have their own)."""

    wait_for_children: bool = True
    step_cap: int | None = None  # None: the task's own cap
    #: subtasks whose models are computed from the task's exact transitions, not learned
    given_models: frozenset[str] = frozenset()
    #: observations (abstraction, ending, children of a subtask at a ground state) memoised,
    #: over all subtasks, oldest evicted first; 0: none (the same episodes either way)
    observation_cache: int = OBSERVATION_CACHE_SIZE


class PalmSpec(ModelAgentSpec):
    """A PALM agent's entry in an experiment file (kind ``palm``, the default)."""

    wait_for_children: bool = Field(
        True, description="Ignore a parent's transition while its child is still learning."
    )


class PalmAgent(BaseAgent):
    """A PALM agent for one task: models persist across its episodes.

    Registered as the agent kind ``palm``; it keeps one model per (shared) subtask
    (:class:`~palm_framework.protocols.HasSubtaskModels`).
    """

    Settings: ClassVar[type[PalmSpec]] = PalmSpec
    uses_hierarchy: ClassVar[bool] = True
    keeps_models: ClassVar[bool] = True

    @classmethod
    def build(cls, settings: PalmSpec, context: AgentContext) -> PalmAgent:
        """The agent of one trial, from its checked entry."""
        own = PalmSettings(
            settings.wait_for_children, settings.step_cap, frozenset(settings.given_models)
        )
        return cls(
            context.hierarchy, context.task, context.registry, context.seed, own, context.given
        )

    def __init__(
        self,
        hierarchy: Hierarchy,
        task: Task,
        registry: Any,
        seed: np.random.SeedSequence | int,
        settings: PalmSettings | None = None,
        given: GivenFactory | None = None,
    ) -> None:
        self.hierarchy = hierarchy
        self.task = task
        self.registry = registry
        self.settings = settings or PalmSettings()
        self._given = given
        self.grounder = Grounder(hierarchy, task, self.settings.observation_cache)
        self.models: dict[ModelKey, SubtaskModel] = {}
        self._seeds = (
            seed if isinstance(seed, np.random.SeedSequence) else (np.random.SeedSequence(seed))
        )
        self.step_cap = self.settings.step_cap or task.step_cap
        self._episode: Episode | None = None
        self._stack: list[str] = []
        #: called after every primitive step with (subtask stack, action, new state, reward)
        self.on_step: StepObserver | None = None
        #: False in evaluation episodes: no model learns from what happens
        self.learning = True
        #: the environment's reward of each primitive step of the episode ("reward": "task")
        self._step_rewards: list[float] = []

    # models -----------------------------------------------------------------------------

    def model_for(self, node: GroundedSubtask) -> SubtaskModel:
        found = self.models.get(node.model_key)
        if found is None:
            found = self._new_model(node)
            self.models[node.model_key] = found
        found.groundings.add(node.label)
        return found

    def _new_model(self, node: GroundedSubtask) -> SubtaskModel:
        model = self.make_model(node.spec, node.model_key, node.label)
        if node.name in self.settings.given_models:
            if self._given is None:
                raise RunError(
                    f"subtask {node.label}'s model is to be given, but this agent was built "
                    "without a given-model factory"
                )
            model.learner = self._given(node, model.space, model.gamma, model.rewards)
        return model

    def make_model(self, spec: CheckedSubtask, key: ModelKey, label: str) -> SubtaskModel:
        """A fresh, empty model of lifted subtask ``spec`` (used for loading models too)."""
        rng_planner, rng_learner = (np.random.default_rng(s) for s in self._seeds.spawn(2))
        space = AbstractSpace()
        context = LearnerContext(
            space,
            spec.gamma,
            spec.rewards,
            rng_learner,
            label,
            {"has_failure": spec.failure is not None},
        )
        learner_cls = self.registry.learner(spec.learner.name)
        planner_cls = self.registry.planner(spec.planner.name)
        learner = learner_cls(spec.learner.settings, context)
        planner = planner_cls(spec.planner.settings, rng_planner)
        return SubtaskModel(key, space, learner, planner, spec.gamma, spec.rewards)

    # episodes ---------------------------------------------------------------------------

    def play(self, state: State, episode: Episode) -> State:
        """Run the root subtask from ``state`` (one episode of the shared loop)."""
        self._episode = episode
        self._step_rewards = []
        self._stack = [self.grounder.root.label]
        state, *_ = self._run(self.grounder.root, state)
        return state

    def _observe(
        self, node: GroundedSubtask, model: SubtaskModel, state: State
    ) -> tuple[int, Ending, dict[int, ChildRef], bool]:
        """The model's id of ``state``'s abstraction, its ending, the children offered by
        action id, and whether the task is over there (asked only while running).

        The observation's list keeps (space, id, offered, ids, task over): a state met
        again skips ``space.observe`` when the space already holds exactly that, and the
        task's terminal test (a pure function of the state, like the observation).
        ``_run`` reads that list itself at a memoised state (its fast path); this is the
        rest."""
        abstract, ending, children, kept = node.observe(state)
        space = model.space
        if kept:
            done = kept[4]
            if kept[0] is space:
                _, sid, offered, ids, _ = kept
                # the space already holds exactly this: observing again would change nothing
                if space.applicable[sid] is ids and space.endings[sid] is ending:
                    return sid, ending, offered, done
                return space.observe(abstract, ending, ids), ending, offered, done
        else:
            done = ending is _RUNNING and self.task.is_terminal(state)
        offers = model.offers
        found = offers.get(id(children))
        if found is None:
            offered = {space.action_id(ref.key): ref for ref in children}
            if len(offers) >= _MAX_OFFERS:
                offers.clear()
            found = offers[id(children)] = (children, offered, tuple(offered))
        _, offered, ids = found
        sid = space.observe(abstract, ending, ids)
        kept[:] = (space, sid, offered, ids, done)
        return sid, ending, offered, done

    def _run(self, node: GroundedSubtask, state: State) -> tuple[State, Exit, int, bool]:
        """Algorithm 1 for ``node`` from ``state``: returns (state, exit, k, all known).

        It runs once per primitive step of every subtask on the stack, so what does not
        change within a call is read into locals first, and the observation of a state
        the memo and the space already hold is read inline (see ``_observe``)."""
        model = self.model_for(node)
        learner, planner, space, rewards = model.learner, model.planner, model.space, model.rewards
        episode = self._episode
        assert episode is not None
        cap, step, decided = episode.cap, episode.step, episode.decided
        stack, step_rewards = self._stack, self._step_rewards
        memo_get, applicable, endings = node.memo.get, space.applicable, space.endings
        wait = self.settings.wait_for_children
        task_reward = node.spec.reward == "task"
        total_k, all_known = 0, True
        sid, ending, offered, done = self._observe(node, model, state)
        while True:
            if ending is not _RUNNING:
                return state, _EXITS[ending], total_k, all_known
            if done:
                return state, _TASK_DONE, total_k, all_known
            if episode.steps >= cap:  # episode.capped, without a property's call
                return state, _CAPPED, total_k, all_known
            if not offered:
                raise RunError(
                    f"subtask {node.label} has no applicable child in a state where it is "
                    f"neither done nor failed ({node.abstract(state)!r}); check its "
                    "children's 'when' conditions and its goal and failure"
                )
            began = _clock()
            try:
                aid = planner.plan(learner.model, sid)
            except Exception as err:  # a plugin's planner: say which, where
                raise planner_fault(node, state, f"raised {type(err).__name__}: {err}") from err
            decided(began)
            ref = offered.get(aid)
            if ref is None:
                raise planner_fault(node, state, f"chose {aid!r}, which is not offered here")
            first_step = len(step_rewards)
            action = ref.action
            if action is not None:
                state, reward, _ = step(state, action, stack)
                step_rewards.append(reward)
                exit_, k, child_known = None, 1, True
            else:
                child = ref.subtask
                assert child is not None  # a child is a primitive action or a subtask
                stack.append(child.label)
                state, exit_, k, child_known = self._run(child, state)
                stack.pop()
            total_k += k
            # _observe's fast path inline: the memo holds the state, and the space exactly
            # what the agent kept of it (kept: space, id, offered, ids, task over)
            seen = memo_get(state.values)
            if (
                seen is not None
                and (kept := seen[3])
                and kept[0] is space
                and applicable[kept[1]] is kept[3]
                and endings[kept[1]] is seen[1]
            ):
                _, next_sid, offered, _, done = kept
                ending = seen[1]
            else:
                next_sid, ending, offered, done = self._observe(node, model, state)
            if exit_ is _CAPPED or k == 0:
                sid = next_sid
                continue  # a truncated option is no sample of its outcome
            if not self.learning:
                pass  # an evaluation episode: nothing is learned
            elif child_known or not wait:
                if ending is _GOAL:
                    r = rewards.goal
                elif ending is _FAILURE:
                    r = rewards.failure
                else:
                    r = rewards.step
                if task_reward:
                    r += _discounted(step_rewards[first_step:], model.gamma)
                all_known = learner.update(sid, aid, next_sid, r, k) and all_known
            else:
                all_known = False
            sid = next_sid

    # inspection -------------------------------------------------------------------------

    def known_fraction(self) -> dict[str, float]:
        """Per model, the share of observed (state, action) pairs that are known."""
        out = {}
        for model in self.models.values():
            pairs = [
                (s, a) for s in range(model.space.num_states) for a in model.space.applicable[s]
            ]
            known = sum(model.learner.is_known(s, a) for s, a in pairs)
            out[model_label(model.key)] = known / len(pairs) if pairs else 1.0
        return out


def _discounted(rewards: list[float], gamma: float) -> float:
    """The rewards of a child's steps as one SMDP reward: ``sum(gamma**i * r_i)``."""
    if len(rewards) == 1:
        return rewards[0]
    total, weight = 0.0, 1.0
    for reward in rewards:
        total += weight * reward
        weight *= gamma
    return total


def labels(models: Iterable[SubtaskModel]) -> list[str]:
    return [model_label(m.key) for m in models]


@hookimpl
def register_agents(register: Register) -> None:
    """PALM is an agent kind like any plugin's: ``kind: "palm"`` (the default)."""
    register("palm", PalmAgent)
