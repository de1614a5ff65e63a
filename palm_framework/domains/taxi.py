"""Taxi (Dietterich 2000) as the PALM authors ran it: layouts, slippery moves, fickle passengers.

The rules follow ``DOMAINS.md``.  A task precomputes every move's destination, so ``step`` is a
few tuple look-ups and one :class:`State` construction; ``transitions`` enumerates the same
deterministic kernel over every random choice, so the two always agree.

State layout: ``taxi(x, y)`` then ``passenger(x, y, in_taxi, goal, fickle_spent)`` for
``p0, p1, ...``.  Depots and walls are static parts of the task.

The ``taxi-fuel`` variant (:class:`FuelTaxiDomain`) adds a tank: ``taxi(x, y, fuel)``, every
move (blocked ones too) uses one unit, ``refuel`` at the fuel station ``F`` fills the tank, and
an empty tank ends the episode as a failure.  It is a separate domain so that the vocabulary
of plain Taxi stays what its hierarchies were written for.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from palm_framework.hookspecs import Register, hookimpl
from palm_framework.protocols import ClassSpec, HelperSpec, PrimitiveSpec
from palm_framework.state import Action, State, StateLayout

# --------------------------------------------------------------------------- options


class TaxiOptions(BaseModel):
    """How to build a Taxi task; every field has the authors' default."""

    model_config = ConfigDict(extra="forbid")

    layout: Literal["small", "classic", "medium", "large"] = Field(
        "classic",
        description="Grid: small (1x5), classic (Dietterich's 5x5), medium (4x4, random "
        "passenger 0) or large (20x20).",
    )
    passengers: int = Field(
        1,
        ge=1,
        description="Number of passengers; those after the first start on a random depot "
        "with a different random goal.",
    )
    correct_move_probability: float = Field(
        1.0,
        gt=0.0,
        le=1.0,
        description="Probability that a move goes the intended way; otherwise it goes to "
        "either perpendicular side with half of the rest (the old slippery runs used 0.85).",
    )
    fickle_probability: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="Probability that a riding passenger switches to another depot, "
        "uniformly, when the taxi moves (the authors used 0.05).",
    )
    fickle_mode: Literal["per_step", "once"] = Field(
        "per_step",
        description="per_step: after every move the first riding passenger may change its "
        "goal (the authors' code); once: each passenger may change only at its first move "
        "after pickup (Dietterich's).",
    )
    rewards: Literal["palm", "dietterich"] = Field(
        "palm",
        description="palm: -0.05 a step, a further -0.5 for an illegal pickup/putdown, +1.0 "
        "more on completing the task; dietterich: -1 a step, -10 illegal, +20 a delivery.",
    )
    step_cap: int = Field(100000, ge=1, description="The per-episode cap on primitive steps.")


#: Where the fuel station stands when the options do not say (on every layout's road).
FUEL_STATIONS: dict[str, tuple[int, int]] = {
    "small": (0, 4),
    "classic": (2, 2),
    "medium": (1, 2),
    "large": (10, 8),
}


class FuelTaxiOptions(TaxiOptions):
    """Taxi options plus a fuel tank: its size, its level at the start, the station."""

    fuel: int = Field(14, ge=1, description="Tank capacity; every move uses one unit.")
    fuel_start: int | None = Field(
        None, ge=1, description="Fuel at the start of an episode (default: a full tank)."
    )
    fuel_station: tuple[int, int] | None = Field(
        None, description="Cell (x, y) of the fuel station (default: one per layout)."
    )

    @model_validator(mode="after")
    def _fits(self) -> FuelTaxiOptions:
        if self.fuel_start is not None and self.fuel_start > self.fuel:
            raise ValueError(f"fuel_start {self.fuel_start} exceeds the tank's {self.fuel}")
        x, y = self.station
        grid = LAYOUTS[self.layout]
        if not (0 <= x < grid.width and 0 <= y < grid.height):
            raise ValueError(
                f"fuel_station ({x}, {y}) is off the {grid.width} x {grid.height} grid"
            )
        return self

    @property
    def station(self) -> tuple[int, int]:
        return self.fuel_station if self.fuel_station is not None else FUEL_STATIONS[self.layout]


# --------------------------------------------------------------------------- layouts


class Wall(NamedTuple):
    """A wall segment as in DOMAINS.md: vertical walls stand west of column ``start_x``,
    horizontal walls south of row ``start_y``."""

    start_x: int
    start_y: int
    length: int
    horizontal: bool


