"""Load a hierarchy file: JSON -> pydantic -> checked, domain-aware :class:`Hierarchy`.

Every problem found is collected with its file, JSON path and text, so ``palm validate``
can report them all at once; nothing here raises anything but :class:`ProblemsError`.
"""

from __future__ import annotations

import json
import keyword
import math
import os
import stat
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from pydantic import BaseModel, ValidationError

from palm_framework.errors import (
    Problem,
    ProblemsError,
    describe_json,
    json_path,
    problems_from_validation,
    shown_text,
)
from palm_framework.hierarchy.expressions import (
    UNCHECKED,
    VALUE_TYPES,
    Expr,
    ExpressionError,
    Literal,
    Scope,
    Variable,
    mismatch,
    parse,
    with_article,
)
from palm_framework.hierarchy.graph import check_graph
from palm_framework.hierarchy.schema import (
    ChildSpec,
    HierarchySpec,
    PluginChoice,
    PseudoRewardSpec,
    SubtaskSpec,
)
from palm_framework.hierarchy.static_checks import check_subtasks
from palm_framework.plugins import Kind, validate_settings
from palm_framework.protocols import Domain, PseudoRewards
from palm_framework.util.suggest import suggest

#: The plugins a subtask chooses (each may have a default for the whole hierarchy).
SUBTASK_PLUGINS: tuple[Kind, ...] = ("planner", "learner")


class Loop(NamedTuple):
    """A loop variable of a child: over the objects of a class, or over listed values."""

    var: str
    type: str  # the object class, or the value type of ``values``
    values: tuple[Any, ...] | None = None  # None: every object of the class in the task


@dataclass(frozen=True)
class CheckedChild:
    """A child spec with its expressions parsed; ``args`` follows the child's parameters."""

    task: str
    is_primitive: bool
    args: tuple[tuple[str, Expr], ...]
    loops: tuple[Loop, ...]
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
    #: "pseudo" (the pseudo-rewards alone) or "task" (the environment's reward as well)
    reward: str = "pseudo"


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
    #: what is allowed but probably not meant (printed as warnings)
    notes: list[Problem] = field(default_factory=list)


#: Largest JSON file read (hierarchies, experiments, saved models): larger is refused unread.
MAX_FILE_BYTES = 256 * 2**20
#: Largest magnitude a setting, an option or a saved count may hold: past it, adding a
#: reward of 0.01 is lost to rounding (``vmax = 1e308`` made every episode hit the step cap).
MAX_MAGNITUDE = 1e12


def read_bytes(path: Path, limit: int = MAX_FILE_BYTES) -> bytes:
    """A regular file's bytes; a device, FIFO or folder (or a symlink to one) is refused
    without reading from it, and so is a file past ``limit`` bytes."""
    file = str(path)
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as err:
        reason = err.strerror or str(err)
        raise ProblemsError([Problem(file, "", f"cannot read the file: {reason}")]) from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise ProblemsError([Problem(file, "", "cannot read the file: Is a directory")])
        if not stat.S_ISREG(info.st_mode):
            raise ProblemsError(
                [Problem(file, "", "not a regular file (a device or a FIFO); refused unread")]
            )
        if info.st_size > limit:
            raise ProblemsError(
                [
                    Problem(
                        file,
                        "",
                        f"the file has {info.st_size} bytes, larger than the {limit} it may have",
                    )
                ]
            )
        with os.fdopen(os.dup(fd), "rb") as handle:
            raw = handle.read(limit + 1)
    except OSError as err:
        reason = err.strerror or str(err)
        raise ProblemsError([Problem(file, "", f"cannot read the file: {reason}")]) from None
    finally:
        os.close(fd)
    if len(raw) > limit:
        message = f"the file is larger than the {limit} bytes it may have"
        raise ProblemsError([Problem(file, "", message)])
    return raw


