"""The hierarchy expression language: parsed once, checked, compiled to closures.

An expression is Python-like text (``taxi.x == d.x and not p.in_taxi``) parsed with
:mod:`ast` and accepted only if every node is one of a small whitelist: literals, names of
parameters, bound variables and object classes, attribute access on objects, comparisons,
``and``/``or``/``not``, arithmetic, ``x if c else y``, the domain's helper functions, and the
quantifiers ``all``/``any``/``count``/``sum``/``min``/``max`` over an object class
(``all(passenger_at_goal(p) for p in passenger)``).  Nothing else parses: no imports, no
attribute walks beyond the domain's attributes, no evaluation of raw text.

Checking happens once at load time against the domain's classes (:func:`parse`); binding to a
task (:meth:`Expr.bind`) resolves every object attribute to a constant (static objects) or a
slot of the state tuple, so evaluating is a chain of small closures.
"""

from __future__ import annotations

import ast
import operator
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from palm_framework.errors import RunError
from palm_framework.protocols import ClassSpec, HelperSpec, Task
from palm_framework.util.suggest import suggest

Compiled = Callable[[Any], Any]
"""A bound expression: called with a ground state, returns a value."""

VALUE_TYPES = ("int", "bool", "str", "float", "any")

QUANTIFIERS = ("all", "any", "count", "sum", "min", "max", "tuple")
BUILTINS = ("abs",)

#: Longest expression text accepted: hierarchy expressions are one-liners, and a bound keeps
#: a hostile file from making the parser work hard.
MAX_LENGTH = 4000
#: Deepest nesting of sub-expressions accepted; the checker and the compiled closures recurse
#: once per level, so this keeps both far from Python's recursion limit.
MAX_DEPTH = 60
#: Most quantifier loops that may run inside one another (``for a in c for b in c`` is two).
MAX_LOOPS = 4

_NUMBER_TYPES = ("int", "float", "bool")

UNCHECKED = "?"
"""The type given to a variable whose declared type is wrong (and already reported): what
uses it is not checked further, so one mistake makes one problem, not one per use."""


class EvaluationError(RunError):
    """An expression that raised while a run evaluated it; ``cause`` is what it raised."""

    def __init__(self, message: str, cause: str = "") -> None:
        super().__init__(message)
        self.cause = cause

    def __reduce__(self) -> tuple[type, tuple[str, str]]:
        return (type(self), (str(self), self.cause))


class ExpressionError(ValueError):
    """An expression that does not parse or check; ``text`` and ``column`` point at it.

    ``column`` counts characters of ``text`` from 0 (the message shows it from 1).
    """

    def __init__(self, message: str, text: str, column: int | None = None) -> None:
        self.message = message
        self.text = text
        self.column = column
        where = f" (column {column + 1})" if column is not None else ""
        super().__init__(f"{message}{where} in {text!r}")


@dataclass(frozen=True)
class Scope:
    """What names an expression may use: the domain's vocabulary plus typed variables.

    ``variables`` maps a parameter or loop variable to its type: an object class name or a
    value type (``int``, ``bool``, ``str``...).
    """

    classes: Mapping[str, ClassSpec]
    helpers: Mapping[str, HelperSpec]
    variables: Mapping[str, str]

    def with_variables(self, extra: Mapping[str, str]) -> Scope:
        return Scope(self.classes, self.helpers, {**self.variables, **extra})


# ----------------------------------------------------------------------------- nodes
#
# Each checked node knows its static type (a class name for object references, else a
# value type) and binds to a closure given a task and the values of free variables.

Env = Mapping[str, Any]


class Expr:
    """A checked expression, ready to bind to any task of its domain."""

    type: str = "any"
    text: str = ""
    #: where the expression was written, for run-time errors: "FILE: JSON path (subtask S)"
    where: str = ""

    def failed(self, err: BaseException, state: Any, env: Env) -> EvaluationError:
        """The run-time error of an evaluation that raised ``err`` (a division by a zero
        difference, an order of mixed types...): where, what, with what, in which state."""
        bound = ", ".join(f"{k} = {v!r}" for k, v in env.items())
        shown = repr(state)
        shown = shown if len(shown) <= 300 else shown[:297] + "..."
        cause = f"{type(err).__name__}: {err}"
        return EvaluationError(
            f"{self.where or 'an expression'}: cannot evaluate {self.text!r}"
            f"{' with ' + bound if bound else ''} in state {shown}: {cause}",
            cause,
        )

    def bind(self, task: Task, env: Env) -> Compiled:
        raise NotImplementedError

    def constant(self, task: Task, env: Env) -> tuple[bool, Any]:
        """``(True, value)`` when the value does not depend on the state."""
        return False, None


