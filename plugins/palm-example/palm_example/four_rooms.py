"""Four rooms (Sutton, Precup & Singh 1999): a grid of four rooms joined by four hallways.

The agent moves north, south, east or west; a wall leaves it in place.  With
``correct_move_probability`` below 1 a move goes the intended way with that probability and
otherwise one of the other three ways, uniformly (Sutton et al. used 2/3).  The episode ends
on the goal cell.

Coordinates are ``(x, y)`` with ``x`` growing east and ``y`` growing north, as in Taxi.
State layout: ``agent(x, y)``.  Rooms and the goal are static objects of the task, so a
hierarchy can loop over rooms (``"for": {"r": "room"}``) and read ``goal.room``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from palm_framework.hookspecs import Register, hookimpl
from palm_framework.protocols import ClassSpec, HelperSpec, PrimitiveSpec
from palm_framework.state import Action, State, StateLayout
from pydantic import BaseModel, ConfigDict, Field

# --------------------------------------------------------------------------- options

Cell = tuple[int, int]


class FourRoomsOptions(BaseModel):
    """How to build a four-rooms task."""

    model_config = ConfigDict(extra="forbid")

    layout: Literal["sutton", "small"] = Field(
        "sutton",
        description="sutton: the 13 x 13 grid of Sutton, Precup & Singh (104 cells); "
        "small: four 2 x 2 rooms (20 cells), for quick runs.",
    )
    start: Cell | Literal["random"] | None = Field(
        None,
        description="Start cell (x, y); 'random' draws any open cell but the goal; None is "
        "the layout's north-west corner.",
    )
    goal: Cell | Literal["random"] | None = Field(
        None,
        description="Goal cell (x, y) inside a room; 'random' draws a room cell; None is the "
        "layout's south-east corner.",
    )
    correct_move_probability: float = Field(
        1.0,
        gt=0.0,
        le=1.0,
        description="Probability that a move goes the intended way; otherwise one of the "
        "other three, uniformly.",
    )
    step_reward: float = Field(-1.0, description="Reward of every step.")
    goal_reward: float = Field(0.0, description="Added on the step that reaches the goal.")
    step_cap: int = Field(10000, ge=1, description="The per-episode cap on primitive steps.")


# --------------------------------------------------------------------------- layouts

#: ``#`` wall, a letter a room's cell, ``.`` a hallway.  Row 0 is the north edge.
MAPS: dict[str, tuple[str, ...]] = {
    "sutton": (
        "#############",
        "#aaaaa#bbbbb#",
        "#aaaaa#bbbbb#",
        "#aaaaa.bbbbb#",
        "#aaaaa#bbbbb#",
        "#aaaaa#bbbbb#",
        "##.####bbbbb#",
        "#ccccc###.###",
        "#ccccc#ddddd#",
        "#ccccc#ddddd#",
        "#ccccc.ddddd#",
        "#ccccc#ddddd#",
        "#############",
    ),
    "small": (
        "#######",
        "#aa#bb#",
        "#aa.bb#",
        "##.##.#",
        "#cc#dd#",
        "#cc.dd#",
        "#######",
    ),
}
ROOM_NAMES = {"a": "NW", "b": "NE", "c": "SW", "d": "SE"}

MOVES: tuple[str, ...] = ("north", "south", "east", "west")
_DELTA: tuple[Cell, ...] = ((0, 1), (0, -1), (1, 0), (-1, 0))


@dataclass(frozen=True)
class Grid:
    """A parsed map: size, open cells, the room of each room cell, rooms' bounding boxes."""

    width: int
    height: int
    open_cells: frozenset[Cell]
    room_of: Mapping[Cell, str]
    #: room -> (x0, y0, x1, y1), inclusive
    boxes: Mapping[str, tuple[int, int, int, int]]

    @classmethod
    def parse(cls, rows: Sequence[str]) -> Grid:
        height, width = len(rows), len(rows[0])
        open_cells: set[Cell] = set()
        room_of: dict[Cell, str] = {}
        for row, line in enumerate(rows):
            for x, mark in enumerate(line):
                if mark == "#":
                    continue
                cell = (x, height - 1 - row)
                open_cells.add(cell)
                if mark != ".":
                    room_of[cell] = ROOM_NAMES[mark]
        boxes = {}
        for room in sorted(set(room_of.values())):
            xs = [x for (x, _), r in room_of.items() if r == room]
            ys = [y for (_, y), r in room_of.items() if r == room]
            boxes[room] = (min(xs), min(ys), max(xs), max(ys))
        return cls(width, height, frozenset(open_cells), room_of, boxes)

    @property
    def corners(self) -> tuple[Cell, Cell]:
        """The north-west and south-east corner cells (the default start and goal)."""
        nw = min(self.open_cells, key=lambda c: (c[0] - c[1], c[0]))
        se = max(self.open_cells, key=lambda c: (c[0] - c[1], c[0]))
        return nw, se


