"""The hierarchy expression language on real Taxi states: every construct, every check.

Values are exact; every rejected text must raise :class:`ExpressionError` naming the text and
the column of the offending part, before anything of it can run.
"""

from __future__ import annotations

import builtins
import contextlib
import warnings
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from palm_framework.domains.taxi import LAYOUTS, TaxiDomain, TaxiOptions, TaxiTask
from palm_framework.errors import RunError
from palm_framework.hierarchy.expressions import (
    MAX_DEPTH,
    MAX_LENGTH,
    MAX_LOOPS,
    ExpressionError,
    Scope,
    parse,
)
from palm_framework.state import State

DOMAIN = TaxiDomain()
#: Parameters of every type the language knows, as a subtask could declare them.
VARIABLES = {
    "p": "passenger",
    "d": "depot",
    "n": "int",
    "flag": "bool",
    "name": "str",
    "v": "any",
}
ENV = {"p": "p0", "d": "G", "n": 3, "flag": True, "name": "R", "v": 2}
SCOPE = Scope(DOMAIN.classes, DOMAIN.helpers, VARIABLES)


def classic_task() -> TaxiTask:
    """Dietterich's 5x5 grid: R(0,4) G(4,4) B(3,0) Y(0,0); taxi (0,3); p0 at B going to R."""
    return DOMAIN.sample_task(TaxiOptions(layout="classic"), np.random.default_rng(0))


def three_passengers() -> TaxiTask:
    """The classic grid with p0 B->R, p1 Y->G, p2 R->B."""
    return TaxiTask(LAYOUTS["classic"], [("B", "R"), ("Y", "G"), ("R", "B")])


def three_state(task: TaxiTask) -> State:
    """Taxi at (3, 0) carrying p0 (goal R); p1 stands on G, its goal; p2 waits on R (goal B)."""
    s = task.initial_state()
    return s.replace(
        [
            ("taxi", "x", 3),
            ("taxi", "y", 0),
            ("p0", "in_taxi", True),
            ("p1", "x", 4),
            ("p1", "y", 4),
        ]
    )


def evaluate(text: str, state: State | None = None, task: TaxiTask | None = None, **env: Any):
    task = task or classic_task()
    state = state if state is not None else task.initial_state()
    expr = parse(text, SCOPE)
    return expr.bind(task, {**ENV, **env})(state)


def rejected(text: str, scope: Scope = SCOPE, expect: str | None = None) -> ExpressionError:
    with pytest.raises(ExpressionError) as info:
        parse(text, scope, expect)
    assert info.value.text == text
    return info.value


# ----------------------------------------------------------------------------- values


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("3", 3),
        ("2.5", 2.5),
        ("'on road'", "on road"),
        ('"R"', "R"),
        ("True", True),
        ("False", False),
        ("None", None),
        ("-4", -4),
        ("+4", 4),
        ("(1, 'a', None)", (1, "a", None)),
        ("[1, 2]", (1, 2)),
        ("()", ()),
    ],
)
def test_literals(text: str, value: Any) -> None:
    result = evaluate(text)
    assert result == value and type(result) is type(value)


def test_names_of_parameters_objects_and_single_object_classes() -> None:
    assert evaluate("p") == "p0"
    assert evaluate("d") == "G"
    assert evaluate("n") == 3
    assert evaluate("flag") is True
    assert evaluate("name") == "R"
    assert evaluate("taxi") == "taxi"  # the one taxi: a class name standing for its object
    assert evaluate("passenger") == "p0"  # one passenger in this task


def test_attributes_of_dynamic_and_static_objects() -> None:
    task = classic_task()
    s = task.initial_state()
    assert evaluate("taxi.x", s, task) == 0
    assert evaluate("taxi.y", s, task) == 3
    assert evaluate("(p.x, p.y, p.in_taxi, p.goal, p.fickle_spent)", s, task) == (
        3,
        0,
        False,
        "R",
        False,
    )
    assert evaluate("(d.x, d.y)", s, task) == (4, 4)  # depot G, a static object
    assert evaluate("p.goal.x", s, task) == 0  # through the passenger's goal depot R(0, 4)
    assert evaluate("p.goal.y", s, task) == 4
    moved = s.replace([("p0", "goal", "B")])
    assert evaluate("(p.goal.x, p.goal.y)", moved, task) == (3, 0)


