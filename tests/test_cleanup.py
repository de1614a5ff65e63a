"""Cleanup's rules on hand-worked states, its layouts, its helpers and its task sampler."""

from __future__ import annotations

from collections import Counter, deque

import numpy as np
import pytest
from pydantic import ValidationError

from palm_framework.domains.cleanup import (
    ACTIONS,
    DIRECTIONS,
    TARGET_SHAPES,
    CleanupDomain,
    CleanupOptions,
    CleanupTask,
    FloorPlan,
)
from palm_framework.state import Action, State

# 7 x 5, three rooms: room0 (red) on top, room1 (blue) bottom left, room2 (green) bottom right.
#   y=4  #######
#   y=3  #.....#      open: (1..5, 3)
#   y=2  ##=##=#      doors (2, 2) and (5, 2)
#   y=1  #..=..#      open: (1, 1), (2, 1), door (3, 1), (4, 1), (5, 1)
#   y=0  #######
FLOOR = FloorPlan.of("three_rooms", 7, 5, ["red", "blue", "green"])


def task_with(agent, *blocks) -> CleanupTask:
    """``agent = (x, y, direction)``; each block ``(x, y, shape, color)``.  (Without a target
    away from home a task is finished before it starts, so most tests use a blue bag in the
    red room0.)"""
    objects = {"agent": dict(zip(("x", "y", "direction"), agent, strict=True))}
    for i, b in enumerate(blocks):
        objects[f"b{i}"] = dict(zip(("x", "y", "shape", "color"), b, strict=True))
    return CleanupTask(FLOOR, objects)


def step(task: CleanupTask, action: str, state: State | None = None):
    return task.step(state or task.initial_state(), Action(action), np.random.default_rng(0))


def where(state: State) -> dict[str, tuple]:
    d = state.as_dict()
    return {n: tuple(v.values())[:3] if n == "agent" else (v["x"], v["y"]) for n, v in d.items()}


# --------------------------------------------------------------------------- layouts


def test_three_rooms_7x5_is_the_paper_layout() -> None:
    assert FLOOR.doors == ((2, 2), (5, 2), (3, 1))
    open_cells = {(x, 3) for x in range(1, 6)} | {(1, 1), (2, 1), (3, 1), (4, 1), (5, 1), (2, 2)}
    assert set(FLOOR.open_cells) == open_cells | {(5, 2)}
    assert {c: r.name for c, r in FLOOR.room_at.items()} == {
        **{(x, 3): "room0" for x in range(1, 6)},
        (1, 1): "room1",
        (2, 1): "room1",
        (4, 1): "room2",
        (5, 1): "room2",
    }
    assert FLOOR.is_wall(-1, 3) and FLOOR.is_wall(7, 3) and FLOOR.is_wall(3, 2)


def test_two_rooms_5x5_is_the_paper_layout() -> None:
    floor = FloorPlan.of("two_rooms", 5, 5, ["red", "blue"])
    assert floor.doors == ((2, 3), (2, 1))
    assert set(floor.open_cells) == {(1, 1), (1, 2), (1, 3), (3, 1), (3, 2), (3, 3), (2, 3), (2, 1)}
    assert all(floor.room_at.get(d) is None for d in floor.doors)  # a door is in no room


@pytest.mark.parametrize("layout", ["three_rooms", "two_rooms"])
@pytest.mark.parametrize("size", [(5, 5), (7, 5), (7, 7), (8, 6), (11, 9)])
def test_every_layout_is_connected_through_its_doors(layout, size) -> None:
    """From any open cell the agent can walk to every other (no blocks in the way)."""
    floor = FloorPlan.of(
        layout, *size, ["red", "blue", "green"][: 3 if layout == "three_rooms" else 2]
    )
    cells = set(floor.open_cells)
    start = floor.open_cells[0]
    seen, todo = {start}, deque([start])
    while todo:
        x, y = todo.popleft()
        for dx, dy in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            nxt = (x + dx, y + dy)
            if nxt in cells and nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    assert seen == cells
    assert all(r.name for r in floor.rooms) and len(floor.room_at) == len(cells) - len(floor.doors)


# --------------------------------------------------------------------------- dynamics


def test_a_push_into_an_open_cell_moves_block_and_agent() -> None:
    task = task_with((1, 3, "west"), (2, 3, "bag", "blue"))
    nxt, reward, done = step(task, "east")
    assert where(nxt) == {"agent": (2, 3, "east"), "b0": (3, 3)}
    assert (reward, done) == (0.0, False)


def test_a_push_against_a_wall_only_turns_the_agent() -> None:
    task = task_with((4, 3, "north"), (5, 3, "bag", "blue"))
    nxt, _, _ = step(task, "east")
    assert where(nxt) == {"agent": (4, 3, "east"), "b0": (5, 3)}


