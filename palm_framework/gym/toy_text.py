"""Object-oriented adapters of Gymnasium's toy-text envs: Taxi, FrozenLake and CliffWalking.

Each decodes the env's discrete state into objects a hierarchy can name, and offers the
env's ``P`` table as the task's exact model (unless a hidden part of the dynamics, such as
Taxi's fickle passenger, makes the table incomplete).

- **Taxi** (``Taxi-v4``): the vocabulary of the built-in ``taxi`` domain, so its
  hierarchies carry over: ``taxi(x, y)``, one ``passenger`` ``p0(x, y, in_taxi, goal)``
  (while riding its x, y are the taxi's), static ``depot`` objects R, G, Y, B; x is the
  column, y counts rows from the bottom (north up, as in the built-in Taxi).  Primitives
  ``north``, ``south``, ``east``, ``west``, ``pickup(p)``, ``putdown(p)``; helpers
  ``depot_at(x, y)`` and ``passenger_at_goal(p)``.  An episode ends when the passenger is
  put down at its goal.
- **FrozenLake** (``FrozenLake-v1``, ``FrozenLake8x8-v1``, any ``desc``): ``agent(row,
  col)`` (row 0 is the map's top line), primitives ``west``, ``south``, ``east``,
  ``north``, helper ``tile(row, col)`` -> ``'S'``, ``'F'``, ``'H'`` or ``'G'``.  An episode
  ends on a hole (a failure) or the goal.
- **CliffWalking** (``CliffWalking-v1``, ``CliffWalkingSlippery-v1``): ``agent(row, col)``,
  primitives ``north``, ``east``, ``south``, ``west``, helper ``tile(row, col)`` -> ``'S'``,
  ``'.'``, ``'C'`` (the cliff: -100 and back to the start) or ``'G'``.  An episode ends at
  the goal.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from palm_framework.gym.adapters import Adapter
from palm_framework.protocols import ClassSpec, HelperSpec, PrimitiveSpec
from palm_framework.state import Action, State, StateLayout

# --------------------------------------------------------------------------- Taxi

#: Gymnasium's Taxi depots in its own order (pass_loc / dest index 0..3), as (name, row, col).
TAXI_DEPOTS: tuple[tuple[str, int, int], ...] = (("R", 0, 0), ("G", 0, 4), ("Y", 4, 0), ("B", 4, 3))
_TAXI_ACTIONS = {"south": 0, "north": 1, "east": 2, "west": 3, "pickup": 4, "putdown": 5}


class TaxiAdapter(Adapter):
    """Gymnasium's Taxi with the built-in ``taxi`` domain's classes and primitives."""

    classes = {
        "taxi": ClassSpec("taxi", {"x": "int", "y": "int"}, doc="The taxi; y 0 is the bottom row."),
        "passenger": ClassSpec(
            "passenger",
            {"x": "int", "y": "int", "in_taxi": "bool", "goal": "depot"},
            doc="The passenger p0; while in the taxi its x, y are the taxi's.",
        ),
        "depot": ClassSpec("depot", {"x": "int", "y": "int"}, static=True, doc="R, G, Y or B."),
    }
    primitives = {
        **{
            m: PrimitiveSpec(m, doc=f"Move the taxi {m}; a wall leaves it in place.")
            for m in ("north", "south", "east", "west")
        },
        "pickup": PrimitiveSpec("pickup", ("passenger",), doc="Gymnasium's pickup (4)."),
        "putdown": PrimitiveSpec("putdown", ("passenger",), doc="Gymnasium's drop off (5)."),
    }
    helpers = {
        "depot_at": HelperSpec(
            "depot_at", ("x", "y"), doc="The depot on cell (x, y), or None.", returns="depot"
        ),
        "passenger_at_goal": HelperSpec(
            "passenger_at_goal",
            ("p",),
            doc="Whether passenger p is out of the taxi on its goal depot.",
            returns="bool",
        ),
    }

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        u = self.unwrapped
        self.rows, self.cols = u.max_row + 1, u.max_col + 1
        self.layout = StateLayout(
            {"taxi": ["taxi"], "passenger": ["p0"]},
            {"taxi": ("x", "y"), "passenger": ("x", "y", "in_taxi", "goal")},
        )
        self.depots = {name: (col, self.rows - 1 - row) for name, row, col in TAXI_DEPOTS}
        self.static_objects = {"depot": {n: {"x": x, "y": y} for n, (x, y) in self.depots.items()}}
        self._depot_at = {xy: n for n, xy in self.depots.items()}
        self._names = [name for name, _, _ in TAXI_DEPOTS]
        self._states = [self._decode(s) for s in range(u.observation_space.n)]
        self._index = {state: s for s, state in enumerate(self._states)}
        self._actions = (
            *(Action(m) for m in ("north", "south", "east", "west")),
            Action("pickup", ("p0",)),
            Action("putdown", ("p0",)),
        )

    def _decode(self, s: int) -> State:
        row, col, pass_loc, dest = self.unwrapped.decode(s)
        x, y = col, self.rows - 1 - row
        goal = self._names[dest]
        if pass_loc == 4:
            passenger = (x, y, True, goal)
        else:
            px, py = self.depots[self._names[pass_loc]]
            passenger = (px, py, False, goal)
        return State(self.layout, (x, y, *passenger))

    def observe(self, observation: Any, terminated: bool) -> State:
        return self._states[int(observation)]

    def env_action(self, action: Action) -> Any:
        return _TAXI_ACTIONS[action.name]

    def actions(self, state: State) -> Sequence[Action]:
        return self._actions

    def is_terminal(self, state: State) -> bool:
        _, _, px, py, in_taxi, goal = state.values
        return not in_taxi and self.depots[goal] == (px, py)

    def render(self, state: State) -> str:
        """Gymnasium's map with the taxi ``T`` (``t`` with the passenger aboard), then a line
        for the passenger."""
        tx, ty, px, py, in_taxi, goal = state.values
        lines = [list(line) for line in _desc(self)]
        lines[1 + self.rows - 1 - ty][2 * tx + 1] = "t" if in_taxi else "T"
        where = "in the taxi" if in_taxi else f"at {self._depot_at.get((px, py))}"
        return "\n".join(["".join(line) for line in lines] + [f"p0 {where}, goal {goal}"])

    def helper(self, name: str) -> Callable[..., Any]:
        if name == "depot_at":
            return self.depot_at
        if name == "passenger_at_goal":
            return self.passenger_at_goal
        return super().helper(name)

    def depot_at(self, state: State, x: int, y: int) -> str | None:
        return self._depot_at.get((x, y))

    def passenger_at_goal(self, state: State, passenger: str) -> bool:
        _, _, px, py, in_taxi, goal = state.values
        return not in_taxi and self.depots[goal] == (px, py)

    def index(self, state: State) -> int | None:
        return self._index[state]

    def state_of(self, index: int, terminated: bool) -> State:
        return self._states[index]

    def has_exact_model(self) -> bool:
        # A fickle passenger's change of goal is drawn outside the P table.
        return not getattr(self.unwrapped, "fickle_passenger", False)


def _desc(adapter: Adapter) -> list[Any]:
    return [bytes(row).decode() for row in adapter.unwrapped.desc]


# --------------------------------------------------------------------------- grid worlds


class _GridAdapter(Adapter):
    """An agent on a grid whose discrete state is ``row * cols + col``."""

    classes = {"agent": ClassSpec("agent", {"row": "int", "col": "int"}, doc="Row 0 is the top.")}
    helpers = {
        "tile": HelperSpec(
            "tile", ("row", "col"), doc="The map's letter at (row, col).", returns="str"
        )
    }
    #: primitive name -> Gymnasium action, in declaration order
    moves: dict[str, int] = {}

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self.tiles = self._tiles()
        self.rows, self.cols = len(self.tiles), len(self.tiles[0])
        self.layout = StateLayout({"agent": ["agent"]}, {"agent": ("row", "col")})
        self._states = [
            State(self.layout, divmod(s, self.cols)) for s in range(self.rows * self.cols)
        ]
        self._actions = tuple(Action(m) for m in self.moves)

    def _tiles(self) -> list[str]:
        raise NotImplementedError

    def observe(self, observation: Any, terminated: bool) -> State:
        return self._states[int(observation)]

    def env_action(self, action: Action) -> Any:
        return self.moves[action.name]

    def actions(self, state: State) -> Sequence[Action]:
        return self._actions

    def tile(self, state: State, row: int, col: int) -> str:
        if 0 <= row < self.rows and 0 <= col < self.cols:
            return self.tiles[row][col]
        return "#"

    def helper(self, name: str) -> Callable[..., Any]:
        if name == "tile":
            return self.tile
        return super().helper(name)

    def render(self, state: State) -> str:
        row, col = state.values
        lines = [
            "".join("A" if (r, c) == (row, col) else t for c, t in enumerate(line))
            for r, line in enumerate(self.tiles)
        ]
        return "\n".join([*lines, f"agent at row {row}, col {col}"])

    def index(self, state: State) -> int | None:
        row, col = state.values
        return row * self.cols + col

    def state_of(self, index: int, terminated: bool) -> State:
        return self._states[index]

    def has_exact_model(self) -> bool:
        return True


class FrozenLakeAdapter(_GridAdapter):
    """Gymnasium's FrozenLake: an agent on ice; holes fail, the goal succeeds."""

    primitives = {
        name: PrimitiveSpec(name, doc=f"Try to move {name} (the ice may slip sideways).")
        for name in ("west", "south", "east", "north")
    }
    moves = {"west": 0, "south": 1, "east": 2, "north": 3}

    def _tiles(self) -> list[str]:
        return _desc(self)

    def is_terminal(self, state: State) -> bool:
        return self.tiles[state.values[0]][state.values[1]] in "HG"

    def is_failure(self, state: State) -> bool:
        """Whether the agent fell into a hole."""
        return self.tiles[state.values[0]][state.values[1]] == "H"


