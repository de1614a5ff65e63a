"""Load a hierarchy file: JSON -> pydantic -> checked, domain-aware :class:`Hierarchy`.

Every problem found is collected with its file, JSON path and text, so ``palm validate``
can report them all at once; nothing here raises anything but :class:`ProblemsError`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from palm_framework.errors import Problem, ProblemsError, json_path, problems_from_validation
from palm_framework.hierarchy.expressions import (
    VALUE_TYPES,
    Expr,
    ExpressionError,
    Literal,
    Scope,
    Variable,
    parse,
)
from palm_framework.hierarchy.graph import check_graph
from palm_framework.hierarchy.schema import (
    ChildSpec,
    HierarchySpec,
    PluginChoice,
    PseudoRewardSpec,
    SubtaskSpec,
)
from palm_framework.protocols import Domain, PseudoRewards


@dataclass(frozen=True)
class CheckedChild:
    """A child spec with its expressions parsed; ``args`` follows the child's parameters."""

    task: str
    is_primitive: bool
    args: tuple[tuple[str, Expr], ...]
    loops: tuple[tuple[str, str], ...]
    when: Expr | None


@dataclass(frozen=True)
class PluginUse:
    """A planner or learner chosen for a subtask, its settings validated."""

    name: str
    settings: BaseModel


@dataclass(frozen=True)
class CheckedSubtask:
    """A lifted subtask whose every expression parsed and checked against the domain."""

    name: str
    params: tuple[tuple[str, str], ...]
    goal: Expr | None
    failure: Expr | None
    features: tuple[tuple[str, Expr], ...] | None  # None: the whole ground state
    children: tuple[CheckedChild, ...]
    share_model_across: frozenset[str]
    planner: PluginUse
    learner: PluginUse
    rewards: PseudoRewards
    gamma: float
    description: str = ""


@dataclass
class Hierarchy:
    """A checked hierarchy, ready to ground on any task of its domain."""

    name: str
    domain_name: str
    domain: Domain
    root: str
    subtasks: dict[str, CheckedSubtask]
    source: str
    spec: HierarchySpec
    order: list[str] = field(default_factory=list)  # children before parents


def read_json(path: Path) -> Any:
    """Parse a JSON file, turning any failure into a :class:`ProblemsError` with its place."""
    file = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ProblemsError([Problem(file, "", f"cannot read the file: {err.strerror}")]) from None
    except UnicodeDecodeError:
        raise ProblemsError([Problem(file, "", "the file is not UTF-8 text")]) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        line = text.splitlines()[err.lineno - 1] if text.splitlines() else ""
        raise ProblemsError(
            [
                Problem(
                    file,
                    f"line {err.lineno}, column {err.colno}",
                    f"malformed JSON: {err.msg}",
                    line.strip(),
                )
            ]
        ) from None


def load_hierarchy(path: str | Path, registry: Any) -> Hierarchy:
    """Load and check a hierarchy file (or a hierarchy registered by name)."""
    path = resolve_hierarchy_path(path, registry)
    return check_hierarchy(read_json(path), str(path), registry)


def resolve_hierarchy_path(path: str | Path, registry: Any) -> Path:
    candidate = Path(path)
    if candidate.exists() or candidate.suffix == ".json" or "/" in str(path):
        return candidate
    return Path(str(registry.hierarchy(str(path))))


def check_hierarchy(data: Any, file: str, registry: Any) -> Hierarchy:
    """Check parsed JSON ``data``; raise :class:`ProblemsError` listing every problem."""
    try:
        spec = HierarchySpec.model_validate(data)
    except ValidationError as err:
        raise ProblemsError(problems_from_validation(err, file)) from None
    return _Checker(spec, file, registry).run()