def test_a_push_against_another_block_only_turns_the_agent() -> None:
    task = task_with((1, 3, "south"), (2, 3, "bag", "blue"), (3, 3, "basket", "blue"))
    nxt, _, _ = step(task, "east")
    assert where(nxt) == {"agent": (1, 3, "east"), "b0": (2, 3), "b1": (3, 3)}


def test_a_pull_swaps_agent_and_block_and_turns_the_agent_to_face_it() -> None:
    task = task_with((2, 3, "east"), (3, 3, "bag", "blue"))
    nxt, _, _ = step(task, "pull")
    assert where(nxt) == {"agent": (3, 3, "west"), "b0": (2, 3)}
    # nothing faced: nothing happens, and the very same state comes back
    alone = task_with((2, 3, "west"), (3, 3, "bag", "blue"))
    same, reward, _ = step(alone, "pull")
    assert same is alone.initial_state() and reward == 0.0


def test_a_move_into_a_wall_turns_the_agent() -> None:
    task = task_with((1, 3, "east"), (5, 3, "bag", "blue"))
    nxt, _, _ = step(task, "south")  # (1, 2) is wall
    assert where(nxt)["agent"] == (1, 3, "south")
    again, _, _ = step(task, "south", nxt)
    assert again is nxt  # already facing it: a self-transition


def test_moves_go_through_doors() -> None:
    task = task_with((2, 3, "north"), (5, 3, "bag", "blue"))
    path = ["south", "south", "east", "east", "east", "north", "north"]
    state = task.initial_state()
    cells = []
    for action in path:
        state, _, _ = step(task, action, state)
        cells.append(where(state)["agent"][:2])
    assert cells == [(2, 2), (2, 1), (3, 1), (4, 1), (5, 1), (5, 2), (5, 2)]
    # the last move north from the door (5, 2) meets the block on (5, 3), which cannot go
    # further north (the wall at (5, 4)): the agent only turned
    assert where(state) == {"agent": (5, 2, "north"), "b0": (5, 3)}


def test_a_target_standing_in_a_door_is_not_in_a_room() -> None:
    task = task_with((2, 1, "north"), (2, 2, "bag", "red"))
    assert not task.is_terminal(task.initial_state())  # the door (2, 2) belongs to no room
    nxt, reward, done = step(task, "north")  # push it up into room0, which is red
    assert where(nxt) == {"agent": (2, 2, "north"), "b0": (2, 3)}
    assert (reward, done) == (1.0, True) and task.is_terminal(nxt)


def test_distractors_do_not_count_towards_the_goal() -> None:
    done = task_with((1, 3, "north"), (4, 1, "backpack", "green"), (2, 3, "chair", "blue"))
    assert done.is_terminal(done.initial_state())  # the chair is in the wrong room: no matter
    undone = task_with((1, 3, "north"), (4, 1, "backpack", "red"), (2, 3, "basket", "red"))
    assert not undone.is_terminal(undone.initial_state())


def test_every_target_must_be_home() -> None:
    task = task_with((3, 1, "north"), (2, 3, "bag", "red"), (4, 1, "bag", "blue"))
    assert not task.is_terminal(task.initial_state())
    nxt, reward, _ = step(task, "west")  # the agent steps into room1; nothing else changes
    assert reward == 0.0 and where(nxt)["b1"] == (4, 1)


def test_transitions_are_the_step_function_everywhere() -> None:
    """Enumerate every reachable state of a two-block task: both views of the kernel agree
    and every next state keeps everything on distinct open cells."""
    task = task_with((1, 3, "north"), (2, 3, "bag", "green"), (2, 1, "chair", "red"))
    seen, todo = {task.initial_state()}, [task.initial_state()]
    while todo:
        state = todo.pop()
        for action in ACTIONS:
            nxt, reward, done = task.step(state, action, np.random.default_rng(0))
            assert task.transitions(state, action) == [(1.0, nxt, reward)]
            assert done == task.is_terminal(nxt) and reward == (1.0 if done else 0.0)
            cells = [v[:2] for v in where(nxt).values()]
            assert len(set(cells)) == len(cells) and all(not FLOOR.is_wall(*c) for c in cells)
            if nxt not in seen and not done:
                seen.add(nxt)
                todo.append(nxt)
    assert len(seen) > 500


# --------------------------------------------------------------------------- helpers


def test_helpers() -> None:
    task = task_with((4, 1, "east"), (5, 1, "bag", "green"), (4, 3, "chair", "blue"))
    s = task.initial_state()
    h = task.helper
    assert (h("dx")(s, "east"), h("dy")(s, "east"), h("dy")(s, "south")) == (1, 0, -1)
    assert (h("faced_x")(s), h("faced_y")(s)) == (5, 1)
    assert h("block_at")(s, 5, 1) == "b0" and h("block_at")(s, 1, 1) is None
    assert h("room_of")(s, 5, 1) == "room2" and h("room_of")(s, 5, 2) is None
    assert h("in_room")(s, 5, 1, "room2") and not h("in_room")(s, 5, 1, "room1")
    assert h("adjacent")(s, 4, 1, 5, 1) and not h("adjacent")(s, 4, 1, 5, 2)
    assert h("is_target")(s, "b0") and not h("is_target")(s, "b1")
    assert h("in_color_room")(s, "b0") and not h("in_color_room")(s, "b1")
    assert h("wall_at")(s, 6, 1) and not h("wall_at")(s, 5, 2)
    # east: b0 would go into the wall (6, 1); north: the door (4, 2)? no, (4, 2) is wall
    assert [d for d in DIRECTIONS if h("can_move")(s, d)] == ["west"]
    with pytest.raises(KeyError, match="no helper 'nope'"):
        h("nope")