def _const(value: Any) -> Compiled:
    return lambda _s: value


@dataclass
class Literal(Expr):
    value: Any
    type: str = "any"

    def bind(self, task: Task, env: Env) -> Compiled:
        return _const(self.value)

    def constant(self, task: Task, env: Env) -> tuple[bool, Any]:
        return True, self.value


@dataclass
class Variable(Expr):
    """A parameter or loop variable; an object variable evaluates to the object's name."""

    name: str
    type: str = "any"

    def bind(self, task: Task, env: Env) -> Compiled:
        return _const(env[self.name])

    def constant(self, task: Task, env: Env) -> tuple[bool, Any]:
        return True, env[self.name]


@dataclass
class Unchecked(Expr):
    """A use of an :data:`UNCHECKED` variable: accepted by the checker, never bound."""

    type: str = "any"

    def bind(self, task: Task, env: Env) -> Compiled:
        raise ExpressionError("the expression uses a variable of unknown type", self.text)


@dataclass
class SingleObject(Expr):
    """A class name used as an object: the class's only object (``taxi``, ``agent``)."""

    cls: str
    type: str = "any"

    def _name(self, task: Task) -> str:
        names = _objects_of(task, self.cls)
        if len(names) != 1:
            raise ExpressionError(
                f"{self.cls!r} names a class with {len(names)} objects in this task, "
                "so it cannot stand for one object",
                self.text,
            )
        return names[0]

    def bind(self, task: Task, env: Env) -> Compiled:
        return _const(self._name(task))

    def constant(self, task: Task, env: Env) -> tuple[bool, Any]:
        return True, self._name(task)


@dataclass
class AttributeOf(Expr):
    """``obj.attr``: a constant for static objects, a state slot for dynamic ones."""

    base: Expr
    attr: str
    cls: str
    type: str = "any"

    def bind(self, task: Task, env: Env) -> Compiled:
        static = task.static_objects.get(self.cls)
        is_const, name = self.base.constant(task, env)
        if static is not None:
            if is_const:
                return _const(_static_value(static, name, self.attr, self.text))
            base = self.base.bind(task, env)
            table = {obj: attrs[self.attr] for obj, attrs in static.items()}
            return lambda s: table.get(base(s))
        layout = task.layout
        if is_const:
            index = layout.index(name, self.attr)
            return lambda s: s.values[index]
        base = self.base.bind(task, env)
        slots = {obj: layout.index(obj, self.attr) for obj in layout.objects.get(self.cls, ())}

        def attribute(s: Any) -> Any:
            try:
                return s.values[slots[base(s)]]
            except _FAILURES as err:
                raise self.failed(err, s, env) from None

        return attribute

    def constant(self, task: Task, env: Env) -> tuple[bool, Any]:
        static = task.static_objects.get(self.cls)
        if static is None:
            return False, None
        is_const, name = self.base.constant(task, env)
        if not is_const:
            return False, None
        return True, _static_value(static, name, self.attr, self.text)


def _static_value(static: Mapping[str, Mapping[str, Any]], name: Any, attr: str, text: str) -> Any:
    try:
        return static[name][attr]
    except KeyError:
        raise ExpressionError(f"no static object {name!r} with attribute {attr!r}", text) from None


def _objects_of(task: Task, cls: str) -> tuple[str, ...]:
    static = task.static_objects.get(cls)
    if static is not None:
        return tuple(static)
    return task.layout.objects.get(cls, ())


def _numeric(op: Callable[[Any, Any], Any], symbol: str) -> Callable[[Any, Any], Any]:
    """``op`` refused on strings and tuples, so repetition (``'x' * 10**12``) or ``%``
    formatting can never run, even where the checker could not know the operand types."""

    def apply(a: Any, b: Any) -> Any:
        if isinstance(a, _SEQUENCES) or isinstance(b, _SEQUENCES):
            raise TypeError(f"{symbol!r} works on numbers, got {a!r} and {b!r}")
        return op(a, b)

    return apply


_SEQUENCES = (str, bytes, tuple, list)
#: What evaluating our own operators can raise on values the checker could not type.
_FAILURES = (ArithmeticError, TypeError, ValueError, LookupError, AttributeError)
_BINARY_SYMBOLS: dict[type, str] = {
    ast.Add: "+",
    ast.Sub: "-",
    ast.Mult: "*",
    ast.Div: "/",
    ast.FloorDiv: "//",
    ast.Mod: "%",
}
_BINARY: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: _numeric(operator.add, "+"),
    ast.Sub: _numeric(operator.sub, "-"),
    ast.Mult: _numeric(operator.mul, "*"),
    ast.Div: _numeric(operator.truediv, "/"),
    ast.FloorDiv: _numeric(operator.floordiv, "//"),
    ast.Mod: _numeric(operator.mod, "%"),
}


