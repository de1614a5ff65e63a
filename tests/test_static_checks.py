"""Static checks of ``palm validate``: goals that can never be reached, typed helper
arguments, abstractions that merge goal and non-goal states, shared models that merge
different models.  Each input is a shipped hierarchy with one thing broken."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from palm_framework.cli import main
from palm_framework.errors import ProblemsError
from palm_framework.hierarchy.loader import check_hierarchy, load_hierarchy
from palm_framework.plugins import default_registry

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted(
    [
        *(ROOT / "hierarchies").glob("*.json"),
        *(ROOT / "plugins/palm-example/palm_example/hierarchies").glob("*.json"),
        *(p for p in (ROOT / "docs/examples").glob("taxi-*.json") if "task-graph" not in p.name),
    ]
)
REGISTRY = default_registry()
FILE = "h.json"


def expert() -> dict[str, Any]:
    return copy.deepcopy(json.loads((ROOT / "hierarchies/taxi-expert.json").read_text()))


def problems(data: dict[str, Any]) -> list[tuple[str, str, str | None]]:
    with pytest.raises(ProblemsError) as info:
        check_hierarchy(data, FILE, REGISTRY)
    assert all(p.file == FILE for p in info.value.problems)
    return [(p.path, p.message, p.text) for p in info.value.problems]


def notes(data: dict[str, Any]) -> list[tuple[str, str, str | None]]:
    hierarchy = check_hierarchy(data, FILE, REGISTRY)
    return [(n.path, n.message, n.text) for n in hierarchy.notes]


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_hierarchy_passes_without_notes(path: Path) -> None:
    hierarchy = load_hierarchy(path, REGISTRY)
    assert [str(n) for n in hierarchy.notes if "gamma = 1" not in n.message] == []


@pytest.mark.parametrize("goal", ["d.x == 0", "True", "d == d", "1 == 2"])
def test_a_goal_that_reads_no_state_is_refused(goal: str) -> None:
    data = expert()
    data["subtasks"]["navigate"]["goal"] = goal
    ((path, message, text),) = problems(data)
    assert path == "subtasks.navigate.goal" and text == goal
    assert "reads no state attribute" in message
    assert "either done before it starts or can never reach its goal" in message


@pytest.mark.parametrize(
    ("goal", "reason"),
    [
        ("taxi.x == 'R' and taxi.y == d.y", "taxi.x is a number and 'R' a text"),
        ("p.in_taxi == 2", "p.in_taxi is true or false, never 2"),
        ("p.goal == 3 or p.in_taxi == 'yes'", "p.goal is a text (or an object's name)"),
        ("p.x == None", "p.x is declared int, never None"),
    ],
)
def test_a_goal_that_can_never_be_true_is_refused(goal: str, reason: str) -> None:
    data = expert()
    sub = "navigate" if "taxi.x" in goal else "get"
    data["subtasks"][sub]["goal"] = goal
    if sub == "get":  # keep what the goal reads in the abstraction: one problem only
        data["subtasks"][sub]["state"] = "*"
    ((path, message, text),) = problems(data)
    assert path == f"subtasks.{sub}.goal" and text == goal
    assert "can never be true" in message and reason in message


def test_goals_that_may_be_true_are_kept() -> None:
    data = expert()
    data["subtasks"]["get"]["goal"] = "p.in_taxi == 1 or depot_at(p.x, p.y) == None"
    data["subtasks"]["get"]["state"] = "*"
    check_hierarchy(data, FILE, REGISTRY)


def test_a_helper_argument_of_the_wrong_type_names_file_path_and_text() -> None:
    data = expert()
    data["subtasks"]["put"]["failure"] = "not p.in_taxi and not passenger_at_goal(taxi)"
    data["subtasks"]["navigate"]["children"][0]["when"] = "depot_at(taxi.x, True) != d"
    found = problems(data)
    assert found == [
        (
            "subtasks.put.failure",
            "passenger_at_goal() takes a passenger as 'p'; 'taxi' is a taxi",
            "not p.in_taxi and not passenger_at_goal(taxi)",
        ),
        (
            "subtasks.navigate.children[0].when",
            "depot_at() takes an int as 'y'; 'True' is a bool",
            "depot_at(taxi.x, True) != d",
        ),
    ]


def test_the_helper_type_error_is_shown_by_palm_validate(tmp_path, capsys) -> None:
    data = expert()
    data["subtasks"]["navigate"]["goal"] = "depot_at(taxi.x, d) == d"
    path = tmp_path / "typed.json"
    path.write_text(json.dumps(data))
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"error: {path}: subtasks.navigate.goal: depot_at() takes an int as 'y'" in err
    assert "text: depot_at(taxi.x, d) == d" in err and "Traceback" not in err


def test_an_abstraction_that_drops_what_the_goal_reads_is_noted() -> None:
    data = expert()
    data["subtasks"]["get"]["share_model_across"] = []  # that would be noted too
    data["subtasks"]["get"]["state"] = {"taxi_at": "depot_at(taxi.x, taxi.y)"}
    assert notes(data) == []  # the abstraction calls a helper: it may read p.in_taxi
    data["subtasks"]["get"]["state"] = {"x": "taxi.x", "y": "taxi.y"}
    ((path, message, text),) = notes(data)
    assert path == "subtasks.get.goal" and text == "p.in_taxi"
    assert "reads passenger.in_taxi, which the abstraction (its 'state') does not" in message
    assert "add a feature that reads it" in message


def test_sharing_across_a_parameter_the_abstraction_drops_is_noted(capsys) -> None:
    bad = ROOT / "docs/examples/broken/taxi-expert-bad-share.json"
    ((path, message, text),) = notes(json.loads(bad.read_text()))
    assert (path, text) == ("subtasks.navigate.share_model_across", "d")
    assert "'navigate' shares one model across 'd', which its goal read(s)" in message
    assert 'keep \'d\' in the abstraction (e.g. a feature "target": "d")' in message
    assert main(["validate", str(bad)]) == 0
    captured = capsys.readouterr()
    assert "warning: " in captured.err and f"ok: {bad} (hierarchy)" in captured.out


def test_sharing_across_a_parameter_a_child_reads_is_noted() -> None:
    data = expert()
    put = data["subtasks"]["put"]
    put["state"] = {"taxi_at": "depot_at(taxi.x, taxi.y)"}
    put["goal"] = "not taxi.x == 9"
    put["failure"] = None
    ((path, message, _),) = notes(data)
    assert path == "subtasks.put.share_model_across"
    assert "children[1].when read(s) but its abstraction does not" in message


def test_children_that_can_never_be_applicable_are_named() -> None:
    data = expert()
    children = data["subtasks"]["navigate"]["children"]
    children[0]["when"] = "taxi.y == 'north'"
    ((path, message, text),) = notes(data)
    assert (path, text) == ("subtasks.navigate.children[0].when", "taxi.y == 'north'")
    assert "the child 'north' is never applicable" in message
    for child in children:
        child["when"] = "taxi.y == 'north'"
    ((path, message, _),) = problems(data)
    assert path == "subtasks.navigate.children"
    assert "no child of 'navigate' can ever be applicable" in message
