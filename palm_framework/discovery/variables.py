"""State variables of object-oriented states, ground and lifted.

A *ground variable* is ``(object, attribute)`` of a dynamic class (static classes belong to the
task, not to the state).  Action models speak of *lifted variables*, named relative to the
action: ``$0.in_taxi`` is an attribute of the action's first argument, ``taxi.x`` one of a
singleton class (one object in every task), ``passenger.x`` one of any other object of that
class.  Lifting is what lets a model learned from ``pickup(p0)`` in one demonstration speak of
``pickup(p3)`` in another.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from palm_framework.protocols import Domain
from palm_framework.state import Action, State, StateLayout

GroundVar = tuple[str, str]
"""``(object, attribute)``."""


@dataclass(frozen=True)
class Vocabulary:
    """What the learner knows of a domain beyond the states: attribute types and singletons.

    ``singletons`` are the dynamic classes with exactly one object in every demonstration
    and that no primitive takes as an argument (so a second one would make no sense to the
    actions: the taxi, not a passenger); they are named by their class in expressions
    (``taxi.x``), as the hierarchy language does.
    """

    domain: Domain
    singletons: frozenset[str]

    def attribute_type(self, cls: str, attr: str) -> str:
        return self.domain.classes[cls].attributes.get(attr, "any")

    def reference_class(self, cls: str, attr: str) -> str | None:
        """The class an attribute names (``passenger.goal`` -> ``depot``), or None."""
        kind = self.attribute_type(cls, attr)
        return kind if kind in self.domain.classes else None

    def is_static(self, cls: str) -> bool:
        spec = self.domain.classes.get(cls)
        return spec is not None and spec.static


def vocabulary_of(domain: Domain, layouts: Iterable[StateLayout]) -> Vocabulary:
    """The vocabulary of ``domain`` for demonstrations with these layouts."""
    counts: dict[str, set[int]] = {}
    for layout in layouts:
        for cls, names in layout.objects.items():
            counts.setdefault(cls, set()).add(len(names))
    arguments = {c for spec in domain.primitives.values() for c in spec.params}
    singletons = frozenset(
        cls for cls, sizes in counts.items() if sizes == {1} and cls not in arguments
    )
    return Vocabulary(domain, singletons)


@functools.lru_cache(maxsize=256)
def ground_variables(layout: StateLayout) -> tuple[GroundVar, ...]:
    """Every variable of the layout in slot order (the order of the state tuple); cached per
    layout, which every state of a task shares."""
    out: list[tuple[int, GroundVar]] = []
    for cls, names in layout.objects.items():
        for name in names:
            for attr in layout.attributes[cls]:
                out.append((layout.index(name, attr), (name, attr)))
    return tuple(v for _, v in sorted(out))


def changed(before: State, after: State) -> set[GroundVar]:
    """The ground variables whose value differs between two states of one layout."""
    a, b = before.values, after.values
    return {v for slot, v in enumerate(ground_variables(before.layout)) if a[slot] != b[slot]}


def same_value(a: Any, b: Any) -> bool:
    """Equal, and not a boolean standing for an integer (Python's ``False == 0``)."""
    return a == b and isinstance(a, bool) == isinstance(b, bool)


def value(state: State, var: GroundVar) -> Any:
    return state.values[state.layout.index(*var)]


def lift(var: GroundVar, action: Action, layout: StateLayout, vocab: Vocabulary) -> str:
    """The lifted name of ``var`` as seen by ``action``: ``$i.attr``, ``cls.attr`` or
    ``cls.attr`` for any non-argument object of a class (the class's name stands for it)."""
    obj, attr = var
    if obj in action.args:
        return f"${action.args.index(obj)}.{attr}"
    return f"{layout.object_class[obj]}.{attr}"


def ground(
    lifted: str, action: Action, layout: StateLayout, owner: str | None = None
) -> list[GroundVar]:
    """The ground variables a lifted name stands for under ``action``.

    ``cls.attr`` of a non-singleton class means the object the effect is about (``owner``)
    when given, else every object of that class that is not an argument.
    """
    role, attr = lifted.split(".", 1)
    if role.startswith("$"):
        index = int(role[1:])
        return [(str(action.args[index]), attr)] if index < len(action.args) else []
    names = layout.objects.get(role, ())
    if owner is not None and owner in names:
        return [(owner, attr)]
    return [(n, attr) for n in names if n not in action.args]


def candidate_parents(
    effect_object: str, action: Action, layout: StateLayout, vocab: Vocabulary
) -> list[GroundVar]:
    """The variables an effect on ``effect_object`` may depend on: that object's own
    attributes, the action's arguments' and the singletons' (a locality assumption the
    docs state), in slot order."""
    objects = {effect_object, *map(str, action.args)}
    objects |= {layout.objects[c][0] for c in vocab.singletons if c in layout.objects}
    return [v for v in ground_variables(layout) if v[0] in objects]


def static_value(static: Mapping[str, Mapping[str, Mapping[str, Any]]], obj: Any, attr: str) -> Any:
    """``obj.attr`` of a static object, or None when ``obj`` is not one."""
    for objects in static.values():
        if obj in objects:
            return objects[obj].get(attr)
    return None