_COMPARE: dict[type, Callable[[Any, Any], Any]] = {
    ast.Eq: operator.eq,
    ast.NotEq: operator.ne,
    ast.Lt: operator.lt,
    ast.LtE: operator.le,
    ast.Gt: operator.gt,
    ast.GtE: operator.ge,
    ast.In: lambda a, b: a in b,
    ast.NotIn: lambda a, b: a not in b,
}


@dataclass
class Apply(Expr):
    """A pure function of sub-expressions (operators, comparisons, builtins)."""

    fn: Callable[..., Any]
    args: tuple[Expr, ...]
    type: str = "any"

    def bind(self, task: Task, env: Env) -> Compiled:
        consts = [a.constant(task, env) for a in self.args]
        if all(c for c, _ in consts):
            return _const(self._compute(*(v for _, v in consts)))
        fn = self.fn
        parts = [
            _const(v) if c else a.bind(task, env)
            for (c, v), a in zip(consts, self.args, strict=True)
        ]
        # The try blocks cost nothing until something raises (Python 3.11).
        if len(parts) == 1:
            (a,) = parts

            def apply1(s: Any) -> Any:
                try:
                    return fn(a(s))
                except _FAILURES as err:
                    raise self.failed(err, s, env) from None

            return apply1
        if len(parts) == 2:
            a, b = parts

            def apply2(s: Any) -> Any:
                try:
                    return fn(a(s), b(s))
                except _FAILURES as err:
                    raise self.failed(err, s, env) from None

            return apply2

        def apply(s: Any) -> Any:
            try:
                return fn(*(p(s) for p in parts))
            except _FAILURES as err:
                raise self.failed(err, s, env) from None

        return apply

    def constant(self, task: Task, env: Env) -> tuple[bool, Any]:
        consts = [a.constant(task, env) for a in self.args]
        if all(c for c, _ in consts):
            return True, self._compute(*(v for _, v in consts))
        return False, None

    def _compute(self, *values: Any) -> Any:
        """``fn`` on values known at bind time; a failure names the expression."""
        try:
            return self.fn(*values)
        except (ArithmeticError, TypeError, ValueError) as err:
            raise ExpressionError(f"cannot be computed: {err}", self.text) from None


@dataclass
class Chain(Expr):
    """Chained comparison ``a < b <= c`` (each operand evaluated once)."""

    ops: tuple[Callable[[Any, Any], Any], ...]
    operands: tuple[Expr, ...]
    type: str = "bool"

    def bind(self, task: Task, env: Env) -> Compiled:
        parts = [o.bind(task, env) for o in self.operands]
        ops = self.ops
        if len(ops) == 1:
            op, (a, b) = ops[0], parts

            def compare(s: Any) -> Any:
                try:
                    return op(a(s), b(s))
                except _FAILURES as err:
                    raise self.failed(err, s, env) from None

            return compare

        def chain(s: Any) -> bool:
            try:
                left = parts[0](s)
                for op, part in zip(ops, parts[1:], strict=True):
                    right = part(s)
                    if not op(left, right):
                        return False
                    left = right
                return True
            except _FAILURES as err:
                raise self.failed(err, s, env) from None

        return chain


@dataclass
class Logic(Expr):
    """``and`` / ``or`` with short-circuit; the value is a bool."""

    is_and: bool
    parts: tuple[Expr, ...]
    type: str = "bool"

    def bind(self, task: Task, env: Env) -> Compiled:
        parts = tuple(p.bind(task, env) for p in self.parts)
        if len(parts) == 2:
            a, b = parts
            if self.is_and:
                return lambda s: bool(a(s) and b(s))
            return lambda s: bool(a(s) or b(s))
        if self.is_and:
            return lambda s: all(p(s) for p in parts)
        return lambda s: any(p(s) for p in parts)


@dataclass
class Choice(Expr):
    """``then if cond else other``."""

    cond: Expr
    then: Expr
    other: Expr
    type: str = "any"

    def bind(self, task: Task, env: Env) -> Compiled:
        c, t, o = (e.bind(task, env) for e in (self.cond, self.then, self.other))
        return lambda s: t(s) if c(s) else o(s)