GRIDS: dict[str, Grid] = {name: Grid.parse(rows) for name, rows in MAPS.items()}


# --------------------------------------------------------------------------- task


class FourRoomsTask:
    """One four-rooms MDP.  Pure: all randomness comes from the generator given to ``step``."""

    domain = "four_rooms"

    def __init__(self, grid: Grid, start: Cell, goal: Cell, options: FourRoomsOptions) -> None:
        if start not in grid.open_cells:
            raise ValueError(f"the start {start} is not an open cell")
        if goal not in grid.room_of:
            raise ValueError(f"the goal {goal} is not a cell inside a room")
        self.grid = grid
        self.options = options
        self.start, self.goal = start, goal
        self.step_cap = options.step_cap
        self.layout = StateLayout({"agent": ["agent"]}, {"agent": ("x", "y")})
        self.static_objects = {
            "room": {
                name: {"x0": x0, "y0": y0, "x1": x1, "y1": y1}
                for name, (x0, y0, x1, y1) in grid.boxes.items()
            },
            "goal": {"goal": {"x": goal[0], "y": goal[1], "room": grid.room_of[goal]}},
        }
        self._actions = tuple(Action(m) for m in MOVES)
        self._move = {m: i for i, m in enumerate(MOVES)}
        #: _dest[cell][move]: where the move leads from the cell
        self._dest = {
            cell: tuple(_moved(grid, cell, delta) for delta in _DELTA) for cell in grid.open_cells
        }
        p = options.correct_move_probability
        self._spread = ((p, 0),) if p == 1.0 else ((p, 0), *(((1 - p) / 3, d) for d in (1, 2, 3)))
        self._initial = State(self.layout, start)

    def __repr__(self) -> str:
        return f"FourRoomsTask({self.grid.width}x{self.grid.height}, {self.start} -> {self.goal})"

    # ----------------------------------------------------------------- protocol

    def initial_state(self) -> State:
        return self._initial

    def actions(self, state: State) -> Sequence[Action]:
        """The four moves, everywhere."""
        return self._actions

    def is_terminal(self, state: State) -> bool:
        return state.values == self.goal

    def step(
        self, state: State, action: Action, rng: np.random.Generator
    ) -> tuple[State, float, bool]:
        """Sample one move; the generator is drawn from only when moves can slip."""
        move = self._move_index(action)
        if len(self._spread) > 1:
            u, p = rng.random(), self._spread[0][0]
            if u >= p:  # slipped: the other three moves split the rest evenly
                move = (move + 1 + min(int((u - p) / (1 - p) * 3), 2)) % 4
        cell = self._dest[state.values][move]
        return State(self.layout, cell), self._reward(cell), cell == self.goal

    def transitions(self, state: State, action: Action) -> list[tuple[float, State, float]]:
        """The exact distribution, one entry per distinct next cell."""
        move = self._move_index(action)
        merged: dict[Cell, float] = {}
        for p, turn in self._spread:
            cell = self._dest[state.values][(move + turn) % 4]
            merged[cell] = merged.get(cell, 0.0) + p
        return [(p, State(self.layout, cell), self._reward(cell)) for cell, p in merged.items()]

    def render(self, state: State) -> str:
        """The map, north up: ``#`` wall, ``.`` floor, ``:`` hallway, ``G`` goal, ``A`` agent;
        then a line saying where the agent and the goal are."""
        grid, agent = self.grid, state.values
        lines = []
        for y in range(grid.height - 1, -1, -1):
            row = []
            for x in range(grid.width):
                cell = (x, y)
                if cell == agent:
                    row.append("A")
                elif cell == self.goal:
                    row.append("G")
                elif cell not in grid.open_cells:
                    row.append("#")
                else:
                    row.append("." if cell in grid.room_of else ":")
            lines.append("".join(row))
        where = grid.room_of.get(agent, "a hallway")
        lines.append(
            f"agent at {agent} in {where}; goal at {self.goal} in {grid.room_of[self.goal]}"
        )
        return "\n".join(lines)

    def helper(self, name: str) -> Callable[..., Any]:
        """``room_of(state, x, y)`` or ``in_hallway(state, x, y)``."""
        helpers: dict[str, Callable[..., Any]] = {
            "room_of": self.room_of,
            "in_hallway": self.in_hallway,
        }
        try:
            return helpers[name]
        except KeyError:
            raise KeyError(f"four_rooms has no helper {name!r}") from None

    # ----------------------------------------------------------------- helpers

    def room_of(self, state: State, x: int, y: int) -> str | None:
        """The room holding cell (x, y), or None on a hallway or a wall."""
        return self.grid.room_of.get((x, y))

    def in_hallway(self, state: State, x: int, y: int) -> bool:
        """Whether (x, y) is a hallway cell between two rooms."""
        cell = (x, y)
        return cell in self.grid.open_cells and cell not in self.grid.room_of

    # ----------------------------------------------------------------- kernel

    def _move_index(self, action: Action) -> int:
        move = self._move.get(action[0])
        if move is None or action[1]:
            raise ValueError(f"four_rooms has no action {action}")
        return move

    def _reward(self, cell: Cell) -> float:
        if cell == self.goal:
            return self.options.step_reward + self.options.goal_reward
        return self.options.step_reward