def test_attribute_of_a_helper_result() -> None:
    task = classic_task()
    s = task.initial_state()
    on_b = s.replace([("taxi", "x", 3), ("taxi", "y", 0)])
    assert evaluate("depot_at(taxi.x, taxi.y)", s, task) is None
    assert evaluate("depot_at(taxi.x, taxi.y)", on_b, task) == "B"
    assert evaluate("depot_at(taxi.x, taxi.y).x", on_b, task) == 3
    assert evaluate("depot_at(taxi.x, taxi.y).x", s, task) is None  # on the road: no depot


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("taxi.y == 3", True),
        ("taxi.y != 3", False),
        ("taxi.x < 1", True),
        ("taxi.x <= 0", True),
        ("taxi.x > 0", False),
        ("taxi.x >= 0", True),
        ("p.goal in ('R', 'G')", True),
        ("p.goal not in ('R', 'G')", False),
        ("'o' in 'road'", True),
        ("0 <= taxi.x < taxi.y <= 3", True),
        ("0 <= taxi.x < taxi.y < 3", False),
        ("p.goal == 'R'", True),
        ("depot_at(taxi.x, taxi.y) != None", False),
    ],
)
def test_comparisons(text: str, value: bool) -> None:
    assert evaluate(text) is value


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("taxi.y == 3 and p.goal == 'R'", True),
        ("taxi.y == 3 and p.in_taxi", False),
        ("p.in_taxi or taxi.x == 0", True),
        ("p.in_taxi or taxi.x == 1", False),
        ("not p.in_taxi", True),
        ("not taxi.y", False),
        ("taxi.x == 0 and taxi.y == 3 and p.x == 3 and not p.in_taxi", True),
        ("p.in_taxi or taxi.x == 1 or p.y == 0", True),
        ("taxi.y and 5", True),  # and/or give a bool, not an operand
    ],
)
def test_boolean_operators(text: str, value: bool) -> None:
    assert evaluate(text) is value


def test_and_or_short_circuit_what_would_fail() -> None:
    # taxi.x is 0: the right operands would divide by zero if they were evaluated.
    assert evaluate("taxi.x != 0 and 1 // taxi.x == 1") is False
    assert evaluate("taxi.x == 0 or 1 // taxi.x == 1") is True
    with pytest.raises(RunError, match="ZeroDivisionError"):  # issue 13: a clean error
        evaluate("taxi.x == 0 and 1 // taxi.x == 1")


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("taxi.y + 2", 5),
        ("taxi.y - 5", -2),
        ("taxi.y * p.x", 9),
        ("taxi.y / 2", 1.5),
        ("7 // taxi.y", 2),
        ("7 % taxi.y", 1),
        ("-taxi.y", -3),
        ("+taxi.y", 3),
        ("d.x * 10 + d.y", 44),
        ("(taxi.x + 1) * (taxi.y - 1)", 2),
        ("n + v", 5),
        ("p.in_taxi + 1", 1),
        ("abs(taxi.x - p.x) + abs(taxi.y - p.y)", 6),
        ("abs(-2.5)", 2.5),
        ("min(taxi.y, p.x, 7)", 3),
        ("max(taxi.x, p.y, -1)", 0),
    ],
)
def test_arithmetic(text: str, value: Any) -> None:
    result = evaluate(text)
    assert result == value and type(result) is type(value)


def test_conditional_expression() -> None:
    task = classic_task()
    s = task.initial_state()
    riding = s.replace([("p0", "in_taxi", True)])
    text = "'taxi' if p.in_taxi else depot_at(p.x, p.y)"
    assert evaluate(text, s, task) == "B"
    assert evaluate(text, riding, task) == "taxi"


