"""Cleanup as the PALM authors ran it: rooms, doors, blocks to push and pull into rooms.

The rules follow ``DOMAINS.md``.  The grid is covered by rectangular rooms; a room's boundary
cells are walls except where a door stands, and a cell is *in* a room when strictly inside
its boundary (a door belongs to no room).  The agent moves north, south, east or west
(turning to face that way, pushing a block ahead of it when the cell behind is open) and
``pull``s the block it faces (the two swap cells and the agent turns to face the block).
Every transition is deterministic; the step that reaches the goal pays 1.0.

The goal: every *target* block (a bag or a backpack) stands in a room of its own color;
chairs and baskets are distractors.

State layout: ``agent(x, y, direction)`` then ``block(x, y, shape, color)`` for ``b0, b1,
...``.  Rooms and doors are static parts of the task.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from palm_framework.errors import RunError
from palm_framework.hookspecs import Register, hookimpl
from palm_framework.limits import too_many_states
from palm_framework.protocols import ClassSpec, HelperSpec, PrimitiveSpec
from palm_framework.state import Action, State, StateLayout

DIRECTIONS: tuple[str, ...] = ("north", "south", "east", "west")
DELTA: dict[str, tuple[int, int]] = {
    "north": (0, 1),
    "south": (0, -1),
    "east": (1, 0),
    "west": (-1, 0),
}
OPPOSITE = {"north": "south", "south": "north", "east": "west", "west": "east"}
COLORS: tuple[str, ...] = ("blue", "green", "magenta", "red", "yellow")
TARGET_SHAPES: tuple[str, ...] = ("bag", "backpack")
DISTRACTOR_SHAPES: tuple[str, ...] = ("chair", "basket")
SHAPES = TARGET_SHAPES + DISTRACTOR_SHAPES
ACTIONS: tuple[Action, ...] = (*(Action(d) for d in DIRECTIONS), Action("pull"))

Cell = tuple[int, int]


class CleanupOptions(BaseModel):
    """How to sample a Cleanup task; defaults are the paper's 7 x 5 three-room task."""

    model_config = ConfigDict(extra="forbid")

    layout: Literal["three_rooms", "two_rooms"] = Field(
        "three_rooms", description="three_rooms: one wide room above two; two_rooms: side by side."
    )
    width: int = Field(7, ge=5, description="Grid width W (cells), at least 5.")
    height: int = Field(5, ge=5, description="Grid height H (cells), at least 5.")
    blocks: int = Field(1, ge=1, description="Number of blocks.")
    targets: int = Field(
        1, ge=1, description="How many of the blocks are targets (bag or backpack)."
    )
    step_cap: int = Field(10000, ge=1, description="The per-episode cap on primitive steps.")
    max_resamples: int = Field(
        10000, ge=1, description="Draws allowed before giving up on a valid task."
    )

    @model_validator(mode="after")
    def _fits(self) -> CleanupOptions:
        if self.targets > self.blocks:
            raise ValueError(f"targets ({self.targets}) exceeds blocks ({self.blocks})")
        # Laying the grid out costs memory per cell: refuse a grid past the state limit
        # (the agent's cells alone are states) before building it.
        cells = self.width * self.height
        refused = too_many_states(
            cells, f"the grid has {self.width} x {self.height} = {cells} cells, so"
        )
        if refused is not None:
            raise ValueError(refused)
        rooms = len(_room_bounds(self.layout, self.width, self.height))
        cells = len(FloorPlan.of(self.layout, self.width, self.height, ["gray"] * rooms).open_cells)
        if self.blocks + 1 > cells:
            raise ValueError(
                f"{self.blocks} blocks and the agent need {self.blocks + 1} open cells; "
                f"layout {self.layout!r} on {self.width} x {self.height} has {cells}"
            )
        if self.targets > rooms:
            raise ValueError(
                f"{self.targets} targets need as many distinct room colors; "
                f"layout {self.layout!r} has {rooms} rooms"
            )
        return self


# --------------------------------------------------------------------------- layouts


