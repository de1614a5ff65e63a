"""Observations of PALM states as Gymnasium spaces, built from a domain's declared values.

Every attribute becomes one discrete component.  An attribute declared as a ``range`` is
observed as its value (``MultiDiscrete``'s ``start`` is the range's start), so ``taxi.x`` reads
the same in the observation as in the state; any other declared sequence is observed as the
index of the value in it (``False``/``True`` as 0/1, a depot name as its position in the
declared list).  The components come in the state's own slot order, then the static objects'
attributes (class by class, object by object), so a vector observation ``obs[:n]`` is the
state with ``n = layout.size``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from palm_framework.protocols import DeclaresValues, Domain, Task
from palm_framework.state import State

#: States whose codes are remembered at most (then the memo starts again).
MEMO_LIMIT = 100_000

#: What the ``observation`` argument of :class:`~palm_framework.envs.PalmEnv` accepts.
OBSERVATION_KINDS = ("multidiscrete", "dict")


@dataclass(frozen=True)
class Component:
    """One observed attribute: which object and attribute, and how its values are coded."""

    obj: str
    attr: str
    #: the declared values, in order
    values: Sequence[Any]
    #: the first integer of a ``range`` (observed as the value itself), or None (an index)
    start: int | None
    #: value -> code, for the declared values that are not a range
    codes: Mapping[Any, int]

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def low(self) -> int:
        return 0 if self.start is None else self.start

    def encode(self, value: Any) -> int:
        if self.start is not None:
            if isinstance(value, int | np.integer) and self.start <= value < self.start + self.n:
                return int(value)
        else:
            code = self.codes.get(value)
            if code is not None:
                return code
        raise ValueError(
            f"{self.obj}.{self.attr} = {value!r} is not among the domain's declared values "
            f"({_shown(self.values)}); its attribute_values() must cover every value"
        )

    def decode(self, code: int) -> Any:
        return int(code) if self.start is not None else self.values[int(code)]


def _shown(values: Sequence[Any]) -> str:
    if isinstance(values, range):
        return f"{values.start}..{values.stop - 1}"
    return ", ".join(repr(v) for v in values)


def _component(obj: str, attr: str, values: Sequence[Any], domain: str) -> Component:
    where = f"domain {domain!r}: {obj}.{attr}"
    if len(values) == 0:
        raise ValueError(f"{where} declares no values")
    if isinstance(values, range):
        if values.step != 1:
            raise ValueError(f"{where} declares a range with step {values.step}; use step 1")
        return Component(obj, attr, values, values.start, {})
    values = tuple(values)
    codes = {v: i for i, v in enumerate(values)}
    if len(codes) != len(values):
        raise ValueError(f"{where} declares a value twice ({_shown(values)})")
    return Component(obj, attr, values, None, codes)


def declared_values(domain: Domain, options: Any) -> Mapping[str, Mapping[str, Sequence[Any]]]:
    """The domain's :class:`~palm_framework.protocols.DeclaresValues`, or a clear error."""
    if not isinstance(domain, DeclaresValues):
        raise TypeError(
            f"domain {domain.name!r} does not declare its attributes' values, which a "
            "Gymnasium observation space needs: give it a method attribute_values(options) "
            "returning {class: {attribute: range or list of values}} "
            "(palm_framework.protocols.DeclaresValues)"
        )
    return domain.attribute_values(options)