def test_helpers() -> None:
    task = classic_task()
    s = task.initial_state()
    assert evaluate("depot_at(0, 4)", s, task) == "R"
    assert evaluate("depot_at(1, 1)", s, task) is None
    assert evaluate("passenger_at_goal(p)", s, task) is False
    at_goal = s.replace([("p0", "x", 0), ("p0", "y", 4)])
    assert evaluate("passenger_at_goal(p)", at_goal, task) is True
    riding_at_goal = at_goal.replace([("p0", "in_taxi", True)])
    assert evaluate("passenger_at_goal(p)", riding_at_goal, task) is False


def test_quantifiers_over_a_class() -> None:
    task = three_passengers()
    s = three_state(task)
    # p0 rides at (3, 0) with goal R; p1 stands on G, its goal; p2 waits on R, goal B.
    assert evaluate("all(passenger_at_goal(q) for q in passenger)", s, task) is False
    assert evaluate("any(passenger_at_goal(q) for q in passenger)", s, task) is True
    assert evaluate("count(q.in_taxi for q in passenger)", s, task) == 1
    assert evaluate("count(not q.in_taxi for q in passenger)", s, task) == 2
    assert evaluate("sum(q.x for q in passenger)", s, task) == 3 + 4 + 0
    assert evaluate("min(q.y for q in passenger)", s, task) == 0
    assert evaluate("max(q.x for q in passenger)", s, task) == 4
    assert evaluate("tuple(q.goal for q in passenger)", s, task) == ("R", "G", "B")
    assert evaluate("[q for q in passenger]", s, task) == ("p0", "p1", "p2")
    assert evaluate("[d2 for d2 in depot]", s, task) == ("R", "G", "B", "Y")
    assert evaluate("all([q.x >= 0 for q in passenger])", s, task) is True
    assert evaluate("min([q.x for q in passenger])", s, task) == 0


def test_quantifier_conditions_and_nested_loops() -> None:
    task = three_passengers()
    s = three_state(task)
    assert evaluate("[q for q in passenger if not q.in_taxi]", s, task) == ("p1", "p2")
    assert evaluate("[q for q in passenger if not q.in_taxi if q.x > 0]", s, task) == ("p1",)
    assert evaluate("sum(q.x for q in passenger if q.in_taxi)", s, task) == 3
    assert evaluate("count(q for q in passenger if q.goal == 'Y')", s, task) == 0
    # Empty selections: all() true, any() false, sum 0, min/max None, tuple empty.
    assert evaluate("all(q.in_taxi for q in passenger if q.goal == 'Y')", s, task) is True
    assert evaluate("any(q.in_taxi for q in passenger if q.goal == 'Y')", s, task) is False
    assert evaluate("sum(q.x for q in passenger if q.goal == 'Y')", s, task) == 0
    assert evaluate("min(q.x for q in passenger if q.goal == 'Y')", s, task) is None
    assert evaluate("max(q.x for q in passenger if q.goal == 'Y')", s, task) is None
    # Which passenger waits on which depot: a loop over passengers, then over depots.
    pairs = (
        "[(q, e) for q in passenger if not q.in_taxi for e in depot if e.x == q.x and e.y == q.y]"
    )
    assert evaluate(pairs, s, task) == (("p1", "G"), ("p2", "R"))
    # The loop variable may hide a parameter: inside, p is the loop's passenger.
    assert evaluate("[p.goal for p in passenger]", s, task, p="p0") == ("R", "G", "B")


def test_quantifier_follows_the_state() -> None:
    task = three_passengers()
    expr = parse("count(passenger_at_goal(q) for q in passenger)", SCOPE).bind(task, ENV)
    s = task.initial_state()
    assert expr(s) == 0
    s = s.replace([("p0", "x", 0), ("p0", "y", 4)])  # p0 on R, its goal
    assert expr(s) == 1
    s = s.replace([("p2", "x", 3), ("p2", "y", 0)])  # p2 on B, its goal
    assert expr(s) == 2


