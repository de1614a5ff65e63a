"""Loading hierarchy files: each mistake is one problem naming file, JSON path and text.

The inputs are the shipped hierarchies with one thing broken, checked against the real Taxi
domain and the real plugin registry.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from palm_framework.errors import Problem, ProblemsError
from palm_framework.hierarchy.loader import Loop, check_hierarchy, load_hierarchy, read_json
from palm_framework.plugins import default_registry
from palm_framework.protocols import PseudoRewards

HIERARCHIES = Path(__file__).resolve().parent.parent / "hierarchies"
REGISTRY = default_registry()
FILE = "h.json"


def known(kind: str) -> str:
    """The names of ``kind`` registered here (other installed plugins may add some)."""
    return ", ".join(sorted(REGISTRY.table(kind)))


def shipped(name: str) -> dict[str, Any]:
    return json.loads((HIERARCHIES / f"{name}.json").read_text(encoding="utf-8"))


def problems(data: Any) -> list[tuple[str, str, str | None]]:
    """``(path, message, text)`` of every problem ``check_hierarchy`` raises on ``data``."""
    with pytest.raises(ProblemsError) as info:
        check_hierarchy(data, FILE, REGISTRY)
    assert all(p.file == FILE for p in info.value.problems)
    return [(p.path, p.message, p.text) for p in info.value.problems]


def only_problem(data: Any) -> tuple[str, str, str | None]:
    found = problems(data)
    assert len(found) == 1, found
    return found[0]


def expert() -> dict[str, Any]:
    return copy.deepcopy(shipped("taxi-expert"))


# ----------------------------------------------------------------------------- good files


@pytest.mark.parametrize("name", ["taxi-expert", "taxi-hiergen", "taxi-flat"])
def test_shipped_hierarchies_load(name: str) -> None:
    hierarchy = load_hierarchy(HIERARCHIES / f"{name}.json", REGISTRY)
    assert hierarchy.name == name
    assert hierarchy.domain_name == "taxi"
    assert hierarchy.root == "root"


def test_expert_hierarchy_is_checked_into_what_grounding_needs() -> None:
    hierarchy = load_hierarchy("taxi-expert", REGISTRY)  # by its registered name
    # the installed copy (site-packages, or this tree when installed editable)
    assert hierarchy.source == str(REGISTRY.hierarchy("taxi-expert"))
    assert Path(hierarchy.source).read_bytes() == (HIERARCHIES / "taxi-expert.json").read_bytes()
    assert list(hierarchy.subtasks) == ["root", "get", "put", "navigate"]
    order = hierarchy.order
    assert sorted(order) == ["get", "navigate", "put", "root"]
    assert order[0] == "navigate" and order[-1] == "root"  # children before parents
    get = hierarchy.subtasks["get"]
    assert get.params == (("p", "passenger"),)
    assert get.share_model_across == frozenset({"p"})
    assert [c.task for c in get.children] == ["navigate", "pickup"]
    assert [c.is_primitive for c in get.children] == [False, True]
    assert get.children[0].loops == (Loop("d", "depot"),)
    assert [name for name, _ in get.features or ()] == ["taxi_at", "p_at"]
    assert get.goal is not None and get.goal.text == "p.in_taxi"
    assert get.failure is None
    assert hierarchy.subtasks["put"].failure is not None
    assert get.rewards == PseudoRewards(10.0, -10.0, 0.0)
    assert get.gamma == 0.99
    assert (get.planner.name, get.learner.name) == ("value_iteration", "rmax")
    assert get.learner.settings.m == 5
    assert hierarchy.subtasks["root"].goal is not None
    assert hierarchy.subtasks["navigate"].share_model_across == frozenset()


def test_flat_hierarchy_keeps_the_whole_state_and_the_task_goal() -> None:
    root = load_hierarchy(HIERARCHIES / "taxi-flat.json", REGISTRY).subtasks["root"]
    assert root.features is None and root.goal is None
    assert [c.task for c in root.children] == [
        "north",
        "south",
        "east",
        "west",
        "pickup",
        "putdown",
    ]


def test_subtask_settings_override_the_defaults() -> None:
    data = expert()
    data["subtasks"]["navigate"]["planner"] = {
        "name": "value_iteration",
        "params": {"max_sweeps": 7},
    }
    data["subtasks"]["navigate"]["learner"] = {"name": "rmax", "params": {"m": 2}}
    data["subtasks"]["navigate"]["pseudo_rewards"] = {"goal": 1, "failure": -1, "step": -0.1}
    data["subtasks"]["navigate"]["gamma"] = 0.9
    hierarchy = check_hierarchy(data, FILE, REGISTRY)
    navigate = hierarchy.subtasks["navigate"]
    assert navigate.planner.settings.max_sweeps == 7
    assert navigate.learner.settings.m == 2
    assert navigate.rewards == PseudoRewards(1.0, -1.0, -0.1)
    assert navigate.gamma == 0.9
    assert hierarchy.subtasks["get"].learner.settings.m == 5


# ----------------------------------------------------------------------------- one problem each


def test_attribute_typo_in_a_goal() -> None:
    data = expert()
    data["subtasks"]["get"]["goal"] = "p.in_taxy"
    with pytest.raises(ProblemsError) as info:
        check_hierarchy(data, FILE, REGISTRY)
    (problem,) = info.value.problems
    assert problem == Problem(
        FILE,
        "subtasks.get.goal",
        "class 'passenger' has no attribute 'in_taxy'; did you mean 'in_taxi'? "
        "(its attributes: x, y, in_taxi, goal, fickle_spent)",
        "p.in_taxy",
        2,
    )
    assert str(problem) == (
        "h.json: subtasks.get.goal: class 'passenger' has no attribute 'in_taxy'; did you mean "
        "'in_taxi'? (its attributes: x, y, in_taxi, goal, fickle_spent)\n"
        "    text: p.in_taxy\n"
        "            ^"
    )


@pytest.mark.parametrize(
    ("where", "text", "message"),
    [
        (("state", "taxi_at"), "depot_at(taxi.x)", "depot_at() takes 2 argument(s) (x, y), got 1"),
        (
            ("failure",),
            "p.in_taxi and",
            "syntax error: invalid syntax",
        ),
        (
            ("goal",),
            "taxi.x",
            "expected a condition (true or false), got an int",
        ),
    ],
)
def test_bad_expressions_in_each_place(where: tuple[str, ...], text: str, message: str) -> None:
    data = expert()
    node = data["subtasks"]["put"]
    for key in where[:-1]:
        node = node[key]
    node[where[-1]] = text
    path = "subtasks.put." + ".".join(where)
    assert only_problem(data) == (path, message, text)


def test_bad_when_and_argument_expressions() -> None:
    data = expert()
    data["subtasks"]["get"]["children"][1]["when"] = "taxi.x == p.xx"
    assert only_problem(data) == (
        "subtasks.get.children[1].when",
        "class 'passenger' has no attribute 'xx'; did you mean 'x'? "
        "(its attributes: x, y, in_taxi, goal, fickle_spent)",
        "taxi.x == p.xx",
    )
    data = expert()
    data["subtasks"]["root"]["children"][0]["args"]["p"] = "q"
    assert only_problem(data) == (
        "subtasks.root.children[0].args.p",
        "unknown name 'q'; known: p, taxi, passenger, depot",
        "q",
    )


def test_unknown_child() -> None:
    data = expert()
    data["subtasks"]["navigate"]["children"][0]["task"] = "nort"
    assert only_problem(data) == (
        "subtasks.navigate.children[0].task",
        "'nort' is neither a subtask of this file nor a primitive of 'taxi'; did you mean "
        "'north'?; known: east, get, navigate, north, pickup, put, putdown, root, south, west",
        "nort",
    )


def test_unknown_planner_and_learner() -> None:
    data = expert()
    data["defaults"]["planner"]["name"] = "value_iter"
    assert only_problem(data) == (
        "defaults.planner.name",
        f"unknown planner 'value_iter'; known: {known('planner')}; did you mean 'value_iteration'?",
        "value_iter",
    )
    data = expert()
    data["subtasks"]["navigate"]["learner"] = {"name": "rmx"}
    assert only_problem(data) == (
        "subtasks.navigate.learner.name",
        f"unknown learner 'rmx'; known: {known('learner')}; did you mean 'rmax'?",
        "rmx",
    )


@pytest.mark.parametrize(
    ("kind", "params", "expected"),
    [
        (
            "planner",
            {"max_sweeps": "many"},
            ("max_sweeps", "expected an integer, got the string 'many'", "'many'"),
        ),
        (
            "planner",
            {"max_sweep": 10},
            ("max_sweep", "unknown field 'max_sweep'; did you mean 'max_sweeps'?", "max_sweep"),
        ),
        (
            "learner",
            {"m": 1.5},
            # strict: a number with a fraction is no integer (nor would 5.0 be)
            ("m", "expected an integer, got the number 1.5", "1.5"),
        ),
        (
            "learner",
            {"refresh": "sometimes"},
            ("refresh", "Input should be 'never', 'doubling' or 'always'", "'sometimes'"),
        ),
        ("learner", {"m": 0}, ("m", "Input should be greater than or equal to 1", "0")),
    ],
)
def test_plugin_settings_of_the_wrong_type(
    kind: str, params: dict[str, Any], expected: tuple[str, str, str]
) -> None:
    data = expert()
    data["defaults"][kind]["params"] = params
    key, message, text = expected
    assert only_problem(data) == (f"defaults.{kind}.params.{key}", message, text)


def test_unknown_domain() -> None:
    data = expert()
    data["domain"] = "taxo"
    assert only_problem(data) == (
        "domain",
        f"unknown domain 'taxo'; known: {known('domain')}; did you mean 'taxi'?",
        "taxo",
    )


def test_unknown_domain_still_reports_what_needs_no_domain() -> None:
    data = expert()
    data["domain"] = "cleanupp"
    data["defaults"]["planner"]["name"] = "policy_search"
    data["subtasks"]["get"]["children"][0]["task"] = "get"  # get -> get
    assert [path for path, _, _ in problems(data)] == [
        "domain",
        "defaults.planner.name",
        "subtasks.get.children[0].task",
    ]


def test_parameter_of_unknown_type() -> None:
    data = expert()
    data["subtasks"]["get"]["params"]["p"] = "passengr"
    # One problem: the uses of p in get's expressions are not reported again.
    assert only_problem(data) == (
        "subtasks.get.params.p",
        "unknown parameter type 'passengr'; did you mean 'passenger'?; use an object class "
        "(taxi, passenger, depot) or one of int, bool, str, float, any",
        "passengr",
    )


def test_loop_over_unknown_class() -> None:
    data = expert()
    data["subtasks"]["root"]["children"][0]["for"]["p"] = "passengers"
    assert only_problem(data) == (
        "subtasks.root.children[0].for.p",
        "unknown object class 'passengers'; did you mean 'passenger'?; "
        "known: taxi, passenger, depot",
        "passengers",
    )


def test_loop_variable_problems() -> None:
    data = expert()
    data["subtasks"]["get"]["children"][0]["for"] = {"p": "depot"}
    data["subtasks"]["get"]["children"][0]["args"] = {"d": "p"}
    found = problems(data)
    assert found[0] == (
        "subtasks.get.children[0].for.p",
        "loop variable 'p' hides a parameter of the same name",
        "p",
    )
    data = expert()
    data["subtasks"]["root"]["children"][1]["for"]["the passenger"] = "passenger"
    assert only_problem(data) == (
        "subtasks.root.children[1].for.the passenger",
        "a loop variable must be a name usable in expressions (letters, digits, _)",
        "the passenger",
    )


def test_wrong_child_arguments() -> None:
    data = expert()
    data["subtasks"]["root"]["children"][0]["args"] = {}
    assert only_problem(data) == (
        "subtasks.root.children[0].args",
        "no value for the parameter 'p' of 'get'",
        "get",
    )
    data = expert()
    data["subtasks"]["root"]["children"][0]["args"]["q"] = "p"
    assert only_problem(data) == (
        "subtasks.root.children[0].args.q",
        "'get' has no parameter 'q'; its parameters: p",
        "q",
    )
    data = expert()
    data["subtasks"]["navigate"]["children"][0]["args"] = {"d": "d"}
    assert only_problem(data) == (
        "subtasks.navigate.children[0].args.d",
        "'north' has no parameter 'd'; its parameters: none",
        "d",
    )
    data = expert()
    data["subtasks"]["get"]["children"][1]["args"] = {}
    assert only_problem(data) == (
        "subtasks.get.children[1].args",
        "no value for the parameter 'passenger' of 'pickup'",
        "pickup",
    )


def test_child_arguments_of_the_wrong_type() -> None:
    data = expert()
    data["subtasks"]["root"]["children"][0]["args"]["p"] = "taxi"
    assert only_problem(data) == (
        "subtasks.root.children[0].args.p",
        "'get' expects a passenger for 'p', got a taxi",
        "taxi",
    )
    data = copy.deepcopy(shipped("taxi-hiergen"))
    data["subtasks"]["root"]["children"][0]["args"]["x"] = "p.goal"
    assert only_problem(data) == (
        "subtasks.root.children[0].args.x",
        "'navigate_to' expects an int for 'x', got a depot",
        "p.goal",
    )
    data = copy.deepcopy(shipped("taxi-hiergen"))
    data["subtasks"]["get"]["children"][0]["args"]["y"] = True
    assert only_problem(data) == (
        "subtasks.get.children[0].args.y",
        "'navigate_to' expects an int for 'y', got a bool",
        "True",
    )


def test_literal_child_arguments_are_accepted() -> None:
    data = copy.deepcopy(shipped("taxi-hiergen"))
    data["subtasks"]["get"]["children"][0]["args"] = {"x": 2, "y": "1 + 1"}
    child = check_hierarchy(data, FILE, REGISTRY).subtasks["get"].children[0]
    assert [name for name, _ in child.args] == ["x", "y"]


def test_cycle_between_subtasks() -> None:
    data = expert()
    data["subtasks"]["navigate"]["children"].append(
        {"task": "get", "for": {"q": "passenger"}, "args": {"p": "q"}}
    )
    assert only_problem(data) == (
        "subtasks.get.children[0].task",
        "the subtask graph has a cycle: get -> navigate -> get; a subtask cannot be its own "
        "descendant",
        "navigate",
    )


def test_a_subtask_that_is_its_own_child() -> None:
    data = copy.deepcopy(shipped("taxi-hiergen"))
    data["subtasks"]["navigate_to"]["children"].append(
        {"task": "navigate_to", "args": {"x": "x", "y": "y"}}
    )
    assert only_problem(data) == (
        "subtasks.navigate_to.children[4].task",
        "the subtask graph has a cycle: navigate_to -> navigate_to; a subtask cannot be its "
        "own descendant",
        "navigate_to",
    )


def test_unreachable_subtask() -> None:
    data = expert()
    data["subtasks"]["spare"] = copy.deepcopy(data["subtasks"]["navigate"])
    assert only_problem(data) == (
        "subtasks.spare",
        "subtask 'spare' is never used: it is not reachable from the root 'root'",
        "spare",
    )


def test_root_problems() -> None:
    data = expert()
    data["root"] = "main"
    assert only_problem(data) == (
        "root",
        "the root 'main' is not among the subtasks; subtasks: root, get, put, navigate",
        "main",
    )
    data = expert()
    data["subtasks"]["root"]["params"] = {"q": "passenger"}
    assert only_problem(data) == (
        "subtasks.root.params",
        "the root 'root' cannot have parameters: nothing would give them values",
        "q",
    )


def test_subtask_named_like_a_primitive() -> None:
    data = expert()
    data["subtasks"]["north"] = {
        "goal": "taxi.y == 4",
        "state": {"y": "taxi.y"},
        "children": [{"task": "south"}],
    }
    data["subtasks"]["root"]["children"].append({"task": "north"})
    assert only_problem(data) == (
        "subtasks.north",
        "the subtask 'north' has the name of a primitive action of 'taxi'; children could not "
        "tell them apart, so rename the subtask",
        "north",
    )


def test_other_subtask_checks() -> None:
    data = expert()
    data["subtasks"]["get"]["share_model_across"] = ["q"]
    assert only_problem(data) == (
        "subtasks.get.share_model_across",
        "'q' is not a parameter of 'get'",
        "q",
    )
    data = expert()
    del data["subtasks"]["navigate"]["goal"]
    assert only_problem(data) == (
        "subtasks.navigate.goal",
        "a subtask other than the root needs a goal",
        None,
    )
    data = expert()
    data["subtasks"]["navigate"]["state"] = {}
    assert only_problem(data) == (
        "subtasks.navigate.state",
        'the abstraction keeps no feature; use "*" for the whole ground state',
        None,
    )
    data = expert()
    data["subtasks"]["navigate"]["params"]["2d"] = "int"
    assert (
        "subtasks.navigate.params.2d",
        "a parameter must be a name usable in expressions (letters, digits, _)",
        "2d",
    ) in problems(data)


# ----------------------------------------------------------------------------- file shape


@pytest.mark.parametrize(
    ("field", "path"),
    [
        (("domain",), "domain"),
        (("name",), "name"),
        (("subtasks",), "subtasks"),
        (("subtasks", "get", "state"), "subtasks.get.state"),
        (("subtasks", "get", "children"), "subtasks.get.children"),
        (("subtasks", "get", "children", 1, "task"), "subtasks.get.children[1].task"),
        (("defaults", "planner", "name"), "defaults.planner.name"),
    ],
)
def test_missing_required_fields(field: tuple[Any, ...], path: str) -> None:
    data = expert()
    node = data
    for key in field[:-1]:
        node = node[key]
    del node[field[-1]]
    assert only_problem(data) == (path, f"missing required field {field[-1]!r}", field[-1])


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (
            lambda d: d["subtasks"]["get"].update(goal=5),
            ("subtasks.get.goal", "expected a string, got the number 5", "5"),
        ),
        (
            lambda d: d["subtasks"]["get"].update(state="all"),
            ("subtasks.get.state", "expected an object or \"*\", got the string 'all'", "'all'"),
        ),
        (
            lambda d: d["subtasks"]["get"].update(state={"x": 5}),
            ("subtasks.get.state.x", "expected a string, got the number 5", "5"),
        ),
        (
            lambda d: d["subtasks"]["get"]["children"][1].update(args={"passenger": [1]}),
            (
                "subtasks.get.children[1].args.passenger",
                "expected a string, an integer or true/false, got a list",
                "[1]",
            ),
        ),
        (
            lambda d: d["subtasks"]["get"]["children"][1].update(args={"passenger": 1.5}),
            (
                "subtasks.get.children[1].args.passenger",
                "expected a string, an integer or true/false, got the number 1.5",
                "1.5",
            ),
        ),
        (
            lambda d: d["subtasks"]["get"].update(children=[]),
            ("subtasks.get.children", "must not be empty", "[]"),
        ),
        (
            lambda d: d.update(subtasks={}),
            ("subtasks", "must not be empty", "{}"),
        ),
        (
            lambda d: d["subtasks"]["get"].update(params=["p"]),
            ("subtasks.get.params", "expected an object, got a list", '["p"]'),
        ),
        (
            lambda d: d["subtasks"]["root"]["children"].__setitem__(0, "get"),
            ("subtasks.root.children[0]", "expected an object, got the string 'get'", "'get'"),
        ),
        (
            lambda d: d.update(defaults=None),
            ("defaults", "expected an object, got null", None),
        ),
        (
            lambda d: d["subtasks"]["get"].update(gamma=0),
            ("subtasks.get.gamma", "Input should be greater than 0", "0"),
        ),
        (
            lambda d: d["subtasks"]["get"].update(gamma=float("nan")),
            ("subtasks.get.gamma", "Input should be a finite number", "nan"),
        ),
        (
            lambda d: d["subtasks"]["get"].update(pseudo_rewards={"goal": "ten"}),
            (
                "subtasks.get.pseudo_rewards.goal",
                "expected a number, got the string 'ten'",
                "'ten'",
            ),
        ),
        (
            lambda d: d["subtasks"]["get"].update(descripton="x"),
            (
                "subtasks.get.descripton",
                "unknown field 'descripton'; did you mean 'description'?",
                "descripton",
            ),
        ),
        (
            lambda d: d["subtasks"]["get"].update(chidren=d["subtasks"]["get"].pop("children")),
            (
                "subtasks.get.chidren",
                "unknown field 'chidren'; did you mean 'children'? (a required field)",
                "chidren",
            ),
        ),
        (
            lambda d: d.update(colour="red"),
            (
                "colour",
                "unknown field 'colour'; allowed: $schema, name, description, domain, root, "
                "defaults, subtasks",
                "colour",
            ),
        ),
    ],
)
def test_wrong_shapes_give_one_problem_at_the_real_path(change, expected) -> None:
    data = expert()
    change(data)
    assert only_problem(data) == expected


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        ([1, 2], ("", "a hierarchy file holds a JSON object, got a list", "[1, 2]")),
        ("taxi", ("", "a hierarchy file holds a JSON object, got the string 'taxi'", "'taxi'")),
        (None, ("", "a hierarchy file holds a JSON object, got null", None)),
        (3, ("", "a hierarchy file holds a JSON object, got the number 3", "3")),
    ],
)
def test_non_object_top_level(data: Any, expected: tuple[str, str, str | None]) -> None:
    assert only_problem(data) == expected


# ----------------------------------------------------------------------------- several at once


def test_several_problems_are_all_reported_in_file_order() -> None:
    data = expert()
    data["defaults"]["planner"]["name"] = "policy_search"
    data["subtasks"]["get"]["goal"] = "p.in_taxy"
    data["subtasks"]["put"]["children"][1]["task"] = "put_down"
    data["subtasks"]["navigate"]["children"].append(
        {"task": "get", "for": {"q": "passenger"}, "args": {"p": "q"}}
    )
    assert [path for path, _, _ in problems(data)] == [
        "defaults.planner.name",
        "subtasks.get.goal",
        "subtasks.put.children[1].task",
        "subtasks.get.children[0].task",  # the cycle get -> navigate -> get
    ]


def test_shape_problems_do_not_hide_the_other_subtasks_problems() -> None:
    data = expert()
    data["subtasks"]["get"]["goal"] = 5
    data["subtasks"]["put"]["goal"] = "p.in_taxy"
    data["subtasks"]["navigate"]["children"][0]["task"] = "nort"
    assert [path for path, _, _ in problems(data)] == [
        "subtasks.get.goal",
        "subtasks.put.goal",
        "subtasks.navigate.children[0].task",
    ]


def test_several_shape_problems() -> None:
    data = expert()
    del data["name"]
    data["subtasks"]["get"]["state"] = 1
    data["subtasks"]["put"]["children"][0]["when"] = ["x"]
    assert problems(data) == [
        ("name", "missing required field 'name'", "name"),
        ("subtasks.get.state", 'expected an object or "*", got the number 1', "1"),
        ("subtasks.put.children[0].when", "expected a string, got a list", '["x"]'),
    ]


# ----------------------------------------------------------------------------- reading files


def write(tmp_path: Path, text: str | bytes, name: str = "h.json") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


NO_NAME = "malformed JSON: Expecting property name enclosed in double quotes"


def read_problem(path: Path) -> Problem:
    with pytest.raises(ProblemsError) as info:
        read_json(path)
    (problem,) = info.value.problems
    assert problem.file == str(path)
    return problem


def test_malformed_json_gives_line_and_column(tmp_path: Path) -> None:
    path = write(tmp_path, '{"name": "x",\n "domain": "taxi"\n "subtasks": {}}\n')
    problem = read_problem(path)
    assert (problem.path, problem.message, problem.text, problem.column) == (
        "line 3, column 2",
        "malformed JSON: Expecting ',' delimiter",
        '"subtasks": {}}',
        0,
    )


@pytest.mark.parametrize(
    ("text", "path", "message", "shown"),
    [
        ("", "line 1, column 1", "malformed JSON: Expecting value", ""),
        ("{\n", "line 2, column 1", NO_NAME, ""),
        ('{"a": 1,}', "line 1, column 9", NO_NAME, '{"a": 1,}'),
        ('{"a": tru}', "line 1, column 7", "malformed JSON: Expecting value", '{"a": tru}'),
        ('{"a": 1} x', "line 1, column 10", "malformed JSON: Extra data", '{"a": 1} x'),
    ],
)
def test_malformed_json_cases(
    tmp_path: Path, text: str, path: str, message: str, shown: str
) -> None:
    problem = read_problem(write(tmp_path, text))
    assert (problem.path, problem.message, problem.text) == (path, message, shown)


def test_unreadable_files(tmp_path: Path) -> None:
    problem = read_problem(tmp_path / "missing.json")
    assert (problem.path, problem.message) == (
        "",
        "cannot read the file: No such file or directory",
    )
    problem = read_problem(tmp_path)
    assert problem.message == "cannot read the file: Is a directory"
    problem = read_problem(write(tmp_path, b'{"name": "\xff"}'))
    assert problem.message == "the file is not UTF-8 text (bad byte at offset 10)"
    problem = read_problem(write(tmp_path, '{"a": ' + "9" * 5000 + "}"))
    assert problem.message == "malformed JSON: a number has more than 4300 digits"
    problem = read_problem(write(tmp_path, "[" * 100000 + "]" * 100000))
    assert problem.message == "malformed JSON: nested too deeply"


def test_byte_order_mark_is_tolerated(tmp_path: Path) -> None:
    text = (HIERARCHIES / "taxi-flat.json").read_text(encoding="utf-8")
    path = write(tmp_path, "\ufeff".encode() + text.encode())
    assert load_hierarchy(path, REGISTRY).name == "taxi-flat"


def test_unknown_hierarchy_name() -> None:
    with pytest.raises(ProblemsError) as info:
        load_hierarchy("taxi-expret", REGISTRY)
    (problem,) = info.value.problems
    assert (problem.file, problem.message) == (
        "taxi-expret",
        f"no such file, and unknown hierarchy 'taxi-expret'; known: {known('hierarchy')}; "
        "did you mean 'taxi-expert'?",
    )


def test_repeated_keys_are_reported_where_they_are(tmp_path: Path) -> None:
    text = (HIERARCHIES / "taxi-expert.json").read_text(encoding="utf-8")
    # A second "get" subtask pasted after the first: JSON would silently keep only one.
    text = text.replace(
        '    "put": {',
        '    "get": {"state": "*", "children": [{"task": "north"}]},\n    "put": {',
        1,
    )
    text = text.replace('"state": {"x": "taxi.x",', '"state": {"x": "taxi.x", "x": "1",', 1)
    with pytest.raises(ProblemsError) as info:
        read_json(write(tmp_path, text))
    found = [(p.path, p.text) for p in info.value.problems]
    assert found == [("subtasks.get", "get"), ("subtasks.navigate.state.x", "x")]
    assert info.value.problems[0].message == (
        "the key 'get' appears more than once in this object; JSON would keep only the last, "
        "so the others would be silently lost"
    )


def test_a_long_line_is_shown_around_the_error(tmp_path: Path) -> None:
    minified = json.dumps(shipped("taxi-expert"), separators=(",", ":"))
    broken = minified.replace('"p.in_taxi"', '"p.in_taxi"?', 1)
    problem = read_problem(write(tmp_path, broken))
    assert problem.message == "malformed JSON: Expecting ',' delimiter"
    column = broken.index("?") + 1
    assert problem.path == f"line 1, column {column}"
    assert len(problem.text) <= 106
    assert problem.text.startswith("...") and problem.text.endswith("...")
    assert problem.text[problem.column :].startswith("?}")


def test_names_that_would_hide_a_class() -> None:
    data = expert()
    data["subtasks"]["navigate"]["params"] = {"depot": "depot"}
    data["subtasks"]["navigate"]["goal"] = "taxi.x == depot.x and taxi.y == depot.y"
    for child in (*data["subtasks"]["get"]["children"], *data["subtasks"]["put"]["children"]):
        if child["task"] == "navigate":
            child["args"] = {"depot": "d"}
    assert only_problem(data) == (
        "subtasks.navigate.params.depot",
        "a parameter cannot be named 'depot': it would hide the class 'depot' in expressions",
        "depot",
    )
    data = expert()
    data["subtasks"]["root"]["children"][0]["for"] = {"taxi": "passenger"}
    data["subtasks"]["root"]["children"][0]["args"] = {"p": "taxi"}
    data["subtasks"]["root"]["children"][0]["when"] = "not taxi.in_taxi"
    assert only_problem(data) == (
        "subtasks.root.children[0].for.taxi",
        "a loop variable cannot be named 'taxi': it would hide the class 'taxi' in expressions",
        "taxi",
    )
