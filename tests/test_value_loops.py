"""Children looping over listed values (``"for": {"dir": ["north", ...]}``)."""

from __future__ import annotations

import copy

import pytest

from palm_framework.domains.cleanup import CleanupTask, FloorPlan
from palm_framework.errors import ProblemsError
from palm_framework.hierarchy.grounding import Grounder
from palm_framework.hierarchy.loader import Loop, check_hierarchy, load_hierarchy, read_json
from palm_framework.plugins import default_registry


@pytest.fixture(scope="module")
def registry():
    return default_registry()


@pytest.fixture(scope="module")
def amended(registry):
    return read_json(registry.hierarchy("cleanup-amended"))


def test_a_value_loop_is_checked_into_its_values(registry) -> None:
    hierarchy = load_hierarchy("cleanup-amended", registry)
    move, _, look = hierarchy.subtasks["agent_to_block"].children
    values = ("north", "south", "east", "west")
    assert move.loops == (Loop("dir", "str", values),)
    assert look.loops == (Loop("dir", "str", values),)


def test_value_loops_ground_one_child_per_value_in_order(registry) -> None:
    """Agent on (2, 3) of the 7 x 5 three-room floor, facing north, with a block east of it
    that another block stops: only the moves that change its cell are offered (south into
    the door, west), and looking east, because that block cannot be pushed."""
    floor = FloorPlan.of("three_rooms", 7, 5, ["red", "blue", "green"])
    task = CleanupTask(
        floor,
        {
            "agent": {"x": 2, "y": 3, "direction": "north"},
            "b0": {"x": 3, "y": 3, "shape": "bag", "color": "blue"},
            "b1": {"x": 4, "y": 3, "shape": "chair", "color": "red"},
        },
    )
    grounder = Grounder(load_hierarchy("cleanup-amended", registry), task)
    node = grounder.ground("block_to_room", ("b0", "room1"))
    labels = [ref.label for ref in node.children(task.initial_state())]
    assert labels == ["move(south, 2, 2)", "move(west, 1, 3)", "look(east)"]


@pytest.mark.parametrize(
    "values, message",
    [
        ([], "a loop over values needs at least one value"),
        (["north", 1], "the values of a loop must all have one type"),
        (["north", "north"], "the values of a loop must be distinct"),
    ],
)
def test_bad_value_loops_are_reported_where_they_are(registry, amended, values, message) -> None:
    data = copy.deepcopy(amended)
    data["subtasks"]["agent_to_block"]["children"][0]["for"]["dir"] = values
    with pytest.raises(ProblemsError) as info:
        check_hierarchy(data, "amended.json", registry)
    found = [(p.path, p.message) for p in info.value.problems]
    assert ("subtasks.agent_to_block.children[0].for.dir", message) in found


def test_a_list_of_objects_is_a_shape_error(registry, amended) -> None:
    data = copy.deepcopy(amended)
    data["subtasks"]["agent_to_block"]["children"][0]["for"]["dir"] = [{"x": 1}]
    with pytest.raises(ProblemsError) as info:
        check_hierarchy(data, "amended.json", registry)
    assert any(
        p.path.startswith("subtasks.agent_to_block.children[0].for.dir")
        for p in info.value.problems
    )