def test_static_types() -> None:
    types = {
        "taxi.x": "int",
        "p.in_taxi": "bool",
        "p.goal": "depot",
        "p": "passenger",
        "taxi": "taxi",
        "depot_at(1, 2)": "depot",
        "passenger_at_goal(p)": "bool",
        "taxi.x + 1": "int",
        "taxi.x / 2": "float",
        "taxi.x + 0.5": "float",
        "n + v": "any",
        "taxi.x < 3": "bool",
        "not taxi.x": "bool",
        "taxi.x and taxi.y": "bool",
        "(1, 2)": "tuple",
        "[q.x for q in passenger]": "tuple",
        "count(q for q in passenger)": "int",
        "sum(q.x for q in passenger)": "int",
        "min(q.goal for q in passenger)": "depot",
        "all(q.in_taxi for q in passenger)": "bool",
        "1 if flag else 2": "int",
        "1 if flag else 'a'": "any",
        "None": "none",
        "'a'": "str",
        "abs(-3)": "int",
        "min(1, 2)": "int",
    }
    assert {text: parse(text, SCOPE).type for text in types} == types


def test_expect_bool_rejects_what_is_not_a_condition() -> None:
    for text in ("p.in_taxi", "taxi.x == 1", "all(q.in_taxi for q in passenger)", "v"):
        parse(text, SCOPE, "bool")
    cases = {
        "taxi.x": "expected a condition (true or false), got an int",
        "p": "expected a condition (true or false), got a passenger",
        "None": "expected a condition (true or false), got None",
        "'yes'": "expected a condition (true or false), got a str",
        "depot_at(taxi.x, taxi.y)": "expected a condition (true or false), got a depot",
        "[q.in_taxi for q in passenger]": "expected a condition (true or false), got a tuple",
    }
    for text, message in cases.items():
        assert rejected(text, expect="bool").message == message


def test_constant_parts_are_folded_when_bound() -> None:
    task = classic_task()
    expr = parse("d.x * 10 + d.y", SCOPE)
    assert expr.constant(task, ENV) == (True, 44)
    assert parse("taxi.x + 1", SCOPE).constant(task, ENV) == (False, None)


def test_one_object_class_name_with_several_objects_fails_to_bind() -> None:
    expr = parse("passenger.x", SCOPE)
    with pytest.raises(ExpressionError) as info:
        expr.bind(three_passengers(), ENV)
    assert info.value.message == (
        "'passenger' names a class with 3 objects in this task, so it cannot stand for one object"
    )
    assert info.value.text == "passenger.x"


# ----------------------------------------------------------------------------- name checks


@pytest.mark.parametrize(
    ("text", "message", "column"),
    [
        (
            "taxi.xx == 1",
            "class 'taxi' has no attribute 'xx'; did you mean 'x'? (its attributes: x, y)",
            5,
        ),
        (
            "p.in_tax",
            "class 'passenger' has no attribute 'in_tax'; did you mean 'in_taxi'? "
            "(its attributes: x, y, in_taxi, goal, fickle_spent)",
            2,
        ),
        (
            "p.goal.z",
            "class 'depot' has no attribute 'z' (its attributes: x, y)",
            7,
        ),
        (
            "all(q.x for q in passengers)",
            "loops run over an object class; 'passengers' is not one; did you mean "
            "'passenger'?; the classes are: taxi, passenger, depot",
            17,
        ),
        (
            "taxis.x",
            "unknown name 'taxis'; did you mean 'taxi'?; "
            "known: p, d, n, flag, name, v, taxi, passenger, depot",
            0,
        ),
        (
            "q.x > 1",
            "unknown name 'q'; known: p, d, n, flag, name, v, taxi, passenger, depot",
            0,
        ),
        (
            "depot_on(1, 2)",
            "unknown function 'depot_on'; did you mean 'depot_at'?; the functions are: "
            "depot_at, passenger_at_goal, all, any, count, sum, min, max, tuple, abs",
            0,
        ),
        ("not depot_at(1)", "depot_at() takes 2 argument(s) (x, y), got 1", 4),
        ("passenger_at_goal(p, 1)", "passenger_at_goal() takes 1 argument(s) (p), got 2", 0),
        (
            "passenger_at_goal",
            "'passenger_at_goal' is a function; call it as passenger_at_goal(p)",
            0,
        ),
        ("n.x", "'n' is an int, not an object, so it has no attribute 'x'", 2),
        ("taxi.x.y", "'taxi.x' is an int, not an object, so it has no attribute 'y'", 7),
    ],
)
def test_name_checks_point_at_the_offending_text(text: str, message: str, column: int) -> None:
    err = rejected(text)
    assert (err.message, err.column) == (message, column)
    assert str(err) == f"{message} (column {column + 1}) in {text!r}"