def number_problems(
    data: Any, file: str, prefix: Sequence[object] = (), limit: float | None = None
) -> list[Problem]:
    """A problem per NaN or infinite number in ``data`` (and, with ``limit``, per number past
    it in magnitude), at its JSON path."""
    problems = []
    stack: list[tuple[tuple[object, ...], Any]] = [(tuple(prefix), data)]
    while stack:
        where, node = stack.pop()
        if isinstance(node, dict):
            stack.extend(((*where, k), v) for k, v in reversed(node.items()))
        elif isinstance(node, list | tuple):
            stack.extend(((*where, i), v) for i, v in reversed(list(enumerate(node))))
        elif isinstance(node, float) and not math.isfinite(node):
            problems.append(
                Problem(
                    file,
                    json_path(where),
                    f"{node!r} is not a finite number; only finite numbers are accepted",
                    repr(node),
                )
            )
        elif (
            limit is not None
            and isinstance(node, int | float)
            and not isinstance(node, bool)
            and abs(node) > limit
        ):
            problems.append(
                Problem(
                    file,
                    json_path(where),
                    f"{node:.3g} is beyond the {limit:.0e} in magnitude a setting may hold "
                    "(past it, rewards are lost to rounding)",
                    shown_text(node),
                )
            )
    return problems


