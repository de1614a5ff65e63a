"""Value iteration over the reachable part of a learned SMDP, cached per model version.

PALM plans at every decision, but a plan only changes when the model does, so the greedy
policy over the reachable set is kept per ``(model, model.version)`` and a decision on an
unchanged model is a dictionary lookup.  A replan flattens every (state, action) pair and its
multi-time outcomes into arrays and sweeps them with numpy, warm-started from the values the
same model had last time.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import chain
from typing import Any

import numpy as np
from pydantic import BaseModel, Field

from palm_framework.hookspecs import hookimpl
from palm_framework.planners.model_cache import ModelCache
from palm_framework.protocols import IMAGINED, LearnedModel, Outcome
from palm_framework.util.ties import TIE_TOLERANCE


class ValueIterationSettings(BaseModel, extra="forbid"):
    """Stopping rule of the sweeps."""

    max_delta: float = Field(
        1e-6, gt=0, description="Stop when no state value changes by this much in a sweep."
    )
    max_sweeps: int = Field(
        1000, ge=1, description="Stop after this many sweeps even if not converged."
    )


@dataclass(frozen=True, slots=True)
class PlanReport:
    """What the last ``plan``/``solve`` did, for diagnostics and tests."""

    states: int
    sweeps: int
    max_delta: float
    converged: bool
    cached: bool


@dataclass(slots=True)
class _Solution:
    """The flattened reachable SMDP and its solved values (positions, not state ids)."""

    states: list[int]  # reachable state ids, discovery order
    active: np.ndarray  # positions in ``states`` of states that have actions
    pair_action: np.ndarray  # action id of each pair; pairs grouped by active state
    seg_starts: np.ndarray  # first pair of each active state
    q: np.ndarray  # Q of each pair under ``v``
    v: np.ndarray  # value of each active state
    report: PlanReport


class _Entry:
    """What is kept for one model: its plan for one version, warm values, outcome arrays.

    The plan keeps the Q-values of the reachable pairs; the greedy action of a state is
    drawn the first time that state is planned at, then kept for the version (most states
    of a plan are never asked, so drawing every state's action up front would be waste).
    """

    __slots__ = (
        "actions",
        "bounds",
        "hit_report",
        "index",
        "last",
        "mark",
        "policy",
        "preferred",
        "qs",
        "roots",
        "rows",
        "states",
        "values",
        "version",
    )

    def __init__(self) -> None:
        self.version: int | None = None
        self.roots: list[int] = []
        self.index: dict[int, int] = {}  # state id -> position in the plan
        self.states: list[int] = []  # position in the plan -> state id
        self.mark: Any = None  # the model's change mark when the plan was made, if it has one
        self.policy: dict[int, int] = {}  # position -> greedy action drawn for it
        self.qs: list[float] = []  # Q of every pair of the plan
        self.actions: list[int] = []  # action id of every pair
        self.bounds: list[tuple[int, int]] = []  # per position: its pairs, (0, 0) if none
        self.hit_report: PlanReport | None = None
        self.values: dict[int, float] = {}  # warm start: last value of each state id
        self.rows: dict[int, _Row] = {}  # state id -> its flattened actions and outcomes
        #: state id -> the action last chosen there, under any version (see ``choices``)
        self.last: dict[int, int] = {}
        #: state id -> the action to take among tied ones instead of drawing (see ``prefer``)
        self.preferred: dict[int, int] = {}


@dataclass(slots=True)
class _Row:
    """One state's actions and their outcomes, flattened; reused while they compare equal.

    ``actions`` and ``outcomes`` are tuples (copies if the model handed out lists), so an
    equality test against what the model returns now is exact and, for the same objects,
    costs one identity check each.
    """

    actions: tuple[int, ...]
    outcomes: tuple[Sequence[Outcome], ...]
    table: np.ndarray  # (n, 4): probability, next state, reward, k of every outcome
    lengths: list[int]  # outcomes per action
    nexts: tuple[int, ...]  # distinct real successors


def _row(actions: Sequence[int], outcomes: tuple[Sequence[Outcome], ...]) -> _Row:
    """Flatten one state's outcomes, checking their successor ids."""
    nexts: dict[int, None] = {}
    for outs in outcomes:
        for o in outs:
            nxt = int(o[1])
            if nxt >= 0:
                nexts[nxt] = None
            elif nxt != IMAGINED:
                raise ValueError(f"outcome {o!r} names next state {nxt}; ids are >= 0 or IMAGINED")
    flat = [o for outs in outcomes for o in outs]
    if any(len(o) != 4 for o in flat):
        raise ValueError("an outcome is (probability, next_state, reward, k)")
    table = np.fromiter(chain.from_iterable(flat), np.float64, 4 * len(flat)).reshape(-1, 4)
    if not all(type(outs) is tuple for outs in outcomes):
        outcomes = tuple(tuple(outs) for outs in outcomes)
    return _Row(tuple(actions), outcomes, table, [len(o) for o in outcomes], tuple(nexts))


def _positions(active_ids: np.ndarray, next_ids: np.ndarray, max_id: int) -> np.ndarray:
    """Position among ``active_ids`` of each next state id, -1 for any other (absorbing)."""
    if max_id < 4 * len(active_ids) + 65536:  # ids are interned small integers: a table
        lut = np.full(max_id + 2, -1, dtype=np.int64)  # lut[-1] stays -1 for IMAGINED
        lut[active_ids] = np.arange(len(active_ids))
        return lut[next_ids]
    where = dict(zip(active_ids.tolist(), range(len(active_ids)), strict=True))
    return np.fromiter((where.get(x, -1) for x in next_ids.tolist()), np.int64, len(next_ids))


class ValueIteration:
    """Greedy planner by value iteration on the reachable states, one cached plan per model.

    Planning from ``state`` covers every state reachable from it (and from the other states
    planned at under the same model version) through ``model.outcomes``.  Terminal states,
    states without actions and the imagined state (``IMAGINED``) are absorbing with value 0.
    A state's flattened outcomes are kept and reused while the model returns equal actions
    and outcomes for it (tuples are compared, by identity first, lists always rebuilt).
    """

    Settings = ValueIterationSettings

    def __init__(self, settings: ValueIterationSettings, rng: np.random.Generator) -> None:
        self.settings = settings
        self.rng = rng
        self.last_report: PlanReport | None = None
        self.plans_computed = 0
        self.plans_reused = 0
        self._models: ModelCache[_Entry] = ModelCache(_Entry)

    # ------------------------------------------------------------------ public

    def plan(self, model: LearnedModel, state: int) -> int:
        """The greedy action at ``state``; reuses the cached plan if the model is unchanged."""
        entry = self._models.get(model)
        if entry is not None:
            pos = entry.index.get(state)
            if pos is not None and entry.bounds[pos][1] and self._still_valid(model, entry):
                self.plans_reused += 1
                self.last_report = entry.hit_report
                return self._choice(entry, pos)
        self._check_root(model, state)
        entry = self._models.entry(model)
        version = model.version
        roots = [*entry.roots, state] if entry.version == version else [state]
        sol = self._compute(model, entry, roots)
        bounds = [(0, 0)] * len(sol.states)
        cuts = [*sol.seg_starts.tolist(), len(sol.pair_action)]
        for j, pos in enumerate(sol.active.tolist()):
            bounds[pos] = (cuts[j], cuts[j + 1])
        entry.version = version
        entry.mark = model.change_mark() if hasattr(model, "changed_since") else None
        entry.roots = roots
        entry.index = {s: i for i, s in enumerate(sol.states)}
        entry.states = sol.states
        entry.policy = {}
        entry.qs = sol.q.tolist()
        entry.actions = sol.pair_action.tolist()
        entry.bounds = bounds
        r = sol.report
        entry.hit_report = PlanReport(r.states, 0, r.max_delta, r.converged, cached=True)
        self.plans_computed += 1
        self.last_report = r
        return self._choice(entry, entry.index[state])

    @staticmethod
    def _still_valid(model: LearnedModel, entry: _Entry) -> bool:
        """Whether the cached plan is the one the model's current version would give.

        A plan covers a set of states closed under the model's successors, so it is still
        exact when no state of that set changed since it was made: a model that keeps a
        change log (``change_mark``/``changed_since``, as R-MAX does) lets most changes
        elsewhere in the model skip the replan.
        """
        version = model.version
        if entry.version == version:
            return True
        if entry.mark is None:
            return False
        changed = model.changed_since(entry.mark)  # type: ignore[attr-defined]
        index = entry.index
        if changed is None or any(c in index for c in changed):
            return False
        entry.version = version
        entry.mark = model.change_mark()  # type: ignore[attr-defined]
        return True

    def _choice(self, entry: _Entry, pos: int) -> int:
        """The greedy action at plan position ``pos``: drawn uniformly among the actions
        within TIE_TOLERANCE of the best the first time it is asked (unless ``prefer`` named
        one of them for this state), then kept."""
        found = entry.policy.get(pos)
        if found is not None:
            return found
        lo, hi = entry.bounds[pos]
        qs, actions = entry.qs, entry.actions
        best = max(qs[lo:hi])
        tied = [i for i in range(lo, hi) if qs[i] >= best - TIE_TOLERANCE]
        state = entry.states[pos]
        if len(tied) == 1:
            pick = tied[0]
        else:
            hint = entry.preferred.get(state)
            hinted = [i for i in tied if actions[i] == hint]
            pick = hinted[0] if hinted else tied[int(self.rng.random() * len(tied))]
        action = entry.policy[pos] = entry.last[state] = actions[pick]
        return action

    def choices(self, model: LearnedModel) -> dict[int, int]:
        """The action last chosen at each state of ``model`` (saved with a model's file)."""
        entry = self._models.get(model)
        return dict(entry.last) if entry is not None else {}

    def prefer(self, model: LearnedModel, choices: dict[int, int]) -> None:
        """Among tied actions at these states take the given one instead of drawing.

        Loading a saved model passes the saving agent's :meth:`choices`, so that where its
        plan had ties (an unknown pair promises ``vmax``, which can equal a sure goal) the
        loaded agent takes the branch the saving one took, and acts as it did.
        """
        self._models.entry(model).preferred.update(choices)

    def solve(
        self, model: LearnedModel, state: int
    ) -> tuple[list[int], np.ndarray, dict[int, dict[int, float]]]:
        """Solve the states reachable from ``state``: ids, their values, and Q per action.

        Always sweeps (warm-started) and leaves the cached plan alone.  ``values[i]`` is the
        value of ``states[i]``; ``q`` has an entry for every reachable state with actions.
        """
        self._check_root(model, state)
        sol = self._compute(model, self._models.entry(model), [state])
        self.last_report = sol.report
        values = np.zeros(len(sol.states))
        values[sol.active] = sol.v
        q: dict[int, dict[int, float]] = {}
        bounds = [*sol.seg_starts.tolist(), len(sol.pair_action)]
        actions = sol.pair_action.tolist()
        qs = sol.q.tolist()
        for j, pos in enumerate(sol.active.tolist()):
            lo, hi = bounds[j], bounds[j + 1]
            q[sol.states[pos]] = dict(zip(actions[lo:hi], qs[lo:hi], strict=True))
        return sol.states, values, q

    # ------------------------------------------------------------------ internals

    @staticmethod
    def _check_root(model: LearnedModel, state: int) -> None:
        if model.is_terminal(state):
            raise ValueError(f"state {state} is terminal: there is nothing to plan there")
        if not model.actions(state):
            raise ValueError(f"state {state} has no applicable actions: cannot plan there")

    def _compute(self, model: LearnedModel, entry: _Entry, roots: list[int]) -> _Solution:
        """Flatten the SMDP reachable from ``roots`` and sweep it to convergence."""
        states: list[int] = []
        index: dict[int, int] = {}
        for s in roots:
            if s not in index:
                index[s] = len(states)
                states.append(s)
        active: list[int] = []
        seg_starts: list[int] = []
        pair_action: list[int] = []
        tables: list[np.ndarray] = []
        lengths: list[int] = []
        rows = entry.rows
        actions_of = model.actions
        outcomes_of = model.outcomes
        is_terminal = model.is_terminal
        # A model may hand out each state's outcomes as one tuple that stays the same object
        # while the state is unchanged (R-MAX does): then one identity test reuses the row.
        outcome_rows = getattr(model, "outcome_rows", None)
        pos = 0
        while pos < len(states):
            s = states[pos]
            acts = () if is_terminal(s) else actions_of(s)
            if acts:
                row = rows.get(s)
                if outcome_rows is not None:
                    outs = outcome_rows(s)
                    stale = row is None or row.outcomes is not outs or row.actions != acts
                else:
                    outs = tuple([outcomes_of(s, a) for a in acts])
                    stale = row is None or row.actions != acts or row.outcomes != outs
                if stale:
                    row = rows[s] = _row(acts, outs)
                active.append(pos)
                seg_starts.append(len(pair_action))
                pair_action.extend(row.actions)
                tables.append(row.table)
                lengths.extend(row.lengths)
                for nxt in row.nexts:
                    if nxt not in index:
                        index[nxt] = len(states)
                        states.append(nxt)
            pos += 1

        n_pairs = len(pair_action)
        flat = np.concatenate(tables)
        o_pair = np.repeat(np.arange(n_pairs), lengths)
        prob, nxt_id, reward, k = flat[:, 0], flat[:, 1].astype(np.int64), flat[:, 2], flat[:, 3]
        # Expected immediate reward of each pair, and the discounted successor weights of
        # the outcomes whose successor has a value to sweep (absorbing ones are worth 0).
        r_bar = np.bincount(o_pair, weights=prob * reward, minlength=n_pairs)
        ids = np.asarray(states, dtype=np.int64)
        active_arr = np.asarray(active, dtype=np.int64)
        active_ids = ids[active_arr]
        o_next = _positions(active_ids, nxt_id, int(ids.max()))
        keep = o_next >= 0
        o_next = o_next[keep]
        o_pair_k = o_pair[keep]
        o_weight = (prob * np.power(float(model.gamma), k))[keep]

        values = entry.values
        active_list = active_ids.tolist()
        v = np.array([values.get(s, 0.0) for s in active_list], dtype=np.float64)
        starts = np.asarray(seg_starts, dtype=np.int64)
        max_delta, max_sweeps = self.settings.max_delta, self.settings.max_sweeps
        sweeps, delta, converged = 0, float("inf"), False
        reduce_max = np.maximum.reduceat
        while sweeps < max_sweeps:
            q = r_bar + np.bincount(o_pair_k, weights=o_weight * v[o_next], minlength=n_pairs)
            v_new = reduce_max(q, starts)
            delta = float(np.max(np.abs(v_new - v)))
            v = v_new
            sweeps += 1
            if delta < max_delta:
                converged = True
                break
        q = r_bar + np.bincount(o_pair_k, weights=o_weight * v[o_next], minlength=n_pairs)
        values.update(zip(active_list, v.tolist(), strict=True))
        report = PlanReport(len(states), sweeps, delta, converged, cached=False)
        return _Solution(
            states, active_arr, np.asarray(pair_action, dtype=np.int64), starts, q, v, report
        )


def solve(
    model: LearnedModel, state: int, settings: ValueIterationSettings | None = None
) -> tuple[list[int], np.ndarray, dict[int, dict[int, float]]]:
    """One-off :meth:`ValueIteration.solve` with default (or given) settings."""
    vi = ValueIteration(settings or ValueIterationSettings(), np.random.default_rng(0))
    return vi.solve(model, state)


@hookimpl
def register_planners(register: Callable[[str, Any], None]) -> None:
    """Offer value iteration as the planner ``value_iteration``."""
    register("value_iteration", ValueIteration)