@dataclass
class HelperCall(Expr):
    """A domain helper, bound to the task and called as ``f(state, *args)``."""

    name: str
    args: tuple[Expr, ...]
    type: str = "any"

    def bind(self, task: Task, env: Env) -> Compiled:
        fn = task.helper(self.name)
        parts = [a.bind(task, env) for a in self.args]
        if not parts:
            return fn
        # A helper is a plugin's code: any exception of it (not ours) becomes a RunError.
        if len(parts) == 1:
            (a,) = parts

            def call1(s: Any) -> Any:
                try:
                    return fn(s, a(s))
                except RunError:
                    raise
                except Exception as err:
                    raise self.failed(err, s, env) from None

            return call1
        if len(parts) == 2:
            a, b = parts

            def call2(s: Any) -> Any:
                try:
                    return fn(s, a(s), b(s))
                except RunError:
                    raise
                except Exception as err:
                    raise self.failed(err, s, env) from None

            return call2

        def call(s: Any) -> Any:
            try:
                return fn(s, *(p(s) for p in parts))
            except RunError:
                raise
            except Exception as err:
                raise self.failed(err, s, env) from None

        return call


_REDUCERS: dict[str, Callable[[list[Any]], Any]] = {
    "all": all,
    "any": any,
    "count": lambda values: sum(1 for v in values if v),
    "sum": sum,
    "min": lambda values: min(values, default=None),
    "max": lambda values: max(values, default=None),
    "tuple": tuple,
}


@dataclass
class Quantifier(Expr):
    """``q(body for v in cls [if cond] ...)``: expanded over the task's objects at bind time."""

    reducer: str
    body: Expr
    loops: tuple[tuple[str, str], ...]
    conditions: tuple[tuple[Expr, ...], ...]
    type: str = "any"

    def bind(self, task: Task, env: Env) -> Compiled:
        bodies: list[tuple[Compiled, tuple[Compiled, ...]]] = []
        for bound in self._environments(task, env, 0):
            conds = tuple(c.bind(task, bound) for level in self.conditions for c in level)
            bodies.append((self.body.bind(task, bound), conds))
        reduce = _REDUCERS[self.reducer]
        if self.reducer in ("all", "any") and all(not c for _, c in bodies):
            fns = tuple(b for b, _ in bodies)
            if self.reducer == "all":
                return lambda s: all(f(s) for f in fns)
            return lambda s: any(f(s) for f in fns)
        if all(not c for _, c in bodies):
            fns = tuple(b for b, _ in bodies)

            def reduced(s: Any) -> Any:
                try:
                    return reduce([f(s) for f in fns])
                except _FAILURES as err:
                    raise self.failed(err, s, env) from None

            return reduced

        def evaluate(s: Any) -> Any:
            try:
                return reduce([b(s) for b, conds in bodies if all(c(s) for c in conds)])
            except _FAILURES as err:
                raise self.failed(err, s, env) from None

        return evaluate

    def _environments(self, task: Task, env: Env, level: int):
        if level == len(self.loops):
            yield env
            return
        var, cls = self.loops[level]
        for name in _objects_of(task, cls):
            yield from self._environments(task, {**env, var: name}, level + 1)


# ----------------------------------------------------------------------------- parser


def parse(text: str, scope: Scope, expect: str | None = None, where: str = "") -> Expr:
    """Parse and check ``text`` in ``scope``; raise :class:`ExpressionError` if it is bad.

    ``expect="bool"`` rejects expressions that are clearly not predicates (an object, a
    number literal).  Nothing of ``text`` is ever evaluated: it is only parsed to a tree,
    and only whitelisted nodes become closures.
    """
    if not isinstance(text, str) or not text.strip():
        raise ExpressionError("an expression must be a non-empty string", str(text))
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            f"the expression is {len(text)} characters long; at most {MAX_LENGTH} are allowed",
            text,
        )
    lead = len(text) - len(text.lstrip())
    # Newlines become spaces (one for one, so columns stay right): an expression is one line.
    source = text.strip().replace("\r", " ").replace("\n", " ")
    for i, char in enumerate(source):
        if char == "\0" or "\ud800" <= char <= "\udfff":
            raise ExpressionError(f"the character {char!r} is not allowed", text, lead + i)
    try:
        with warnings.catch_warnings():
            # e.g. "invalid escape sequence": Python would print it on the user's terminal
            warnings.simplefilter("ignore")
            tree = ast.parse(source, mode="eval")
    except SyntaxError as err:
        column = None
        if err.lineno == 1 and err.offset is not None:
            # offset 0: the parser ran out of text, so point just past its end
            offset = err.offset - 1 if err.offset > 0 else len(source)
            column = lead + min(offset, len(source))
        raise ExpressionError(f"syntax error: {err.msg}", text, column) from None
    except (MemoryError, RecursionError, ValueError):
        raise ExpressionError("the expression nests too deeply", text) from None
    _ascii_names(tree, source, text, lead)
    try:
        expr = _Checker(text, scope, source, lead, where).visit(tree.body)
    except RecursionError:
        raise ExpressionError("the expression nests too deeply", text) from None
    if expect == "bool" and expr.type not in ("bool", "any"):
        raise ExpressionError(
            f"expected a condition (true or false), got {with_article(expr.type)}", text, lead
        )
    return expr


