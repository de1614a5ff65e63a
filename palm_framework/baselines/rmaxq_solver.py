"""R-MAXQ's dynamic programming: each grounded subtask's policy and option model.

For a grounded subtask i, a :class:`SubtaskSolver` keeps a *domain*: ground states where i is
running, closed under where its children (by their current models) can take it from the
states it was asked about.  Solving i is value iteration over the domain,

    Q_i(s, a) = R_a(s) + vmax_i * Z_a(s) + sum over x of P_a(x | s) V_i(x),

where ``(R_a, Z_a, P_a)`` is child a's option model row at s (a primitive's from the R-MAX
counts, a subtask's computed by its own solver), ``Z`` is the discounted mass that reaches an
unknown primitive pair, and ``V_i(x)`` is i's pseudo-reward at its goal and failure states (0
for the root, which maximises the task's own reward), ``V_i`` itself elsewhere.  The greedy
policy pi_i then gives i's option model, by solving

    R_i(s) = R_pi(s) + sum over s' not in T_i of P_pi(s' | s) R_i(s'),   likewise Z_i and P_i,

on the states that pi_i reaches from the states a parent asks about.

Nothing is recomputed that did not change: a solver is solved again only when a primitive
pair it reads changed, when it is asked about a state outside its domain, or when a child's
rows that it read changed (each solver's ``stamp`` moves exactly then).  So a settled agent
decides by dictionary look-ups.  The array kernels are in ``dynamic_programming``; the
registry of solvers, which also routes primitive model changes, is ``rmaxq.Solvers``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np

from palm_framework.abstract_space import Ending
from palm_framework.baselines.dynamic_programming import (
    greedy,
    option_rows,
    reaching,
    value_iteration,
)
from palm_framework.baselines.primitive_models import STUCK, Row
from palm_framework.baselines.tables import END, RUN, UNSEEN, PairTable, StateTable
from palm_framework.hierarchy.grounding import ChildRef, GroundedSubtask
from palm_framework.state import Action

if TYPE_CHECKING:
    from palm_framework.baselines.rmaxq import Solvers


class SubtaskSolver:
    """The policy and option model of one grounded subtask over ground states.

    Each domain state owns one *pair* per applicable child, in the order the grounding offers
    them; a pair holds the child's row there, padded to a common width, so value iteration is
    a few array operations and only the rows that changed are read again.
    """

    def __init__(self, solvers: Solvers, node: GroundedSubtask, is_root: bool) -> None:
        self.solvers = solvers
        self.node = node
        rewards = node.spec.rewards
        self.goal_value = 0.0 if is_root else rewards.goal
        self.failure_value = 0.0 if is_root else rewards.failure
        self.vmax = rewards.goal if solvers.vmax is None else solvers.vmax
        self.reads_primitives = any(o.spec.is_primitive for o in node.options)
        self.domain: list[int] = []
        self.local: dict[int, int] = {}
        self.dirty = True
        #: moves when a row handed to a parent changes
        self.stamp = 0
        self.solves = 0
        self._g = StateTable()
        self._children: dict[int, list[ChildRef]] = {}
        self._pairs = PairTable()
        self._first: list[int] = []  # per domain state: its first pair
        self._p_sid: list[int] = []
        self._p_action: list[Action | None] = []
        self._p_child: list[SubtaskSolver | None] = []
        self._prim_pair: dict[tuple[int, Action], int] = {}
        self._child_pairs: dict[SubtaskSolver, tuple[list[int], list[int]]] = {}
        self._child_stamp: dict[SubtaskSolver, int] = {}
        self._unread: set[int] = set()
        # the solution
        self._values = np.zeros(0)
        self._choice = np.zeros(0, dtype=np.int64)  # per domain state: chosen pair, or -1
        self._rows: dict[int, Row] = {}  # evaluated option rows under the current policy
        self._asked: set[int] = set()  # the states whose rows parents have read

    def __repr__(self) -> str:
        return f"SubtaskSolver({self.node.label}, {len(self.domain)} states)"

    # states ---------------------------------------------------------------------------

    def _status(self, state: int) -> int:
        table = self._g
        table.cover(state)
        found = int(table.status[state])
        if found != UNSEEN:
            return found
        ground = self.solvers.primitives.states[state]
        ending = self.node.ending(ground)
        value: float | None = None
        if ending is Ending.GOAL:
            value = self.goal_value
        elif ending is Ending.FAILURE:
            value = self.failure_value
        elif self.solvers.task.is_terminal(ground):
            value = 0.0
        status = RUN if value is None else END
        table.status[state] = status
        table.value[state] = value or 0.0
        return status

    def value(self, state: int) -> float:
        """V_i at ``state``: its value at an end, else as last solved (state in the domain)."""
        ended = self.terminal_value(state)
        return float(self._values[self.local[state]]) if ended is None else ended

    def terminal_value(self, state: int) -> float | None:
        """The value of ``state`` if the subtask ends there, else None (it runs there)."""
        return None if self._status(state) == RUN else float(self._g.value[state])

    def children(self, state: int) -> list[ChildRef]:
        found = self._children.get(state)
        if found is None:
            found = self.node.children(self.solvers.primitives.states[state])
            self._children[state] = found
        return found

    def _add(self, state: int) -> None:
        """Put a running state into the domain, with one unread pair per applicable child."""
        i = len(self.domain)
        self.domain.append(state)
        self.local[state] = i
        self._g.local[state] = i
        refs = self.children(state)
        first = self._pairs.add(i, len(refs))
        self._first.append(first)
        for c, ref in enumerate(refs):
            j = first + c
            self._p_sid.append(state)
            self._p_action.append(ref.action)
            child = None
            if ref.action is not None:
                self._prim_pair[(state, ref.action)] = j
            else:
                assert ref.subtask is not None  # a child is a primitive action or a subtask
                child = self.solvers.solver(ref.subtask)
                states, pairs = self._child_pairs.setdefault(child, ([], []))
                states.append(state)
                pairs.append(j)
            self._p_child.append(child)
            self._unread.add(j)
        if self.reads_primitives:
            self.solvers.watch(state, self)

    def primitive_changed(self, state: int, action: Action) -> None:
        j = self._prim_pair.get((state, action))
        if j is not None:
            self._unread.add(j)
            self.dirty = True

    # solving --------------------------------------------------------------------------

    def decide(self, state: int) -> ChildRef | None:
        """The child the subtask's current policy takes at ``state`` (None: none applies)."""
        self.ensure((state,))
        i = self.local[state]
        j = int(self._choice[i])
        return None if j < 0 else self.children(state)[j - self._first[i]]

    def ensure(self, states: Iterable[int]) -> None:
        """Make the solution current and cover ``states`` (where the subtask runs)."""
        grew = False
        for state in states:
            if state not in self.local and self._status(state) == RUN:
                self._add(state)
                grew = True
        if grew or self.dirty or not self._children_unchanged():
            self._solve()

    def _children_unchanged(self) -> bool:
        for child, (states, _) in self._child_pairs.items():
            child.ensure(states)
            if child.stamp != self._child_stamp.get(child):
                return False
        return True

    def _solve(self) -> None:
        self.dirty = False
        self.solves += 1
        solvers = self.solvers
        read: list[int] = []
        while True:
            while True:  # a child solved for us may change another through a shared child
                epoch = solvers.epoch
                for child, (states, _) in list(self._child_pairs.items()):
                    child.ensure(states)
                if solvers.epoch == epoch:
                    break
            for child, (_, pairs) in self._child_pairs.items():
                if child.stamp != self._child_stamp.get(child):
                    self._child_stamp[child] = child.stamp
                    self._unread.update(pairs)
            if not self._unread:
                break
            todo = sorted(self._unread)
            self._unread = set()
            self._read(todo)
            read += todo
        before = self._choice
        self._plan()
        self._refresh_rows(before, read)

    def _read(self, pairs: list[int]) -> None:
        """Read the rows of ``pairs`` and add the running states they lead to."""
        primitives = self.solvers.primitives
        asked: dict[SubtaskSolver, list[int]] = {}
        for j in pairs:
            child = self._p_child[j]
            if child is not None:
                asked.setdefault(child, []).append(self._p_sid[j])
        for child, states in asked.items():
            child.evaluate(states)
        for j in pairs:
            state, child = self._p_sid[j], self._p_child[j]
            if child is None:
                action = self._p_action[j]
                assert action is not None  # a pair without a child subtask is a primitive's
                row = primitives.row(state, action)
            else:
                row = child.ready_row(state) or STUCK
            self._pairs.write(j, row)
            for nxt in row.ends.tolist():
                if self._status(nxt) == RUN and self._g.local[nxt] < 0:
                    self._add(nxt)

    def _plan(self) -> None:
        """Value iteration over the domain, then the greedy policy.

        Values start from a lower bound, not from the last solution: learning mostly lowers
        optimistic values, and values too high drain through every cycle of the model only by
        a factor gamma a sweep, while from below a state whose best course ends within d
        decisions is exact after d sweeps.
        """
        n, pairs, g = len(self.domain), self._pairs, self._g
        values = np.zeros(n)
        if not pairs.n:
            self._values, self._choice = values, np.full(n, -1, dtype=np.int64)
            return
        ends, weights = pairs.ends, pairs.weights
        valid = ends >= 0
        safe = np.where(valid, ends, 0)
        status = g.status[safe]
        running = valid & (status == RUN)
        ending = valid & (status == END)
        reward = (
            pairs.raw
            + self.vmax * pairs.imagined
            + np.where(ending, weights * g.value[safe], 0.0).sum(axis=1)
        )
        pair_state = pairs.state
        solvers = self.solvers
        values[pair_state] = min(0.0, float(reward.min())) / (1.0 - solvers.gamma)
        q = value_iteration(
            reward,
            np.where(running, g.local[safe], 0),
            np.where(running, weights, 0.0),
            pair_state,
            values,
            solvers.max_delta,
            solvers.max_sweeps,
        )
        self._values = values
        self._choice = greedy(pair_state, q, self._choice, n, solvers.rng)

    # option model ---------------------------------------------------------------------

    def ready_row(self, state: int) -> Row | None:
        """The option model row at ``state`` if it has been evaluated."""
        return self._rows.get(state)

    def evaluate(self, states: Iterable[int]) -> None:
        """Compute the option model rows at ``states`` (in the domain) under the policy, by
        solving the linear system on the states the policy reaches from them."""
        states = list(states)
        self._asked.update(states)
        rows, status, choice = self._rows, self._g.status, self._choice
        pairs, all_ends = self._pairs, self._pairs.ends
        order: list[int] = []
        pos: set[int] = set()
        stack = [s for s in states if s not in rows]
        while stack:
            s = stack.pop()
            if s in pos or s in rows:
                continue
            pos.add(s)
            order.append(s)
            j = int(choice[self.local[s]])
            if j >= 0:
                for nxt in all_ends[j].tolist():
                    if nxt < 0:
                        break
                    if status[nxt] == RUN and nxt not in pos and nxt not in rows:
                        stack.append(nxt)
        if not order:
            return
        picked = choice[[self.local[s] for s in order]]
        live = picked >= 0
        rows_at = np.where(live, picked, 0)
        ends = np.where(live[:, None], pairs.ends[rows_at], -1)
        position = np.full(len(status), -1, dtype=np.int64)
        position[order] = np.arange(len(order))
        solved = option_rows(
            ends,
            np.where(live[:, None], pairs.weights[rows_at], 0.0),
            np.where(live, pairs.raw[rows_at], 0.0),
            np.where(live, pairs.imagined[rows_at], 0.0),
            position,
            status[np.where(ends >= 0, ends, 0)] == END,
            rows,
        )
        rows.update(zip(order, solved, strict=True))

    def _refresh_rows(self, before: np.ndarray, read: list[int]) -> None:
        """Drop the rows the new solution changes, re-evaluate those parents have read, and
        move the stamp if any of them changed.

        A row changes only if the policy, from its state on, meets a state whose choice
        changed or whose chosen pair was read again: those states and all that reach them
        under the new policy.
        """
        if not self._rows:
            return
        n = len(self.domain)
        choice = self._choice
        changed = choice != np.r_[before, np.full(n - len(before), -1, dtype=np.int64)]
        if read:
            changed |= np.isin(choice, np.array(read, dtype=np.int64))
        if not changed.any():
            return
        live = np.flatnonzero(choice >= 0)
        ends = self._pairs.ends[choice[live]]
        valid = ends >= 0
        valid &= self._g.status[np.where(valid, ends, 0)] == RUN
        affected = reaching(changed, np.repeat(live, valid.sum(axis=1)), self._g.local[ends[valid]])
        old = self._rows
        self._rows = {s: row for s, row in old.items() if not affected[self.local[s]]}
        again = [s for s in self._asked if affected[self.local[s]]]
        if not again:
            return
        self.evaluate(again)
        if any(not self._rows[s].close_to(old[s]) for s in again if s in old):
            self.stamp += 1
            self.solvers.epoch += 1
