"""Grounding the shipped hierarchies on classic Taxi tasks: subtasks, children, abstractions,
endings and model sharing, all with exact values.

Classic Taxi: depots R(0,4) G(4,4) B(3,0) Y(0,0); the taxi starts at (0,3); p0 waits on B
and wants R.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from palm_framework.abstract_space import Ending
from palm_framework.domains.taxi import LAYOUTS, TaxiDomain, TaxiOptions, TaxiTask
from palm_framework.errors import ProblemsError
from palm_framework.hierarchy.grounding import GroundedSubtask, Grounder
from palm_framework.hierarchy.loader import Hierarchy, check_hierarchy, load_hierarchy
from palm_framework.hierarchy.show import describe_grounded
from palm_framework.plugins import default_registry
from palm_framework.state import Action, State

HIERARCHIES = Path(__file__).resolve().parent.parent / "hierarchies"
REGISTRY = default_registry()
MOVES = ["north", "south", "east", "west"]


def hierarchy(name: str) -> Hierarchy:
    return load_hierarchy(HIERARCHIES / f"{name}.json", REGISTRY)


def edited(name: str, change) -> Hierarchy:
    """A shipped hierarchy with ``change`` applied to its JSON, checked."""
    data = json.loads((HIERARCHIES / f"{name}.json").read_text(encoding="utf-8"))
    data = copy.deepcopy(data)
    change(data)
    return check_hierarchy(data, f"{name}-edited.json", REGISTRY)


def classic() -> TaxiTask:
    return TaxiDomain().sample_task(TaxiOptions(layout="classic"), np.random.default_rng(0))


def two_passengers() -> TaxiTask:
    """Classic grid; p0 on B wants R, p1 on Y wants G."""
    return TaxiTask(LAYOUTS["classic"], [("B", "R"), ("Y", "G")])


def place(state: State, **where: Any) -> State:
    """``place(s, taxi=(3, 0), p0=(3, 0, True))``: move the taxi and passengers."""
    changes: list[tuple[str, str, Any]] = []
    for obj, value in where.items():
        changes += [(obj, "x", value[0]), (obj, "y", value[1])]
        if len(value) > 2:
            changes.append((obj, "in_taxi", value[2]))
    return state.replace(changes)


def labels(node: GroundedSubtask, state: State) -> list[str]:
    return [ref.label for ref in node.children(state)]


def node(grounder: Grounder, label: str) -> GroundedSubtask:
    (found,) = [n for n in grounder.grounded if n.label == label]
    return found


# ----------------------------------------------------------------------------- ET


def test_expert_grounded_subtasks_on_the_classic_task() -> None:
    grounder = Grounder(hierarchy("taxi-expert"), classic())
    assert sorted(n.label for n in grounder.grounded) == [
        "get(p0)",
        "navigate(B)",
        "navigate(G)",
        "navigate(R)",
        "navigate(Y)",
        "put(p0)",
        "root",
    ]
    assert grounder.root.label == "root"
    assert grounder.ground("navigate", ("R",)) is node(grounder, "navigate(R)")  # cached
    get = node(grounder, "get(p0)")
    assert (get.name, get.args, get.env) == ("get", ("p0",), {"p": "p0"})


def test_expert_children_of_each_subtask() -> None:
    grounder = Grounder(hierarchy("taxi-expert"), classic())
    options = {
        n.label: [o.fixed.label if o.fixed else None for o in n.options] for n in grounder.grounded
    }
    navigates = ["navigate(R)", "navigate(G)", "navigate(B)", "navigate(Y)"]
    assert options == {
        "root": ["get(p0)", "put(p0)"],
        "get(p0)": [*navigates, "pickup(p0)"],
        "put(p0)": [*navigates, "putdown(p0)"],
        **{label: MOVES for label in navigates},
    }
    move = node(grounder, "navigate(R)").children(classic().initial_state())[0]
    assert move.action == Action("north") and move.subtask is None


def test_expert_for_loops_expand_over_every_passenger_and_depot() -> None:
    task = TaxiTask(LAYOUTS["classic"], [("B", "R"), ("Y", "G"), ("G", "B")])
    grounder = Grounder(hierarchy("taxi-expert"), task)
    root = grounder.root
    assert [o.fixed.label for o in root.options] == [
        "get(p0)",
        "get(p1)",
        "get(p2)",
        "put(p0)",
        "put(p1)",
        "put(p2)",
    ]
    assert [o.env for o in root.options[:3]] == [{"p": "p0"}, {"p": "p1"}, {"p": "p2"}]
    get = node(grounder, "get(p2)")
    assert [o.env.get("d") for o in get.options] == ["R", "G", "B", "Y", None]
    assert len(grounder.grounded) == 1 + 3 + 3 + 4


def test_expert_when_conditions_filter_children() -> None:
    task = two_passengers()
    grounder = Grounder(hierarchy("taxi-expert"), task)
    root = grounder.root
    s = task.initial_state()
    assert labels(root, s) == ["get(p0)", "get(p1)"]
    riding = place(s, taxi=(3, 0), p0=(3, 0, True))
    assert labels(root, riding) == ["get(p1)", "put(p0)"]
    p1_delivered = place(riding, p1=(4, 4))  # p1 on G, its goal, out of the taxi
    assert labels(root, p1_delivered) == ["put(p0)"]

    get = node(grounder, "get(p0)")
    on_road = place(s, taxi=(2, 2))
    assert labels(get, on_road) == ["navigate(R)", "navigate(G)", "navigate(B)", "navigate(Y)"]
    on_b = place(s, taxi=(3, 0))  # on B, where p0 waits
    assert labels(get, on_b) == ["navigate(R)", "navigate(G)", "navigate(Y)", "pickup(p0)"]
    on_y = place(s, taxi=(0, 0))  # on Y, where p1 waits, not p0
    assert labels(get, on_y) == ["navigate(R)", "navigate(G)", "navigate(B)"]

    put = node(grounder, "put(p0)")
    carried_on_road = place(s, taxi=(2, 2), p0=(2, 2, True))
    assert labels(put, carried_on_road) == [
        "navigate(R)",
        "navigate(G)",
        "navigate(B)",
        "navigate(Y)",
    ]
    carried_on_g = place(s, taxi=(4, 4), p0=(4, 4, True))
    assert labels(put, carried_on_g) == ["navigate(R)", "navigate(B)", "navigate(Y)", "putdown(p0)"]


def test_expert_state_abstraction() -> None:
    task = two_passengers()
    grounder = Grounder(hierarchy("taxi-expert"), task)
    s = task.initial_state()
    riding = place(s, taxi=(0, 4), p0=(0, 4, True))  # on R with p0 aboard
    root, get, put = grounder.root, node(grounder, "get(p0)"), node(grounder, "put(p0)")
    navigate = node(grounder, "navigate(G)")
    assert root.abstract(s) == (None, (("B", "R"), ("Y", "G")))
    assert root.abstract(riding) == ("R", (("taxi", "R"), ("Y", "G")))
    assert get.abstract(s) == (None, "B")
    assert get.abstract(riding) == ("R", "taxi")
    assert node(grounder, "get(p1)").abstract(riding) == ("R", "Y")
    assert put.abstract(riding) == ("R", "taxi", "R")
    assert navigate.abstract(s) == (0, 3)
    assert navigate.abstract(riding) == (0, 4)
    # The abstraction forgets what the subtask does not look at: p1's place, for navigate.
    assert navigate.abstract(place(s, p1=(4, 4))) == navigate.abstract(s)


def test_expert_goal_and_failure_endings() -> None:
    task = two_passengers()
    grounder = Grounder(hierarchy("taxi-expert"), task)
    s = task.initial_state()
    get, put = node(grounder, "get(p0)"), node(grounder, "put(p0)")
    riding = place(s, taxi=(1, 1), p0=(1, 1, True))
    dropped_on_g = place(s, taxi=(4, 4), p0=(4, 4, False))
    dropped_on_r = place(s, taxi=(0, 4), p0=(0, 4, False))
    assert get.ending(s) is Ending.RUNNING
    assert get.ending(riding) is Ending.GOAL
    assert put.ending(riding) is Ending.RUNNING
    assert put.ending(dropped_on_r) is Ending.GOAL
    assert put.ending(dropped_on_g) is Ending.FAILURE  # out of the taxi, not on its goal
    assert put.ending(s) is Ending.FAILURE  # put is only offered while p0 rides
    navigate = node(grounder, "navigate(B)")
    assert navigate.ending(place(s, taxi=(3, 0))) is Ending.GOAL
    assert navigate.ending(place(s, taxi=(3, 1))) is Ending.RUNNING
    root = grounder.root
    assert root.ending(dropped_on_r) is Ending.RUNNING  # p1 still waits
    assert root.ending(place(dropped_on_r, p1=(4, 4))) is Ending.GOAL


def test_expert_model_sharing_across_passengers() -> None:
    task = two_passengers()
    grounder = Grounder(hierarchy("taxi-expert"), task)
    get0, get1 = node(grounder, "get(p0)"), node(grounder, "get(p1)")
    put0, put1 = node(grounder, "put(p0)"), node(grounder, "put(p1)")
    assert get0.model_key == get1.model_key == ("get", ())
    assert put0.model_key == put1.model_key == ("put", ())
    # navigate is not shared: each depot has its own model
    keys = {node(grounder, f"navigate({d})").model_key for d in "RGBY"}
    assert keys == {("navigate", (d,)) for d in "RGBY"}
    assert grounder.root.model_key == ("root", ())
    # Children of shared groundings have the same keys in the shared model.
    on_b = place(task.initial_state(), taxi=(3, 0))
    on_y = place(task.initial_state(), taxi=(0, 0))
    pickup0 = get0.children(on_b)[-1]
    pickup1 = get1.children(on_y)[-1]
    assert (pickup0.action, pickup1.action) == (
        Action("pickup", ("p0",)),
        Action("pickup", ("p1",)),
    )
    assert pickup0.key == pickup1.key == ("pickup", ("$p",))
    assert [r.key for r in get0.children(on_y)] == [
        ("navigate", ("R",)),
        ("navigate", ("G",)),
        ("navigate", ("B",)),
    ]


def test_without_sharing_each_grounding_has_its_own_model() -> None:
    def unshare(data: dict[str, Any]) -> None:
        for sub in data["subtasks"].values():
            sub.pop("share_model_across", None)

    task = two_passengers()
    grounder = Grounder(edited("taxi-expert", unshare), task)
    get0, get1 = node(grounder, "get(p0)"), node(grounder, "get(p1)")
    assert get0.model_key == ("get", ("p0",))
    assert get1.model_key == ("get", ("p1",))
    assert node(grounder, "put(p0)").model_key != node(grounder, "put(p1)").model_key
    on_b = place(task.initial_state(), taxi=(3, 0))
    assert get0.children(on_b)[-1].key == ("pickup", ("p0",))


# ----------------------------------------------------------------------------- HT


def test_hiergen_grounds_navigation_cells_from_the_state() -> None:
    task = classic()
    grounder = Grounder(hierarchy("taxi-hiergen"), task)
    s = task.initial_state()
    assert sorted(n.label for n in grounder.grounded) == ["get(p0)", "root"]
    root = grounder.root
    assert [o.fixed is None for o in root.options] == [True, False, False]
    assert labels(root, s) == ["get(p0)", "putdown(p0)"]
    riding = place(s, taxi=(2, 2), p0=(2, 2, True))
    offered = root.children(riding)
    assert [r.label for r in offered] == ["navigate_to(0, 4)", "putdown(p0)"]
    assert offered[0].key == ("navigate_to", (0, 4))  # p0's goal R is at (0, 4)
    get = node(grounder, "get(p0)")
    assert labels(get, s) == ["navigate_to(3, 0)", "pickup(p0)"]
    assert [r.key for r in get.children(s)] == [("navigate_to", (3, 0)), ("pickup", ("$p",))]
    assert sorted(n.label for n in grounder.grounded) == [
        "get(p0)",
        "navigate_to(0, 4)",
        "navigate_to(3, 0)",
        "root",
    ]
    # A fickle passenger who now wants G: the same option grounds another navigation.
    fickle = riding.replace([("p0", "goal", "G")])
    assert labels(root, fickle) == ["navigate_to(4, 4)", "putdown(p0)"]


def test_hiergen_children_already_ended_are_not_offered() -> None:
    task = classic()
    grounder = Grounder(hierarchy("taxi-hiergen"), task)
    get = node(grounder, "get(p0)")
    at_p0 = place(task.initial_state(), taxi=(3, 0))
    # navigate_to(3, 0) has no `when`, but it has reached its goal, so it is left out.
    assert labels(get, at_p0) == ["pickup(p0)"]
    navigate = grounder.ground("navigate_to", (3, 0))
    assert navigate.ending(at_p0) is Ending.GOAL
    assert navigate.model_key == ("navigate_to", (3, 0))


def test_hiergen_state_abstraction_and_endings() -> None:
    task = classic()
    grounder = Grounder(hierarchy("taxi-hiergen"), task)
    s = task.initial_state()
    get = node(grounder, "get(p0)")
    assert grounder.root.abstract(s) == (0, 3, ((3, 0, 0, 4, False),))
    assert get.abstract(s) == (0, 3, 3, 0, False)
    assert get.ending(s) is Ending.RUNNING
    assert get.ending(place(s, taxi=(3, 0), p0=(3, 0, True))) is Ending.GOAL
    navigate = grounder.ground("navigate_to", (1, 2))
    assert navigate.abstract(place(s, taxi=(4, 1))) == (4, 1)
    assert navigate.ending(place(s, taxi=(1, 2))) is Ending.GOAL
    assert navigate._failure is None  # HierGen's subtasks have no failure condition


# ----------------------------------------------------------------------------- flat


def test_flat_root_over_the_primitives() -> None:
    task = two_passengers()
    grounder = Grounder(hierarchy("taxi-flat"), task)
    root = grounder.root
    s = task.initial_state()
    assert [n.label for n in grounder.grounded] == ["root"]
    assert labels(root, s) == [*MOVES, "pickup(p0)", "pickup(p1)", "putdown(p0)", "putdown(p1)"]
    assert [r.action for r in root.children(s)][4] == Action("pickup", ("p0",))
    assert root.abstract(s) == s.values == (0, 3, 3, 0, False, "R", False, 0, 0, False, "G", False)
    # No goal of its own: the task's terminal test.
    done = place(s, p0=(0, 4), p1=(4, 4))
    assert root.ending(s) is Ending.RUNNING
    assert root.ending(done) is Ending.GOAL


# ----------------------------------------------------------------------------- problems


def test_an_expression_that_only_a_task_can_refute_is_a_problem_when_grounding() -> None:
    def one_passenger_feature(data: dict[str, Any]) -> None:
        data["subtasks"]["navigate"]["state"]["p"] = "passenger.in_taxi"

    h = edited("taxi-expert", one_passenger_feature)
    Grounder(h, classic())  # one passenger: `passenger` stands for it
    with pytest.raises(ProblemsError) as info:
        Grounder(h, two_passengers())
    (problem,) = info.value.problems
    assert (problem.file, problem.path, problem.message, problem.text) == (
        "taxi-expert-edited.json",
        "subtasks.navigate.state.p",
        "cannot ground navigate(R) on this task: 'passenger' names a class with 2 objects in "
        "this task, so it cannot stand for one object",
        "passenger.in_taxi",
    )


def test_a_child_argument_that_names_no_object_is_a_problem_when_offered() -> None:
    def navigate_here(data: dict[str, Any]) -> None:
        data["subtasks"]["get"]["children"][0] = {
            "task": "navigate",
            "args": {"d": "depot_at(taxi.x, taxi.y)"},
        }

    task = classic()
    grounder = Grounder(edited("taxi-expert", navigate_here), task)
    get = node(grounder, "get(p0)")
    assert labels(get, place(task.initial_state(), taxi=(0, 4))) == []  # on R: ended at once
    with pytest.raises(ProblemsError) as info:
        get.children(task.initial_state())  # on the road: depot_at gives None
    (problem,) = info.value.problems
    assert (problem.path, problem.message) == (
        "subtasks.navigate.goal",
        "cannot ground navigate(None) on this task: no static object None with attribute 'x'",
    )


# ----------------------------------------------------------------------------- show


def test_show_describes_every_grounding() -> None:
    text = describe_grounded(hierarchy("taxi-expert"), classic())
    lines = text.splitlines()
    assert lines[0] == (
        f"hierarchy 'taxi-expert' ({HIERARCHIES / 'taxi-expert.json'}) on a taxi task"
    )
    headers = [line.split("   ")[0] for line in lines if line and not line.startswith(" ")]
    assert headers[1:] == [
        "root",
        "get(p0)",
        "put(p0)",
        "navigate(R)",
        "navigate(G)",
        "navigate(B)",
        "navigate(Y)",
    ]
    assert (
        "get(p0)   [model get, shared across p; planner value_iteration, learner rmax, gamma 0.99]"
    ) in lines
    assert "    pickup(p0)  when taxi.x == p.x and taxi.y == p.y" in lines
    assert "  failure: not p.in_taxi and not passenger_at_goal(p)" in lines
    assert (
        "navigate(R)   [model navigate(R); planner value_iteration, learner rmax, gamma 0.99]"
        in lines
    )


def test_show_marks_children_read_from_the_state() -> None:
    text = describe_grounded(hierarchy("taxi-hiergen"), classic())
    assert (
        "    navigate_to(x=p.goal.x, y=p.goal.y)  [arguments read from the state]  when p.in_taxi"
        "  (for p=p0)"
    ) in text.splitlines()
    assert "  state: the whole ground state" in describe_grounded(hierarchy("taxi-flat"), classic())