def mismatch(expected: str, got: str) -> bool:
    """Whether a value of static type ``got`` surely cannot fill a parameter of ``expected``
    (a subtask's, a primitive's or a typed helper's)."""
    if UNCHECKED in (expected, got) or "any" in (expected, got) or expected == got:
        return False
    if expected == "float" and got == "int":
        return False
    # an object fits a str parameter: its name is a string
    return not (expected == "str" and got not in VALUE_TYPES and got not in ("none", "tuple"))


def with_article(kind: str) -> str:
    """``int`` -> ``an int``, ``passenger`` -> ``a passenger``, ``none`` -> ``None``."""
    if kind == "none":
        return "None"
    return f"an {kind}" if kind[:1] in "aeiou" else f"a {kind}"


def _ascii_names(tree: ast.AST, source: str, text: str, lead: int) -> None:
    """Refuse a non-ASCII character outside string literals: Python folds lookalikes
    (full-width or bold-math letters) into ASCII names, so a lookalike of ``taxi`` would
    pass as ``taxi``."""
    if source.isascii():
        return
    literals = [
        (n.col_offset, n.end_col_offset or n.col_offset)
        for n in ast.walk(tree)
        if isinstance(n, ast.Constant) and isinstance(n.value, str)
    ]
    offset = 0
    for i, char in enumerate(source):
        if not char.isascii() and not any(a <= offset < b for a, b in literals):
            raise ExpressionError(
                f"names are plain ASCII; {char!r} (U+{ord(char):04X}) is not (Python would "
                "read a lookalike as an ASCII letter)",
                text,
                lead + i,
            )
        offset += len(char.encode("utf-8"))


def _source(node: ast.AST, limit: int = 60) -> str:
    """A sub-expression as messages show it: shortened, and never failing on a deep one."""
    try:
        text = ast.unparse(node)
    except RecursionError:
        return "(a deeply nested expression)"
    return text if len(text) <= limit else text[: limit - 3] + "..."