def test_columns_count_characters_of_the_text_as_written() -> None:
    # leading blanks, a multi-byte character before the error, a line break
    assert rejected("   taxi.xx").column == 8
    assert rejected("'é' == taxi.xx").column == 12
    assert rejected("(taxi.x == 1 and\n taxi.xx)").column == 23
    assert rejected("taxi.x +").column == 8  # the parser ran out: just past the end


def test_syntax_errors() -> None:
    cases = {
        "taxi.x ==": ("syntax error: invalid syntax", 9),
        "(taxi.x": ("syntax error: '(' was never closed", 0),
        "taxi.x if p.in_taxi": ("syntax error: expected 'else' after 'if' expression", 0),
        "a b": ("syntax error: invalid syntax", 2),
    }
    for text, expected in cases.items():
        err = rejected(text)
        assert (err.message, err.column) == expected


@pytest.mark.parametrize("text", ["", "   ", "\n"])
def test_empty_expressions(text: str) -> None:
    assert rejected(text).message == "an expression must be a non-empty string"


# ----------------------------------------------------------------------------- forbidden


@pytest.mark.parametrize(
    ("text", "message", "column"),
    [
        ("taxi.__class__", "class 'taxi' has no attribute '__class__' (its attributes: x, y)", 5),
        (
            "p.goal.__class__",
            "class 'depot' has no attribute '__class__' (its attributes: x, y)",
            7,
        ),
        ("(1).__class__", "'1' is an int, not an object, so it has no attribute '__class__'", 4),
        (
            "''.__class__.__mro__",
            "\"''\" is a str, not an object, so it has no attribute '__class__'",
            3,
        ),
        (
            "taxi.x.__class__",
            "'taxi.x' is an int, not an object, so it has no attribute '__class__'",
            7,
        ),
        ("__import__('os')", "unknown function '__import__'", 0),
        ("eval('1')", "unknown function 'eval'", 0),
        ("exec('x = 1')", "unknown function 'exec'", 0),
        ("open('/etc/passwd')", "unknown function 'open'", 0),
        ("getattr(taxi, 'x')", "unknown function 'getattr'", 0),
        ("globals()", "unknown function 'globals'", 0),
        ("__builtins__", "unknown name '__builtins__'", 0),
        ("taxi.x()", "only the domain's helper functions and quantifiers can be called", 0),
        ("(lambda: 1)()", "only the domain's helper functions and quantifiers can be called", 0),
        ("lambda: 1", "a lambda is not allowed in hierarchy expressions", 0),
        ("passenger[0]", "indexing is not allowed in hierarchy expressions", 0),
        ("'abc'[0]", "indexing is not allowed in hierarchy expressions", 0),
        ("(1, 2)[0:1]", "indexing is not allowed in hierarchy expressions", 0),
        ("f'{taxi.x}'", "an f-string is not allowed in hierarchy expressions", 0),
        ("(n := 1)", ":= is not allowed in hierarchy expressions", 1),
        ("{1}", "a set is not allowed in hierarchy expressions", 0),
        ("{'a': 1}", "a dict is not allowed in hierarchy expressions", 0),
        ("{q for q in passenger}", "a set is not allowed in hierarchy expressions", 0),
        ("{q: 1 for q in passenger}", "a dict is not allowed in hierarchy expressions", 0),
        (
            "(q for q in passenger)",
            "a generator outside all/any/count/sum/min/max/tuple is not allowed in hierarchy "
            "expressions",
            0,
        ),
        ("n ** 2", "the operator '**' is not allowed", 0),
        ("n & 1", "the operator '&' is not allowed", 0),
        ("n | 1", "the operator '|' is not allowed", 0),
        ("n ^ 1", "the operator '^' is not allowed", 0),
        ("n << 1", "the operator '<<' is not allowed", 0),
        ("n >> 1", "the operator '>>' is not allowed", 0),
        ("n @ n", "the operator '@' is not allowed", 0),
        ("~n", "the operator '~' is not allowed", 0),
        ("p is None", "the comparison 'is' is not allowed", 0),
        ("p is not None", "the comparison 'is not' is not allowed", 0),
        ("depot_at(*p)", "unpacking (*) is not allowed in hierarchy expressions", 9),
        ("depot_at(x=1, y=2)", "keyword arguments are not allowed", 0),
        ("...", "the literal Ellipsis is not allowed", 0),
        ("1j", "the literal 1j is not allowed", 0),
        ("b'x'", "the literal b'x' is not allowed", 0),
        ("await n", "await is not allowed in hierarchy expressions", 0),
        ("[q async for q in passenger]", "async loops are not allowed", 13),
        ("sum(1 for (a, b) in passenger)", "a loop variable must be a single name", 10),
        (
            "all(q for q in taxi.x)",
            "loops run over an object class; 'taxi.x' is not one; "
            "the classes are: taxi, passenger, depot",
            15,
        ),
        ("tuple(1, 2)", "tuple() takes one generator, as in tuple(... for x in some_class)", 0),
        ("count()", "count() takes one generator, as in count(... for x in some_class)", 0),
        (
            "min(n)",
            "min() takes one generator, as in min(... for x in some_class) or two or more values",
            0,
        ),
        ("abs(n, n)", "abs() takes 1 argument, got 2", 0),
        ("abs()", "abs() takes 1 argument, got 0", 0),
    ],
)
def test_forbidden_constructs(text: str, message: str, column: int) -> None:
    err = rejected(text)
    assert err.message.startswith(message)
    assert err.column == column


