"""Defects ``palm validate`` can see without a task: what each expression of a subtask reads.

Each check is sound in one direction: it reports only what is certain from the text and the
domain's declared types (it does not know which attributes a primitive changes, nor what a
helper reads, so a helper call counts as reading anything).

Errors (the hierarchy is refused):

- **A goal that reads nothing that changes.**  A goal made only of parameters, static
  objects and literals has one value per grounding for the whole episode: the subtask is
  done before it starts, or it can never reach its goal.
- **A goal that can never be true on the declared types**, e.g. ``taxi.x == 'R'`` (a number
  is never equal to a text), ``p.in_taxi == 2``, ``taxi.x == None`` (attributes are never
  None), or an ``and`` with such a part.
- **No child that can ever be applicable**: every child's ``when`` is never true, as above
  (one such child alone is a warning).

Warnings (allowed, but learning on them is unsound; see docs/hierarchy-language.md):

- **An abstraction that merges goal and non-goal states**: the goal (or the failure) reads a
  state attribute that no feature of the abstraction reads, so two ground states that differ
  only there share an abstract state, though one may be a goal and the other not.
- **``share_model_across`` that merges different models**: a shared parameter is read by
  the goal, the failure or a child (its ``when``, or an argument computed from it), but not
  by the abstraction; the groundings then share abstract states whose endings or children
  differ.
"""

from __future__ import annotations

import operator
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from palm_framework.errors import Problem, json_path
from palm_framework.hierarchy.expressions import (
    AttributeOf,
    Chain,
    Choice,
    Expr,
    HelperCall,
    Literal,
    Logic,
    Quantifier,
    SingleObject,
    Unchecked,
    Variable,
)
from palm_framework.protocols import ClassSpec


@dataclass
class Reads:
    """What an expression reads: state attributes by (class, attribute), free variables,
    and whether it calls a helper (which may read any part of the state)."""

    attributes: set[tuple[str, str]] = field(default_factory=set)
    variables: set[str] = field(default_factory=set)
    helpers: bool = False

    def add(self, other: Reads) -> None:
        self.attributes |= other.attributes
        self.variables |= other.variables
        self.helpers = self.helpers or other.helpers

    @property
    def reads_state(self) -> bool:
        return bool(self.attributes) or self.helpers


def reads(expr: Expr | None, classes: Mapping[str, ClassSpec]) -> Reads:
    """What ``expr`` reads (nothing for None)."""
    found = Reads()
    if expr is None:
        return found
    if isinstance(expr, Variable):
        found.variables.add(expr.name)
    elif isinstance(expr, Unchecked):
        found.helpers = True  # unknown: assume it reads anything
    elif isinstance(expr, AttributeOf):
        found.add(reads(expr.base, classes))
        spec = classes.get(expr.cls)
        if spec is None or not spec.static:
            found.attributes.add((expr.cls, expr.attr))
    elif isinstance(expr, HelperCall):
        found.helpers = True
        for arg in expr.args:
            found.add(reads(arg, classes))
    elif isinstance(expr, Quantifier):
        inner = reads(expr.body, classes)
        for conditions in expr.conditions:
            for condition in conditions:
                inner.add(reads(condition, classes))
        inner.variables -= {var for var, _ in expr.loops}
        found.add(inner)
    else:
        for part in _parts(expr):
            found.add(reads(part, classes))
    return found


def _parts(expr: Expr) -> tuple[Expr, ...]:
    if isinstance(expr, Chain):
        return expr.operands
    if isinstance(expr, Logic):
        return expr.parts
    if isinstance(expr, Choice):
        return (expr.cond, expr.then, expr.other)
    args = getattr(expr, "args", None)
    return tuple(args) if isinstance(args, tuple) else ()


# --------------------------------------------------------------------------- never true


_NUMBER = ("int", "float", "bool")


def never_true(expr: Expr) -> str | None:
    """Why ``expr`` is false in every state, going by declared types alone (None if it
    may be true)."""
    if isinstance(expr, Literal):
        return f"it is the constant {expr.value!r}" if not expr.value else None
    if isinstance(expr, Logic):
        reasons = [never_true(part) for part in expr.parts]
        if expr.is_and:
            return next((r for r in reasons if r), None)
        return "; ".join(r for r in reasons if r) if all(reasons) else None
    if isinstance(expr, Choice):
        then, other = never_true(expr.then), never_true(expr.other)
        return f"{then}; {other}" if then and other else None
    if isinstance(expr, Chain):  # a chain holds when every comparison in it does
        for op, left, right in zip(expr.ops, expr.operands, expr.operands[1:], strict=False):
            if op is operator.eq:
                reason = _never_equal(left, right) or _never_equal(right, left)
                if reason:
                    return reason
    return None


def _never_equal(a: Expr, b: Expr) -> str | None:
    kind_a, kind_b = _kind(a), _kind(b)
    values = ("number", "text", "tuple")
    if kind_a in values and kind_b in values and kind_a != kind_b:
        return f"{_shown(a)} is {_article(kind_a)} and {_shown(b)} {_article(kind_b)}"
    if (
        a.type == "bool"
        and isinstance(b, Literal)
        and _is_number(b.value)
        and b.value not in (0, 1)
    ):
        return f"{_shown(a)} is true or false, never {b.value!r}"
    if kind_b == "none" and isinstance(b, Literal) and _declared(a):
        return f"{_shown(a)} is declared {a.type}, never None"
    return None


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _declared(expr: Expr) -> bool:
    """Whether ``expr``'s value has its declared type for sure (never None): an attribute,
    a parameter, a single object or a literal; not a helper's result."""
    if isinstance(expr, Literal):
        return expr.value is not None
    return isinstance(expr, AttributeOf | Variable | SingleObject)