class _Checker:
    def __init__(self, text: str, scope: Scope, source: str, lead: int, where: str = "") -> None:
        self.text = text
        self.where = where
        self.scope = scope
        self.source_bytes = source.encode("utf-8")
        self.lead = lead
        self.depth = 0
        self.loops = 0  # loop variables in scope at the node being checked

    def column(self, byte_offset: int | None) -> int | None:
        """A character column of ``text`` from one of :mod:`ast`'s UTF-8 byte offsets."""
        if byte_offset is None:
            return None
        prefix = self.source_bytes[:byte_offset].decode("utf-8", errors="ignore")
        return self.lead + len(prefix)

    def fail(self, node: ast.AST, message: str, offset: int | None = None) -> ExpressionError:
        if offset is None:
            offset = getattr(node, "col_offset", None)
        return ExpressionError(message, self.text, self.column(offset))

    def visit(self, node: ast.AST, scope: Scope | None = None) -> Expr:
        saved = self.scope
        if scope is not None:
            self.scope = scope
        self.depth += 1
        try:
            if self.depth > MAX_DEPTH:
                raise self.fail(
                    node, f"the expression nests too deeply (more than {MAX_DEPTH} levels)"
                )
            method = getattr(self, f"visit_{type(node).__name__}", None)
            if method is None:
                raise self.fail(node, f"{_describe(node)} is not allowed in hierarchy expressions")
            expr = method(node)
            expr.text = self.text
            expr.where = self.where
            if isinstance(expr, Apply | Chain) and all(
                isinstance(e, Literal) for e in _operands(expr)
            ):
                self.fold(node, expr)
            return expr
        finally:
            self.depth -= 1
            self.scope = saved

    def fold(self, node: ast.AST, expr: Expr) -> None:
        """Compute a sub-expression of literals now, so ``1 / 0`` is a load-time error."""
        try:
            expr.bind(None, {})(None)  # type: ignore[arg-type]  # literals need no task
        except ExpressionError as err:
            raise self.fail(node, err.message) from None
        except EvaluationError as err:
            raise self.fail(node, f"cannot be computed: {err.cause}") from None
        except (ArithmeticError, TypeError, ValueError) as err:
            raise self.fail(node, f"cannot be computed: {err}") from None

    # literals and names -------------------------------------------------------------

    def visit_Constant(self, node: ast.Constant) -> Expr:
        value = node.value
        if isinstance(value, bool):
            return Literal(value, "bool")
        if isinstance(value, int):
            return Literal(value, "int")
        if isinstance(value, float):
            return Literal(value, "float")
        if isinstance(value, str):
            return Literal(value, "str")
        if value is None:
            return Literal(None, "none")
        raise self.fail(node, f"the literal {value!r} is not allowed")

    def visit_Name(self, node: ast.Name) -> Expr:
        name = node.id
        if name in self.scope.variables:
            if self.scope.variables[name] == UNCHECKED:
                return Unchecked()
            return Variable(name, self.scope.variables[name])
        if name in self.scope.classes:
            return SingleObject(name, name)
        if name in self.scope.helpers:
            params = ", ".join(self.scope.helpers[name].params)
            raise self.fail(node, f"{name!r} is a function; call it as {name}({params})")
        known = [*self.scope.variables, *self.scope.classes]
        listed = ", ".join(known) or "none"
        raise self.fail(node, f"unknown name {name!r}{suggest(name, known)}; known: {listed}")

    def visit_Tuple(self, node: ast.Tuple) -> Expr:
        return Apply(lambda *v: v, tuple(self.visit(e) for e in node.elts), "tuple")

    visit_List = visit_Tuple

    # attributes ----------------------------------------------------------------------

    def visit_Attribute(self, node: ast.Attribute) -> Expr:
        base = self.visit(node.value)
        if isinstance(base, Unchecked):
            return Unchecked()
        cls = self.scope.classes.get(base.type)
        # Point at the attribute's name, not at the start of the object it is read from.
        at = None
        if node.end_col_offset is not None:
            at = node.end_col_offset - len(node.attr.encode("utf-8"))
        if cls is None:
            raise self.fail(
                node,
                f"{_source(node.value)!r} is {with_article(base.type)}, not an object, "
                f"so it has no attribute {node.attr!r}",
                at,
            )
        if node.attr not in cls.attributes:
            known = ", ".join(cls.attributes)
            raise self.fail(
                node,
                f"class {cls.name!r} has no attribute {node.attr!r}"
                f"{suggest(node.attr, cls.attributes)} (its attributes: {known})",
                at,
            )
        return AttributeOf(base, node.attr, cls.name, cls.attributes[node.attr])

    # operators -----------------------------------------------------------------------

    def visit_BoolOp(self, node: ast.BoolOp) -> Expr:
        return Logic(isinstance(node.op, ast.And), tuple(self.visit(v) for v in node.values))

    def visit_UnaryOp(self, node: ast.UnaryOp) -> Expr:
        operand = self.visit(node.operand)
        if isinstance(node.op, ast.Not):
            return Apply(operator.not_, (operand,), "bool")
        if isinstance(node.op, ast.USub | ast.UAdd):
            self.need_number(
                node.operand, operand, "'-'" if isinstance(node.op, ast.USub) else "'+'"
            )
            if isinstance(node.op, ast.UAdd):
                return operand
            return Apply(
                operator.neg, (operand,), "int" if operand.type == "bool" else operand.type
            )
        raise self.fail(node, f"the operator {_describe(node.op)} is not allowed")

    def visit_BinOp(self, node: ast.BinOp) -> Expr:
        fn = _BINARY.get(type(node.op))
        if fn is None:
            raise self.fail(node, f"the operator {_describe(node.op)} is not allowed")
        left, right = self.visit(node.left), self.visit(node.right)
        symbol = _BINARY_SYMBOLS[type(node.op)]
        self.need_number(node.left, left, repr(symbol))
        self.need_number(node.right, right, repr(symbol))
        divides = isinstance(node.op, ast.Div | ast.FloorDiv | ast.Mod)
        if divides and not isinstance(left, Literal) and _is_zero(right):
            raise self.fail(
                node.right, f"{symbol!r} divides by zero: {_source(node.right)!r} is always 0"
            )
        types = {left.type, right.type}
        if "any" in types:
            kind = "any"
        elif "float" in types or isinstance(node.op, ast.Div):
            kind = "float"
        else:
            kind = "int"
        return Apply(fn, (left, right), kind)

    def need_number(self, node: ast.AST, expr: Expr, what: str) -> None:
        if expr.type not in (*_NUMBER_TYPES, "any"):
            raise self.fail(
                node, f"{what} works on numbers; {_source(node)!r} is {with_article(expr.type)}"
            )

    def visit_Compare(self, node: ast.Compare) -> Expr:
        ops = []
        for op in node.ops:
            fn = _COMPARE.get(type(op))
            if fn is None:
                raise self.fail(node, f"the comparison {_describe(op)} is not allowed")
            ops.append(fn)
        operands = (self.visit(node.left), *(self.visit(c) for c in node.comparators))
        nodes = (node.left, *node.comparators)
        for i, op in enumerate(node.ops):
            left, right = operands[i], operands[i + 1]
            if isinstance(op, ast.In | ast.NotIn):
                # Object names are strings, but 'p in passenger' testing for a substring of a
                # name would be a trap: only tuples and plain strings can be looked inside.
                if right.type not in ("tuple", "str", "any"):
                    raise self.fail(
                        nodes[i + 1],
                        f"'in' looks inside a tuple or a string; "
                        f"{_source(nodes[i + 1])!r} is {with_article(right.type)}",
                    )
            elif not isinstance(op, ast.Eq | ast.NotEq):
                kinds = {_kind(left.type), _kind(right.type)}
                if "none" in kinds or ("any" not in kinds and len(kinds) > 1):
                    a, b = _source(nodes[i]), _source(nodes[i + 1])
                    raise self.fail(
                        nodes[i],
                        f"cannot order {with_article(left.type)} ({a!r}) against "
                        f"{with_article(right.type)} ({b!r})",
                    )
        return Chain(tuple(ops), operands)

    def visit_IfExp(self, node: ast.IfExp) -> Expr:
        then, other = self.visit(node.body), self.visit(node.orelse)
        kind = then.type if then.type == other.type else "any"
        return Choice(self.visit(node.test), then, other, kind)

    # calls and quantifiers -------------------------------------------------------------

    def visit_Call(self, node: ast.Call) -> Expr:
        if not isinstance(node.func, ast.Name):
            raise self.fail(
                node, "only the domain's helper functions and quantifiers can be called"
            )
        if node.keywords:
            raise self.fail(node, "keyword arguments are not allowed")
        for arg in node.args:
            if isinstance(arg, ast.Starred):
                raise self.fail(arg, "unpacking (*) is not allowed in hierarchy expressions")
        name = node.func.id
        if (
            name in QUANTIFIERS
            and len(node.args) == 1
            and isinstance(node.args[0], ast.GeneratorExp | ast.ListComp)
        ):
            return self._quantifier(name, node.args[0])
        if name == "abs":
            if len(node.args) != 1:
                raise self.fail(node, f"abs() takes 1 argument, got {len(node.args)}")
            (operand,) = (self.visit(a) for a in node.args)
            self.need_number(node.args[0], operand, "abs()")
            return Apply(abs, (operand,), "int" if operand.type == "bool" else operand.type)
        if name in ("min", "max") and len(node.args) >= 2:
            args = tuple(self.visit(a) for a in node.args)
            types = {a.type for a in args}
            kinds = {_kind(t) for t in types}
            if "none" in kinds or ("any" not in kinds and len(kinds) > 1):
                raise self.fail(node, f"{name}() cannot compare {', '.join(sorted(types))}")
            return Apply(
                min if name == "min" else max, args, types.pop() if len(types) == 1 else "any"
            )
        if name in QUANTIFIERS:
            extra = " or two or more values" if name in ("min", "max") else ""
            raise self.fail(
                node,
                f"{name}() takes one generator, as in {name}(... for x in some_class){extra}",
            )
        helper = self.scope.helpers.get(name)
        if helper is None:
            known = [*self.scope.helpers, *QUANTIFIERS, *BUILTINS]
            raise self.fail(
                node,
                f"unknown function {name!r}{suggest(name, known)}; "
                f"the functions are: {', '.join(known)}",
            )
        if len(node.args) != len(helper.params):
            raise self.fail(
                node,
                f"{name}() takes {len(helper.params)} argument(s) "
                f"({', '.join(helper.params)}), got {len(node.args)}",
            )
        args = tuple(self.visit(a) for a in node.args)
        for arg, param, expr in zip(node.args, helper.params, args, strict=True):
            if expr.type == "none":
                raise self.fail(arg, f"{name}() cannot take None (its argument {param!r})")
        self._check_helper_types(name, helper, node.args, args)
        return HelperCall(name, args, helper.returns)

    def _check_helper_types(
        self, name: str, helper: HelperSpec, nodes: list[ast.expr], args: tuple[Expr, ...]
    ) -> None:
        """Refuse an argument whose static type cannot fill the helper's declared
        ``param_types`` (an untyped helper, or a type it does not know, accepts anything)."""
        types = tuple(helper.param_types or ())
        if len(types) != len(helper.params):
            return
        known = (*VALUE_TYPES, "tuple", *self.scope.classes)
        for node, param, kind, expr in zip(nodes, helper.params, types, args, strict=True):
            if kind in known and mismatch(kind, expr.type):
                raise self.fail(
                    node,
                    f"{name}() takes {with_article(kind)} as {param!r}; "
                    f"{_source(node)!r} is {with_article(expr.type)}",
                )

    def visit_ListComp(self, node: ast.ListComp) -> Expr:
        return self._quantifier("tuple", node)

    def _quantifier(self, reducer: str, node: ast.GeneratorExp | ast.ListComp) -> Expr:
        saved_loops = self.loops
        try:
            return self._checked_quantifier(reducer, node)
        finally:
            self.loops = saved_loops

    def _checked_quantifier(self, reducer: str, node: ast.GeneratorExp | ast.ListComp) -> Expr:
        loops: list[tuple[str, str]] = []
        conditions: list[tuple[Expr, ...]] = []
        scope = self.scope
        for gen in node.generators:
            # Binding expands a loop over every object, so nested loops multiply: bound them.
            self.loops += 1
            if self.loops > MAX_LOOPS:
                raise self.fail(
                    gen.target,
                    f"more than {MAX_LOOPS} loops inside one another; each multiplies the work",
                )
            if not isinstance(gen.target, ast.Name):
                raise self.fail(gen.target, "a loop variable must be a single name")
            if gen.is_async:
                raise self.fail(gen.target, "async loops are not allowed")
            if not isinstance(gen.iter, ast.Name) or gen.iter.id not in scope.classes:
                hint = suggest(gen.iter.id, scope.classes) if isinstance(gen.iter, ast.Name) else ""
                raise self.fail(
                    gen.iter,
                    f"loops run over an object class; {_source(gen.iter)!r} is not one"
                    f"{hint}; the classes are: {', '.join(scope.classes)}",
                )
            scope = scope.with_variables({gen.target.id: gen.iter.id})
            loops.append((gen.target.id, gen.iter.id))
            conditions.append(tuple(self.visit(c, scope) for c in gen.ifs))
        body = self.visit(node.elt, scope)
        if reducer == "sum":
            self.need_number(node.elt, body, "sum()")
        kind = {"all": "bool", "any": "bool", "count": "int", "tuple": "tuple"}.get(reducer, "any")
        if reducer == "sum" and body.type in ("int", "bool"):
            kind = "int"
        elif reducer in ("min", "max") or (reducer == "sum" and body.type == "float"):
            kind = body.type
        return Quantifier(reducer, body, tuple(loops), tuple(conditions), kind)