def read_json(path: Path) -> Any:
    """Parse a JSON file, turning any failure into a :class:`ProblemsError` with its place.

    NaN and infinite numbers (``NaN``, ``Infinity``, ``1e999``) are problems too."""
    file = str(path)
    raw = read_bytes(path)
    try:
        text = raw.decode("utf-8-sig")  # a byte-order mark is tolerated
    except UnicodeDecodeError as err:
        raise ProblemsError(
            [Problem(file, "", f"the file is not UTF-8 text (bad byte at offset {err.start})")]
        ) from None
    # Objects with a repeated key, by id; each is kept here so that no id is reused.
    seen: dict[int, tuple[dict[str, Any], list[str]]] = {}

    def pairs_hook(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        obj = dict(pairs)
        if len(obj) < len(pairs):
            keys = [k for k, _ in pairs]
            seen[id(obj)] = (obj, sorted({k for k in keys if keys.count(k) > 1}, key=keys.index))
        return obj

    try:
        data = json.loads(text, object_pairs_hook=pairs_hook)
    except json.JSONDecodeError as err:
        line = text.split("\n")[err.lineno - 1] if err.lineno >= 1 else ""
        shown, column = _excerpt(line, err.colno - 1)
        raise ProblemsError(
            [
                Problem(
                    file,
                    f"line {err.lineno}, column {err.colno}",
                    f"malformed JSON: {err.msg}",
                    shown,
                    column,
                )
            ]
        ) from None
    except RecursionError:
        raise ProblemsError([Problem(file, "", "malformed JSON: nested too deeply")]) from None
    except ValueError as err:  # Python refuses to convert an integer of thousands of digits
        message = str(err)
        if "integer string conversion" in message:
            message = f"a number has more than {sys.get_int_max_str_digits()} digits"
        raise ProblemsError([Problem(file, "", f"malformed JSON: {message}")]) from None
    non_finite = number_problems(data, file)
    if non_finite:
        raise ProblemsError(non_finite)
    if seen:
        # An object lost to a repeated key is not searched: fixing that one key shows it.
        try:
            places = _duplicates(data, {i: keys for i, (_, keys) in seen.items()})
        except RecursionError:
            places = [((), keys) for _, keys in seen.values()]
        raise ProblemsError(
            [
                Problem(
                    file,
                    json_path([*where, key]),
                    f"the key {key!r} appears more than once in this object; JSON would keep "
                    "only the last, so the others would be silently lost",
                    key,
                )
                for where, keys in places
                for key in keys
            ]
        )
    return data


def _excerpt(line: str, column: int, width: int = 100) -> tuple[str, int]:
    """A line of a file as a problem shows it: stripped, and cut around ``column`` when long
    (a minified file is one line); returns the text and the column within it."""
    lead = len(line) - len(line.lstrip())
    line, column = line.strip(), max(column - lead, 0)
    if len(line) <= width:
        return line, column
    start = max(0, min(column - width // 2, len(line) - width))
    cut = line[start : start + width]
    prefix = "..." if start > 0 else ""
    suffix = "..." if start + width < len(line) else ""
    return prefix + cut + suffix, column - start + len(prefix)


def _duplicates(
    node: Any, seen: Mapping[int, list[str]], path: tuple[object, ...] = ()
) -> list[tuple[tuple[object, ...], list[str]]]:
    """Where the objects with repeated keys are, as JSON paths, in file order."""
    out = []
    if isinstance(node, dict):
        if id(node) in seen:
            out.append((path, seen[id(node)]))
        for key, value in node.items():
            out.extend(_duplicates(value, seen, (*path, key)))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            out.extend(_duplicates(value, seen, (*path, i)))
    return out


def load_hierarchy(path: str | Path, registry: Any) -> Hierarchy:
    """Load and check a hierarchy file (or a hierarchy registered by name)."""
    try:
        path = resolve_hierarchy_path(path, registry)
    except LookupError as err:
        raise ProblemsError(
            [Problem(str(path), "", "no such file, and " + str(err).strip("'\""))]
        ) from None
    return check_hierarchy(read_json(path), str(path), registry)


def resolve_hierarchy_path(path: str | Path, registry: Any) -> Path:
    """A file path, or the file of a hierarchy registered by that name (LookupError if none)."""
    candidate = Path(path)
    if candidate.exists() or candidate.suffix == ".json" or "/" in str(path):
        return candidate
    return Path(str(registry.hierarchy(str(path))))


def check_hierarchy(data: Any, file: str, registry: Any) -> Hierarchy:
    """Check parsed JSON ``data``; raise :class:`ProblemsError` listing every problem."""
    if not isinstance(data, dict):
        raise ProblemsError(
            [
                Problem(
                    file,
                    "",
                    f"a hierarchy file holds a JSON object, got {describe_json(data)}",
                    shown_text(data),
                )
            ]
        )
    try:
        spec = HierarchySpec.model_validate(data)
    except ValidationError as err:
        problems = problems_from_validation(err, file, data=data, model=HierarchySpec)
        partial = _without_broken_subtasks(data, err)
        if partial is not None:
            # The file's shape is wrong only inside some subtasks: check the others too, so
            # one run of `palm validate` reports every problem it can.
            try:
                _Checker(partial[0], file, registry, partial[1]).run()
            except ProblemsError as more:
                problems.extend(more.problems)
        raise ProblemsError(problems) from None
    return _Checker(spec, file, registry).run()


def _without_broken_subtasks(
    data: dict[str, Any], err: ValidationError
) -> tuple[HierarchySpec, frozenset[str]] | None:
    """The file without the subtasks whose shape is wrong, when nothing else is wrong."""
    broken = set()
    for item in err.errors():
        loc = item["loc"]
        if len(loc) < 2 or loc[0] != "subtasks":
            return None
        broken.add(loc[1])
    subtasks = data.get("subtasks")
    if not isinstance(subtasks, dict):
        return None
    rest = {name: sub for name, sub in subtasks.items() if name not in broken}
    if not rest:
        return None
    try:
        spec = HierarchySpec.model_validate({**data, "subtasks": rest})
    except ValidationError:
        return None
    return spec, frozenset(str(b) for b in broken)


class _Checker:
    def __init__(
        self, spec: HierarchySpec, file: str, registry: Any, broken: frozenset[str] = frozenset()
    ) -> None:
        self.spec = spec
        self.file = file
        self.registry = registry
        #: subtasks left out because their shape is wrong (already reported)
        self.broken = broken
        self.domain_classes: Mapping[str, Any] = {}
        self.problems: list[Problem] = []

    def problem(self, path: list[object], message: str, text: str | None = None) -> None:
        self.problems.append(Problem(self.file, json_path(path), message, text))

    def run(self) -> Hierarchy:
        spec = self.spec
        domain = self.domain()
        if spec.root not in spec.subtasks and spec.root not in self.broken:
            self.problem(
                ["root"],
                f"the root {spec.root!r} is not among the subtasks"
                f"{suggest(spec.root, spec.subtasks)}; subtasks: {', '.join(spec.subtasks)}",
                spec.root,
            )
        default_planner = self.plugin("planner", spec.defaults.planner, ["defaults", "planner"])
        default_learner = self.plugin("learner", spec.defaults.learner, ["defaults", "learner"])
        subtasks: dict[str, CheckedSubtask] = {}
        for name, sub in spec.subtasks.items():
            if domain is None:  # without a domain, only what does not need one is checked
                for kind in SUBTASK_PLUGINS:
                    choice = getattr(sub, kind)
                    if choice is not None:
                        self.plugin(kind, choice, ["subtasks", name, kind])
                continue
            checked = self.subtask(domain, name, sub, default_planner, default_learner)
            if checked is not None:
                subtasks[name] = checked
        order = check_graph(spec, self.file, self.problems, unreachable=not self.broken)
        notes: list[Problem] = []
        if not self.problems and domain is not None:
            errors, notes = check_subtasks(subtasks, domain.classes, self.file)
            self.problems.extend(errors)
        if self.problems or domain is None:
            raise ProblemsError(self.problems)
        return Hierarchy(
            spec.name,
            spec.domain,
            domain,
            spec.root,
            subtasks,
            self.file,
            spec,
            order,
            [*_undiscounted(subtasks, self.file), *notes],
        )

    def domain(self) -> Domain | None:
        """The domain named by the file, or None (and a problem) when it cannot be had."""
        try:
            domain_cls = self.registry.domain(self.spec.domain)
        except LookupError as err:
            self.problem(["domain"], str(err).strip("'\""), self.spec.domain)
            return None
        try:
            domain = domain_cls()
            self.domain_classes = domain.classes
            return domain
        except Exception as err:  # a plugin's constructor: report it, do not crash
            self.problem(
                ["domain"],
                f"the domain {self.spec.domain!r} could not be created: "
                f"{type(err).__name__}: {err}",
                self.spec.domain,
            )
            return None

    # plugins --------------------------------------------------------------------------

    def plugin(self, kind: Kind, choice: PluginChoice, path: list[object]) -> PluginUse | None:
        lookup = self.registry.planner if kind == "planner" else self.registry.learner
        try:
            cls = lookup(choice.name)
        except LookupError as err:
            self.problem([*path, "name"], str(err).strip("'\""), choice.name)
            return None
        model = cls.Settings
        try:
            settings = validate_settings(cls, choice.params, kind=kind)
            out_of_range = number_problems(
                settings.model_dump(), self.file, [*path, "params"], MAX_MAGNITUDE
            )
            if out_of_range:
                self.problems.extend(out_of_range)
                return None
            return PluginUse(choice.name, settings)
        except ValidationError as err:
            self.problems.extend(
                problems_from_validation(
                    err, self.file, [*path, "params"], data=choice.params, model=model
                )
            )
        except Exception as err:  # a plugin's own validator failing: report it, do not crash
            self.problem(
                [*path, "params"],
                f"the settings of {kind} {choice.name!r} could not be checked: "
                f"{type(err).__name__}: {err}",
            )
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
        if name in domain.primitives:
            self.problem(
                path,
                f"the subtask {name!r} has the name of a primitive action of {domain.name!r}; "
                "children could not tell them apart, so rename the subtask",
                name,
            )
        if name == self.spec.root and sub.params:
            self.problem(
                [*path, "params"],
                f"the root {name!r} cannot have parameters: nothing would give them values",
                ", ".join(sub.params),
            )
        # A parameter with a bad name or type gets UNCHECKED, so its uses add no problems.
        types: dict[str, str] = {}
        for param, kind in sub.params.items():
            types[param] = UNCHECKED
            if not self.check_name([*path, "params", param], param, "a parameter"):
                continue
            if kind in domain.classes or kind in VALUE_TYPES:
                types[param] = kind
            else:
                self.problem(
                    [*path, "params", param],
                    f"unknown parameter type {kind!r}"
                    f"{suggest(kind, [*domain.classes, *VALUE_TYPES])}; use an object class "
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
        scope = Scope(domain.classes, domain.helpers, types)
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
            # every feature's expression is set here: one that failed added a problem
            features=(
                None if features is None else tuple((f, e) for f, e in features if e is not None)
            ),
            children=tuple(c for c in children if c is not None),
            share_model_across=frozenset(sub.share_model_across),
            planner=planner,
            learner=learner,
            rewards=PseudoRewards(rewards.goal, rewards.failure, rewards.step),
            gamma=sub.gamma if sub.gamma is not None else self.spec.defaults.gamma,
            description=sub.description,
            reward=sub.reward,
        )

    def child(
        self, domain: Domain, child: ChildSpec, scope: Scope, path: list[object]
    ) -> CheckedChild | None:
        before = len(self.problems)
        loops: list[Loop] = []
        unchecked: dict[str, str] = {}
        for var, over in child.for_.items():
            if not self.check_name([*path, "for", var], var, "a loop variable"):
                unchecked[var] = UNCHECKED
                continue
            loop = self.loop([*path, "for", var], domain, var, over)
            if loop is None:
                unchecked[var] = UNCHECKED
            elif var in scope.variables:
                self.problem(
                    [*path, "for", var],
                    f"loop variable {var!r} hides a parameter of the same name",
                    var,
                )
            else:
                loops.append(loop)
        inner = scope.with_variables({**{lp.var: lp.type for lp in loops}, **unchecked})
        when = self.expr(child.when, inner, [*path, "when"], "bool")
        target_params = self.child_params(domain, child.task)
        if target_params is None and child.task in self.broken:
            return None
        if target_params is None:
            known = sorted({*self.spec.subtasks, *domain.primitives})
            self.problem(
                [*path, "task"],
                f"{child.task!r} is neither a subtask of this file nor a primitive "
                f"of {domain.name!r}{suggest(child.task, known)}; known: {', '.join(known)}",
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
                    f"no value for the parameter {param!r} of {child.task!r}",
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
            known_kind = kind in domain.classes or kind in VALUE_TYPES
            if known_kind and mismatch(kind, expr.type):
                self.problem(
                    [*path, "args", param],
                    f"{child.task!r} expects {with_article(kind)} for {param!r}, "
                    f"got {with_article(expr.type)}",
                    str(raw),
                )
            args.append((param, expr))
        if len(self.problems) > before:
            return None
        return CheckedChild(
            child.task, child.task not in self.spec.subtasks, tuple(args), tuple(loops), when
        )

    def loop(self, path: list[object], domain: Domain, var: str, over: Any) -> Loop | None:
        """Check one ``for`` entry: an object class, or a non-empty list of distinct values
        of one type."""
        if isinstance(over, str):
            if over in domain.classes:
                return Loop(var, over)
            self.problem(
                path,
                f"unknown object class {over!r}{suggest(over, domain.classes)}; "
                f"known: {', '.join(domain.classes)}",
                over,
            )
            return None
        shown = json.dumps(over)
        if not over:
            self.problem(path, "a loop over values needs at least one value", shown)
            return None
        kinds = {type(v) for v in over}
        if len(kinds) > 1:
            self.problem(path, "the values of a loop must all have one type", shown)
            return None
        if len(set(over)) < len(over):
            self.problem(path, "the values of a loop must be distinct", shown)
            return None
        return Loop(var, {bool: "bool", int: "int", str: "str"}[kinds.pop()], tuple(over))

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
        subtask = f" (subtask {path[1]})" if len(path) > 1 and path[0] == "subtasks" else ""
        try:
            return parse(text, scope, expect, f"{self.file}: {json_path(path)}{subtask}")
        except ExpressionError as err:
            self.problems.append(Problem(self.file, json_path(path), err.message, text, err.column))
            return None

    def check_name(self, path: list[object], name: str, what: str) -> bool:
        """Whether ``name`` can be written in an expression without hiding a class of the
        domain (``taxi.x`` must keep meaning the taxi); a problem if not."""
        if not name.isidentifier() or keyword.iskeyword(name):
            self.problem(
                path, f"{what} must be a name usable in expressions (letters, digits, _)", name
            )
            return False
        if name in self.domain_classes:
            self.problem(
                path,
                f"{what} cannot be named {name!r}: it would hide the class {name!r} in expressions",
                name,
            )
            return False
        return True


def _undiscounted(subtasks: Mapping[str, CheckedSubtask], file: str) -> list[Problem]:
    """A note when ``gamma = 1`` meets pseudo-rewards without a step cost: a policy that
    never ends is then worth 0, as much as any that ends, so values mean little."""
    names = [n for n, s in subtasks.items() if s.gamma >= 1.0 and s.rewards.step >= 0]
    if not names:
        return []
    return [
        Problem(
            file,
            "gamma",
            f"gamma = 1 with no step cost in subtask(s) {', '.join(names)}: undiscounted "
            "values need a proper goal or a step cost (a negative pseudo-reward 'step'), "
            "or a subtask may wander for ever",
        )
    ]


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
