"""The four-rooms domain: grid, exact transitions, sampling, helpers, options, rendering."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from palm_framework.protocols import Domain, Task
from palm_framework.state import Action, State
from pydantic import ValidationError

from palm_example.four_rooms import (
    GRIDS,
    FourRoomsDomain,
    FourRoomsOptions,
    FourRoomsTask,
)

NORTH, SOUTH, EAST, WEST = (Action(m) for m in ("north", "south", "east", "west"))


def task_of(**options: object) -> FourRoomsTask:
    return FourRoomsDomain().sample_task(FourRoomsOptions(**options), np.random.default_rng(0))


def at(task: FourRoomsTask, x: int, y: int) -> State:
    return State(task.layout, (x, y))


def shortest_path(task: FourRoomsTask) -> int:
    """Breadth-first search over the exact transitions: the optimal deterministic length."""
    start = task.initial_state()
    seen, frontier, depth = {start}, [start], 0
    while frontier:
        if any(task.is_terminal(s) for s in frontier):
            return depth
        nxt = []
        for s in frontier:
            for a in task.actions(s):
                for _, s2, _ in task.transitions(s, a):
                    if s2 not in seen:
                        seen.add(s2)
                        nxt.append(s2)
        frontier, depth = nxt, depth + 1
    raise AssertionError("the goal cannot be reached")


def test_protocols() -> None:
    domain = FourRoomsDomain()
    assert isinstance(domain, Domain)
    assert isinstance(task_of(), Task)
    assert set(domain.primitives) == {"north", "south", "east", "west"}
    assert set(domain.helpers) == {"room_of", "in_hallway"}
    assert domain.classes["room"].static and domain.classes["goal"].static
    assert not domain.classes["agent"].static


def test_sutton_grid_has_104_cells_in_four_rooms_and_four_hallways() -> None:
    grid = GRIDS["sutton"]
    assert (grid.width, grid.height, len(grid.open_cells)) == (13, 13, 104)
    sizes = Counter(grid.room_of.values())
    assert sizes == {"NW": 25, "NE": 30, "SW": 25, "SE": 20}
    hallways = sorted(grid.open_cells - set(grid.room_of))
    assert hallways == [(2, 6), (6, 2), (6, 9), (9, 5)]
    assert grid.boxes == {
        "NE": (7, 6, 11, 11),
        "NW": (1, 7, 5, 11),
        "SE": (7, 1, 11, 4),
        "SW": (1, 1, 5, 5),
    }
    assert len(GRIDS["small"].open_cells) == 20


def test_static_objects_for_the_hierarchy() -> None:
    task = task_of()
    assert (task.start, task.goal) == ((1, 11), (11, 1))
    assert task.static_objects["goal"] == {"goal": {"x": 11, "y": 1, "room": "SE"}}
    assert task.static_objects["room"]["NW"] == {"x0": 1, "y0": 7, "x1": 5, "y1": 11}
    assert task.layout.objects == {"agent": ("agent",)}
    assert task.initial_state().get("agent", "x") == 1


def test_deterministic_moves_walls_and_hallways() -> None:
    task = task_of()
    rng = np.random.default_rng(0)
    cases = [
        ((1, 11), NORTH, (1, 11)),  # the outer wall
        ((1, 11), WEST, (1, 11)),
        ((1, 11), EAST, (2, 11)),
        ((5, 11), EAST, (5, 11)),  # the wall between NW and NE
        ((5, 9), EAST, (6, 9)),  # into the hallway
        ((6, 9), EAST, (7, 9)),  # through it into NE
        ((6, 9), NORTH, (6, 9)),  # a hallway is one cell wide
        ((2, 7), SOUTH, (2, 6)),
        ((2, 6), SOUTH, (2, 5)),
    ]
    for start, action, end in cases:
        state = at(task, *start)
        assert task.transitions(state, action) == [(1.0, at(task, *end), -1.0)]
        before = rng.bit_generator.state
        nxt, reward, done = task.step(state, action, rng)
        assert (nxt, reward, done) == (at(task, *end), -1.0, False)
        assert rng.bit_generator.state == before  # deterministic moves draw nothing


def test_reaching_the_goal_ends_the_episode_with_the_goal_reward() -> None:
    task = task_of(goal_reward=5.0, step_reward=-0.5)
    state = at(task, 11, 2)
    assert task.transitions(state, SOUTH) == [(1.0, at(task, 11, 1), 4.5)]
    assert task.step(state, SOUTH, np.random.default_rng(0)) == (at(task, 11, 1), 4.5, True)
    assert task.is_terminal(at(task, 11, 1)) and not task.is_terminal(state)


def test_slippery_transitions_are_exact_and_sampling_agrees() -> None:
    task = task_of(correct_move_probability=2 / 3)
    state = at(task, 3, 9)  # the middle of NW: every move lands somewhere else
    dist = {s.values: p for p, s, _ in task.transitions(state, NORTH)}
    assert dist == pytest.approx({(3, 10): 2 / 3, (3, 8): 1 / 9, (4, 9): 1 / 9, (2, 9): 1 / 9})
    corner = at(task, 1, 11)  # north and west both bump: they merge into "stay"
    dist = {s.values: p for p, s, _ in task.transitions(corner, NORTH)}
    assert dist == pytest.approx({(1, 11): 2 / 3 + 1 / 9, (1, 10): 1 / 9, (2, 11): 1 / 9})
    rng = np.random.default_rng(1)
    n = 30000
    counts = Counter(task.step(state, NORTH, rng)[0].values for _ in range(n))
    for cell, p in {(3, 10): 2 / 3, (3, 8): 1 / 9, (4, 9): 1 / 9, (2, 9): 1 / 9}.items():
        assert counts[cell] / n == pytest.approx(p, abs=0.01)


def test_helpers() -> None:
    task = task_of()
    room_of, in_hallway = task.helper("room_of"), task.helper("in_hallway")
    state = task.initial_state()
    assert [room_of(state, *c) for c in ((1, 11), (11, 11), (1, 1), (11, 1))] == [
        "NW",
        "NE",
        "SW",
        "SE",
    ]
    assert room_of(state, 6, 9) is None and in_hallway(state, 6, 9)
    assert room_of(state, 0, 0) is None and not in_hallway(state, 0, 0)  # a wall
    assert not in_hallway(state, 1, 11)
    with pytest.raises(KeyError, match="no helper 'depot_at'"):
        task.helper("depot_at")
    with pytest.raises(ValueError, match="no action"):
        task.step(state, Action("pickup", ("p0",)), np.random.default_rng(0))


def test_options_and_random_tasks() -> None:
    domain = FourRoomsDomain()
    options = FourRoomsOptions(start="random", goal="random")
    tasks = [domain.sample_task(options, np.random.default_rng(seed)) for seed in range(40)]
    again = [domain.sample_task(options, np.random.default_rng(seed)) for seed in range(40)]
    assert [(t.start, t.goal) for t in tasks] == [(t.start, t.goal) for t in again]
    assert len({(t.start, t.goal) for t in tasks}) > 30
    grid = GRIDS["sutton"]
    for t in tasks:
        assert t.goal in grid.room_of and t.start in grid.open_cells and t.start != t.goal
    fixed = domain.sample_task({"start": [3, 3], "goal": [9, 9]}, np.random.default_rng(0))
    assert (fixed.start, fixed.goal) == ((3, 3), (9, 9))
    with pytest.raises(ValueError, match="not a cell inside a room"):
        task_of(goal=(6, 9))  # a hallway
    with pytest.raises(ValueError, match="not an open cell"):
        task_of(start=(0, 0))
    for bad in ({"layout": "huge"}, {"correct_move_probability": 0}, {"goals": 2}):
        with pytest.raises(ValidationError):
            FourRoomsOptions(**bad)


def test_optimal_lengths() -> None:
    assert shortest_path(task_of()) == 20
    assert shortest_path(task_of(layout="small")) == 8
    assert shortest_path(task_of(start=(10, 2))) == 2


def test_render() -> None:
    task = task_of(layout="small")
    assert task.render(at(task, 3, 4)) == "\n".join(
        [
            "#######",
            "#..#..#",
            "#..A..#",
            "##:##:#",
            "#..#..#",
            "#..:.G#",
            "#######",
            "agent at (3, 4) in a hallway; goal at (5, 1) in SE",
        ]
    )
    assert task.render(task.initial_state()).splitlines()[1] == "#A.#..#"