def _describe(node: ast.AST) -> str:
    names = {
        "Lambda": "a lambda",
        "Subscript": "indexing",
        "Starred": "unpacking",
        "Dict": "a dict",
        "Set": "a set",
        "JoinedStr": "an f-string",
        "NamedExpr": ":=",
        "Await": "await",
        "Yield": "yield",
        "Pow": "'**'",
        "BitAnd": "'&'",
        "BitOr": "'|'",
        "BitXor": "'^'",
        "LShift": "'<<'",
        "RShift": "'>>'",
        "Invert": "'~'",
        "Is": "'is'",
        "IsNot": "'is not'",
        "MatMult": "'@'",
        "Slice": "a slice",
        "SetComp": "a set",
        "DictComp": "a dict",
        "GeneratorExp": "a generator outside all/any/count/sum/min/max/tuple",
        "Not": "'not'",
    }
    return names.get(type(node).__name__, type(node).__name__)


def _is_zero(expr: Expr) -> bool:
    """Whether ``expr`` is made of literals only and its value is 0."""
    if isinstance(expr, Literal):
        return expr.value == 0 and expr.value is not None
    if isinstance(expr, Apply) and all(isinstance(e, Literal) for e in expr.args):
        try:
            return expr.bind(None, {})(None) == 0  # type: ignore[arg-type]  # no task: literals
        except Exception:
            return False
    return False


def _operands(expr: Apply | Chain) -> tuple[Expr, ...]:
    return expr.args if isinstance(expr, Apply) else expr.operands


def _kind(type_name: str) -> str:
    """What an expression's values are made of, for checking comparisons: number, text
    (strings and object names), tuple, none or any."""
    if type_name in _NUMBER_TYPES:
        return "number"
    if type_name in ("tuple", "none", "any"):
        return type_name
    return "text"
