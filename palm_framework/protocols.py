"""The contracts between the core and its plugins.

Domains, planners and model learners are plugins; the core knows them only through these
protocols.  Planners and learners speak of abstract states and actions as small integers
interned by an :class:`~palm_framework.abstract_space.AbstractSpace`, so a model is a set of
growing arrays and a plan can be cached per model version.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np
from pydantic import BaseModel

from palm_framework.abstract_space import AbstractSpace
from palm_framework.state import Action, State, StateLayout

if TYPE_CHECKING:
    from palm_framework.learners.counts import CountsData

#: The ``next`` of an outcome that leads to R-MAX's imagined absorbing state (value 0).
IMAGINED = -1


class Outcome(NamedTuple):
    """One multi-time outcome of taking an action: ``P``, next state id, reward, duration."""

    probability: float
    next_state: int
    reward: float
    k: int


# --------------------------------------------------------------------------- domains


@dataclass(frozen=True)
class ClassSpec:
    """An object class: its attributes (name -> type name) and whether it lives in the state.

    Static classes (Taxi's depots, Cleanup's rooms) belong to the task, not to the state.
    An attribute type is ``int``, ``bool``, ``str`` or the name of another class whose
    objects the attribute names (e.g. a passenger's goal names a depot).
    """

    name: str
    attributes: Mapping[str, str]
    static: bool = False
    doc: str = ""


@dataclass(frozen=True)
class PrimitiveSpec:
    """A primitive action schema: its name and the classes of its object parameters."""

    name: str
    params: tuple[str, ...] = ()
    doc: str = ""


@dataclass(frozen=True)
class HelperSpec:
    """A function a domain lends to hierarchy expressions; ``params`` name its arguments.

    ``returns`` and each of ``param_types`` is a type as attributes have them (``int``,
    ``bool``, ``str``, ``float``, ``any``, ``tuple``) or an object class name.  With
    ``param_types`` (one per parameter) ``palm validate`` refuses an argument of the wrong
    type, and ``palm check`` can call the helper to check what it returns; empty means
    untyped (any argument accepted).
    """

    name: str
    params: tuple[str, ...]
    doc: str = ""
    returns: str = "any"
    param_types: tuple[str, ...] = ()


@runtime_checkable
class Task(Protocol):
    """One MDP of a domain.  Pure: stepping takes the state and a random generator.

    This is what every task must have; a task with only these members is a simulator.
    Optional capabilities, which the core asks for with ``isinstance`` and refuses cleanly
    without: a failure test (:class:`HasFailure`), exact transitions
    (:class:`HasTransitions`), a start distribution (:class:`HasStartDistribution`), a fresh
    start per episode (:class:`SamplesStarts`), drawing a state as a picture
    (:class:`RendersRGB`).
    """

    domain: str
    layout: StateLayout
    #: static objects: class -> object name -> attribute -> value
    static_objects: Mapping[str, Mapping[str, Mapping[str, Any]]]
    #: the per-episode cap on primitive steps
    step_cap: int

    def initial_state(self) -> State: ...

    def actions(self, state: State) -> Sequence[Action]:
        """Every primitive action the agent may take in ``state``."""
        ...

    def step(
        self, state: State, action: Action, rng: np.random.Generator
    ) -> tuple[State, float, bool]:
        """Sample ``(next state, reward, terminal)``."""
        ...

    def is_terminal(self, state: State) -> bool: ...

    def render(self, state: State) -> str: ...

    def helper(self, name: str) -> Callable[..., Any]:
        """The helper ``name`` bound to this task, called as ``f(state, *args)``."""
        ...


@runtime_checkable
class HasFailure(Protocol):
    """An optional capability of a :class:`Task`: some terminal states are failures.

    Probed by :func:`reached_goal` (so by the episode loop, whose ``reached_goal`` column
    it decides), by the demonstrations recorder and by Phase 1's goal labels.  A task
    without it has no failures: every terminal state is its goal.
    """

    def is_failure(self, state: State) -> bool: ...


@runtime_checkable
class HasTransitions(Protocol):
    """An optional capability of a :class:`Task`: its exact transition distribution.

    A task without it is a simulator only (``step`` alone).  Probed by ``palm optimum``,
    by given models (``given_models``, :mod:`palm_framework.transfer.given`), by Phase 1's
    ``models: exact`` and by the report's optimum; each refuses a task without it by name.
    """

    def transitions(self, state: State, action: Action) -> Sequence[tuple[float, State, float]]:
        """The exact distribution ``[(probability, next state, reward), ...]``."""
        ...


@runtime_checkable
class HasStartDistribution(Protocol):
    """An optional capability of a :class:`Task`: the distribution its episodes start from.

    For exact analyses that weigh start states (an optimum over starts); a task without it
    starts from ``initial_state()`` alone.
    """

    def start_distribution(self) -> Sequence[tuple[float, State]]:
        """``[(probability, state), ...]``, probabilities summing to 1."""
        ...


@runtime_checkable
class SamplesStarts(Protocol):
    """An optional capability of a :class:`Task`: a fresh start state each episode.

    Probed by the runner when an experiment asks for sampled starts; the draw comes from
    the generator it is given, so it is reproducible under the experiment's seed.
    """

    def sample_start(self, rng: np.random.Generator) -> State: ...


def reached_goal(task: Task, state: State) -> bool:
    """Whether ``state`` is the task's own goal: terminal, and not a failure
    (:class:`HasFailure`)."""
    if not task.is_terminal(state):
        return False
    return not (isinstance(task, HasFailure) and task.is_failure(state))


@runtime_checkable
class RendersRGB(Protocol):
    """An optional capability of a :class:`Task`: it can draw a state as a picture.

    Not part of the :class:`Task` contract: a task may be text-only.  Commands that need
    pictures (``palm play --out``, the episodes of ``palm report``) ask for it with
    ``isinstance(task, RendersRGB)`` and refuse cleanly without it; a Gymnasium wrapper can
    serve ``render_mode="rgb_array"`` from it.  The built-in Taxi and Cleanup tasks have it.
    """

    def render_rgb(self, state: State) -> np.ndarray:
        """The state as a ``height x width x 3`` ``uint8`` array; the same size for every
        state of the task, so frames stack into an animation."""
        ...


@runtime_checkable
class EstimatesStates(Protocol):
    """An optional capability of a :class:`Domain`: how many ground states a task drawn with
    some options has, at most, computed from the options alone.

    Commands that enumerate states (``palm optimum``) ask for it with
    ``isinstance(domain, EstimatesStates)`` and refuse past ``--max-states`` before building
    anything (:mod:`palm_framework.limits`).  The built-in Taxi and Cleanup domains have it.
    """

    def estimated_states(self, options: BaseModel) -> float: ...


@runtime_checkable
class ChecksStepCap(Protocol):
    """An optional capability of a :class:`Domain` whose tasks cannot play an episode past a
    limit of their own (a Gymnasium env's TimeLimit: :mod:`palm_framework.gym`), so that an
    agent's larger ``step_cap`` is refused when the experiment is checked, not met mid-run
    (``check_experiment`` asks for it)."""

    def step_cap_problem(self, options: BaseModel, step_cap: int) -> str | None:
        """Why ``step_cap`` cannot run on the tasks of ``options``, or None."""
        ...


@runtime_checkable
class DeclaresValues(Protocol):
    """An optional capability of a :class:`Domain`: every value each attribute can take in
    any task drawn with some options, in a fixed order.

    ``attribute_values(options)[cls][attr]`` covers the attributes of every class, static
    ones too (a sampled task may vary them: Cleanup's room colors).  A ``range`` declares an
    interval of integers; any other sequence lists the values (``(False, True)``, depot
    names).  The Gymnasium bridge (:mod:`palm_framework.envs`) builds its observation space
    from it; the built-in Taxi and Cleanup domains have it.
    """

    def attribute_values(self, options: BaseModel) -> Mapping[str, Mapping[str, Sequence[Any]]]: ...


@runtime_checkable
class Domain(Protocol):
    """A family of tasks: object classes, primitives, helpers, and a task sampler.

    Optional capabilities: estimating a task's size before building it
    (:class:`EstimatesStates`); declaring every value of every attribute
    (:class:`DeclaresValues`).
    """

    name: str
    Options: ClassVar[type[BaseModel]]
    classes: Mapping[str, ClassSpec]
    primitives: Mapping[str, PrimitiveSpec]
    helpers: Mapping[str, HelperSpec]

    def sample_task(self, options: BaseModel, rng: np.random.Generator) -> Task: ...


# --------------------------------------------------------------------------- models


@runtime_checkable
class LearnedModel(Protocol):
    """What a planner plans on: an SMDP over interned abstract states.

    ``version`` changes exactly when any transition, reward or applicability changes, so a
    planner may cache its plan per version.  Terminal states (goal or failure of the
    subtask) and the imagined state have value 0; their reward comes on the way in.
    """

    version: int
    gamma: float

    def actions(self, state: int) -> Sequence[int]: ...

    def outcomes(self, state: int, action: int) -> Sequence[Outcome]: ...

    def is_terminal(self, state: int) -> bool: ...

    def reward_bounds(self) -> tuple[float, float]:
        """The smallest and largest reward a transition can carry."""
        ...


class OutcomeArrays(NamedTuple):
    """The outcomes of some states' applicable actions, flattened in two CSR-style levels.

    For the ``i``-th state asked, its pairs (one per applicable action, in ``actions``
    order) are ``pair_start[i]:pair_start[i + 1]``; pair ``j`` is action ``action[j]`` and
    its outcomes are ``outcome_start[j]:outcome_start[j + 1]``, each a next state id (or
    ``IMAGINED``), a probability, a reward and a discount ``gamma**k`` (computed with
    :func:`discounts`, so that every path to the planner gives the same bits).  A terminal
    state, or one without actions, has no pairs.
    """

    pair_start: np.ndarray  # int64, one more than the states asked
    action: np.ndarray  # int64 per pair
    outcome_start: np.ndarray  # int64, one more than the pairs
    next_state: np.ndarray  # int64 per outcome
    probability: np.ndarray  # float64 per outcome
    reward: np.ndarray  # float64 per outcome
    discount: np.ndarray  # float64 per outcome: gamma**k


def discounts(gamma: float, k: np.ndarray) -> np.ndarray:
    """``gamma**k`` per outcome, the one way every model and planner computes it."""
    return np.power(float(gamma), np.asarray(k, dtype=np.float64))


@functools.lru_cache(maxsize=4096)
def discount(gamma: float, k: int) -> float:
    """``gamma**k`` for one outcome, as :func:`discounts` gives it (the same bits), for code
    that reads a few outcomes without arrays."""
    return float(discounts(gamma, np.array([k], dtype=np.float64))[0])


def flatten_outcomes(
    states: Sequence[int],
    applicable: Sequence[Sequence[int]],
    outcomes: Callable[[int, int], Sequence[Outcome]],
    gamma: float,
) -> OutcomeArrays:
    """The :class:`OutcomeArrays` of ``states``: per applicable action, in order, its
    ``outcomes(state, action)``.  The one way a model that keeps :class:`Outcome` tuples
    hands its rows over (R-MAX's and E3's)."""
    pair_start, outcome_start = [0], [0]
    acts: list[int] = []
    flat: list[Outcome] = []
    for s in states:
        for a in applicable[s]:  # no actions where the state ends the subtask
            flat.extend(outcomes(s, a))
            acts.append(a)
            outcome_start.append(len(flat))
        pair_start.append(len(acts))
    table = np.array(flat, dtype=np.float64).reshape(-1, 4)
    return OutcomeArrays(
        np.array(pair_start, dtype=np.int64),
        np.array(acts, dtype=np.int64),
        np.array(outcome_start, dtype=np.int64),
        table[:, 1].astype(np.int64),
        table[:, 0],
        table[:, 2],
        discounts(gamma, table[:, 3]),
    )


@runtime_checkable
class HasOutcomeArrays(Protocol):
    """An optional capability of a :class:`LearnedModel`: its rows as arrays.

    A planner that sweeps the model (value iteration) asks for it with ``isinstance`` and
    then reads the rows of many states in one call, with no Python object per outcome;
    without it, it reads ``actions``/``outcomes`` state by state.  R-MAX's and E3's models
    have it.
    """

    def outcome_arrays(self, states: Sequence[int]) -> OutcomeArrays: ...


@runtime_checkable
class HasChangeLog(Protocol):
    """An optional capability of a :class:`LearnedModel`: which states changed, and since when.

    ``change_mark()`` is an opaque mark of the model as it is now; ``changed_since(mark)``
    lists the states whose actions, ending or any action's outcomes changed after it (new
    states included; repeats allowed), or None when anything may have changed (the log was
    started afresh).  A planner keeps its flattened rows between versions and reads again
    only these states; without it, it compares every row it uses at each new version.
    R-MAX's and E3's models have it.
    """

    def change_mark(self) -> Any: ...

    def changed_since(self, mark: Any) -> Sequence[int] | None: ...


@runtime_checkable
class BoundsValues(Protocol):
    """An optional capability of a :class:`LearnedModel`: a bound on every value planned on it.

    ``value_bound()`` is an ``H >= 0`` such that every pair the model has had (since it was
    made) satisfies ``r + H * sum(P gamma**k over real successors) <= H``, ``r`` the pair's
    expected reward: then Bellman sweeps from values at most ``H`` never exceed it, whatever
    the model becomes.  A value-iteration planner uses it to see, without solving, that an
    action leading surely to the imagined state (R-MAX's unknown pairs, worth their reward)
    beats every other one (docs/performance.md).  It never decreases.  R-MAX's model has it.
    """

    def value_bound(self) -> float: ...


def pair_value_bound(outcomes: Sequence[Outcome], gamma: float) -> float:
    """The least ``H >= 0`` with ``r + H * sum(P gamma**k over real successors) <= H`` for
    one pair's outcomes (``inf`` where none exists): what :class:`BoundsValues` maxes over."""
    reward = sum(o.probability * o.reward for o in outcomes)
    if reward <= 0.0:
        return 0.0
    weight = sum(o.probability * gamma**o.k for o in outcomes if o.next_state != IMAGINED)
    return reward / (1.0 - weight) if weight < 1.0 else math.inf


@dataclass(frozen=True)
class PseudoRewards:
    """A subtask's pseudo-reward: on reaching its goal, its failure, and on any other step."""

    goal: float = 10.0
    failure: float = -10.0
    step: float = 0.0


@dataclass
class LearnerContext:
    """What a learner is built with for one (possibly shared) subtask model."""

    space: AbstractSpace
    gamma: float
    rewards: PseudoRewards
    rng: np.random.Generator
    label: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class ModelLearner(Protocol):
    """Learns one subtask's model from ``(s, a, s', r, k)`` and says what it knows (KWIK)."""

    Settings: ClassVar[type[BaseModel]]

    @property
    def model(self) -> LearnedModel: ...

    def update(self, state: int, action: int, next_state: int, reward: float, k: int) -> bool:
        """Record one transition; return whether the pair was already known before it."""
        ...

    def is_known(self, state: int, action: int) -> bool: ...


@runtime_checkable
class Planner(Protocol):
    """Chooses an action at an abstract state under a learned model."""

    Settings: ClassVar[type[BaseModel]]

    def plan(self, model: LearnedModel, state: int) -> int: ...


@runtime_checkable
class ExportsCounts(Protocol):
    """An optional capability of a :class:`ModelLearner`: its counts as plain data.

    Probed by :mod:`palm_framework.transfer.store` (saving models with ``--save-models``,
    carrying pretrained models; loading them with ``load_models`` / ``--load-models``,
    which refuse a learner without it by name).  The data's format is
    :mod:`palm_framework.learners.counts` (``format``, ``m``, ``vmax``, ``pairs``), which
    a model file's ``counts`` holds with state and action keys instead of ids.
    """

    def export_counts(self) -> CountsData: ...

    def load_counts(self, counts: Mapping[str, Any]) -> None:
        """Replace what was learned by ``counts``; ValueError if they do not fit."""
        ...


@runtime_checkable
class RecordsChoices(Protocol):
    """An optional capability of a :class:`Planner`: the child it last chose per state.

    Probed by :func:`palm_framework.transfer.store.export_model`, which writes each state's
    choice into a saved model file (so a loaded model breaks ties as the saved one did).
    """

    def choices(self, model: LearnedModel) -> Mapping[int, int]: ...


@runtime_checkable
class TakesPreferences(Protocol):
    """An optional capability of a :class:`Planner`: start from saved choices.

    Probed by :func:`palm_framework.transfer.store.install` with the choices a model file
    recorded (:class:`RecordsChoices`), state id -> action id.
    """

    def prefer(self, model: LearnedModel, choices: Mapping[int, int]) -> None: ...


# --------------------------------------------------------------------------- agents

#: Called after every primitive step with (subtask stack, action, new state, reward).
StepObserver = Callable[[list[str], Action, State, float], None]


@dataclass
class EpisodeResult:
    """The outcome of one episode: one row of episodes.csv."""

    steps: int
    reward: float
    seconds: float
    plan_seconds: float
    decisions: int
    reached_goal: bool


@dataclass
class AgentContext:
    """What an agent kind is built with for one trial (besides its checked settings)."""

    task: Task
    registry: Any
    #: the agent's own stream; spawn children for its planners, learners, exploration
    seed: np.random.SeedSequence
    #: the checked hierarchy (its overrides applied) of a kind that ``uses_hierarchy``
    hierarchy: Any = None
    #: builds a given model (``given_models``) of a grounded subtask, for a kind that
    #: ``keeps_models``: ``given(node, space, gamma, rewards) -> learner``; passed in by the
    #: runner, so agents do not import the exact analysis
    given: Callable[..., ModelLearner] | None = None


@runtime_checkable
class Agent(Protocol):
    """One agent on one task; what it learned persists across its episodes.

    Every agent must set ``task`` (the task it acts on), ``step_cap`` (its per-episode cap
    on primitive steps) and ``on_step`` (a :data:`StepObserver` or None, which the episode
    loop calls after each step), and implement :meth:`play`.  The one episode loop
    (:func:`palm_framework.agent.episode.run_episode`) draws the start, calls ``play``
    unless the start is terminal, and writes the :class:`EpisodeResult`; ``play`` takes
    primitive steps only through the :class:`~palm_framework.agent.episode.Episode` it is
    given, so steps, rewards, decisions and the cap are counted alike for every kind.

    Optional capabilities: subtask models that can be saved, loaded, inspected
    (:class:`HasSubtaskModels`); learning that can be frozen for evaluation episodes
    (:class:`FreezesLearning`).
    """

    task: Task
    step_cap: int
    on_step: StepObserver | None

    def play(self, state: State, episode: Any) -> State:
        """Act from the non-terminal ``state`` until the task ends or ``episode.capped``;
        return the last state."""
        ...


@runtime_checkable
class FreezesLearning(Protocol):
    """An optional capability of an :class:`Agent`: learning can be switched off.

    Probed by the runner for an experiment's ``"evaluate"`` episodes, which a copy of the
    agent plays with ``learning`` set to False (greedy, no model or value updated; see
    :mod:`palm_framework.experiments.evaluation`).  An agent without it cannot be evaluated,
    and the run says so by name.  PALM, Q-learning and R-MAXQ have it.
    """

    learning: bool


@runtime_checkable
class HasSubtaskModels(Protocol):
    """An optional capability of an :class:`Agent`: one learned model per (shared)
    subtask, as PALM keeps them.

    Probed by the runner (``--save-models``, ``load_models``, ``pretrain``), by
    :mod:`palm_framework.transfer.store` and by ``palm inspect``; a kind whose agents have
    it says so with ``keeps_models = True`` (:class:`AgentKind`).
    """

    hierarchy: Any
    models: dict[Any, Any]

    def make_model(self, spec: Any, key: Any, label: str) -> Any:
        """A fresh, empty model of lifted subtask ``spec`` (to load a saved one into)."""
        ...


@runtime_checkable
class AgentKind(Protocol):
    """What the core needs of an agent kind: the class a plugin registers with
    ``register_agents``.  Checked when it is registered.

    ``Settings`` is the pydantic model of the kind's whole entry in an experiment's
    ``agents``: it extends :class:`~palm_framework.agent.spec.AgentSpec`, or
    :class:`~palm_framework.agent.spec.HierarchyAgentSpec` when ``uses_hierarchy``, or
    :class:`~palm_framework.agent.spec.ModelAgentSpec` when ``keeps_models`` (its agents
    then have :class:`HasSubtaskModels`).  :meth:`build` makes an :class:`Agent` for one
    trial.  Optional: ``check_settings(settings, hierarchy) -> settings``, a classmethod
    completing or refusing settings against the hierarchy at load time (a ValueError
    ``"params.gamma: message"`` names the field).
    """

    Settings: ClassVar[type[BaseModel]]
    uses_hierarchy: ClassVar[bool]
    keeps_models: ClassVar[bool]

    @classmethod
    def build(cls, settings: Any, context: AgentContext) -> Agent: ...


@runtime_checkable
class ChecksSettings(Protocol):
    """An optional capability of an :class:`AgentKind`: its settings checked against the
    agent's hierarchy when the experiment file is loaded (R-MAXQ fills its defaults from
    the root's learner and refuses gamma 1).  Probed by
    :mod:`palm_framework.experiments.config`."""

    @classmethod
    def check_settings(cls, settings: Any, hierarchy: Any) -> Any:
        """The settings to run with; ValueError ``"params.gamma: message"`` (the field's
        path in the entry, a colon, what is wrong) to refuse them."""
        ...


#: How plugins build planners and learners: ``Cls(settings, rng)`` and ``Cls(settings, ctx)``.
PlannerFactory = Callable[[BaseModel, np.random.Generator], Planner]
LearnerFactory = Callable[[BaseModel, LearnerContext], ModelLearner]