@dataclass(frozen=True)
class GridSpec:
    """One row of the layout table: size, inner walls, depots, and the fixed start."""

    width: int
    height: int
    walls: tuple[Wall, ...]
    depots: tuple[tuple[str, int, int], ...]
    taxi_start: tuple[int, int]
    #: (start depot, goal depot) of passenger 0, or None when it is drawn at random
    passenger0: tuple[str, str] | None


def _depots(r: tuple[int, int], g: tuple[int, int], b: tuple[int, int], y: tuple[int, int]):
    """Depots always in the order R, G, B, Y, so random draws mean the same on every layout."""
    return (("R", *r), ("G", *g), ("B", *b), ("Y", *y))


LAYOUTS: dict[str, GridSpec] = {
    "small": GridSpec(1, 5, (), _depots((0, 2), (0, 3), (0, 1), (0, 0)), (0, 4), ("B", "R")),
    "classic": GridSpec(
        5,
        5,
        (Wall(1, 0, 2, False), Wall(3, 0, 2, False), Wall(2, 3, 2, False)),
        _depots((0, 4), (4, 4), (3, 0), (0, 0)),
        (0, 3),
        ("B", "R"),
    ),
    "medium": GridSpec(4, 4, (), _depots((0, 3), (3, 3), (3, 0), (0, 0)), (1, 1), None),
    "large": GridSpec(
        20,
        20,
        (
            Wall(5, 0, 10, False),
            Wall(15, 0, 10, False),
            Wall(10, 10, 10, False),
            Wall(8, 6, 5, True),
            Wall(16, 15, 5, True),
            Wall(0, 15, 5, True),
            Wall(8, 15, 5, True),
        ),
        _depots((0, 19), (19, 19), (12, 0), (0, 0)),
        (0, 12),
        ("B", "R"),
    ),
}

MOVES: tuple[str, ...] = ("north", "south", "east", "west")
NORTH, SOUTH, EAST, WEST = range(4)
_DELTA = ((0, 1), (0, -1), (1, 0), (-1, 0))
#: the two sides a slippery move may slip to
_PERPENDICULAR = ((EAST, WEST), (EAST, WEST), (NORTH, SOUTH), (NORTH, SOUTH))


def blocked_moves(
    width: int, height: int, walls: Sequence[Wall]
) -> frozenset[tuple[int, int, int]]:
    """Every ``(x, y, move)`` that a wall or the border stops, for cells inside the grid."""
    blocked: set[tuple[int, int, int]] = set()
    for x in range(width):
        blocked |= {(x, height - 1, NORTH), (x, 0, SOUTH)}
    for y in range(height):
        blocked |= {(width - 1, y, EAST), (0, y, WEST)}
    for wall in walls:
        for k in range(wall.length):
            if wall.horizontal:
                x, y = wall.start_x + k, wall.start_y
                blocked |= {(x, y - 1, NORTH), (x, y, SOUTH)}
            else:
                x, y = wall.start_x, wall.start_y + k
                blocked |= {(x - 1, y, EAST), (x, y, WEST)}
    return frozenset((x, y, m) for x, y, m in blocked if 0 <= x < width and 0 <= y < height)


def _destination_table(
    width: int, height: int, blocked: frozenset[tuple[int, int, int]]
) -> tuple[tuple[tuple[tuple[int, int], ...], ...], ...]:
    """``table[x][y][move]`` is where the taxi ends up, so a step needs no wall logic."""
    return tuple(
        tuple(
            tuple(
                (x, y) if (x, y, m) in blocked else (x + _DELTA[m][0], y + _DELTA[m][1])
                for m in range(4)
            )
            for y in range(height)
        )
        for x in range(width)
    )


@dataclass(frozen=True)
class RewardScheme:
    """Totals for one step, by what the step did."""

    step: float
    illegal: float
    #: a putdown on the passenger's goal that leaves the task unfinished
    deliver: float
    #: the step that finishes the task
    complete: float


REWARDS: dict[str, RewardScheme] = {
    "palm": RewardScheme(step=-0.05, illegal=-0.05 - 0.5, deliver=-0.05, complete=-0.05 + 1.0),
    "dietterich": RewardScheme(step=-1.0, illegal=-10.0, deliver=20.0, complete=20.0),
}