@dataclass(frozen=True)
class Room:
    """A rectangle given by its boundary lines (inclusive), and its color."""

    name: str
    left: int
    right: int
    bottom: int
    top: int
    color: str

    def contains(self, x: int, y: int) -> bool:
        """Strictly inside the boundary."""
        return self.left < x < self.right and self.bottom < y < self.top

    def on_boundary(self, x: int, y: int) -> bool:
        inside_box = self.left <= x <= self.right and self.bottom <= y <= self.top
        return inside_box and not self.contains(x, y)


def _room_bounds(layout: str, width: int, height: int) -> list[tuple[int, int, int, int]]:
    """(left, right, bottom, top) of each room, as DOMAINS.md gives them."""
    r, h = width - 1, height
    if layout == "three_rooms":
        return [(0, r, h // 2, h - 1), (0, r // 2, 0, h // 2), (r // 2, r, 0, h // 2)]
    return [(0, r // 2, 0, h - 1), (r // 2, r, 0, h - 1)]


def _door_cells(layout: str, width: int, height: int) -> list[Cell]:
    r, h = width - 1, height
    if layout == "three_rooms":
        return [(r // 3, h // 2), (2 * r // 3 + 1, h // 2), (r // 2, h // 4)]
    return [(r // 2, h - 2), (r // 2, 1)]


class FloorPlan:
    """The static part of a task: grid size, rooms, doors, and the walls they make."""

    def __init__(self, width: int, height: int, rooms: Sequence[Room], doors: Sequence[Cell]):
        self.width, self.height = width, height
        self.rooms = tuple(rooms)
        self.doors = tuple(doors)
        door_set = set(self.doors)
        cells = [(x, y) for y in range(height) for x in range(width)]
        self.walls: frozenset[Cell] = frozenset(
            c for c in cells if c not in door_set and any(r.on_boundary(*c) for r in self.rooms)
        )
        self.room_at: dict[Cell, Room] = {c: r for r in self.rooms for c in cells if r.contains(*c)}
        self.open_cells: tuple[Cell, ...] = tuple(c for c in cells if c not in self.walls)

    @classmethod
    def of(cls, layout: str, width: int, height: int, colors: Sequence[str]) -> FloorPlan:
        """A named layout with its rooms colored ``colors`` in order."""
        bounds = _room_bounds(layout, width, height)
        rooms = [
            Room(f"room{i}", *b, c) for i, (b, c) in enumerate(zip(bounds, colors, strict=True))
        ]
        return cls(width, height, rooms, _door_cells(layout, width, height))

    def is_wall(self, x: int, y: int) -> bool:
        """A wall cell; everything off the grid counts as wall."""
        return not (0 <= x < self.width and 0 <= y < self.height) or (x, y) in self.walls


# --------------------------------------------------------------------------- task

# Slots: agent x, y, direction; then per block x, y, shape, color.
_AGENT_SLOTS = 3
_BLOCK_SLOTS = 4


class CleanupTask:
    """One Cleanup MDP: a fixed layout, room colors and start state."""

    domain = "cleanup"

    def __init__(
        self, floor: FloorPlan, initial: Mapping[str, Mapping[str, Any]], step_cap: int = 10000
    ) -> None:
        """``initial`` maps ``agent`` and each block ``b0, b1, ...`` to its attributes."""
        self.floor = floor
        self.width, self.height = floor.width, floor.height
        self.rooms, self.doors, self.walls = floor.rooms, floor.doors, floor.walls
        self.open_cells = floor.open_cells
        self._room_at = floor.room_at
        #: the kernel's tables (a step is a few look-ups): every open cell, and each room
        #: cell's color
        self._open = frozenset(floor.open_cells)
        self._color_at = {cell: room.color for cell, room in floor.room_at.items()}
        self.step_cap = step_cap
        blocks = sorted((n for n in initial if n != "agent"), key=lambda n: int(n[1:]))
        self.block_names = tuple(blocks)
        self.layout = StateLayout(
            {"agent": ["agent"], "block": self.block_names},
            {"agent": ("x", "y", "direction"), "block": ("x", "y", "shape", "color")},
        )
        self.static_objects = {
            "room": {
                r.name: {
                    "left": r.left,
                    "right": r.right,
                    "bottom": r.bottom,
                    "top": r.top,
                    "color": r.color,
                }
                for r in self.rooms
            },
            "door": {
                f"door{i}": {"x": x, "y": y, "color": "gray"} for i, (x, y) in enumerate(self.doors)
            },
        }
        self._bases = tuple(_AGENT_SLOTS + _BLOCK_SLOTS * i for i in range(len(blocks)))
        self._base_of = dict(zip(self.block_names, self._bases, strict=True))
        self._targets = tuple(
            b
            for b, n in zip(self._bases, blocks, strict=True)
            if initial[n]["shape"] in TARGET_SHAPES
        )
        self._initial = self.layout.make(initial)
        for name in ("agent", *blocks):
            x, y = initial[name]["x"], initial[name]["y"]
            if self.is_wall(x, y):
                raise ValueError(f"{name} starts on ({x}, {y}), which is not an open cell")

    def __repr__(self) -> str:
        size = f"{self.width}x{self.height}"
        return f"CleanupTask({size}, rooms={len(self.rooms)}, blocks={len(self._bases)})"

    # ----------------------------------------------------------------- geometry

    def is_wall(self, x: int, y: int) -> bool:
        """A wall cell; everything off the grid counts as wall."""
        return self.floor.is_wall(x, y)

    def is_open(self, x: int, y: int) -> bool:
        return not self.is_wall(x, y)

    def room_at(self, x: int, y: int) -> Room | None:
        """The room (x, y) is strictly inside, or None (walls and doors)."""
        return self._room_at.get((x, y))

    # ----------------------------------------------------------------- protocol

    def initial_state(self) -> State:
        return self._initial

    def actions(self, state: State) -> Sequence[Action]:
        return ACTIONS

    def is_terminal(self, state: State) -> bool:
        return self._goal(state.values)

    def step(
        self, state: State, action: Action, rng: np.random.Generator | None
    ) -> tuple[State, float, bool]:
        """Deterministic: ``rng`` is never drawn from (so it may be None)."""
        v = state.values
        values = self._next(v, action[0])
        if values is v:
            return state, 0.0, self._goal(v)
        done = self._goal(values)
        return State(self.layout, values), 1.0 if done else 0.0, done

    def transitions(self, state: State, action: Action) -> list[tuple[float, State, float]]:
        nxt, reward, _ = self.step(state, action, None)
        return [(1.0, nxt, reward)]

    def helper(self, name: str) -> Callable[..., Any]:
        try:
            return getattr(self, f"_helper_{name}")
        except AttributeError:
            raise KeyError(f"cleanup has no helper {name!r}") from None

    # ----------------------------------------------------------------- kernel

    def _block_at(self, v: Sequence[Any], x: int, y: int) -> int | None:
        """The base slot of the block on (x, y), or None."""
        for b in self._bases:
            if v[b] == x and v[b + 1] == y:
                return b
        return None

    def _goal(self, v: Sequence[Any]) -> bool:
        """Every target in a room of its color (a loop: ``all`` of a generator costs more at
        every step)."""
        color_at = self._color_at
        for b in self._targets:  # noqa: SIM110
            if color_at.get((v[b], v[b + 1])) != v[b + 3]:  # no room there, or another color
                return False
        return True

    def _next(self, v: tuple[Any, ...], name: str) -> tuple[Any, ...]:
        """The values after ``name``; ``v`` itself when nothing changes."""
        delta = DELTA.get(name)
        if delta is None:
            if name == "pull":
                return self._pulled(v)
            raise ValueError(f"cleanup has no action {name!r}")
        dx, dy = delta
        x, y = v[0] + dx, v[1] + dy
        if (x, y) not in self._open:  # a wall, or off the grid: the agent only turns
            return self._turned(v, name)
        for b in self._bases:  # _block_at inline: this runs at every step
            if v[b] == x and v[b + 1] == y:
                break
        else:
            return (x, y, name, *v[3:])
        bx, by = x + dx, y + dy
        if (bx, by) not in self._open or self._block_at(v, bx, by) is not None:
            return self._turned(v, name)
        vals = list(v)
        vals[b], vals[b + 1] = bx, by
        vals[0], vals[1], vals[2] = x, y, name
        return tuple(vals)

    @staticmethod
    def _turned(v: tuple[Any, ...], direction: str) -> tuple[Any, ...]:
        if v[2] == direction:
            return v
        return (v[0], v[1], direction, *v[3:])

    def _pulled(self, v: tuple[Any, ...]) -> tuple[Any, ...]:
        direction = v[2]
        dx, dy = DELTA[direction]
        x, y = v[0] + dx, v[1] + dy
        b = self._block_at(v, x, y)
        if b is None:
            return v
        vals = list(v)
        vals[b], vals[b + 1] = v[0], v[1]
        vals[0], vals[1], vals[2] = x, y, OPPOSITE[direction]
        return tuple(vals)

    def can_move(self, v: Sequence[Any], direction: str) -> bool:
        """Whether a move that way changes the agent's cell (no wall; a block there can be
        pushed)."""
        dx, dy = DELTA[direction]
        x, y = v[0] + dx, v[1] + dy
        if self.is_wall(x, y):
            return False
        if self._block_at(v, x, y) is None:
            return True
        return not self.is_wall(x + dx, y + dy) and self._block_at(v, x + dx, y + dy) is None

    # ----------------------------------------------------------------- helpers
    # Each is called as f(state, *args) from hierarchy expressions; see CleanupDomain.helpers.

    def _helper_dx(self, state: State, direction: str) -> int:
        return DELTA[direction][0]

    def _helper_dy(self, state: State, direction: str) -> int:
        return DELTA[direction][1]

    def _helper_wall_at(self, state: State, x: int, y: int) -> bool:
        return self.is_wall(x, y)

    def _helper_block_at(self, state: State, x: int, y: int) -> str | None:
        b = self._block_at(state.values, x, y)
        return None if b is None else self.block_names[self._bases.index(b)]

    def _helper_room_of(self, state: State, x: int, y: int) -> str | None:
        room = self._room_at.get((x, y))
        return None if room is None else room.name

    def _helper_in_room(self, state: State, x: int, y: int, room: str) -> bool:
        found = self._room_at.get((x, y))
        return found is not None and found.name == room

    def _helper_adjacent(self, state: State, x: int, y: int, x2: int, y2: int) -> bool:
        return abs(x - x2) + abs(y - y2) == 1

    def _helper_is_target(self, state: State, block: str) -> bool:
        return state.values[self._base_of[block] + 2] in TARGET_SHAPES

    def _helper_in_color_room(self, state: State, block: str) -> bool:
        v = state.values
        b = self._base_of[block]
        room = self._room_at.get((v[b], v[b + 1]))
        return room is not None and room.color == v[b + 3]

    def _helper_can_move(self, state: State, direction: str) -> bool:
        return self.can_move(state.values, direction)

    def _helper_faced_x(self, state: State) -> int:
        return state.values[0] + DELTA[state.values[2]][0]

    def _helper_faced_y(self, state: State) -> int:
        return state.values[1] + DELTA[state.values[2]][1]

    # ----------------------------------------------------------------- rendering

    def render_rgb(self, state: State) -> np.ndarray:
        """The optional picture capability: the state as an RGB array (see
        :mod:`palm_framework.domains.rgb`)."""
        from palm_framework.domains.rgb import cleanup_rgb

        return cleanup_rgb(self, state)

    def render(self, state: State) -> str:
        """A map, north up: ``#`` wall, ``.`` open, ``=`` door, the agent as ``^ v > <``
        (its facing), blocks by number; then one line per room and per block.  A cell of a
        room shows the first letter of the room's color."""
        v = state.values
        arrows = {"north": "^", "south": "v", "east": ">", "west": "<"}
        doors = set(self.doors)
        rows = []
        for y in range(self.height - 1, -1, -1):
            row = []
            for x in range(self.width):
                b = self._block_at(v, x, y)
                if (v[0], v[1]) == (x, y):
                    row.append(arrows[v[2]])
                elif b is not None:
                    row.append(str(self._bases.index(b)))
                elif (x, y) in self.walls:
                    row.append("#")
                elif (x, y) in doors:
                    row.append("=")
                else:
                    room = self._room_at.get((x, y))
                    row.append(room.color[0] if room else ".")
            rows.append("".join(row))
        rows.append(f"agent at ({v[0]}, {v[1]}) facing {v[2]}")
        rows.extend(
            f"{r.name}: {r.color}, x {r.left}..{r.right}, y {r.bottom}..{r.top}" for r in self.rooms
        )
        for name, b in zip(self.block_names, self._bases, strict=True):
            room = self._room_at.get((v[b], v[b + 1]))
            role = "target" if v[b + 2] in TARGET_SHAPES else "distractor"
            where = room.name if room else "no room"
            rows.append(
                f"{name}: {v[b + 3]} {v[b + 2]} ({role}) at ({v[b]}, {v[b + 1]}), in {where}"
            )
        return "\n".join(rows)


# --------------------------------------------------------------------------- domain


def _int(*names: str) -> dict[str, str]:
    return dict.fromkeys(names, "int")


class CleanupDomain:
    """The Cleanup domain: its classes, primitives, helpers, and a sampler of tasks."""

    name = "cleanup"
    Options: ClassVar[type[CleanupOptions]] = CleanupOptions
    classes: Mapping[str, ClassSpec] = {
        "agent": ClassSpec(
            "agent",
            {"x": "int", "y": "int", "direction": "str"},
            doc="The one agent; direction is north, south, east or west.",
        ),
        "block": ClassSpec(
            "block",
            {"x": "int", "y": "int", "shape": "str", "color": "str"},
            doc="A block; bags and backpacks are targets, chairs and baskets distractors.",
        ),
        "room": ClassSpec(
            "room",
            {**_int("left", "right", "bottom", "top"), "color": "str"},
            static=True,
            doc="A room: its boundary lines (inclusive) and its color.",
        ),
        "door": ClassSpec(
            "door", {**_int("x", "y"), "color": "str"}, static=True, doc="A door cell (gray)."
        ),
    }
    primitives: Mapping[str, PrimitiveSpec] = {
        **{
            d: PrimitiveSpec(
                d, doc=f"Face {d} and step that way, pushing a block there if it can move."
            )
            for d in DIRECTIONS
        },
        "pull": PrimitiveSpec("pull", doc="Swap cells with the faced block and turn to face it."),
    }
    helpers: Mapping[str, HelperSpec] = {
        "dx": HelperSpec(
            "dx",
            ("direction",),
            doc="The x step of a direction.",
            returns="int",
            param_types=("str",),
        ),
        "dy": HelperSpec(
            "dy",
            ("direction",),
            doc="The y step of a direction.",
            returns="int",
            param_types=("str",),
        ),
        "wall_at": HelperSpec(
            "wall_at",
            ("x", "y"),
            doc="Whether (x, y) is a wall (or off the grid).",
            returns="bool",
            param_types=("int", "int"),
        ),
        "block_at": HelperSpec(
            "block_at",
            ("x", "y"),
            doc="The block on (x, y), or None.",
            returns="block",
            param_types=("int", "int"),
        ),
        "room_of": HelperSpec(
            "room_of",
            ("x", "y"),
            doc="The room (x, y) is strictly inside, or None.",
            returns="room",
            param_types=("int", "int"),
        ),
        "in_room": HelperSpec(
            "in_room",
            ("x", "y", "r"),
            doc="Whether (x, y) is strictly inside room r.",
            returns="bool",
            param_types=("int", "int", "room"),
        ),
        "adjacent": HelperSpec(
            "adjacent",
            ("x", "y", "x2", "y2"),
            doc="Whether two cells are 4-neighbours.",
            returns="bool",
            param_types=("int", "int", "int", "int"),
        ),
        "is_target": HelperSpec(
            "is_target",
            ("b",),
            doc="Whether block b is a bag or a backpack.",
            returns="bool",
            param_types=("block",),
        ),
        "in_color_room": HelperSpec(
            "in_color_room",
            ("b",),
            doc="Whether block b stands in a room of its own color.",
            returns="bool",
            param_types=("block",),
        ),
        "can_move": HelperSpec(
            "can_move",
            ("direction",),
            doc="Whether moving that way changes the agent's cell: no wall, and a block "
            "there has an open cell behind it.",
            returns="bool",
            param_types=("str",),
        ),
        "faced_x": HelperSpec("faced_x", (), doc="x of the cell the agent faces.", returns="int"),
        "faced_y": HelperSpec("faced_y", (), doc="y of the cell the agent faces.", returns="int"),
    }

    def estimated_states(self, options: BaseModel) -> float:
        """At most: the agent's cells x directions x a cell per block (shapes and colors are
        fixed per task)."""
        opts = (
            options
            if isinstance(options, CleanupOptions)
            else CleanupOptions.model_validate(options)
        )
        cells = float(opts.width * opts.height)
        return cells ** (opts.blocks + 1) * len(DIRECTIONS)

    def attribute_values(self, options: BaseModel) -> dict[str, dict[str, Sequence[Any]]]:
        """Every value of every attribute under ``options`` (the :class:`DeclaresValues`
        capability): coordinates on the grid, and the fixed lists of directions, shapes and
        colors."""
        opts = (
            options
            if isinstance(options, CleanupOptions)
            else CleanupOptions.model_validate(options)
        )
        xs, ys = range(opts.width), range(opts.height)
        return {
            "agent": {"x": xs, "y": ys, "direction": DIRECTIONS},
            "block": {"x": xs, "y": ys, "shape": SHAPES, "color": COLORS},
            "room": {"left": xs, "right": xs, "bottom": ys, "top": ys, "color": COLORS},
            "door": {"x": xs, "y": ys, "color": ("gray",)},
        }

    def sample_task(self, options: BaseModel, rng: np.random.Generator) -> CleanupTask:
        """Draw room colors, the agent and the blocks from ``rng``; redraw until valid."""
        opts = (
            options
            if isinstance(options, CleanupOptions)
            else CleanupOptions.model_validate(options)
        )
        for _ in range(opts.max_resamples):
            task = _draw_task(opts, rng)
            if task is not None and not task.is_terminal(task.initial_state()):
                return task
        raise RunError(
            f"no valid Cleanup task in {opts.max_resamples} draws ({opts}): every draw was "
            "already a goal or left a target without an allowed color; allow more draws "
            "(max_resamples) or change the options"
        )


def _draw_task(opts: CleanupOptions, rng: np.random.Generator) -> CleanupTask | None:
    """One draw of DOMAINS.md's sampler, or None when a target has no color left."""
    bounds = _room_bounds(opts.layout, opts.width, opts.height)
    colors = [COLORS[int(rng.integers(len(COLORS)))] for _ in bounds]
    floor = FloorPlan.of(opts.layout, opts.width, opts.height, colors)
    cells = list(floor.open_cells)
    ax, ay = cells[int(rng.integers(len(cells)))]
    objects: dict[str, dict[str, Any]] = {
        "agent": {"x": ax, "y": ay, "direction": DIRECTIONS[int(rng.integers(4))]}
    }
    taken = {(ax, ay)}
    colors_left = list(colors)
    for i in range(opts.blocks):
        free = [c for c in cells if c not in taken]
        x, y = free[int(rng.integers(len(free)))]
        taken.add((x, y))
        if i < opts.targets:
            shape = TARGET_SHAPES[int(rng.integers(len(TARGET_SHAPES)))]
            start = floor.room_at.get((x, y))
            allowed = [k for k, c in enumerate(colors_left) if start is None or c != start.color]
            if not allowed:
                return None
            color = colors_left.pop(allowed[int(rng.integers(len(allowed)))])
        else:
            shape = DISTRACTOR_SHAPES[int(rng.integers(len(DISTRACTOR_SHAPES)))]
            color = COLORS[int(rng.integers(len(COLORS)))]
        objects[f"b{i}"] = {"x": x, "y": y, "shape": shape, "color": color}
    return CleanupTask(floor, objects, opts.step_cap)


@hookimpl
def register_domains(register: Register) -> None:
    """Make Cleanup known to the plugin manager as ``cleanup``."""
    register("cleanup", CleanupDomain)