def test_render() -> None:
    task = task_with((4, 1, "east"), (5, 1, "bag", "green"), (2, 2, "chair", "red"))
    assert task.render(task.initial_state()) == "\n".join(
        [
            "#######",
            "#rrrrr#",
            "##1##=#",
            "#bb=>0#",
            "#######",
            "agent at (4, 1) facing east",
            "room0: red, x 0..6, y 2..4",
            "room1: blue, x 0..3, y 0..2",
            "room2: green, x 3..6, y 0..2",
            "b0: green bag (target) at (5, 1), in room2",
            "b1: red chair (distractor) at (2, 2), in no room",
        ]
    )


# --------------------------------------------------------------------------- sampling

PAPER_TASKS = [
    {"layout": "three_rooms", "width": 7, "height": 5},
    {"layout": "three_rooms", "width": 7, "height": 7},
    {"layout": "two_rooms", "width": 5, "height": 5, "blocks": 2, "targets": 1},
    {"layout": "two_rooms", "width": 5, "height": 5, "blocks": 2, "targets": 2},
]


@pytest.mark.parametrize(
    "options",
    PAPER_TASKS,
    ids=lambda o: f"{o['layout']}-{o['width']}x{o['height']}-{o.get('targets', 1)}",
)
def test_sampled_tasks_are_valid_over_1000_seeds(options) -> None:
    domain = CleanupDomain()
    opts = CleanupOptions(**options)
    starts = set()
    for seed in range(1000):
        task = domain.sample_task(opts, np.random.default_rng(seed))
        state = task.initial_state()
        assert not task.is_terminal(state)
        d = state.as_dict()
        cells = [(v["x"], v["y"]) for v in d.values()]
        assert len(set(cells)) == len(cells)  # nothing shares a cell
        assert all(c in task.open_cells for c in cells)
        room_colors = Counter(r.color for r in task.rooms)
        targets = [v for n, v in d.items() if n != "agent" and v["shape"] in TARGET_SHAPES]
        assert len(targets) == opts.targets and len(d) - 1 == opts.blocks
        assert not Counter(t["color"] for t in targets) - room_colors  # drawn without replacement
        for t in targets:
            start_room = task.room_at(t["x"], t["y"])
            assert start_room is None or start_room.color != t["color"]
        starts.add(state)
    assert len(starts) > 900  # the sampler does vary


def test_sampling_is_seeded() -> None:
    domain = CleanupDomain()
    a = domain.sample_task(CleanupOptions(), np.random.default_rng(7))
    b = domain.sample_task(CleanupOptions(), np.random.default_rng(7))
    assert a.initial_state() == b.initial_state()
    assert [r.color for r in a.rooms] == [r.color for r in b.rooms]


@pytest.mark.parametrize(
    "options, message",
    [
        ({"width": 4}, "greater than or equal to 5"),
        ({"blocks": 1, "targets": 2}, "targets (2) exceeds blocks (1)"),
        ({"layout": "two_rooms", "blocks": 3, "targets": 3}, "2 rooms"),
        ({"layout": "four_rooms"}, "three_rooms"),
        (
            {"layout": "two_rooms", "blocks": 14},
            "need 15 open cells; layout 'two_rooms' on 7 x 5 has 14",
        ),
    ],
)
def test_bad_options_say_what_is_wrong(options, message) -> None:
    with pytest.raises(ValidationError) as info:
        CleanupOptions(**options)
    assert message in str(info.value)


def test_a_block_off_the_open_cells_is_refused() -> None:
    with pytest.raises(ValueError, match=r"b0 starts on \(3, 2\), which is not an open cell"):
        task_with((1, 3, "north"), (3, 2, "bag", "red"))


def test_a_sampler_that_gives_up_says_why() -> None:
    from palm_framework.errors import RunError

    # two rooms, two targets: both rooms must differ in color and neither target may start
    # in the room of its color; one draw is rarely enough
    opts = CleanupOptions(layout="two_rooms", width=5, height=5, blocks=2, targets=2)
    with pytest.raises(RunError, match="no valid Cleanup task in 1 draws"):
        for seed in range(50):
            CleanupDomain().sample_task(
                opts.model_copy(update={"max_resamples": 1}), np.random.default_rng(seed)
            )