# Slots of a passenger's attributes relative to its base slot.
_X, _Y, _IN, _GOAL, _SPENT = range(5)
_TAXI_SLOTS = 2
_PASSENGER_SLOTS = 5

Outcomes = list[tuple[float, list[Any]]]


# --------------------------------------------------------------------------- task


class TaxiTask:
    """One Taxi MDP.  Pure: all randomness comes from the generator given to ``step``."""

    domain = "taxi"

    def __init__(
        self,
        grid: GridSpec,
        passengers: Sequence[tuple[str, str]],
        options: TaxiOptions | None = None,
    ) -> None:
        """``passengers`` lists each passenger's (start depot, goal depot)."""
        self.options = options or TaxiOptions()
        self.grid = grid
        self.width, self.height = grid.width, grid.height
        self.step_cap = self.options.step_cap
        self.depots: dict[str, tuple[int, int]] = {n: (x, y) for n, x, y in grid.depots}
        self.static_objects = {"depot": {n: {"x": x, "y": y} for n, x, y in grid.depots}}
        self.passenger_names = tuple(f"p{i}" for i in range(len(passengers)))
        fuel = self.options.fuel if isinstance(self.options, FuelTaxiOptions) else None
        #: the tank's capacity, or None for plain Taxi (no fuel slot in the state)
        self.fuel: int | None = fuel
        self.station: tuple[int, int] | None = None
        if isinstance(self.options, FuelTaxiOptions):
            self.station = self.options.station
            sx, sy = self.station
            capacity = self.options.fuel
            self.static_objects["station"] = {"F": {"x": sx, "y": sy, "capacity": capacity}}
        self.layout = StateLayout(
            {"taxi": ["taxi"], "passenger": self.passenger_names},
            {
                "taxi": ("x", "y", "fuel") if fuel else ("x", "y"),
                "passenger": ("x", "y", "in_taxi", "goal", "fickle_spent"),
            },
        )
        self.blocked = blocked_moves(grid.width, grid.height, grid.walls)
        self._dest = _destination_table(grid.width, grid.height, self.blocked)
        self._depot_at = {xy: n for n, xy in self.depots.items()}
        self._others = {n: tuple(o for o in self.depots if o != n) for n in self.depots}
        taxi_slots = _TAXI_SLOTS + (1 if fuel else 0)
        self._bases = tuple(taxi_slots + _PASSENGER_SLOTS * i for i in range(len(passengers)))
        self._base_of = dict(zip(self.passenger_names, self._bases, strict=True))
        self._rewards = REWARDS[self.options.rewards]
        self._setup_randomness()
        self._actions = (
            tuple(Action(m) for m in MOVES)
            + tuple(
                Action(kind, (p,)) for kind in ("pickup", "putdown") for p in self.passenger_names
            )
            + ((Action("refuel"),) if fuel else ())
        )
        self._initial = self._make_initial(passengers)

    def _setup_randomness(self) -> None:
        """Cache the option values ``step`` reads, as plain attributes."""
        p = self.options.correct_move_probability
        self._p_correct = p
        self._p_slip = (1.0 - p) / 2.0
        self._slippery = p < 1.0
        self._fickle = self.options.fickle_probability
        self._fickle_once = self.options.fickle_mode == "once"

    def _make_initial(self, passengers: Sequence[tuple[str, str]]) -> State:
        for start, goal in passengers:
            if start not in self.depots or goal not in self.depots:
                raise ValueError(f"unknown depot in passenger {start!r} -> {goal!r}")
        values: list[Any] = list(self.grid.taxi_start)
        if isinstance(self.options, FuelTaxiOptions):
            fuel_start = self.options.fuel_start
            values.append(self.options.fuel if fuel_start is None else fuel_start)
        for start, goal in passengers:
            values += [*self.depots[start], False, goal, False]
        return State(self.layout, tuple(values))

    def __repr__(self) -> str:
        return f"TaxiTask({self.width}x{self.height}, passengers={len(self._bases)})"

    # ----------------------------------------------------------------- protocol

    def initial_state(self) -> State:
        return self._initial

    def actions(self, state: State) -> Sequence[Action]:
        """All actions in every state: illegal pickups and putdowns are takeable (penalised)."""
        return self._actions

    def is_terminal(self, state: State) -> bool:
        return self._terminal(state.values)

    def is_failure(self, state: State) -> bool:
        """Whether the episode ended without the goal: the tank ran dry."""
        return self._dry(state.values)

    def step(
        self, state: State, action: Action, rng: np.random.Generator
    ) -> tuple[State, float, bool]:
        """Sample one transition, drawing from ``rng`` only when the outcome is random."""
        move = _MOVE_INDEX.get(action[0])
        if move is not None:
            v = state.values
            if self._slippery:
                move = self._sample_slip(move, rng)
            vals = self._moved(v, move)
            if self._fickle:
                self._sample_fickle(vals, rng)
            if self.fuel and self._dry(vals):
                return State(self.layout, tuple(vals)), self._rewards.illegal, True
            # A move leaves riders riding and nobody else changes: terminal iff it was.
            return State(self.layout, tuple(vals)), self._rewards.step, self._terminal(v)
        return self._manipulate(state, action)

    def transitions(self, state: State, action: Action) -> list[tuple[float, State, float]]:
        """The exact distribution, one entry per distinct next state."""
        if action[0] not in _MOVE_INDEX:
            nxt, reward, _ = self._manipulate(state, action)
            return [(1.0, nxt, reward)]
        merged: dict[tuple[Any, ...], float] = {}
        for p_move, move in self._move_outcomes(_MOVE_INDEX[action[0]]):
            for p_goal, vals in self._fickle_outcomes(self._moved(state.values, move)):
                key = tuple(vals)
                merged[key] = merged.get(key, 0.0) + p_move * p_goal
        step, dry = self._rewards.step, self._rewards.illegal
        return [
            (p, State(self.layout, key), dry if self.fuel and self._dry(key) else step)
            for key, p in merged.items()
        ]

    def render(self, state: State) -> str:
        """An ASCII map (north up) with walls, depots, taxi ``T`` and waiting passengers, then
        one line for the taxi and one per passenger.

        A cell is three characters: depot letter, ``T``, and the number of the passenger
        waiting there (``*`` for several); ``|`` is a vertical wall, ``:`` open road, and a
        line of ``---`` between two rows a horizontal wall.
        """
        v = state.values
        lines = [self._border_line()]
        for y in range(self.height - 1, -1, -1):
            lines.append(self._cell_line(v, y))
            if y > 0 and any((x, y, SOUTH) in self.blocked for x in range(self.width)):
                lines.append(self._wall_line(y))
        lines.append(self._border_line())
        lines.append(
            f"taxi at ({v[0]}, {v[1]})" + (f", fuel {v[2]}/{self.fuel}" if self.fuel else "")
        )
        lines.extend(self._passenger_line(name, v) for name in self.passenger_names)
        return "\n".join(lines)

    def render_rgb(self, state: State) -> np.ndarray:
        """The optional picture capability: the state as an RGB array (see
        :mod:`palm_framework.domains.rgb`)."""
        from palm_framework.domains.rgb import taxi_rgb

        return taxi_rgb(self, state)

    def helper(self, name: str) -> Callable[..., Any]:
        """``depot_at(state, x, y)``, ``passenger_at_goal(state, p)``; with fuel also
        ``at_station(state, x, y)``."""
        helpers: dict[str, Callable[..., Any]] = {
            "depot_at": self.depot_at,
            "passenger_at_goal": self.passenger_at_goal,
        }
        if self.fuel:
            helpers["at_station"] = self.at_station
        try:
            return helpers[name]
        except KeyError:
            raise KeyError(f"taxi has no helper {name!r}") from None

    # ----------------------------------------------------------------- helpers

    def depot_at(self, state: State, x: int, y: int) -> str | None:
        """The name of the depot on cell (x, y), or None on the road."""
        return self._depot_at.get((x, y))

    def passenger_at_goal(self, state: State, passenger: str) -> bool:
        """Whether ``passenger`` is out of the taxi and standing on its goal depot."""
        return self._at_goal(state.values, self._base_of[passenger])

    def at_station(self, state: State, x: int, y: int) -> bool:
        """Whether (x, y) is the fuel station's cell."""
        return (x, y) == self.station

    # ----------------------------------------------------------------- kernel

    def _dry(self, v: Sequence[Any]) -> bool:
        """An empty tank (never in plain Taxi); the slot after the taxi's x, y holds fuel."""
        return bool(self.fuel) and v[2] <= 0

    def _at_goal(self, v: Sequence[Any], b: int) -> bool:
        return not v[b + _IN] and self.depots[v[b + _GOAL]] == (v[b + _X], v[b + _Y])

    def _terminal(self, v: Sequence[Any]) -> bool:
        if self.fuel and v[2] <= 0:
            return True
        depots = self.depots
        for b in self._bases:
            if v[b + _IN] or depots[v[b + _GOAL]] != (v[b + _X], v[b + _Y]):
                return False
        return True

    def _moved(self, v: Sequence[Any], move: int) -> list[Any]:
        """The values after the taxi, and everyone riding in it, takes ``move``."""
        x, y = self._dest[v[0]][v[1]][move]
        vals = list(v)
        vals[0], vals[1] = x, y
        if self.fuel:
            vals[2] -= 1
        for b in self._bases:
            if vals[b + _IN]:
                vals[b + _X], vals[b + _Y] = x, y
        return vals

    def _move_outcomes(self, move: int) -> list[tuple[float, int]]:
        if not self._slippery:
            return [(1.0, move)]
        side_a, side_b = _PERPENDICULAR[move]
        return [(self._p_correct, move), (self._p_slip, side_a), (self._p_slip, side_b)]

    def _sample_slip(self, move: int, rng: np.random.Generator) -> int:
        u = rng.random()
        if u < self._p_correct:
            return move
        return _PERPENDICULAR[move][0 if u < self._p_correct + self._p_slip else 1]

    def _fickle_candidates(self, vals: Sequence[Any]) -> list[int]:
        """Base slots of the passengers whose goal this move may change."""
        if self._fickle_once:
            return [b for b in self._bases if vals[b + _IN] and not vals[b + _SPENT]]
        for b in self._bases:  # the first rider only (a loop: it runs at every move)
            if vals[b + _IN]:
                return [b]
        return []

    def _fickle_outcomes(self, vals: list[Any]) -> Outcomes:
        """Every way the fickle rule can rewrite goals after a move, with its probability."""
        outcomes: Outcomes = [(1.0, vals)]
        if not self._fickle:
            return outcomes
        f = self._fickle
        for b in self._fickle_candidates(vals):
            expanded: Outcomes = []
            for p, base in outcomes:
                if self._fickle_once:
                    base = _with(base, b + _SPENT, True)
                if f < 1.0:
                    expanded.append((p * (1.0 - f), base))
                others = self._others[base[b + _GOAL]]
                expanded += [(p * f / len(others), _with(base, b + _GOAL, o)) for o in others]
            outcomes = expanded
        return outcomes

    def _sample_fickle(self, vals: list[Any], rng: np.random.Generator) -> None:
        """Rewrite goals in place; one uniform draw picks both whether and where to switch."""
        f = self._fickle
        for b in self._fickle_candidates(vals):
            if self._fickle_once:
                vals[b + _SPENT] = True
            u = rng.random()
            if u < f:
                others = self._others[vals[b + _GOAL]]
                vals[b + _GOAL] = others[min(int(u / f * len(others)), len(others) - 1)]

    def _manipulate(self, state: State, action: Action) -> tuple[State, float, bool]:
        """A pickup or putdown: deterministic; an illegal one leaves the state unchanged."""
        name, args = action[0], action[1]
        if name == "refuel" and self.fuel and not args:
            return self._refuel(state)
        b = self._base_of.get(args[0]) if len(args) == 1 else None
        if b is None or name not in ("pickup", "putdown"):
            raise ValueError(f"taxi has no action {action}")
        v = state.values
        if name == "pickup":
            legal = not v[b + _IN] and v[b + _X] == v[0] and v[b + _Y] == v[1]
        else:
            legal = v[b + _IN] and (v[0], v[1]) in self._depot_at
        if not legal:
            return state, self._rewards.illegal, self._terminal(v)
        vals = list(v)
        vals[b + _IN] = name == "pickup"
        if name == "pickup":
            return State(self.layout, tuple(vals)), self._rewards.step, False
        done = self._terminal(vals)
        return State(self.layout, tuple(vals)), self._putdown_reward(vals, b, done), done

    def _refuel(self, state: State) -> tuple[State, float, bool]:
        """Fill the tank on the station's cell; anywhere else an illegal no-op."""
        v = state.values
        if (v[0], v[1]) != self.station:
            return state, self._rewards.illegal, self._terminal(v)
        vals = list(v)
        vals[2] = self.fuel
        return State(self.layout, tuple(vals)), self._rewards.step, False

    def _putdown_reward(self, vals: Sequence[Any], b: int, done: bool) -> float:
        if done:
            return self._rewards.complete
        if self._at_goal(vals, b):
            return self._rewards.deliver
        return self._rewards.step

    # ----------------------------------------------------------------- rendering

    def _border_line(self) -> str:
        return "+" + "-" * (4 * self.width - 1) + "+"

    def _cell_line(self, v: Sequence[Any], y: int) -> str:
        cells = []
        for x in range(self.width):
            sep = "|" if (x, y, EAST) in self.blocked else ":"
            cells.append(self._cell(v, x, y) + sep)
        return "|" + "".join(cells)

    def _cell(self, v: Sequence[Any], x: int, y: int) -> str:
        depot = self._depot_at.get((x, y), "F" if (x, y) == self.station else " ")
        taxi = "T" if (v[0], v[1]) == (x, y) else " "
        waiting = [
            str(i)
            for i, b in enumerate(self._bases)
            if not v[b + _IN] and (v[b + _X], v[b + _Y]) == (x, y)
        ]
        if not waiting:
            mark = " "
        else:
            mark = waiting[0] if len(waiting) == 1 and len(waiting[0]) == 1 else "*"
        return depot + taxi + mark

    def _wall_line(self, y: int) -> str:
        """The boundary between row ``y`` and row ``y - 1``: ``---`` where a wall stands."""
        parts = ["---" if (x, y, SOUTH) in self.blocked else "   " for x in range(self.width)]
        return "|" + " ".join(parts) + "|"

    def _passenger_line(self, name: str, v: Sequence[Any]) -> str:
        b = self._base_of[name]
        x, y = v[b + _X], v[b + _Y]
        if v[b + _IN]:
            where = "in taxi"
        else:
            depot = self._depot_at.get((x, y))
            where = f"at {depot} ({x}, {y})" if depot else f"at ({x}, {y})"
        return f"{name}: {where}, goal {v[b + _GOAL]}"


