"""Phase 1 on one demonstration: the recursive decomposition of its CAT into segments.

A segment is a contiguous run of steps ``[start, end)`` that achieves a goal: a set of ground
variables and the values they hold at its end.  For a segment of more than one step:

1. its *ultimate action* ``u`` is its last step (the CAT edge into ``end`` that completes the
   goal); the goal's variables that ``u`` does not change must already hold before it;
2. the *subgoal* ``R`` of the prefix ``[start, u)`` is the variables ``u`` checks for its
   effect on the goal (the CAT edges into ``u`` from the prefix) plus the goal's own
   variables that ``u`` leaves alone, kept where the prefix changed them and the change is
   the agent's doing (not a random effect such as a fickle passenger's new goal);
3. if ``R`` lies within the goal's own variables, the prefix works on the same variables as
   the segment (driving the taxi closer to its target): the segment is a *leaf subtask*
   whose children are primitive steps;
4. otherwise the prefix is cut after each *landmark*: a step that changes one variable of
   the subgoal and nothing else, sets it to a fixed value (a pickup sets ``in_taxi`` to True,
   where a Cleanup move that also turns the agent changes two) and is the only change of it
   in the prefix.  Each piece gets the subgoal variables whose last change lies in it (minus those
   that merely follow another: a riding passenger's position follows the taxi's); a piece
   with no goal joins the next one, so pieces stay contiguous, as MAXQ needs;
5. each piece is decomposed in turn; ``u`` is a primitive child.

Across demonstrations, :mod:`palm_framework.discovery.task_graph` merges the segments into
lifted subtasks.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from palm_framework.discovery.action_models import (
    ActionModels,
    ground_parents,
    is_random,
    sets_constant,
)
from palm_framework.discovery.cat import Trajectory
from palm_framework.discovery.variables import GroundVar, value

#: Deepest recursion of the decomposition (a guard: each level is a strictly shorter segment).
MAX_DEPTH = 64


@dataclass
class Segment:
    """A run of steps ``[start, end)`` of demonstration ``demo`` that achieves ``goal``."""

    demo: int
    start: int
    end: int
    goal: dict[GroundVar, Any]
    children: list[Segment] = field(default_factory=list)
    #: a leaf subtask: its children are all primitive steps
    leaf: bool = False
    #: a one-step piece of a prefix, whose goal is the piece's (not just what the step changed)
    piece: bool = False

    @property
    def primitive(self) -> bool:
        return not self.children

    def __len__(self) -> int:
        return self.end - self.start

    def describe(self, traj: Trajectory, indent: int = 0) -> str:
        pad = "  " * indent
        if self.primitive:
            return f"{pad}{traj.actions[self.start]}"
        goal = ", ".join(f"{o}.{a}={v!r}" for (o, a), v in sorted(self.goal.items()))
        lines = [f"{pad}[{self.start}, {self.end}) goal {goal}{' (leaf)' if self.leaf else ''}"]
        lines += [c.describe(traj, indent + 1) for c in self.children]
        return "\n".join(lines)


@dataclass(frozen=True)
class Knowledge:
    """What the decomposition reads besides the trajectory: the action models, and which
    variables follow which (see :func:`~palm_framework.discovery.action_models.follower_pairs`)."""

    models: ActionModels
    followers: frozenset[tuple[GroundVar, GroundVar]] = frozenset()


def decompose(
    traj: Trajectory, known: Knowledge, goal: Mapping[GroundVar, Any], demo: int = 0
) -> Segment:
    """The segment tree of a whole demonstration whose final state satisfies ``goal``."""
    return _decompose(traj, known, demo, 0, len(traj), set(goal), 0)


def _goal_values(traj: Trajectory, end: int, vars_: set[GroundVar]) -> dict[GroundVar, Any]:
    state = traj.states[end]
    return {v: value(state, v) for v in sorted(vars_)}


def _primitive(traj: Trajectory, demo: int, t: int) -> Segment:
    return Segment(demo, t, t + 1, _goal_values(traj, t + 1, traj.changes[t]))


def _decompose(
    traj: Trajectory,
    known: Knowledge,
    demo: int,
    start: int,
    end: int,
    goal: set[GroundVar],
    depth: int,
) -> Segment:
    if end - start == 1:
        return Segment(demo, start, end, _goal_values(traj, end, goal), piece=True)
    segment = Segment(demo, start, end, _goal_values(traj, end, goal))
    u = end - 1
    if depth >= MAX_DEPTH:
        return _leaf(segment, traj, demo)
    subgoal = _subgoal(traj, known.models, start, u, goal)
    if subgoal <= goal:
        return _leaf(segment, traj, demo)
    for piece_start, piece_end, piece_goal in _pieces(traj, known, start, u, subgoal):
        segment.children.append(
            _decompose(traj, known, demo, piece_start, piece_end, piece_goal, depth + 1)
        )
    segment.children.append(_primitive(traj, demo, u))
    return segment


def _leaf(segment: Segment, traj: Trajectory, demo: int) -> Segment:
    segment.leaf = True
    segment.children = [_primitive(traj, demo, t) for t in range(segment.start, segment.end)]
    return segment


def _subgoal(
    traj: Trajectory, models: ActionModels, start: int, u: int, goal: set[GroundVar]
) -> set[GroundVar]:
    """What the prefix ``[start, u)`` must achieve for ``u`` to complete ``goal``."""
    action, state = traj.actions[u], traj.states[u]
    effects = goal & traj.changes[u] or traj.changes[u]
    needed: set[GroundVar] = set()
    for effect in effects:
        needed |= set(ground_parents(models, action, effect, state))
    needed |= goal - traj.changes[u]
    return {v for v in needed if _achieved(traj, models, v, start, u)}


def _achieved(traj: Trajectory, models: ActionModels, var: GroundVar, start: int, end: int) -> bool:
    """Whether the agent changed ``var`` in ``[start, end)`` (a random effect does not count)."""
    return any(
        var in traj.changes[t] and not is_random(models, traj.actions[t], var, traj.states[t])
        for t in range(start, end)
    )


def _pieces(
    traj: Trajectory, known: Knowledge, start: int, end: int, subgoal: set[GroundVar]
) -> list[tuple[int, int, set[GroundVar]]]:
    """The prefix ``[start, end)`` cut after its landmarks, each piece with its goal.

    A piece that ends at a landmark has the landmark's variables as its goal; the last
    piece has every other subgoal variable (those achieved earlier still hold when it ends).
    """
    landmarks: dict[int, set[GroundVar]] = {}
    for t in range(start, end):
        own = _without_followers(traj.changes[t], known.followers)
        if len(own) != 1:
            continue  # a landmark does one thing (a move that also turns the agent does not)
        for v in own & subgoal:
            if sets_constant(known.models, traj.actions[t], v, traj.states[t]) and (
                _changes_of(traj, v, start, end) == [t]
            ):
                landmarks.setdefault(t, set()).add(v)
    pieces: list[tuple[int, int, set[GroundVar]]] = []
    piece_start, rest = start, set(subgoal)
    for t in sorted(landmarks):
        if t + 1 >= end:
            break
        pieces.append((piece_start, t + 1, landmarks[t]))
        rest -= landmarks[t]
        piece_start = t + 1
    rest = _without_followers(rest, known.followers)
    if rest:
        pieces.append((piece_start, end, rest))
    elif pieces:  # nothing left to achieve: the trailing steps join the last piece
        s, _, g = pieces.pop()
        pieces.append((s, end, g))
    else:
        pieces.append((start, end, set(subgoal)))
    return pieces


def _changes_of(traj: Trajectory, var: GroundVar, start: int, end: int) -> list[int]:
    return [t for t in range(start, end) if var in traj.changes[t]]


def _without_followers(
    vars_: set[GroundVar], followers: frozenset[tuple[GroundVar, GroundVar]]
) -> set[GroundVar]:
    """Each variable that only ever changes together with another (a riding passenger's x
    follows the taxi's x) stands for that one: the goal is about what drives it."""
    drivers: dict[GroundVar, GroundVar] = {}
    for v, w in sorted(followers):
        drivers.setdefault(v, w)
    out: set[GroundVar] = set()
    for v in vars_:
        seen = {v}
        while v in drivers and drivers[v] not in seen:
            v = drivers[v]
            seen.add(v)
        out.add(v)
    return out
