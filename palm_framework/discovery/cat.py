"""Causally annotated trajectories (CATs), after HI-MAT.

For one demonstration the nodes are ``start``, the steps ``0 .. n-1`` and ``end``.  ``start``
changes every variable and ``end`` checks the goal's.  A causal edge ``i -v-> j`` (``i < j``)
exists when step ``i`` changes ``v``, step ``j`` checks ``v`` (by the action models), and no
step strictly between them changes ``v``.  Edges carry the set of variables as ``vars``.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import networkx as nx

from palm_framework.discovery.action_models import ActionModels, ground_checks
from palm_framework.discovery.variables import GroundVar, changed, ground_variables
from palm_framework.state import Action, State

START, END = "start", "end"


@dataclass
class Trajectory:
    """A demonstration as the decomposition reads it: states, actions, and per step the
    variables it changed (observed) and checked (by the models)."""

    states: Sequence[State]
    actions: Sequence[Action]
    changes: list[set[GroundVar]]
    checks: list[set[GroundVar]]

    def __len__(self) -> int:
        return len(self.actions)

    def changed_between(self, start: int, end: int) -> set[GroundVar]:
        out: set[GroundVar] = set()
        for t in range(start, end):
            out |= self.changes[t]
        return out

    def last_change(self, var: GroundVar, start: int, end: int) -> int | None:
        for t in range(end - 1, start - 1, -1):
            if var in self.changes[t]:
                return t
        return None


def trajectory(
    states: Sequence[State], actions: Sequence[Action], models: ActionModels
) -> Trajectory:
    return Trajectory(
        states,
        actions,
        [changed(states[t], states[t + 1]) for t in range(len(actions))],
        [ground_checks(models, actions[t], states[t]) for t in range(len(actions))],
    )


def build_cat(traj: Trajectory, goal: Iterable[GroundVar]) -> nx.DiGraph:
    """The CAT of one trajectory whose ``end`` checks ``goal``."""
    graph: nx.DiGraph[int | str] = nx.DiGraph()
    graph.add_node(START)
    for t, action in enumerate(traj.actions):
        graph.add_node(t, action=str(action))
    graph.add_node(END)
    last: dict[GroundVar, int | str] = {v: START for v in ground_variables(traj.states[0].layout)}

    def link(source: int | str, target: int | str, var: GroundVar) -> None:
        if graph.has_edge(source, target):
            graph.edges[source, target]["vars"].add(var)
        else:
            graph.add_edge(source, target, vars={var})

    for t in range(len(traj)):
        for var in traj.checks[t]:
            if var in last:
                link(last[var], t, var)
        for var in traj.changes[t]:
            last[var] = t
    for var in goal:
        if var in last:
            link(last[var], END, var)
    return graph


def ultimate_actions(cat: nx.DiGraph) -> list[int]:
    """The steps with an edge into ``end``: the ones that achieve the goal's final values."""
    return sorted(n for n in cat.predecessors(END) if n != START)