@pytest.mark.parametrize(
    ("text", "message", "column"),
    [
        ("'x' * 999999999999", "'*' works on numbers; \"'x'\" is a str", 0),
        ("(1,) * 99999999", "'*' works on numbers; '(1,)' is a tuple", 0),
        ("'%*d' % (999999999, 1)", "'%' works on numbers; \"'%*d'\" is a str", 0),
        ("'a' + name", "'+' works on numbers; \"'a'\" is a str", 0),
        ("taxi.x + p", "'+' works on numbers; 'p' is a passenger", 9),
        ("-'a'", "'-' works on numbers; \"'a'\" is a str", 1),
        ("abs(p.goal)", "abs() works on numbers; 'p.goal' is a depot", 4),
        ("sum(q for q in passenger)", "sum() works on numbers; 'q' is a passenger", 4),
        ("1 / 0", "cannot be computed: division by zero", 0),
        ("taxi.x == 5 % 0", "cannot be computed: integer modulo by zero", 10),
        ("taxi.x < 'a'", "cannot order an int ('taxi.x') against a str (\"'a'\")", 0),
        ("None < 1", "cannot order None ('None') against an int ('1')", 0),
        ("min(1, 'a')", "min() cannot compare int, str", 0),
        ("3 in 4", "'in' looks inside a tuple or a string; '4' is an int", 5),
        ("p in passenger", "'in' looks inside a tuple or a string; 'passenger' is a passenger", 5),
    ],
)
def test_type_errors_found_at_load_time(text: str, message: str, column: int) -> None:
    err = rejected(text)
    assert (err.message, err.column) == (message, column)