_MOVE_INDEX: dict[str, int] = {m: i for i, m in enumerate(MOVES)}


def _with(values: list[Any], slot: int, value: Any) -> list[Any]:
    """A copy of ``values`` with one slot changed (for enumerating outcomes)."""
    out = list(values)
    out[slot] = value
    return out


# --------------------------------------------------------------------------- domain


class TaxiDomain:
    """The Taxi domain: its classes, primitives, helpers, and a sampler of tasks."""

    name = "taxi"
    Options: ClassVar[type[TaxiOptions]] = TaxiOptions
    classes: Mapping[str, ClassSpec] = {
        "taxi": ClassSpec("taxi", {"x": "int", "y": "int"}, doc="The one taxi."),
        "passenger": ClassSpec(
            "passenger",
            {"x": "int", "y": "int", "in_taxi": "bool", "goal": "depot", "fickle_spent": "bool"},
            doc="A passenger; while in the taxi its x, y follow the taxi's. fickle_spent is "
            "True once its one goal change (fickle_mode 'once') has been rolled.",
        ),
        "depot": ClassSpec(
            "depot", {"x": "int", "y": "int"}, static=True, doc="A depot, named R, G, B or Y."
        ),
    }
    primitives: Mapping[str, PrimitiveSpec] = {
        **{
            m: PrimitiveSpec(m, doc=f"Move the taxi {m}; a wall leaves it in place.") for m in MOVES
        },
        "pickup": PrimitiveSpec(
            "pickup", ("passenger",), doc="Pick up a passenger on the taxi's cell."
        ),
        "putdown": PrimitiveSpec(
            "putdown",
            ("passenger",),
            doc="Put down a riding passenger; the taxi must be on a depot.",
        ),
    }
    helpers: Mapping[str, HelperSpec] = {
        "depot_at": HelperSpec(
            "depot_at",
            ("x", "y"),
            doc="The depot on cell (x, y), or None.",
            returns="depot",
            param_types=("int", "int"),
        ),
        "passenger_at_goal": HelperSpec(
            "passenger_at_goal",
            ("p",),
            doc="Whether passenger p is out of the taxi on its goal depot.",
            returns="bool",
            param_types=("passenger",),
        ),
    }

    def estimated_states(self, options: BaseModel) -> float:
        """At most: taxi cells x (a depot or the taxi, and a goal depot) per passenger, x the
        fuel levels where there is a tank (a float: 20 passengers give about 2.6e27)."""
        opts = options if isinstance(options, TaxiOptions) else TaxiOptions.model_validate(options)
        grid = LAYOUTS[opts.layout]
        depots = len(grid.depots)
        fuel = getattr(opts, "fuel", None)
        levels = fuel + 1 if isinstance(fuel, int) else 1
        return (
            float(grid.width * grid.height)
            * float((depots + 1) * depots) ** opts.passengers
            * levels
        )

    def attribute_values(self, options: BaseModel) -> dict[str, dict[str, Sequence[Any]]]:
        """Every value of every attribute under ``options`` (the :class:`DeclaresValues`
        capability): coordinates on the grid, goals among the depots, fuel up to the tank."""
        opts = options if isinstance(options, TaxiOptions) else self.Options.model_validate(options)
        grid = LAYOUTS[opts.layout]
        xs, ys, flags = range(grid.width), range(grid.height), (False, True)
        taxi: dict[str, Sequence[Any]] = {"x": xs, "y": ys}
        values: dict[str, dict[str, Sequence[Any]]] = {
            "taxi": taxi,
            "passenger": {
                "x": xs,
                "y": ys,
                "in_taxi": flags,
                "goal": tuple(d[0] for d in grid.depots),
                "fickle_spent": flags,
            },
            "depot": {"x": xs, "y": ys},
        }
        if isinstance(opts, FuelTaxiOptions):
            taxi["fuel"] = range(opts.fuel + 1)
            values["station"] = {"x": xs, "y": ys, "capacity": (opts.fuel,)}
        return values

    def sample_task(self, options: BaseModel, rng: np.random.Generator) -> TaxiTask:
        """A task of the chosen layout; random passengers come from ``rng`` alone."""
        opts = options if isinstance(options, TaxiOptions) else TaxiOptions.model_validate(options)
        grid = LAYOUTS[opts.layout]
        passengers = [grid.passenger0] if grid.passenger0 else []
        while len(passengers) < opts.passengers:
            passengers.append(_random_trip(grid, rng))
        return TaxiTask(grid, passengers, opts)


