"""A PALM domain made from a Gymnasium id: ``"domain": "gym:Taxi-v4"`` in an experiment.

The domain's options are the keyword arguments of ``gymnasium.make`` (checked by making the
env once), so ``"options": {"is_rainy": true}`` makes rainy Taxi.  A task is one made env:

- **a sample-only simulator**: :meth:`GymTask.step` steps the env; the runner's generator
  for the agent's environment becomes the env's ``np_random``, so every outcome flows from
  the trial's seed, and two agents of one trial see independent but reproducible draws;
- **its start** is ``env.reset(seed=...)`` with a seed drawn from the trial's generator:
  the same start every episode of a trial unless the experiment asks for ``"starts":
  "sample"``, which resets with a fresh seed each episode (:meth:`GymTask.sample_start`);
- **truncation** is the task's step cap: Gymnasium's ``TimeLimit`` (``max_episode_steps``)
  becomes ``step_cap``, so PALM ends the episode as capped on the step the env truncates
  it; an agent's own ``step_cap`` above the TimeLimit is refused when the experiment is
  checked (:func:`step_cap_refusal`), since a toy-text task, stepped past a truncation,
  starts a new env episode (for probes), and a simulator refuses the step;
- **goal and failure**: ``terminated`` is a property of the adapter's states (Taxi:
  delivered; FrozenLake: a hole or the goal, the hole a failure).  Which terminations are
  goals is the hierarchy's to say, in its root's goal and failure expressions.

Where the adapter maps states to the env's table (the toy-text ``P``) the task also
steps from any state and offers the exact model (``transitions``, ``start_distribution``),
for ``palm optimum`` and exact yardsticks; PALM itself only ever samples.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, PrivateAttr, model_validator

from palm_framework.errors import RunError
from palm_framework.gym.adapters import Adapter, GenericAdapter, transition_table
from palm_framework.protocols import ClassSpec, HelperSpec, PrimitiveSpec
from palm_framework.state import Action, State
from palm_framework.util.suggest import closest

if TYPE_CHECKING:
    from palm_framework.plugins import DomainFactory

PREFIX = "gym:"
#: When the env has no TimeLimit, the per-episode cap on primitive steps.
DEFAULT_STEP_CAP = 100000


class GymUnavailable(LookupError):
    """``gym:<id>`` cannot be had: Gymnasium is missing or knows no such id."""


def _gymnasium() -> Any:
    try:
        import gymnasium
    except ImportError:
        raise GymUnavailable(
            "a 'gym:' domain needs Gymnasium: pip install 'palm-framework[gym]'"
        ) from None
    return gymnasium


def adapter_for(env: Any) -> type[Adapter]:
    """The adapter of a made env: a toy-text one by the env's entry point, else generic."""
    from palm_framework.gym.toy_text import TOY_TEXT

    entry = getattr(env.spec, "entry_point", None)
    if isinstance(entry, str) and entry in TOY_TEXT:
        return TOY_TEXT[entry]
    cls = type(env.unwrapped)
    return TOY_TEXT.get(f"{cls.__module__}:{cls.__qualname__}", GenericAdapter)


def time_limit(env: Any) -> int | None:
    """The made env's ``TimeLimit`` (``max_episode_steps``), or None if it has none."""
    steps = env.spec.max_episode_steps if env.spec is not None else None
    return None if steps is None else int(steps)


def step_cap_refusal(domain: str, step_cap: int, limit: int | None) -> str | None:
    """Why an agent's per-episode ``step_cap`` cannot run on an env whose TimeLimit is
    ``limit``, or None if it can.

    The env truncates its episode at the TimeLimit.  A task that can be restored (the
    toy-text envs) starts a new env episode on a step past it, as the exact-model probes
    need, so a larger cap would silently play on into another episode; a simulator
    refuses the step mid-run.  Either way it must be refused before anything runs.
    """
    if limit is None or step_cap <= limit:
        return None
    return (
        f"step_cap {step_cap} is more than {domain}'s TimeLimit of {limit} steps, where the "
        "env ends its episode (a step past it would begin a new one); lower the step_cap to "
        f"at most {limit}, or raise the option max_episode_steps to at least {step_cap}"
    )


# --------------------------------------------------------------------------- the task