def test_arithmetic_on_strings_is_refused_when_bound_and_when_run() -> None:
    # `v` has no static type, so only binding can see that it holds text.
    task = classic_task()
    with pytest.raises(ExpressionError) as info:
        parse("v * 999999999999", SCOPE).bind(task, {**ENV, "v": "x"})
    assert info.value.message == (
        "cannot be computed: '*' works on numbers, got 'x' and 999999999999"
    )
    # Here only the state decides whether the left operand is a number or a string.
    expr = parse("(1 if taxi.x == 0 else 'x') * 999999999999", SCOPE).bind(task, ENV)
    s = task.initial_state()
    assert expr(s) == 999999999999
    with pytest.raises(RunError, match="'\\*' works on numbers, got 'x' and 999999999999"):
        expr(s.replace([("taxi", "x", 1)]))


def test_nothing_of_a_rejected_text_runs(tmp_path) -> None:
    marker = tmp_path / "ran"
    attacks = [
        f"__import__('pathlib').Path({str(marker)!r}).touch()",
        f"[c for c in ().__class__.__base__.__subclasses__()] or open({str(marker)!r}, 'w')",
        f"(lambda: open({str(marker)!r}, 'w'))()",
        f"taxi.x if open({str(marker)!r}, 'w') else 0",
        f"all(open({str(marker)!r}, 'w') for q in passenger)",
    ]
    for text in attacks:
        rejected(text)
        assert not marker.exists()


def test_parsing_binding_and_evaluating_never_use_eval_or_exec(monkeypatch) -> None:
    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("eval/exec used")

    monkeypatch.setattr(builtins, "eval", refuse)
    monkeypatch.setattr(builtins, "exec", refuse)
    task = three_passengers()
    text = "[('taxi' if q.in_taxi else depot_at(q.x, q.y), q.goal) for q in passenger]"
    value = parse(text, SCOPE).bind(task, ENV)(three_state(task))
    assert value == (("taxi", "R"), ("G", "G"), ("R", "B"))


# ----------------------------------------------------------------------------- limits


@pytest.mark.parametrize(
    "text",
    [
        "not " * (MAX_DEPTH + 1) + "True",
        "1+" * 3000 + "1",
        "-" * 100000 + "1",
        "[" * 120 + "]" * 120,
    ],
)
def test_deep_nesting_is_an_expression_error(text: str) -> None:
    with pytest.raises(ExpressionError) as info:
        parse(text, SCOPE)
    assert "nest" in info.value.message or info.value.message.startswith(
        ("syntax error", "the expression is")
    )


def test_nesting_below_the_limit_is_fine() -> None:
    assert evaluate("not " * (MAX_DEPTH - 2) + "True") is True
    assert evaluate("(" * 150 + "taxi.y" + ")" * 150) == 3  # parentheses add no depth


def test_loops_inside_loops_are_bounded() -> None:
    two = "count(a != b for a in passenger for b in passenger)"
    assert evaluate(two, three_state(three_passengers()), three_passengers()) == 6
    four = "sum(count(c != e for c in depot for e in depot) for a in depot for b in depot)"
    assert evaluate(four) == 16 * 12
    five = (
        "all(all(a != b for a in depot for b in depot)"
        " for c in depot for e in depot for f in depot)"
    )
    err = rejected(five)
    assert (
        err.message == f"more than {MAX_LOOPS} loops inside one another; each multiplies the work"
    )
    assert err.column == five.index("b in depot")  # outer loops c, e, f, then a, then b
    side_by_side = " and ".join(["all(a.x >= 0 for a in depot for b in depot)"] * 4)
    assert evaluate(side_by_side) is True  # loops next to each other do not multiply


