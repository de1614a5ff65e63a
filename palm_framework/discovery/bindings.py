"""Argument bindings of a task-graph call, found over every call in the demonstrations.

A child's object parameter binds to a parameter of the caller holding the same object in
every call, else to a loop variable over its class.  A value parameter binds to an
expression of its type that fits at least ``ACCEPT`` of the calls (equal to the child's target
at the call, or when the child ends if the child did not change it itself), among the
caller's parameters and their attributes (through references: ``p.goal.x``), a loop over
another class's objects and a singleton's attributes; failing that, the call is weak.  A
loop's ``when`` keeps the looped object's boolean attributes that held at every call.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from palm_framework.discovery.action_models import ActionModels, is_random
from palm_framework.discovery.decompose import Segment
from palm_framework.discovery.goals import Static, loop_variable
from palm_framework.discovery.instances import Instance, Role
from palm_framework.discovery.variables import GroundVar, Vocabulary, same_value, static_value
from palm_framework.state import State

#: The share of calls an expression of the scope must fit to be a binding.
ACCEPT = 0.9


def fits(attribute_type: str, kind: str) -> bool:
    """Whether an attribute of this declared type can bind a parameter of ``kind``."""
    return attribute_type == kind or "any" in (attribute_type, kind)


def literal(subject: str, constant: Any) -> str:
    if constant is True:
        return subject
    if constant is False:
        return f"not {subject}"
    return f"{subject} == {constant!r}"


class CallScope:
    """The caller's scope over every record of one call: finds bindings that match."""

    def __init__(
        self,
        vocab: Vocabulary,
        models: ActionModels,
        value_type: Callable[[str, str], str],
        constant_attrs: set[tuple[str, str]],
        role_params: Mapping[Role, str],
        value_params: Mapping[tuple[Role, str], str],
        records: Sequence[tuple[Instance, Segment]],
    ) -> None:
        self.vocab = vocab
        self.models = models
        self.value_type = value_type
        self.constant_attrs = constant_attrs
        self.role_params = role_params
        self.value_params = value_params
        self.records = records
        self.loops: dict[str, str] = {}
        #: set when some value fits no expression of the scope in enough of the calls
        self.weak = False
        self._at_end = False
        #: per call, the child's goal variable being bound (never its own binding)
        self._targets: list[GroundVar] = []
        #: loop variable -> the object it stood for in each record
        self.loop_objects: dict[str, list[str | None]] = {}

    def _state(self, i: int) -> State:
        """The state at call ``i``, or where the child ended while ``_at_end`` is set."""
        inst, child = self.records[i]
        return inst.episode.traj.states[child.end if self._at_end else child.start]

    def _moved_by_child(self, i: int, var: tuple[str, str]) -> bool:
        """Whether a step of the child, not chance, changed ``var`` (a fickle goal's change
        is chance; the taxi's position, and a rider's, are the child's doing)."""
        inst, child = self.records[i]
        traj = inst.episode.traj
        if var[0] not in traj.states[0].layout.object_class:
            return False
        return any(
            var in traj.changes[t]
            and not is_random(self.models, traj.actions[t], var, traj.states[t])
            for t in range(child.start, child.end)
        )

    def _static(self, i: int) -> Static:
        return self.records[i][0].episode.static

    def bind_object(self, cls: str, objects: Sequence[str]) -> str:
        for role, pname in self.role_params.items():
            if role[0] == cls and all(
                inst.roles.get(role) == obj
                for (inst, _), obj in zip(self.records, objects, strict=True)
            ):
                return pname
        if cls in self.vocab.singletons:
            return cls
        var = self._loop(cls)
        previous = self.loop_objects[var]
        self.loop_objects[var] = [
            p if p is not None else o for p, o in zip(previous, objects, strict=True)
        ]
        return var

    def _loop(self, cls: str) -> str:
        for var, c in self.loops.items():
            if c == cls:
                return var
        var = loop_variable(
            cls, [*self.role_params.values(), *self.value_params.values(), *self.loops]
        )
        self.loops[var] = cls
        self.loop_objects[var] = [None] * len(self.records)
        return var

    def bind_value(
        self, values: Sequence[Any], kind: str, attr: str, targets: Sequence[GroundVar]
    ) -> str:
        """The expression of the caller's scope that equals the child's target.

        A candidate fits a call when it equals the target at the call or when the child
        ends (a fickle passenger's goal may change during the ride).  An expression over
        the scope is accepted when it fits at least ``ACCEPT`` of the calls; among those,
        one ending in the same attribute (``y`` from ``p.goal.y`` for ``taxi.y == y``) comes
        first, then the most fits at the call.  When none is accepted the best candidate
        stands, a constant included, and the call is marked weak (the lifter then inlines
        the child: a constant that fitted a few demonstrations, or a coincidence such as
        ``y = block.x``, would send it to the wrong place on a new task).  The child's goal
        variable itself (``y = agent.y`` for ``agent.y == y``) is never a candidate: bound to
        it, the literal holds at the call and constrains nothing.
        """
        n = len(values)
        self._targets = list(targets)
        at_call = list(self._candidates(values, kind))
        self._at_end = True
        at_end = list(self._candidates(values, kind))
        self._at_end, self._targets = False, []
        ranked = []
        for rank, ((text, loop_cls, call, fixed), (_, _, end, _)) in enumerate(
            zip(at_call, at_end, strict=True)
        ):
            fits = [c if c is not None else e for c, e in zip(call, end, strict=True)]
            either = sum(f is not None for f in fits)
            score = sum(c is not None for c in call)
            named = text.rsplit(".", 1)[-1] == attr
            ranked.append((score, -rank, named, fixed, text, loop_cls, fits, either))
        scope = [c for c in ranked if not c[3] and c[7] >= ACCEPT * n]
        if scope:
            chosen = max(scope, key=lambda c: (c[2], c[0], c[7], c[1]))
        else:
            chosen = max(ranked, key=lambda c: (c[0], c[7], c[1]))
            self.weak = True
        best = (chosen[0], chosen[1], chosen[4], chosen[5], chosen[6])
        assert best is not None
        _, _, text, loop_cls, per_record = best
        if loop_cls is not None:
            var = self._loop(loop_cls)
            previous = self.loop_objects[var]
            self.loop_objects[var] = [
                p if p is not None else o for p, o in zip(previous, per_record, strict=True)
            ]
            text = text.replace("{var}", var)
        return text

    def _candidates(self, values: Sequence[Any], kind: str):
        """``(text, loop class or None, per-record match, is the constant)``; a match is the
        object the loop variable stood for (or ``""`` without a loop), None where it misses.
        Only expressions of the parameter's type are candidates."""
        n = len(values)
        vocab = self.vocab

        def hits(found: Sequence[Any]) -> list[str | None]:
            return ["" if same_value(f, v) else None for f, v in zip(found, values, strict=True)]

        for (role, attr), pname in self.value_params.items():
            if self.value_type(role[0], attr) == kind:
                goals = [
                    None
                    if (obj := inst.roles.get(role)) is None
                    else inst.segment.goal.get((obj, attr))
                    for inst, _ in self.records
                ]
                yield pname, None, hits(goals), False
        for role, pname in self.role_params.items():
            for path in self._paths(role[0], kind):
                found = [
                    self._follow(i, self.records[i][0].roles.get(role), path) for i in range(n)
                ]
                yield f"{pname}.{'.'.join(path)}", None, hits(found), False
        layout = self._state(0).layout
        for var, cls in list(self.loops.items()):
            for path in self._paths(cls, kind):
                found = [self._follow(i, self.loop_objects[var][i], path) for i in range(n)]
                yield f"{var}.{'.'.join(path)}", None, hits(found), False
        for cls in layout.objects:
            if cls in vocab.singletons or cls in self.loops.values():
                continue
            for path in self._paths(cls, kind):
                per: list[str | None] = []
                for i in range(n):
                    names = self._state(i).layout.objects.get(cls, ())
                    matching = [o for o in names if same_value(self._follow(i, o, path), values[i])]
                    per.append(matching[0] if matching else None)
                yield "{var}." + ".".join(path), cls, per, False
        for cls in sorted(vocab.singletons):
            obj = layout.objects[cls][0]
            for path in self._paths(cls, kind):
                yield (
                    f"{cls}.{'.'.join(path)}",
                    None,
                    hits([self._follow(i, obj, path) for i in range(n)]),
                    False,
                )
        common = max(set(map(repr, values)), key=[repr(v) for v in values].count)
        constant = next(v for v in values if repr(v) == common)
        yield repr(constant), None, hits([constant] * n), True

    def _paths(self, cls: str, kind: str) -> list[tuple[str, ...]]:
        """Attribute paths from an object of ``cls`` to a value of type ``kind``:
        ``x`` and, through an attribute that names an object, ``goal.x``."""
        vocab = self.vocab
        spec = vocab.domain.classes.get(cls)
        if spec is None:
            return []
        out: list[tuple[str, ...]] = [(a,) for a, t in spec.attributes.items() if fits(t, kind)]
        for attr in spec.attributes:
            target = vocab.reference_class(cls, attr)
            if target is not None:
                attrs = vocab.domain.classes[target].attributes
                out += [(attr, other) for other, t in attrs.items() if fits(t, kind)]
        return out

    def _follow(self, i: int, obj: str | None, path: tuple[str, ...]) -> Any:
        if obj is None:
            return None
        state, static = self._state(i), self._static(i)
        if self._targets and len(path) == 1 and (obj, path[0]) == self._targets[i]:
            return None  # the very variable the child's goal constrains: a literal that holds
        if self._at_end and self._moved_by_child(i, (obj, path[0])):
            return None  # the child's own doing: equal to its target by construction
        current: Any = obj
        for attr in path:
            if current in state.layout.object_class:
                if attr not in state.layout.attributes[state.layout.object_class[current]]:
                    return None
                current = state.get(current, attr)
            else:
                current = static_value(static, current, attr)
            if current is None:
                return None
        return current

    def when(self) -> str | None:
        """The looped objects' boolean attributes that held at every call."""
        parts = []
        vocab = self.vocab
        for var, cls in self.loops.items():
            objects = self.loop_objects[var]
            spec = vocab.domain.classes[cls]
            for attr, kind in spec.attributes.items():
                if kind != "bool" or (cls, attr) in self.constant_attrs:
                    continue
                seen = {
                    self._state(i).get(obj, attr)
                    for i, obj in enumerate(objects)
                    if obj is not None
                }
                if len(seen) == 1:
                    parts.append(literal(f"{var}.{attr}", seen.pop()))
        return " and ".join(parts) or None
