"""Immutable object-oriented states with a shared layout.

A ground state is a flat tuple of attribute values; a :class:`StateLayout`, shared by every
state of one task, says which object and attribute each position holds.  Hashing and
comparing a state therefore costs one tuple operation, and compiled hierarchy expressions
read attributes by constant index.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any, NamedTuple


class Action(NamedTuple):
    """A grounded primitive action such as ``pickup(p0)``."""

    name: str
    args: tuple[Any, ...] = ()

    def __str__(self) -> str:
        if not self.args:
            return self.name
        return f"{self.name}({', '.join(str(a) for a in self.args)})"


class StateLayout:
    """Which object and attribute each slot of a state's value tuple holds.

    ``objects`` maps a class name to its object names in order; ``attributes`` maps a class
    name to its attribute names.  Objects of one class share the attribute order.
    """

    __slots__ = ("_index", "attributes", "object_class", "objects", "size")

    def __init__(
        self,
        objects: Mapping[str, Sequence[str]],
        attributes: Mapping[str, Sequence[str]],
    ) -> None:
        self.objects: dict[str, tuple[str, ...]] = {c: tuple(o) for c, o in objects.items()}
        self.attributes: dict[str, tuple[str, ...]] = {c: tuple(a) for c, a in attributes.items()}
        self.object_class: dict[str, str] = {}
        self._index: dict[tuple[str, str], int] = {}
        slot = 0
        for cls, names in self.objects.items():
            for name in names:
                if name in self.object_class:
                    raise ValueError(f"object name {name!r} is used twice")
                self.object_class[name] = cls
                for attr in self.attributes[cls]:
                    self._index[(name, attr)] = slot
                    slot += 1
        self.size = slot

    def index(self, obj: str, attr: str) -> int:
        """The slot of ``obj.attr``; KeyError names both when there is none."""
        try:
            return self._index[(obj, attr)]
        except KeyError:
            raise KeyError(f"{obj}.{attr}") from None

    def make(self, values: Mapping[str, Mapping[str, Any]]) -> State:
        """Build a state from ``{object: {attribute: value}}``, every slot given."""
        flat: list[Any] = [None] * self.size
        for obj, attrs in values.items():
            for attr, value in attrs.items():
                flat[self.index(obj, attr)] = value
        missing = [k for k, i in self._index.items() if flat[i] is None]
        if missing:
            raise ValueError(f"no value for {', '.join(f'{o}.{a}' for o, a in missing)}")
        return State(self, tuple(flat))


class State:
    """An immutable ground state: a layout and a tuple of values, hash cached."""

    __slots__ = ("_hash", "layout", "values")

    def __init__(self, layout: StateLayout, values: tuple[Any, ...]) -> None:
        self.layout = layout
        self.values = values
        self._hash = hash(values)

    def get(self, obj: str, attr: str) -> Any:
        return self.values[self.layout.index(obj, attr)]

    def replace(self, changes: Iterable[tuple[str, str, Any]]) -> State:
        """A new state with ``(object, attribute, value)`` changes applied."""
        flat = list(self.values)
        for obj, attr, value in changes:
            flat[self.layout.index(obj, attr)] = value
        return State(self.layout, tuple(flat))

    def as_dict(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for cls, names in self.layout.objects.items():
            for name in names:
                out[name] = {a: self.get(name, a) for a in self.layout.attributes[cls]}
        return out

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other: object) -> bool:
        return isinstance(other, State) and self.values == other.values

    def __repr__(self) -> str:
        return f"State({self.as_dict()})"