class FuelTaxiDomain(TaxiDomain):
    """Taxi with a fuel tank: moves use fuel, ``refuel`` at the station fills it, and an
    empty tank is a failure that ends the episode."""

    name = "taxi-fuel"
    Options: ClassVar[type[TaxiOptions]] = FuelTaxiOptions
    classes: Mapping[str, ClassSpec] = {
        **TaxiDomain.classes,
        "taxi": ClassSpec(
            "taxi", {"x": "int", "y": "int", "fuel": "int"}, doc="The one taxi and its fuel."
        ),
        "station": ClassSpec(
            "station",
            {"x": "int", "y": "int", "capacity": "int"},
            static=True,
            doc="The fuel station F, and the capacity of the tank it fills.",
        ),
    }
    primitives: Mapping[str, PrimitiveSpec] = {
        **TaxiDomain.primitives,
        "refuel": PrimitiveSpec("refuel", doc="Fill the tank; only on the station's cell."),
    }
    helpers: Mapping[str, HelperSpec] = {
        **TaxiDomain.helpers,
        "at_station": HelperSpec(
            "at_station",
            ("x", "y"),
            doc="Whether (x, y) is the fuel station.",
            returns="bool",
            param_types=("int", "int"),
        ),
    }

    def sample_task(self, options: BaseModel, rng: np.random.Generator) -> TaxiTask:
        opts = (
            options
            if isinstance(options, FuelTaxiOptions)
            else FuelTaxiOptions.model_validate(options)
        )
        return super().sample_task(opts, rng)


def _random_trip(grid: GridSpec, rng: np.random.Generator) -> tuple[str, str]:
    """A start depot and a different goal depot, uniformly."""
    names = [d[0] for d in grid.depots]
    start = int(rng.integers(len(names)))
    goal = int(rng.integers(len(names) - 1))
    if goal >= start:
        goal += 1
    return names[start], names[goal]


@hookimpl
def register_domains(register: Register) -> None:
    """Make Taxi known to the plugin manager as ``taxi``, and its fuel variant as ``taxi-fuel``."""
    register("taxi", TaxiDomain)
    register("taxi-fuel", FuelTaxiDomain)