class CliffWalkingAdapter(_GridAdapter):
    """Gymnasium's CliffWalking: walk to the goal; the cliff costs -100 and sends you back."""

    primitives = {
        name: PrimitiveSpec(name, doc=f"Move {name}.")
        for name in ("north", "east", "south", "west")
    }
    moves = {"north": 0, "east": 1, "south": 2, "west": 3}

    def _tiles(self) -> list[str]:
        u = self.unwrapped
        rows, cols = u.shape
        start = divmod(int(u.start_state_index), cols)
        lines = []
        for r in range(rows):
            line = ""
            for c in range(cols):
                if (r, c) == start:
                    line += "S"
                elif (r, c) == (rows - 1, cols - 1):
                    line += "G"
                else:
                    line += "C" if u._cliff[r, c] else "."
            lines.append(line)
        return lines

    def is_terminal(self, state: State) -> bool:
        return self.tiles[state.values[0]][state.values[1]] == "G"


#: The adapters of the toy-text envs, by the class of the unwrapped env.
TOY_TEXT: dict[str, type[Adapter]] = {
    "gymnasium.envs.toy_text.taxi:TaxiEnv": TaxiAdapter,
    "gymnasium.envs.toy_text.frozen_lake:FrozenLakeEnv": FrozenLakeAdapter,
    "gymnasium.envs.toy_text.cliffwalking:CliffWalkingEnv": CliffWalkingAdapter,
}