def test_overlong_text() -> None:
    text = "taxi.x == 1 or " * (MAX_LENGTH // 15 + 1) + "True"
    err = rejected(text)
    assert err.message == (
        f"the expression is {len(text)} characters long; at most {MAX_LENGTH} are allowed"
    )


@pytest.mark.parametrize(("text", "column"), [("taxi.x\x00", 6), ("'\ud800' == 1", 1)])
def test_characters_python_cannot_parse(text: str, column: int) -> None:
    err = rejected(text)
    assert err.message == f"the character {text[column]!r} is not allowed"
    assert err.column == column


def test_non_string_input() -> None:
    with pytest.raises(ExpressionError, match="an expression must be a non-empty string"):
        parse(3, SCOPE)  # type: ignore[arg-type]


def test_python_warnings_are_not_printed() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert evaluate("1if taxi.y else 2") == 1  # Python warns: invalid decimal literal
        assert evaluate("'\\d' == name") is False  # Python warns: invalid escape sequence


# ----------------------------------------------------------------------------- property

_NAMES = st.sampled_from(["taxi", "passenger", "depot", "p", "d", "n", "flag", "name", "v", "q"])
_ATTRIBUTES = st.sampled_from(["x", "y", "in_taxi", "goal", "fickle_spent", "xx", "__class__"])
_LITERALS = st.sampled_from(["0", "1", "-1", "2.5", "'R'", "'taxi'", "True", "None", "''", "()"])
_OPERATORS = st.sampled_from(
    ["+", "-", "*", "/", "//", "%", "==", "!=", "<", ">=", "in", "not in", "and", "or", "**"]
)
_FUNCTIONS = st.sampled_from(
    ["depot_at", "passenger_at_goal", "abs", "min", "max", "all", "sum", "count", "tuple", "f"]
)
_QUANTIFIERS = st.sampled_from(["all", "any", "count", "sum", "min", "max", "tuple"])


def _extend(inner: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
    return (
        st.builds(lambda a, op, b: f"({a} {op} {b})", inner, _OPERATORS, inner)
        | st.builds(lambda op, a: f"({op} {a})", st.sampled_from(["not", "-", "~"]), inner)
        | st.builds(lambda a, b, c: f"({a} if {b} else {c})", inner, inner, inner)
        | st.builds(lambda f, a: f"{f}({', '.join(a)})", _FUNCTIONS, st.lists(inner, max_size=3))
        | st.builds(
            lambda q, body, cls, cond: f"{q}({body} for q in {cls} if {cond})",
            _QUANTIFIERS,
            inner,
            st.sampled_from(["passenger", "depot", "taxi", "p"]),
            inner,
        )
        | st.builds(lambda a, b: f"({a}, {b})", inner, inner)
        | st.builds(lambda a, attr: f"{a}.{attr}", inner, _ATTRIBUTES)
    )


EXPRESSIONS = st.recursive(
    _LITERALS | _NAMES | st.builds(lambda a, b: f"{a}.{b}", _NAMES, _ATTRIBUTES),
    _extend,
    max_leaves=8,
)
STATES = [
    (classic_task(), [classic_task().initial_state()]),
    (three_passengers(), [three_passengers().initial_state(), three_state(three_passengers())]),
]
#: What evaluating a checked expression may still raise: values the static types could not
#: foresee (a string where 'any' was allowed, a zero divisor, a helper given a non-object).
RUN_TIME_ERRORS = (TypeError, ZeroDivisionError, KeyError)


@settings(
    max_examples=400,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(EXPRESSIONS)
def test_random_expressions_are_rejected_or_run(text: str) -> None:
    """Parsing and binding fail only with ExpressionError; running only with RUN_TIME_ERRORS."""
    try:
        expr = parse(text, SCOPE)
    except ExpressionError as err:
        assert err.text == text and err.message
        return
    for task, states in STATES:
        try:
            compiled = expr.bind(task, ENV)
        except ExpressionError as err:
            assert err.message
            continue
        for state in states:
            with contextlib.suppress(*RUN_TIME_ERRORS):
                compiled(state)
