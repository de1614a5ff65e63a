"""Adapters: how a Gymnasium environment's observations and actions look to a hierarchy.

A hierarchy speaks of objects, attributes, primitive names and helpers; a Gymnasium env
speaks of observations and actions in its spaces.  An :class:`Adapter` translates between
the two for one made env: it declares the classes, primitives and helpers a hierarchy may
use, turns each observation into a PALM :class:`~palm_framework.state.State` and each
primitive into an env action, and says which states end an episode.

:class:`GenericAdapter` serves any env with a ``Discrete`` or ``MultiDiscrete`` observation
space and a ``Discrete`` action space: one object ``obs`` whose attributes are the
observation's components plus ``terminated`` (True only in a state reached by a step that
ended the episode), and primitives ``a0``, ``a1``, ...  The object-oriented adapters of the
toy-text envs are in :mod:`palm_framework.gym.toy_text`.  ``docs/gymnasium.md`` shows how to
write one for another env.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import numpy as np

from palm_framework.protocols import ClassSpec, HelperSpec, PrimitiveSpec
from palm_framework.state import Action, State, StateLayout


class Adapter:
    """The translation between one made env and PALM's states and actions.

    A subclass sets ``classes``, ``primitives`` and ``helpers`` (or overrides
    :meth:`vocabulary` when they depend on the env's spaces), builds ``layout`` and
    ``static_objects`` in ``__init__``, and implements :meth:`observe`, :meth:`env_action`
    and :meth:`is_terminal`.  The rest has defaults.

    Optional, for envs whose dynamics are a table (the toy-text envs' ``P``): :meth:`index`
    and :meth:`state_of` map states to the env's discrete states and back, which lets the
    task step from any state and offer its exact transitions (``palm optimum``).
    """

    classes: ClassVar[Mapping[str, ClassSpec]] = {}
    primitives: ClassVar[Mapping[str, PrimitiveSpec]] = {}
    helpers: ClassVar[Mapping[str, HelperSpec]] = {}

    layout: StateLayout
    static_objects: Mapping[str, Mapping[str, Mapping[str, Any]]] = {}

    def __init__(self, env: Any) -> None:
        self.env = env
        self.unwrapped = env.unwrapped

    @classmethod
    def vocabulary(
        cls, env: Any
    ) -> tuple[Mapping[str, ClassSpec], Mapping[str, PrimitiveSpec], Mapping[str, HelperSpec]]:
        """The classes, primitives and helpers of the domain, from an env made with the
        default options."""
        return cls.classes, cls.primitives, cls.helpers

    # ---------------------------------------------------------------- translation

    def observe(self, observation: Any, terminated: bool) -> State:
        """The state an observation stands for; ``terminated`` is the step's flag."""
        raise NotImplementedError

    def env_action(self, action: Action) -> Any:
        """The env action of a grounded primitive."""
        raise NotImplementedError

    def actions(self, state: State) -> Sequence[Action]:
        """Every primitive the agent may take in ``state`` (default: all, unparameterised
        ones in declaration order)."""
        return self._all_actions

    @property
    def _all_actions(self) -> tuple[Action, ...]:
        found = getattr(self, "_actions_cache", None)
        if found is None:
            found = tuple(Action(name) for name in self.primitives)
            self._actions_cache = found
        return found

    def is_terminal(self, state: State) -> bool:
        """Whether ``state`` ends the episode (Gymnasium's ``terminated``)."""
        raise NotImplementedError

    def render(self, state: State) -> str:
        return ", ".join(f"{o}.{a}={v}" for o, attrs in state.as_dict().items() for a, v in
                         attrs.items())  # fmt: skip

    def helper(self, name: str) -> Callable[..., Any]:
        """The helper ``name``, called as ``f(state, *args)``."""
        raise KeyError(f"{type(self).__name__} has no helper {name!r}")

    # ---------------------------------------------------------------- exact model

    def index(self, state: State) -> int | None:
        """The env's discrete state for ``state``, or None without a table (default)."""
        return None

    def state_of(self, index: int, terminated: bool) -> State:
        """The state of the env's discrete state ``index`` (with a table)."""
        return self.observe(index, terminated)

    def has_exact_model(self) -> bool:
        """Whether the env's ``P`` table is its whole dynamics (no hidden state)."""
        return False


def transition_table(env: Any) -> Mapping[int, Mapping[int, Sequence[tuple]]] | None:
    """The toy-text ``P`` table of ``env`` (``P[s][a] = [(p, s', r, terminated)]``), if any."""
    table = getattr(env.unwrapped, "P", None)
    return table if isinstance(table, dict) else None


class GenericAdapter(Adapter):
    """Any env with a ``Discrete`` or ``MultiDiscrete`` observation and ``Discrete`` action
    space: object ``obs`` with ``value`` (or ``v0``, ``v1``, ... for ``MultiDiscrete``) and
    ``terminated``; primitives ``a<k>`` for each action ``k``.

    Gymnasium's ``terminated`` does not say whether the episode was won or lost: the
    hierarchy says it, e.g. ``"goal": "obs.terminated and obs.value == 15"``.
    """

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self._names = _observation_names(env.observation_space)
        self.layout = StateLayout({"obs": ["obs"]}, {"obs": (*self._names, "terminated")})
        _, primitives, _ = self.vocabulary(env)
        self._actions = tuple(Action(name) for name in primitives)
        self._start = int(env.action_space.start)
        self._discrete = len(self._names) == 1 and self._names[0] == "value"
        self._cache: dict[tuple[Any, ...], State] = {}
        table = transition_table(env)
        self._table = table if self._discrete else None

    @classmethod
    def vocabulary(cls, env: Any):
        from gymnasium import spaces

        names = _observation_names(env.observation_space)
        if not isinstance(env.action_space, spaces.Discrete):
            raise ValueError(
                f"the generic adapter needs a Discrete action space, not {env.action_space}"
            )
        attributes = {name: "int" for name in names}
        classes = {
            "obs": ClassSpec(
                "obs",
                {**attributes, "terminated": "bool"},
                doc="The observation; terminated is True once a step has ended the episode.",
            )
        }
        start = int(env.action_space.start)
        primitives = {
            f"a{k}": PrimitiveSpec(f"a{k}", doc=f"Gymnasium action {k}.")
            for k in range(start, start + int(env.action_space.n))
        }
        return classes, primitives, {}

    def observe(self, observation: Any, terminated: bool) -> State:
        if self._discrete:
            key: tuple[Any, ...] = (int(observation), bool(terminated))
        else:
            key = (*(int(v) for v in np.asarray(observation).ravel()), bool(terminated))
        found = self._cache.get(key)
        if found is None:
            found = self._cache[key] = State(self.layout, key)
        return found

    def env_action(self, action: Action) -> Any:
        return int(action.name[1:])

    def actions(self, state: State) -> Sequence[Action]:
        return self._actions

    def is_terminal(self, state: State) -> bool:
        return bool(state.values[-1])

    def render(self, state: State) -> str:
        *values, terminated = state.values
        shown = ", ".join(f"{n}={v}" for n, v in zip(self._names, values, strict=True))
        return f"obs {shown}" + (" (terminated)" if terminated else "")

    def index(self, state: State) -> int | None:
        return int(state.values[0]) if self._table is not None else None

    def has_exact_model(self) -> bool:
        return self._table is not None


def _observation_names(space: Any) -> tuple[str, ...]:
    from gymnasium import spaces

    if isinstance(space, spaces.Discrete):
        return ("value",)
    if isinstance(space, spaces.MultiDiscrete):
        return tuple(f"v{i}" for i in range(int(np.prod(space.shape))))
    raise ValueError(
        f"the generic adapter needs a Discrete or MultiDiscrete observation space, not {space}; "
        "write an adapter for this env (docs/gymnasium.md)"
    )