class GymTask:
    """One made env as a PALM task (a simulator; see the module's docstring)."""

    def __init__(
        self, domain: str, env: Any, adapter: Adapter, start_seed: int, step_cap: int
    ) -> None:
        self.domain = domain
        self.env = env
        self.adapter = adapter
        self.layout = adapter.layout
        self.static_objects = adapter.static_objects
        self.step_cap = step_cap
        self._unwrapped = env.unwrapped
        self._start_seed = start_seed
        self._rng: np.random.Generator | None = None
        self._current: State | None = None
        self._truncated = False
        self._steps = 0
        self._initial = self._reset(start_seed)
        #: whether the env can be put in any state (a table env): else it steps only onward
        self._restores = adapter.index(self._initial) is not None
        if hasattr(adapter, "is_failure"):
            self.is_failure = adapter.is_failure

    def __repr__(self) -> str:
        return f"GymTask({self.env.spec.id if self.env.spec else self.env!r})"

    def _reset(self, seed: int) -> State:
        observation, _ = self.env.reset(seed=seed)
        # reset re-seeded the env's generator: the next step hands it the agent's stream
        self._rng = None
        self._truncated = False
        self._steps = 0
        self._current = self.adapter.observe(observation, False)
        return self._current

    def initial_state(self) -> State:
        """The trial's start: the env reset with the trial's start seed (the same state each
        episode)."""
        return self._reset(self._start_seed)

    def sample_start(self, rng: np.random.Generator) -> State:
        """A fresh start: the env reset with a seed drawn from ``rng``."""
        return self._reset(int(rng.integers(2**63 - 1)))

    def actions(self, state: State) -> Sequence[Action]:
        return self.adapter.actions(state)

    def step(
        self, state: State, action: Action, rng: np.random.Generator
    ) -> tuple[State, float, bool]:
        """Step the env from ``state`` (its current state, or any state where the adapter
        maps states to the env's table), drawing from ``rng``."""
        moved = state is not self._current and state != self._current
        if self._restores and (moved or self._truncated):
            # A step from elsewhere, or past a truncation (a checker's or Phase 1's probe),
            # begins a new episode of the env, so its TimeLimit counts from here: reset with
            # a fixed seed (the next step hands the env the agent's stream again), then
            # restore the state.
            self._reset(0)
            self._unwrapped.s = self.adapter.index(state)
            self._current = state
        elif moved:
            raise RunError(
                f"{self.domain} is a simulator: it steps only from its current state, "
                f"not from {self.adapter.render(state)!r}"
            )
        if self._truncated:
            raise RunError(
                f"{self.domain} truncated the episode at step {self._steps} (its TimeLimit), "
                f"but the agent's step cap is larger; set the agent's step_cap to at most "
                f"{self._steps}, or the option max_episode_steps"
            )
        if rng is not self._rng:
            self._unwrapped.np_random = rng
            self._rng = rng
        observation, reward, terminated, truncated, _ = self.env.step(
            self.adapter.env_action(action)
        )
        self._steps += 1
        nxt = self.adapter.observe(observation, terminated)
        if bool(terminated) != self.adapter.is_terminal(nxt):
            raise RunError(
                f"{self.domain}: the env says terminated={bool(terminated)} but the adapter "
                f"{type(self.adapter).__name__} says {not terminated} for "
                f"{self.adapter.render(nxt)!r}; the adapter does not fit this env"
            )
        self._truncated = bool(truncated) and not terminated
        self._current = nxt
        return nxt, float(reward), bool(terminated)

    def is_terminal(self, state: State) -> bool:
        return self.adapter.is_terminal(state)

    def render(self, state: State) -> str:
        return self.adapter.render(state)

    def helper(self, name: str) -> Callable[..., Any]:
        return self.adapter.helper(name)


class ModelGymTask(GymTask):
    """A :class:`GymTask` whose env's ``P`` table is its whole dynamics: it also offers the
    exact model (``transitions``) and the start distribution."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        table = transition_table(self.env)
        assert table is not None, "made only for an env with a P table (see sample_task)"
        self._table = table

    def transitions(self, state: State, action: Action) -> list[tuple[float, State, float]]:
        """``P[s][a]`` with outcomes of the same next state and reward merged."""
        merged: dict[tuple[State, float], float] = {}
        index = self.adapter.index(state)
        assert index is not None  # an adapter with an exact model indexes the env's states
        for p, nxt, reward, terminated in self._table[index][self.adapter.env_action(action)]:
            key = (self.adapter.state_of(int(nxt), bool(terminated)), float(reward))
            merged[key] = merged.get(key, 0.0) + float(p)
        return [(p, s, r) for (s, r), p in merged.items() if p > 0.0]

    def start_distribution(self) -> list[tuple[float, State]]:
        """Gymnasium's ``initial_state_distrib``: every start with its probability."""
        dist = np.asarray(self._unwrapped.initial_state_distrib, dtype=float)
        state_of = self.adapter.state_of
        return [(float(dist[s]), state_of(int(s), False)) for s in np.flatnonzero(dist)]


# --------------------------------------------------------------------------- the domain


def _known_kwargs(gymnasium: Any, env_id: str) -> set[str] | None:
    """The keyword arguments the env's constructor takes, or None if it takes any."""
    spec = gymnasium.spec(env_id)
    entry = spec.entry_point
    try:
        if isinstance(entry, str):
            module, _, name = entry.partition(":")
            target = getattr(__import__(module, fromlist=[name]), name)
        else:
            target = entry
        params = inspect.signature(target).parameters.values()
    except (ImportError, AttributeError, TypeError, ValueError):
        return None
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return None
    return {p.name for p in params} - {"self", "render_mode"}


