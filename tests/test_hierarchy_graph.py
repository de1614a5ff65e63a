"""The subtask graph: edges, children-first order, cycles and unreachable subtasks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from palm_framework.errors import Problem
from palm_framework.hierarchy.graph import check_graph, subtask_graph
from palm_framework.hierarchy.schema import HierarchySpec

HIERARCHIES = Path(__file__).resolve().parent.parent / "hierarchies"


def spec(children: dict[str, list[str]], root: str = "root") -> HierarchySpec:
    """A hierarchy whose subtasks have the given children (names not among them: primitives)."""
    return HierarchySpec.model_validate(
        {
            "name": "g",
            "domain": "taxi",
            "root": root,
            "subtasks": {
                name: {"goal": "True", "state": "*", "children": [{"task": c} for c in kids]}
                for name, kids in children.items()
            },
        }
    )


def check(children: dict[str, list[str]], **kwargs) -> tuple[list[str], list[Problem]]:
    problems: list[Problem] = []
    order = check_graph(spec(children), "g.json", problems, **kwargs)
    return order, problems


def test_graph_of_the_expert_hierarchy() -> None:
    data = json.loads((HIERARCHIES / "taxi-expert.json").read_text(encoding="utf-8"))
    graph = subtask_graph(HierarchySpec.model_validate(data))
    assert set(graph.edges) == {
        ("root", "get"),
        ("root", "put"),
        ("get", "navigate"),
        ("get", "pickup"),
        ("put", "navigate"),
        ("put", "putdown"),
        ("navigate", "north"),
        ("navigate", "south"),
        ("navigate", "east"),
        ("navigate", "west"),
    }
    primitives = {n for n, is_primitive in graph.nodes(data="primitive") if is_primitive}
    assert primitives == {"pickup", "putdown", "north", "south", "east", "west"}


@pytest.mark.parametrize("name", ["taxi-expert", "taxi-hiergen", "taxi-flat"])
def test_shipped_hierarchies_are_acyclic_and_ordered_children_first(name: str) -> None:
    data = json.loads((HIERARCHIES / f"{name}.json").read_text(encoding="utf-8"))
    hierarchy = HierarchySpec.model_validate(data)
    problems: list[Problem] = []
    order = check_graph(hierarchy, name, problems)
    assert problems == []
    assert sorted(order) == sorted(hierarchy.subtasks)
    for parent, sub in hierarchy.subtasks.items():
        for child in sub.children:
            if child.task in hierarchy.subtasks:
                assert order.index(child.task) < order.index(parent)


def test_order_of_a_diamond() -> None:
    order, problems = check({"root": ["a", "b"], "a": ["c", "north"], "b": ["c"], "c": ["south"]})
    assert problems == []
    assert order[0] == "c" and order[-1] == "root"
    assert sorted(order[1:3]) == ["a", "b"]


def test_two_subtask_cycle() -> None:
    order, problems = check({"root": ["a"], "a": ["north", "b"], "b": ["a"]})
    assert order == []
    assert problems == [
        Problem(
            "g.json",
            "subtasks.a.children[1].task",
            "the subtask graph has a cycle: a -> b -> a; a subtask cannot be its own descendant",
            "b",
        )
    ]


def test_self_loop() -> None:
    order, problems = check({"root": ["a"], "a": ["a", "north"]})
    assert order == []
    assert problems == [
        Problem(
            "g.json",
            "subtasks.a.children[0].task",
            "the subtask graph has a cycle: a -> a; a subtask cannot be its own descendant",
            "a",
        )
    ]


def test_cycle_through_the_root() -> None:
    _, problems = check({"root": ["a"], "a": ["root"]})
    assert [(p.path, p.text) for p in problems] == [("subtasks.root.children[0].task", "a")]
    assert problems[0].message.startswith("the subtask graph has a cycle: root -> a -> root;")


def test_separate_cycles_are_each_reported() -> None:
    _, problems = check({"root": ["a", "c"], "a": ["b"], "b": ["a"], "c": ["d"], "d": ["c"]})
    assert [p.message.split(";")[0] for p in problems] == [
        "the subtask graph has a cycle: a -> b -> a",
        "the subtask graph has a cycle: c -> d -> c",
    ]


def test_a_tangle_of_cycles_is_one_problem() -> None:
    # Every pair among five subtasks calls each other: hundreds of simple cycles, one group.
    names = ["a", "b", "c", "d", "e"]
    children = {"root": ["a"], **{n: [m for m in names if m != n] for n in names}}
    _, problems = check(children)
    assert len(problems) == 1
    assert problems[0].path == "subtasks.a.children[0].task"


def test_unreachable_subtasks_in_file_order() -> None:
    order, problems = check({"root": ["north"], "x": ["y"], "y": ["south"], "z": ["east"]})
    assert sorted(order) == ["root", "x", "y", "z"]
    assert [(p.path, p.message, p.text) for p in problems] == [
        (
            "subtasks.x",
            "subtask 'x' is never used: it is not reachable from the root 'root'",
            "x",
        ),
        (
            "subtasks.y",
            "subtask 'y' is never used: it is not reachable from the root 'root'",
            "y",
        ),
        (
            "subtasks.z",
            "subtask 'z' is never used: it is not reachable from the root 'root'",
            "z",
        ),
    ]


def test_unreachable_check_can_be_left_out() -> None:
    _, problems = check({"root": ["north"], "x": ["south"]}, unreachable=False)
    assert problems == []


def test_missing_root_reports_no_unreachable_subtasks() -> None:
    problems: list[Problem] = []
    check_graph(spec({"main": ["north"], "x": ["south"]}, root="root"), "g.json", problems)
    assert problems == []  # the loader reports the missing root itself