def _moved(grid: Grid, cell: Cell, delta: Cell) -> Cell:
    target = (cell[0] + delta[0], cell[1] + delta[1])
    return target if target in grid.open_cells else cell


# --------------------------------------------------------------------------- domain


class FourRoomsDomain:
    """The four-rooms domain: its classes, primitives, helpers, and a sampler of tasks."""

    name = "four_rooms"
    Options: ClassVar[type[FourRoomsOptions]] = FourRoomsOptions
    classes: Mapping[str, ClassSpec] = {
        "agent": ClassSpec("agent", {"x": "int", "y": "int"}, doc="The one agent."),
        "room": ClassSpec(
            "room",
            {"x0": "int", "y0": "int", "x1": "int", "y1": "int"},
            static=True,
            doc="A room, named NW, NE, SW or SE, with its inclusive bounding box.",
        ),
        "goal": ClassSpec(
            "goal",
            {"x": "int", "y": "int", "room": "room"},
            static=True,
            doc="The goal cell (one object, named goal) and the room it is in.",
        ),
    }
    primitives: Mapping[str, PrimitiveSpec] = {
        m: PrimitiveSpec(m, doc=f"Move the agent {m}; a wall leaves it in place.") for m in MOVES
    }
    helpers: Mapping[str, HelperSpec] = {
        "room_of": HelperSpec(
            "room_of",
            ("x", "y"),
            doc="The room of cell (x, y), or None.",
            returns="room",
            param_types=("int", "int"),
        ),
        "in_hallway": HelperSpec(
            "in_hallway",
            ("x", "y"),
            doc="Whether (x, y) is a hallway cell.",
            returns="bool",
            param_types=("int", "int"),
        ),
    }

    def attribute_values(self, options: BaseModel) -> dict[str, dict[str, Sequence[Any]]]:
        """Every value of every attribute (the optional ``DeclaresValues`` capability, from
        which ``palm_framework.envs`` builds a Gymnasium observation space)."""
        opts = (
            options
            if isinstance(options, FourRoomsOptions)
            else FourRoomsOptions.model_validate(options)
        )
        grid = GRIDS[opts.layout]
        xs, ys = range(grid.width), range(grid.height)
        return {
            "agent": {"x": xs, "y": ys},
            "room": {"x0": xs, "y0": ys, "x1": xs, "y1": ys},
            "goal": {"x": xs, "y": ys, "room": tuple(sorted(grid.boxes))},
        }

    def sample_task(self, options: BaseModel, rng: np.random.Generator) -> FourRoomsTask:
        """A task of the chosen layout; a random start or goal comes from ``rng`` alone."""
        opts = (
            options
            if isinstance(options, FourRoomsOptions)
            else FourRoomsOptions.model_validate(options)
        )
        grid = GRIDS[opts.layout]
        nw, se = grid.corners
        goal = _pick(opts.goal, se, sorted(grid.room_of), rng)
        start = _pick(opts.start, nw, sorted(grid.open_cells - {goal}), rng)
        return FourRoomsTask(grid, start, goal, opts)


def _pick(
    choice: Cell | str | None, default: Cell, pool: Sequence[Cell], rng: np.random.Generator
) -> Cell:
    if choice is None:
        return default
    if choice == "random":
        return pool[int(rng.integers(len(pool)))]
    return (int(choice[0]), int(choice[1]))


@hookimpl
def register_domains(register: Register) -> None:
    """Make four rooms known to the plugin manager under the name ``four_rooms``."""
    register("four_rooms", FourRoomsDomain)
