"""Goals and failures learned as classifiers, emitted in the hierarchy language.

The hypotheses are conjunctions of literals over the objects of a state:

- ``o.a == c`` for a constant ``c`` (booleans read as ``o.a`` / ``not o.a``);
- ``o.a == o.r.b``: an attribute against one of the object it names (a passenger's x against
  its goal depot's x);
- ``o.a == s.b`` against an attribute of a singleton or of a one-object static class (a
  four-rooms agent against the goal cell);
- ``h(o)`` for a boolean helper of the domain with one argument, where a task is at hand.

A literal over a class with several objects is read for all of them (``all(... for p in
passenger)``).  The learner is Find-S followed by greedy pruning: keep every literal that holds
in all positive states, check that each negative state breaks the conjunction, then drop
literals (the least informative kinds first) while it still separates.  The literals that
compare an object with the one it names (``p.x == p.goal.x``, ``p.y == p.goal.y``) are kept or
dropped together: half a position is seldom what a goal means, and too few negative examples
would otherwise leave it at that.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from palm_framework.discovery.variables import GroundVar, Vocabulary, same_value, static_value
from palm_framework.protocols import Task
from palm_framework.state import State

Static = Mapping[str, Mapping[str, Mapping[str, Any]]]

#: Pruning order: literals of earlier kinds are dropped first when they are not needed.  A
#: helper goes first: what it reads is learned from data, not seen in its text.
KIND_ORDER = ("helper", "constant", "singleton", "reference")


@dataclass(frozen=True)
class Template:
    """A literal about one object of ``cls`` (or about the singleton ``cls`` itself)."""

    cls: str
    kind: str
    attr: str
    #: constant value; ``(ref_attr, attr)`` of the named object; ``(class, attr)`` of a
    #: singleton; or the helper's name
    other: Any
    #: for a helper: the attributes of the object its value was found to depend on
    reads: tuple[str, ...] = ()

    def holds(self, state: State, obj: str, static: Static, task: Task | None) -> bool:
        mine = state.get(obj, self.attr) if self.kind != "helper" else None
        if self.kind == "constant":
            return same_value(mine, self.other)
        if self.kind == "reference":
            ref_attr, attr = self.other
            named = state.get(obj, ref_attr)
            return same_value(mine, _attribute(state, named, attr, static))
        if self.kind == "singleton":
            cls, attr = self.other
            return same_value(mine, _singleton_value(state, cls, attr, static))
        assert task is not None
        return bool(task.helper(self.other)(state, obj))

    def text(self, var: str) -> str:
        if self.kind == "helper":
            return f"{self.other}({var})"
        left = f"{var}.{self.attr}"
        if self.kind == "constant":
            if self.other is True:
                return left
            if self.other is False:
                return f"not {left}"
            return f"{left} == {self.other!r}"
        if self.kind == "reference":
            return f"{left} == {var}.{self.other[0]}.{self.other[1]}"
        return f"{left} == {self.other[0]}.{self.other[1]}"

    def variables(self, obj: str) -> list[GroundVar]:
        """The ground variables of ``obj`` it reads (helpers: unknown, none)."""
        if self.kind == "helper":
            return [(obj, a) for a in self.reads]
        out = [(obj, self.attr)]
        if self.kind == "reference":
            out.append((obj, self.other[0]))
        return out


@dataclass(frozen=True)
class Classifier:
    """A learned conjunction; ``expression`` is its text in the hierarchy language."""

    templates: tuple[Template, ...]
    expression: str
    positives: int
    negatives: int

    def variables(self, state: State) -> set[GroundVar]:
        out: set[GroundVar] = set()
        for t in self.templates:
            for obj in state.layout.objects.get(t.cls, ()):
                out |= set(t.variables(obj))
        return out


def _attribute(state: State, obj: Any, attr: str, static: Static) -> Any:
    if obj in state.layout.object_class:
        return state.get(obj, attr)
    return static_value(static, obj, attr)


def _singleton_value(state: State, cls: str, attr: str, static: Static) -> Any:
    names = state.layout.objects.get(cls)
    if names:
        return state.get(names[0], attr)
    objects = static.get(cls, {})
    return next(iter(objects.values())).get(attr) if len(objects) == 1 else None


def templates_for(
    vocab: Vocabulary, states: Sequence[State], static: Static, with_helpers: bool
) -> list[Template]:
    """Every candidate literal for the dynamic classes of these states."""
    layout = states[0].layout
    domain = vocab.domain
    singles = [(c, a) for c in sorted(vocab.singletons) for a in layout.attributes.get(c, ())]
    singles += [
        (c, a)
        for c, objects in sorted(static.items())
        if len(objects) == 1
        for a in sorted(next(iter(objects.values())))
    ]
    out: list[Template] = []
    for cls, attrs in layout.attributes.items():
        for attr in attrs:
            kind = vocab.attribute_type(cls, attr)
            for v in sorted(
                {s.get(o, attr) for s in states for o in layout.objects[cls]}, key=repr
            ):
                out.append(Template(cls, "constant", attr, v))
            for ref in attrs:
                target = vocab.reference_class(cls, ref)
                if target is None or ref == attr:
                    continue
                for other in domain.classes[target].attributes:
                    if vocab.attribute_type(target, other) == kind:
                        out.append(Template(cls, "reference", attr, (ref, other)))
            for s_cls, s_attr in singles:
                if s_cls != cls and _type_of(vocab, s_cls, s_attr) == kind:
                    out.append(Template(cls, "singleton", attr, (s_cls, s_attr)))
        if with_helpers:
            for name, spec in sorted(domain.helpers.items()):
                if spec.returns == "bool" and len(spec.params) == 1:
                    out.append(Template(cls, "helper", "", name))
    return out


def _type_of(vocab: Vocabulary, cls: str, attr: str) -> str:
    spec = vocab.domain.classes.get(cls)
    return spec.attributes.get(attr, "any") if spec else "any"


def learn_classifier(
    vocab: Vocabulary,
    positives: Sequence[tuple[State, Static, Task | None]],
    negatives: Sequence[tuple[State, Static, Task | None]],
) -> Classifier | None:
    """The pruned most specific conjunction that accepts every positive state and rejects
    every negative one, or None when no conjunction of the candidate literals does."""
    if not positives:
        return None
    every = [s for s, _, _ in [*positives, *negatives]]
    with_helpers = all(t is not None for _, _, t in [*positives, *negatives])
    candidates = templates_for(vocab, every, positives[0][1], with_helpers)
    table = _truth_table(candidates, [*positives, *negatives])
    n_pos = len(positives)
    kept = [i for i, row in enumerate(table) if all(row[:n_pos])]
    if not _separates(table, kept, n_pos):
        return None
    always = [i for i in kept if all(table[i])]
    order = always + sorted(
        (i for i in kept if i not in always),
        key=lambda i: (KIND_ORDER.index(candidates[i].kind), -i),
    )
    dropped: set[int] = set()
    for i in order:
        if i in dropped:
            continue
        together = _compared_whole(candidates, kept, i)
        trial = [k for k in kept if k not in together]
        if trial and _separates(table, trial, n_pos):
            kept = trial
            dropped |= together
    states = [*positives, *negatives]
    chosen = tuple(
        _with_reads(candidates[i], states) if candidates[i].kind == "helper" else candidates[i]
        for i in sorted(kept)
    )
    return Classifier(chosen, expression(chosen, vocab), n_pos, len(negatives))


def _with_reads(
    template: Template, states: Sequence[tuple[State, Static, Task | None]]
) -> Template:
    """A helper literal with the object's attributes its value depends on in these states
    (the smallest set that determines it, found as for an action's effect)."""
    from palm_framework.discovery.action_models import minimal_parents

    rows: list[tuple[dict[str, Any], Any]] = []
    order: dict[str, int] = {}
    for state, static, task in states:
        attrs = state.layout.attributes[template.cls]
        for obj in state.layout.objects[template.cls]:
            features = {a: state.get(obj, a) for a in attrs}
            for i, a in enumerate(attrs):
                order.setdefault(a, i)
            rows.append((features, _safe_holds(template, state, obj, static, task)))
    reads, _ = minimal_parents(rows, order)
    return Template(
        template.cls, "helper", "", template.other, tuple(sorted(reads, key=order.__getitem__))
    )


def _compared_whole(candidates: Sequence[Template], kept: list[int], i: int) -> set[int]:
    """``i`` and the literals that compare the same object reference (``p.x == p.goal.x``
    and ``p.y == p.goal.y``): an object is compared whole, or not at all."""
    t = candidates[i]
    if t.kind != "reference":
        return {i}
    return {
        k
        for k in kept
        if candidates[k].kind == "reference"
        and candidates[k].cls == t.cls
        and candidates[k].other[0] == t.other[0]
    }


def _truth_table(
    candidates: Sequence[Template], states: Sequence[tuple[State, Static, Task | None]]
) -> list[list[bool]]:
    table = []
    for t in candidates:
        row = []
        for state, static, task in states:
            objects = state.layout.objects.get(t.cls, ())
            row.append(all(_safe_holds(t, state, o, static, task) for o in objects))
        table.append(row)
    return table


def _safe_holds(t: Template, state: State, obj: str, static: Static, task: Task | None) -> bool:
    try:
        return t.holds(state, obj, static, task)
    except (KeyError, TypeError, ValueError):
        return False


def _separates(table: list[list[bool]], kept: list[int], n_pos: int) -> bool:
    """Whether the conjunction of ``kept`` rejects every negative (column past ``n_pos``)."""
    columns = len(table[0]) if table else 0
    return all(not all(table[i][c] for i in kept) for c in range(n_pos, columns))


def expression(templates: Iterable[Template], vocab: Vocabulary) -> str:
    """``all(... for p in passenger)`` per class with several objects, plain for singletons."""
    by_class: dict[str, list[Template]] = {}
    for t in templates:
        by_class.setdefault(t.cls, []).append(t)
    parts = []
    for cls, group in by_class.items():
        if cls in vocab.singletons:
            parts += [t.text(cls) for t in group]
        else:
            var = loop_variable(cls)
            body = " and ".join(t.text(var) for t in group)
            parts.append(f"all({body} for {var} in {cls})")
    return " and ".join(parts) if parts else "True"


def loop_variable(cls: str, taken: Iterable[str] = ()) -> str:
    """A short variable name for objects of ``cls`` (``p`` for passenger) not in ``taken``."""
    used = set(taken)
    base = cls[0].lower() if cls and cls[0].isalpha() else "o"
    name, n = base, 1
    while name in used or name == cls:
        n += 1
        name = f"{base}{n}"
    return name