class _Checker:
    def __init__(self, spec: HierarchySpec, file: str, registry: Any) -> None:
        self.spec = spec
        self.file = file
        self.registry = registry
        self.problems: list[Problem] = []

    def problem(self, path: list[object], message: str, text: str | None = None) -> None:
        self.problems.append(Problem(self.file, json_path(path), message, text))

    def run(self) -> Hierarchy:
        spec = self.spec
        try:
            domain_cls = self.registry.domain(spec.domain)
        except LookupError as err:
            raise ProblemsError(
                [Problem(self.file, "domain", str(err).strip("'\""), spec.domain)]
            ) from None
        domain = domain_cls()
        if spec.root not in spec.subtasks:
            self.problem(["root"], f"the root {spec.root!r} is not among the subtasks", spec.root)
        default_planner = self.plugin("planner", spec.defaults.planner, ["defaults", "planner"])
        default_learner = self.plugin("learner", spec.defaults.learner, ["defaults", "learner"])
        subtasks: dict[str, CheckedSubtask] = {}
        for name, sub in spec.subtasks.items():
            checked = self.subtask(domain, name, sub, default_planner, default_learner)
            if checked is not None:
                subtasks[name] = checked
        order = check_graph(spec, self.file, self.problems)
        if self.problems:
            raise ProblemsError(self.problems)
        return Hierarchy(
            spec.name, spec.domain, domain, spec.root, subtasks, self.file, spec, order
        )

    # plugins --------------------------------------------------------------------------

    def plugin(self, kind: str, choice: PluginChoice, path: list[object]) -> PluginUse | None:
        lookup = self.registry.planner if kind == "planner" else self.registry.learner
        try:
            cls = lookup(choice.name)
        except LookupError as err:
            self.problem([*path, "name"], str(err).strip("'\""), choice.name)
            return None
        try:
            return PluginUse(choice.name, cls.Settings.model_validate(choice.params))
        except ValidationError as err:
            self.problems.extend(problems_from_validation(err, self.file, [*path, "params"]))
            return None

    # subtasks -------------------------------------------------------------------------

    def subtask(
        self,
        domain: Domain,
        name: str,
        sub: SubtaskSpec,
        default_planner: PluginUse | None,
        default_learner: PluginUse | None,
    ) -> CheckedSubtask | None:
        path: list[object] = ["subtasks", name]
        before = len(self.problems)
        for param, kind in sub.params.items():
            if kind not in domain.classes and kind not in VALUE_TYPES:
                self.problem(
                    [*path, "params", param],
                    f"unknown parameter type {kind!r}; use an object class "
                    f"({', '.join(domain.classes)}) or one of {', '.join(VALUE_TYPES)}",
                    kind,
                )
        for param in sub.share_model_across:
            if param not in sub.params:
                self.problem(
                    [*path, "share_model_across"],
                    f"{param!r} is not a parameter of {name!r}",
                    param,
                )
        scope = Scope(domain.classes, domain.helpers, dict(sub.params))
        goal = self.expr(sub.goal, scope, [*path, "goal"], "bool")
        if sub.goal is None and name != self.spec.root:
            self.problem([*path, "goal"], "a subtask other than the root needs a goal")
        failure = self.expr(sub.failure, scope, [*path, "failure"], "bool")
        features = None
        if sub.state != "*":
            if not sub.state:
                self.problem(
                    [*path, "state"],
                    'the abstraction keeps no feature; use "*" for the whole ground state',
                )
            features = tuple(
                (feature, self.expr(text, scope, [*path, "state", feature]))
                for feature, text in sub.state.items()
            )
        children = tuple(
            self.child(domain, child, scope, [*path, "children", i])
            for i, child in enumerate(sub.children)
        )
        planner = (
            self.plugin("planner", sub.planner, [*path, "planner"])
            if sub.planner
            else default_planner
        )
        learner = (
            self.plugin("learner", sub.learner, [*path, "learner"])
            if sub.learner
            else default_learner
        )
        if len(self.problems) > before or planner is None or learner is None:
            return None
        rewards: PseudoRewardSpec = sub.pseudo_rewards or self.spec.defaults.pseudo_rewards
        return CheckedSubtask(
            name=name,
            params=tuple(sub.params.items()),
            goal=goal,
            failure=failure,
            features=features,  # type: ignore[arg-type]
            children=tuple(c for c in children if c is not None),
            share_model_across=frozenset(sub.share_model_across),
            planner=planner,
            learner=learner,
            rewards=PseudoRewards(rewards.goal, rewards.failure, rewards.step),
            gamma=sub.gamma if sub.gamma is not None else self.spec.defaults.gamma,
            description=sub.description,
        )

    def child(
        self, domain: Domain, child: ChildSpec, scope: Scope, path: list[object]
    ) -> CheckedChild | None:
        before = len(self.problems)
        loops = []
        for var, cls in child.for_.items():
            if cls not in domain.classes:
                self.problem(
                    [*path, "for", var],
                    f"unknown object class {cls!r}; known: {', '.join(domain.classes)}",
                    cls,
                )
            elif var in scope.variables:
                self.problem(
                    [*path, "for", var],
                    f"loop variable {var!r} hides a parameter of the same name",
                    var,
                )
            else:
                loops.append((var, cls))
        inner = scope.with_variables(dict(loops))
        when = self.expr(child.when, inner, [*path, "when"], "bool")
        target_params = self.child_params(domain, child.task)
        if target_params is None:
            known = sorted({*self.spec.subtasks, *domain.primitives})
            self.problem(
                [*path, "task"],
                f"{child.task!r} is neither a subtask of this file nor a primitive "
                f"of {domain.name!r}; known: {', '.join(known)}",
                child.task,
            )
            return None
        args = []
        for param in child.args:
            if param not in target_params:
                self.problem(
                    [*path, "args", param],
                    f"{child.task!r} has no parameter {param!r}; its parameters: "
                    f"{', '.join(target_params) or 'none'}",
                    param,
                )
        for param, kind in target_params.items():
            if param not in child.args:
                self.problem(
                    [*path, "args"],
                    f"no value for {child.task!r}'s parameter {param!r}",
                    child.task,
                )
                continue
            raw = child.args[param]
            expr = (
                Literal(raw, "bool" if isinstance(raw, bool) else "int")
                if not isinstance(raw, str)
                else self.expr(raw, inner, [*path, "args", param])
            )
            if expr is None:
                continue
            if kind in domain.classes and expr.type not in (kind, "any"):
                self.problem(
                    [*path, "args", param],
                    f"{child.task!r} expects a {kind} for {param!r}, got a {expr.type}",
                    str(raw),
                )
            args.append((param, expr))
        if len(self.problems) > before:
            return None
        return CheckedChild(
            child.task, child.task not in self.spec.subtasks, tuple(args), tuple(loops), when
        )

    def child_params(self, domain: Domain, task: str) -> dict[str, str] | None:
        if task in self.spec.subtasks:
            return dict(self.spec.subtasks[task].params)
        primitive = domain.primitives.get(task)
        if primitive is None:
            return None
        return primitive_parameters(primitive.params)

    def expr(
        self, text: str | None, scope: Scope, path: list[object], expect: str | None = None
    ) -> Expr | None:
        if text is None:
            return None
        try:
            return parse(text, scope, expect)
        except ExpressionError as err:
            self.problem(path, err.message, text)
            return None


def primitive_parameters(classes: tuple[str, ...]) -> dict[str, str]:
    """Name a primitive's parameters by class: ``(block, room)`` -> ``block, room``;
    a repeated class is numbered: ``(block, block)`` -> ``block, block2``."""
    names: dict[str, str] = {}
    for cls in classes:
        name, n = cls, 1
        while name in names:
            n += 1
            name = f"{cls}{n}"
        names[name] = cls
    return names


def is_parameter_reference(expr: Expr, params: Mapping[str, str]) -> str | None:
    """The parameter name if ``expr`` is just a reference to one of ``params``."""
    if isinstance(expr, Variable) and expr.name in params:
        return expr.name
    return None