def _kind(expr: Expr) -> str:
    kind = expr.type
    if kind in _NUMBER:
        return "number"
    if kind in ("tuple", "none", "any", "?"):
        return kind
    return "text"  # strings and object names


def _article(kind: str) -> str:
    return {"number": "a number", "text": "a text (or an object's name)", "tuple": "a tuple"}[kind]


def _shown(expr: Expr) -> str:
    if isinstance(expr, Literal):
        return repr(expr.value)
    if isinstance(expr, AttributeOf):
        base = expr.base
        name = getattr(base, "name", None) or getattr(base, "cls", None) or "?"
        return f"{name}.{expr.attr}"
    if isinstance(expr, Variable):
        return expr.name
    return "one side"


# --------------------------------------------------------------------------- the checks


def check_subtasks(
    subtasks: Mapping[str, Any], classes: Mapping[str, ClassSpec], file: str
) -> tuple[list[Problem], list[Problem]]:
    """The problems (errors) and notes (warnings) of checked subtasks, by the rules of the
    module docstring."""
    errors: list[Problem] = []
    notes: list[Problem] = []
    for name, sub in subtasks.items():
        path: list[object] = ["subtasks", name]
        if sub.goal is not None:
            errors.extend(_goal_problems(sub, classes, file, path))
        dead = _dead_children(sub, file, path)
        if dead and len(dead) == len(sub.children):
            errors.append(
                Problem(
                    file,
                    json_path([*path, "children"]),
                    f"no child of {sub.name!r} can ever be applicable (every 'when' is never "
                    "true), so the subtask can never act, nor reach its goal",
                    "; ".join(p.text or "" for p in dead),
                )
            )
        else:
            notes.extend(dead)
        if sub.features is not None:
            kept = Reads()
            for _, expr in sub.features:
                kept.add(reads(expr, classes))
        else:
            kept = _whole_state(classes)
        notes.extend(_merged_endings(sub, kept, classes, file, path))
        notes.extend(_merged_models(sub, kept, classes, file, path))
    return errors, notes


def _goal_problems(
    sub: Any, classes: Mapping[str, ClassSpec], file: str, path: list[object]
) -> list[Problem]:
    goal: Expr = sub.goal
    where = json_path([*path, "goal"])
    if not reads(goal, classes).reads_state:
        return [
            Problem(
                file,
                where,
                f"the goal of {sub.name!r} reads no state attribute (only parameters, static "
                "objects and literals): it is fixed for each grounding, so the subtask is "
                "either done before it starts or can never reach its goal; test an attribute "
                "its children change (e.g. taxi.x == d.x)",
                goal.text,
            )
        ]
    reason = never_true(goal)
    if reason:
        return [
            Problem(
                file,
                where,
                f"the goal of {sub.name!r} can never be true: {reason}, so the subtask can "
                "never reach its goal; compare values of one type",
                goal.text,
            )
        ]
    return []


def _dead_children(sub: Any, file: str, path: list[object]) -> list[Problem]:
    """A note per child whose ``when`` is never true on the declared types."""
    dead = []
    for index, child in enumerate(sub.children):
        reason = never_true(child.when) if child.when is not None else None
        if reason:
            dead.append(
                Problem(
                    file,
                    json_path([*path, "children", index, "when"]),
                    f"the child {child.task!r} is never applicable: its 'when' is never true "
                    f"({reason})",
                    child.when.text,
                )
            )
    return dead


def _whole_state(classes: Mapping[str, ClassSpec]) -> Reads:
    """What ``"state": "*"`` keeps: every state attribute, no parameter."""
    kept = Reads()
    for cls, spec in classes.items():
        if not spec.static:
            kept.attributes |= {(cls, attr) for attr in spec.attributes}
    return kept


def _merged_endings(
    sub: Any, kept: Reads, classes: Mapping[str, ClassSpec], file: str, path: list[object]
) -> Iterable[Problem]:
    if kept.helpers:
        return  # a feature calling a helper may read anything
    for part in ("goal", "failure"):
        expr = getattr(sub, part)
        if expr is None:
            continue
        dropped = sorted(reads(expr, classes).attributes - kept.attributes)
        if dropped:
            names = ", ".join(f"{c}.{a}" for c, a in dropped)
            yield Problem(
                file,
                json_path([*path, part]),
                f"the {part} of {sub.name!r} reads {names}, which the abstraction (its "
                "'state') does not: ground states that differ only there share an abstract "
                f"state, though one may be a {part} and the other not; add a feature that "
                "reads it",
                expr.text,
            )


def _merged_models(
    sub: Any, kept: Reads, classes: Mapping[str, ClassSpec], file: str, path: list[object]
) -> Iterable[Problem]:
    for param in sorted(sub.share_model_across):
        if param in kept.variables:
            continue
        readers = [
            part
            for part in ("goal", "failure")
            if param in reads(getattr(sub, part), classes).variables
        ]
        for index, child in enumerate(sub.children):
            if child.when is not None and param in reads(child.when, classes).variables:
                readers.append(f"children[{index}].when")
            for arg, expr in child.args:
                if not isinstance(expr, Variable) and param in reads(expr, classes).variables:
                    readers.append(f"children[{index}].args.{arg}")
        if readers:
            yield Problem(
                file,
                json_path([*path, "share_model_across"]),
                f"{sub.name!r} shares one model across {param!r}, which its "
                f"{', '.join(readers)} read(s) but its abstraction does not: groundings for "
                f"different {param!r} share abstract states whose endings or children "
                f"differ; keep {param!r} in the abstraction (e.g. a feature "
                f'"target": "{param}") or do not share across it',
                param,
            )


__all__ = ["Reads", "check_subtasks", "never_true", "reads"]