#: Options that go to ``gymnasium.make`` itself rather than to the env's constructor.
MAKE_OPTIONS = ("max_episode_steps",)


def make_domain(
    env_id: str, *, adapter: type[Adapter] | None = None, name: str | None = None
) -> DomainFactory:
    """A domain class for the Gymnasium env ``env_id`` (named ``gym:<id>`` unless ``name``
    is given); ``adapter`` overrides the one chosen by :func:`adapter_for`.

    A plugin can register it under its own name::

        register("my-env", make_domain("MyEnv-v0", adapter=MyAdapter))
    """
    gymnasium = _gymnasium()
    try:
        gymnasium.spec(env_id)
    except Exception:
        known = sorted(gymnasium.registry)
        guess = closest(env_id, known)
        hint = f"; did you mean 'gym:{guess}'?" if guess is not None else ""
        raise GymUnavailable(f"Gymnasium has no environment {env_id!r}{hint}") from None
    probe = gymnasium.make(env_id)
    chosen = adapter or adapter_for(probe)
    classes, primitives, helpers = chosen.vocabulary(probe)
    probe.close()
    accepted = _known_kwargs(gymnasium, env_id)
    domain_name = name or f"{PREFIX}{env_id}"

    class GymOptions(BaseModel):
        """Keyword arguments of ``gymnasium.make`` (checked by making the env)."""

        model_config = ConfigDict(extra="allow")
        #: the TimeLimit of the env these options make (measured when they are checked)
        _time_limit: int | None = PrivateAttr(None)

        @model_validator(mode="after")
        def _makes(self) -> GymOptions:
            kwargs = dict(self.model_extra or {})
            if accepted is not None:
                unknown = sorted(set(kwargs) - accepted - set(MAKE_OPTIONS))
                if unknown:
                    allowed = ", ".join(sorted([*accepted, *MAKE_OPTIONS]))
                    raise ValueError(
                        f"{env_id} takes no option {', '.join(map(repr, unknown))}; "
                        f"its options: {allowed}"
                    )
            try:
                env = gymnasium.make(env_id, **kwargs)
            except Exception as err:
                raise ValueError(f"gymnasium.make({env_id!r}, ...) failed: {err}") from None
            self._time_limit = time_limit(env)
            env.close()
            return self

    class GymDomain:
        """Tasks of one Gymnasium env (see :mod:`palm_framework.gym.domain`)."""

        Options: ClassVar[type[BaseModel]] = GymOptions

        def __init__(self) -> None:
            self.name = domain_name
            self.env_id = env_id
            self.adapter = chosen
            self.classes: Mapping[str, ClassSpec] = dict(classes)
            self.primitives: Mapping[str, PrimitiveSpec] = dict(primitives)
            self.helpers: Mapping[str, HelperSpec] = dict(helpers)

        def step_cap_problem(self, options: BaseModel, step_cap: int) -> str | None:
            """Why an agent's ``step_cap`` cannot run on these options' env (above its
            TimeLimit), or None; asked when an experiment is checked."""
            if not isinstance(options, GymOptions):
                options = GymOptions.model_validate(options)
            return step_cap_refusal(domain_name, step_cap, options._time_limit)

        def make_env(self, options: BaseModel) -> Any:
            """The env these options make."""
            return gymnasium.make(env_id, **dict(options.model_extra or {}))

        def sample_task(self, options: BaseModel, rng: np.random.Generator) -> GymTask:
            """A made env; its start seed is drawn from ``rng`` (the trial's generator)."""
            if not isinstance(options, GymOptions):
                options = GymOptions.model_validate(options)
            env = self.make_env(options)
            translate = chosen(env)
            cap = time_limit(env)
            cls = (
                ModelGymTask
                if translate.has_exact_model() and transition_table(env) is not None
                else GymTask
            )
            seed = int(rng.integers(2**63 - 1))
            return cls(domain_name, env, translate, seed, int(cap or DEFAULT_STEP_CAP))

    GymDomain.__qualname__ = GymDomain.__name__ = f"GymDomain[{env_id}]"
    GymOptions.__qualname__ = GymOptions.__name__ = f"GymOptions[{env_id}]"
    return GymDomain


@functools.cache
def domain_class(env_id: str) -> DomainFactory:
    """The domain class of ``gym:<env_id>``, made once per process; a LookupError
    (:class:`GymUnavailable`) says why when there is none."""
    try:
        return make_domain(env_id)
    except ValueError as err:  # no adapter fits the env's spaces
        raise GymUnavailable(f"gym:{env_id}: {err}") from None