class ObservationCodec:
    """Encodes the states (and static objects) of one domain's tasks as observations.

    Built from one task of the domain: its layout names the objects, and every task drawn
    with the same options must have the same objects (:meth:`check_task`).
    """

    def __init__(
        self,
        domain: Domain,
        options: Any,
        task: Task,
        *,
        kind: str = "multidiscrete",
        include_static: bool = True,
    ) -> None:
        if kind not in OBSERVATION_KINDS:
            raise ValueError(
                f"observation must be one of {', '.join(OBSERVATION_KINDS)}, got {kind!r}"
            )
        self.kind = kind
        self.include_static = include_static
        self.layout = task.layout
        values = declared_values(domain, options)

        def lookup(cls: str, obj: str, attr: str) -> Component:
            try:
                declared = values[cls][attr]
            except KeyError:
                raise ValueError(
                    f"domain {domain.name!r}: attribute_values() declares nothing for "
                    f"{cls}.{attr} (object {obj})"
                ) from None
            return _component(obj, attr, declared, domain.name)

        layout = task.layout
        self.state_components = [
            lookup(cls, obj, attr)
            for cls, names in layout.objects.items()
            for obj in names
            for attr in layout.attributes[cls]
        ]
        self.static_components = (
            [
                lookup(cls, obj, attr)
                for cls, objects in task.static_objects.items()
                for obj, attrs in objects.items()
                for attr in attrs
            ]
            if include_static
            else []
        )
        self.components = self.state_components + self.static_components
        self._static_shape = self._static_signature(task)
        clash = {c.obj for c in self.state_components} & {c.obj for c in self.static_components}
        if kind == "dict" and clash:
            raise ValueError(
                f"object {sorted(clash)[0]!r} is both in the state and static: a Dict "
                "observation keys objects by name (use observation='multidiscrete')"
            )
        self.space = self._space()
        self._memo: dict[State, tuple[int, ...]] = {}

    # ------------------------------------------------------------------ spaces

    def _space(self) -> spaces.Space[Any]:
        if self.kind == "multidiscrete":
            return spaces.MultiDiscrete(
                [c.n for c in self.components],
                dtype=np.int64,
                start=[c.low for c in self.components],
            )
        objects: dict[str, dict[str, spaces.Space[Any]]] = {}
        for c in self.components:
            objects.setdefault(c.obj, {})[c.attr] = spaces.Discrete(c.n, start=c.low)
        return spaces.Dict({obj: spaces.Dict(attrs) for obj, attrs in objects.items()})

    @property
    def names(self) -> list[str]:
        """``object.attribute`` of each component, in order (a vector observation's columns)."""
        return [f"{c.obj}.{c.attr}" for c in self.components]

    # ------------------------------------------------------------------ tasks

    @staticmethod
    def _static_signature(task: Task) -> list[tuple[str, str, tuple[str, ...]]]:
        return [
            (cls, obj, tuple(attrs))
            for cls, objects in task.static_objects.items()
            for obj, attrs in objects.items()
        ]

    def check_task(self, task: Task) -> None:
        """Refuse a task whose objects differ from those the space was built for."""
        same_state = (
            task.layout.objects == self.layout.objects
            and task.layout.attributes == self.layout.attributes
        )
        if not same_state or (
            self.include_static and self._static_signature(task) != self._static_shape
        ):
            raise ValueError(
                f"a task drawn from domain {task.domain!r} has other objects than the first "
                "one; a Gymnasium observation space needs the same objects in every task "
                "(fix the number of objects in the options)"
            )

    def static_codes(self, task: Task) -> list[int]:
        """The codes of ``task``'s static objects (fixed for the task, so computed once);
        none when the observation leaves them out."""
        if not self.include_static:
            return []
        flat = [
            value
            for objects in task.static_objects.values()
            for attrs in objects.values()
            for value in attrs.values()
        ]
        return [c.encode(v) for c, v in zip(self.static_components, flat, strict=True)]

    # ------------------------------------------------------------------ codes

    def state_codes(self, state: State) -> tuple[int, ...]:
        """The codes of ``state``'s attributes, remembered per state (a state is hashed once,
        and an episode revisits states: the memo makes a step's encoding one look-up)."""
        codes = self._memo.get(state)
        if codes is None:
            codes = tuple(
                c.encode(v) for c, v in zip(self.state_components, state.values, strict=True)
            )
            if len(self._memo) >= MEMO_LIMIT:
                self._memo.clear()
            self._memo[state] = codes
        return codes

    def encode(self, state: State, static: Sequence[int] = ()) -> Any:
        """The observation of ``state``, with ``static`` from :meth:`static_codes`."""
        codes = self.state_codes(state) + tuple(static)
        if self.kind == "multidiscrete":
            return np.array(codes, dtype=np.int64)
        out: dict[str, dict[str, np.int64]] = {}
        for c, code in zip(self.components, codes, strict=True):
            out.setdefault(c.obj, {})[c.attr] = np.int64(code)
        return out

    def decode(self, observation: Any) -> State:
        """The state an observation shows (static objects are the task's, not the state's)."""
        if self.kind == "multidiscrete":
            codes = [int(x) for x in np.asarray(observation)[: len(self.state_components)]]
        else:
            codes = [int(observation[c.obj][c.attr]) for c in self.state_components]
        values = tuple(c.decode(x) for c, x in zip(self.state_components, codes, strict=True))
        return State(self.layout, values)
