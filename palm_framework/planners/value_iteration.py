"""Value iteration over the reachable part of a learned SMDP, cached per model version.

PALM plans at every decision, but a plan only changes when the model does, so the greedy
policy over the reachable set is kept per ``(model, model.version)`` and a decision on an
unchanged model is a dictionary lookup.

A replan is incremental.  The model's rows are kept flattened between versions
(:class:`~palm_framework.planners.flat_model.FlatModel`) and only the states in the model's
change log are read again (:class:`~palm_framework.protocols.HasChangeLog`), as arrays when
the model hands them over (:class:`~palm_framework.protocols.HasOutcomeArrays`; a model
with neither is read through ``outcomes`` and its rows compared, as before).  The sweeps
start from the values the same model had last time, and after the first sweep only the
states that can reach a value it moved are swept again (:func:`~palm_framework.planners.
kernel.sweep`): every other value is already what a further sweep would give, bit for bit.
So the values, the number of sweeps and therefore the plans are exactly those of sweeping
every reachable state from the same warm start, which is what this planner did before.

One setting, off by default, trades that for speed: ``skip_dominated`` takes a decision
without solving where an unknown action provably wins (``ValueIteration._dominated``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, cast

import numpy as np
from pydantic import BaseModel, Field

from palm_framework.hookspecs import hookimpl
from palm_framework.planners.flat_model import FlatModel, PyRow, arrays_from_outcomes
from palm_framework.planners.kernel import q_small, sweep, sweep_small
from palm_framework.planners.model_cache import ModelCache
from palm_framework.protocols import (
    IMAGINED,
    BoundsValues,
    HasChangeLog,
    HasOutcomeArrays,
    LearnedModel,
)
from palm_framework.util.ties import TIE_TOLERANCE

#: Systems of at most this many reachable states are swept in plain Python (see
#: :func:`~palm_framework.planners.kernel.sweep_small`); larger ones by the array kernel.
SMALL_SYSTEM = 24
#: At most this many rows read at once are read through ``outcomes``, not as arrays (the
#: same rows: :meth:`~palm_framework.planners.flat_model.FlatModel.install_outcomes`).
SMALL_READ = 8


class ValueIterationSettings(BaseModel, extra="forbid"):
    """Stopping rule of the sweeps."""

    max_delta: float = Field(
        1e-6, gt=0, description="Stop when no state value changes by this much in a sweep."
    )
    max_sweeps: int = Field(
        1000, ge=1, description="Stop after this many sweeps even if not converged."
    )
    skip_dominated: bool = Field(
        False,
        description=(
            "Where an action surely leading to the imagined state (an R-MAX unknown pair) "
            "provably beats every other one by the model's value bound, take it without "
            "solving (the same choices, tie draws at other moments; docs/performance.md)."
        ),
    )


class PlanReport(NamedTuple):
    """What the last ``plan``/``solve`` did, for diagnostics and tests (a named tuple: one
    is made at every replan, and a tuple is the cheapest to make)."""

    states: int
    sweeps: int
    max_delta: float
    converged: bool
    cached: bool


class _Entry:
    """What is kept for one model: its flattened rows, warm values, its plan for one version.

    The plan keeps the Q-values of the reachable pairs; the greedy action of a state is
    drawn the first time that state is planned at, then kept for the version (most states
    of a plan are never asked, so drawing every state's action up front would be waste).
    """

    __slots__ = (
        "actions",
        "arrays",
        "bounded",
        "bounds",
        "drawn",
        "drawn_version",
        "fixed",
        "flat",
        "hit_report",
        "index",
        "last",
        "logged",
        "mark",
        "policy",
        "preferred",
        "qs",
        "roots",
        "states",
        "values",
        "version",
        "winner_bound",
        "winner_mark",
        "winners",
    )

    def __init__(self) -> None:
        self.version: int | None = None
        self.roots: list[int] = []
        self.index: dict[int, int] = {}  # state id -> position in the plan
        self.states: list[int] = []  # position in the plan -> state id
        self.mark: Any = None  # the model's change mark when its rows were last read
        self.policy: dict[int, int] = {}  # position -> greedy action drawn for it
        self.qs: list[float] = []  # Q of every pair of the plan
        self.actions: list[int] = []  # action id of every pair
        self.bounds: list[tuple[int, int]] = []  # per position: its pairs, (0, 0) if none
        self.hit_report: PlanReport | None = None
        #: the plan's values are a fixed point bit for bit (a further sweep moves none)
        self.fixed = False
        self.flat = FlatModel()  # the model's rows, kept between versions
        self.values: list[float] = []  # warm start: last value of each slot of ``flat``
        #: the model's declared capabilities, probed once (``_probe``; None: not yet)
        self.logged: bool | None = None
        self.arrays = False
        #: whether the model has a value bound (``BoundsValues``)
        self.bounded = False
        #: state id -> the action last chosen there, under any version (see ``choices``)
        self.last: dict[int, int] = {}
        #: state id -> the action to take among tied ones instead of drawing (see ``prefer``)
        self.preferred: dict[int, int] = {}
        #: (state id, action) of ``_dominated``'s last draw, kept until it draws anew (see
        #: there); ``drawn_version``: the model version it last looked at
        self.drawn: tuple[int, int] | None = None
        self.drawn_version: int | None = None
        #: state id -> its ``_imagined_winners`` under ``winner_bound``, kept until the
        #: state changes (the model's change log since ``winner_mark``)
        self.winners: dict[int, tuple[int, ...] | None] = {}
        self.winner_bound = math.nan
        self.winner_mark: Any = None


@dataclass(slots=True)
class _Solution:
    """The reachable SMDP and its solved values (positions in ``states``)."""

    states: list[int]  # reachable state ids, the roots first
    active: list[int]  # positions in ``states`` of states that have actions
    pair_action: list[int]  # action id of each pair; pairs grouped by active state
    seg_starts: list[int]  # first pair of each active state
    q: list[float]  # Q of each pair under ``v``
    v: list[float]  # value of each active state
    report: PlanReport


class ValueIteration:
    """Greedy planner by value iteration on the reachable states, one cached plan per model.

    Planning from ``state`` covers every state reachable from it (and from the other states
    planned at under the same model version) through the model's outcomes.  Terminal
    states, states without actions and the imagined state (``IMAGINED``) are absorbing with
    value 0.  See the module docstring for what is kept between versions.
    """

    Settings = ValueIterationSettings

    def __init__(self, settings: ValueIterationSettings, rng: np.random.Generator) -> None:
        self.settings = settings
        self.rng = rng
        self.last_report: PlanReport | None = None
        self.plans_computed = 0
        self.plans_reused = 0
        #: decisions taken by ``_dominated`` without a plan
        self.plans_skipped = 0
        #: extend a plan whose values are a fixed point instead of re-sweeping it (see
        #: ``_extend``; off only to check that it changes nothing)
        self.extend = True
        self._models: ModelCache[_Entry] = ModelCache(_Entry)

    # ------------------------------------------------------------------ public

    def plan(self, model: LearnedModel, state: int) -> int:
        """The greedy action at ``state``; reuses the cached plan if the model is unchanged."""
        entry = self._models.get(model)
        if entry is not None:
            pos = entry.index.get(state)
            if (
                pos is not None
                and entry.bounds[pos][1]
                and (entry.version == model.version or self._still_valid(model, entry))
            ):
                self.plans_reused += 1
                self.last_report = entry.hit_report
                found = entry.policy.get(pos)  # what _choice returns once drawn
                return self._choice(entry, pos) if found is None else found
        self._check_root(model, state)
        entry = self._models.entry(model)
        version = model.version
        if entry.logged is None:
            self._probe(model, entry)
        if entry.bounded and self.settings.skip_dominated:
            found = self._dominated(cast(BoundsValues, model), entry, state)
            if found is not None:
                return found
            entry.drawn = None  # a replan draws every choice afresh
        if entry.version != version:
            alone = _imagined_only(model, state)
            if alone is not None:  # every action unknown: no sweep (docs/performance.md)
                return self._plan_alone(model, entry, state, alone)
        elif entry.fixed and entry.logged and self.extend:
            found = self._extend(model, entry, state)
            if found is not None:  # the plan's states kept as they are (docs/performance.md)
                return found
        roots = [*entry.roots, state] if entry.version == version else [state]
        sol = self._compute(model, entry, roots)
        bounds = [(0, 0)] * len(sol.states)
        cuts = [*sol.seg_starts, len(sol.pair_action)]
        for j, pos in enumerate(sol.active):
            bounds[pos] = (cuts[j], cuts[j + 1])
        entry.version = version
        entry.roots = roots
        entry.index = {s: i for i, s in enumerate(sol.states)}
        entry.states = sol.states
        entry.policy = {}
        entry.qs = sol.q
        entry.actions = sol.pair_action
        entry.bounds = bounds
        r = sol.report
        entry.fixed = r.max_delta == 0.0
        entry.hit_report = PlanReport(r.states, 0, r.max_delta, r.converged, cached=True)
        self.plans_computed += 1
        self.last_report = r
        return self._choice(entry, entry.index[state])

    def _dominated(self, model: BoundsValues, entry: _Entry, state: int) -> int | None:
        """The action at ``state`` when an action leading surely to ``IMAGINED`` beats every
        other whatever the values (None: solve).  The ``skip_dominated`` setting.

        A solve would tie exactly the actions :func:`_imagined_winners` names and draw among
        them, as this does, without reading a row or sweeping.  The draw is kept as a solve's
        plan would keep it: a solve at any other state makes a new plan whose choices are all
        drawn afresh, so the draw holds until this draws at another state, until a replan,
        or until the model changes this state; at the same state in between, it is taken
        again.  The episodes still differ from a solve's: the draws fall at other moments,
        and the plan's other states keep their earlier choices (docs/performance.md)."""
        learned = cast(LearnedModel, model)
        version = learned.version
        if entry.drawn_version != version:
            changed = self._forget_winners(learned, entry)
            if entry.drawn is not None and (changed is None or entry.drawn[0] in changed):
                entry.drawn = None
            entry.drawn_version = version
        drawn = entry.drawn
        if drawn is not None and drawn[0] == state:
            self.plans_reused += 1
            return drawn[1]
        winners = entry.winners
        tied = winners.get(state, _UNSEEN)
        if tied is _UNSEEN:
            tied = winners[state] = _imagined_winners(learned, state, entry.winner_bound)
        if tied is None:
            return None
        if len(tied) == 1:
            action = tied[0]
        else:
            hint = entry.preferred.get(state)
            action = hint if hint in tied else tied[int(self.rng.random() * len(tied))]
        entry.drawn = (state, action)
        entry.last[state] = action
        self.plans_skipped += 1
        self.last_report = PlanReport(1, 0, 0.0, True, cached=False)
        return action

    @staticmethod
    def _forget_winners(model: LearnedModel, entry: _Entry) -> Sequence[int] | None:
        """Drop the kept :func:`_imagined_winners` of the states the model changed (all of
        them without a change log, or when the value bound moved); return the states the
        log names (None: any may have changed)."""
        bound = cast(BoundsValues, model).value_bound()
        log = cast(HasChangeLog, model) if entry.logged else None
        changed = None
        if log is not None and entry.winner_mark is not None:
            changed = log.changed_since(entry.winner_mark)
        if changed is None or bound != entry.winner_bound:
            entry.winners = {}
        else:
            pop = entry.winners.pop
            for x in changed:
                pop(x, None)
        entry.winner_bound = bound
        entry.winner_mark = None if log is None else log.change_mark()
        return changed

    def _plan_alone(
        self, model: LearnedModel, entry: _Entry, state: int, rewards: list[float]
    ) -> int:
        """Plan, under a new version, at a state every action of which surely leads to
        ``IMAGINED`` alone (R-MAX's unknown pairs): the one-state plan ``_compute`` would make
        (Q = the reward, the state's value their maximum, the same draw among ties), without
        reading rows or sweeping."""
        self._catch_up(model, entry)
        flat = entry.flat
        slot = flat.slot(state)
        values = entry.values
        if len(values) < len(flat):
            values.extend([0.0] * (len(flat) - len(values)))
        values[slot] = max(rewards)
        entry.version = model.version
        entry.roots = [state]
        entry.index = {state: 0}
        entry.states = [state]
        entry.policy = {}
        entry.qs = rewards
        entry.actions = list(model.actions(state))
        entry.bounds = [(0, len(rewards))]
        entry.fixed = True  # Q = reward, nothing reachable: a further sweep moves nothing
        entry.hit_report = PlanReport(1, 0, 0.0, True, cached=True)
        self.plans_computed += 1
        self.last_report = PlanReport(1, 0, 0.0, True, cached=False)
        return self._choice(entry, 0)

    def _extend(self, model: LearnedModel, entry: _Entry, state: int) -> int | None:
        """Plan at ``state``, outside the cached plan, under the plan's version, when the
        plan's values are a fixed point bit for bit (``entry.fixed``): the plan for the roots
        and ``state`` then is the cached one plus the states only ``state`` reaches.

        Why it is exact: the cached plan's states are closed under successors and their rows
        are unchanged, so re-sweeping them (what solving every root again does) gives their
        values, and so their Q, bit for bit again; the sweeps stop by the largest change, to
        which they add 0.  So solving the new states alone, the old values held as constant
        columns (same entries, same order, same arithmetic), gives the same values, sweeps
        and Q.  The positions of the new states differ (appended), which no choice depends
        on; the policy is reset as a replan resets it.  None: not done here (more than
        ``SMALL_SYSTEM`` new states), solve as before.
        """
        flat, values, known = entry.flat, entry.values, entry.index
        alone = _imagined_only(model, state)
        if alone is not None:  # Q = reward, value their max: exact, as in _plan_alone
            slot = flat.slot(state)
            if len(values) < len(flat):
                values.extend([0.0] * (len(flat) - len(values)))
            best = max(alone)
            moved = abs(best - values[slot])  # the first sweep's change; the next one's is 0
            values[slot] = best
            order, sweeps, delta, converged = [slot], 1, moved, True
            if moved >= self.settings.max_delta:
                if self.settings.max_sweeps > 1:
                    sweeps, delta = 2, 0.0
                else:
                    converged = False
            q, actions, bounds_new = alone, list(model.actions(state)), [(0, len(alone))]
        else:
            order_found = flat.reachable_outside(
                flat.slot(state), self._reader(model, entry), known, SMALL_SYSTEM
            )
            if order_found is None:
                return None
            order = order_found
            if len(values) < len(flat):
                values.extend([0.0] * (len(flat) - len(values)))
            rows, python_row, ids = flat.rows, flat.python_row, flat.ids
            slots: list[int] = []
            found: list[PyRow] = []
            active: list[int] = []
            col: dict[int, int] = {}
            for i, x in enumerate(order):
                row = rows[x]
                if row is None:
                    row = python_row(x)
                if row:
                    col[x] = len(slots)
                    active.append(i)
                    slots.append(x)
                    found.append(row)
            consts: list[int] = []  # old states the new ones lead to, held constant
            bounds = entry.bounds
            local: list[PyRow] = []
            for row in found:
                pairs = []
                for a, r, entries in row:
                    kept = []
                    for y, w in entries:
                        c = col.get(y)
                        if c is None:
                            at = known.get(ids[y])
                            # an old state with pairs (its pairs in the plan: its row in
                            # ``flat`` may be unread, as ``_plan_alone`` leaves it)
                            if at is not None and bounds[at][1]:
                                c = col[y] = len(slots) + len(consts)
                                consts.append(y)
                        if c is not None:
                            kept.append((c, w))
                    pairs.append((a, r, tuple(kept)))
                local.append(tuple(pairs))
            fixed_rows: list[PyRow] = [((-1, values[y], ()),) for y in consts]
            s = self.settings
            v, sweeps, delta, converged = sweep_small(
                local + fixed_rows,
                [values[x] for x in slots] + [values[y] for y in consts],
                s.max_delta,
                s.max_sweeps,
            )
            q = q_small(local, v)
            for x, value in zip(slots, v, strict=False):
                values[x] = value
            actions = [a for row in local for a, _, _ in row]
            bounds_new = [(0, 0)] * len(order)
            at = 0
            for i, row in zip(active, local, strict=True):
                bounds_new[i] = (at, at + len(row))
                at += len(row)
        base, qbase = len(entry.states), len(entry.qs)
        ids = flat.ids
        for i, x in enumerate(order):
            sid = ids[x]
            entry.index[sid] = base + i
            entry.states.append(sid)
        entry.bounds.extend([(lo + qbase, hi + qbase) if hi else (0, 0) for lo, hi in bounds_new])
        entry.qs.extend(q)  # the plan's own lists (made for it, never handed out)
        entry.actions.extend(actions)
        entry.roots.append(state)
        entry.policy = {}
        entry.fixed = alone is not None or delta == 0.0
        n = len(entry.states)
        entry.hit_report = PlanReport(n, 0, delta, converged, cached=True)
        self.plans_computed += 1
        self.last_report = PlanReport(n, sweeps, delta, converged, cached=False)
        return self._choice(entry, entry.index[state])

    @staticmethod
    def _still_valid(model: LearnedModel, entry: _Entry) -> bool:
        """Whether the cached plan is the one the model's current version would give.

        A plan covers a set of states closed under the model's successors, so it is still
        exact when no state of that set changed since it was made: a model with a change
        log (:class:`~palm_framework.protocols.HasChangeLog`, as R-MAX's has) lets most
        changes elsewhere in the model skip the replan.
        """
        version = model.version
        if entry.version == version:
            return True
        if not entry.logged or entry.mark is None:
            return False
        log = cast(HasChangeLog, model)  # entry.logged: probed once per model
        changed = log.changed_since(entry.mark)
        if changed is None:
            return False
        index = entry.index
        if any(c in index for c in changed):
            return False
        entry.flat.forget_rows(changed)
        entry.version = version
        entry.mark = log.change_mark()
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
        entry = self._models.entry(model)
        sol = self._compute(model, entry, [state])
        entry.fixed = False  # the warm values moved under the cached plan
        self.last_report = sol.report
        values = np.zeros(len(sol.states))
        values[sol.active] = sol.v
        q: dict[int, dict[int, float]] = {}
        bounds = [*sol.seg_starts, len(sol.pair_action)]
        actions = sol.pair_action
        qs = sol.q
        for j, pos in enumerate(sol.active):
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

    @staticmethod
    def _probe(model: LearnedModel, entry: _Entry) -> None:
        """Ask the model once which optional capabilities it has (``isinstance`` on a runtime
        protocol costs tens of microseconds: too much for every decision)."""
        entry.logged = isinstance(model, HasChangeLog)
        entry.arrays = isinstance(model, HasOutcomeArrays)
        entry.bounded = isinstance(model, BoundsValues)

    @staticmethod
    def _catch_up(model: LearnedModel, entry: _Entry) -> None:
        """Mark the kept rows the model changed since they were read as to be read again."""
        if entry.logged is None:
            ValueIteration._probe(model, entry)
        flat = entry.flat
        if not entry.logged:
            flat.forget_rows(None)  # no log: every row is compared again
            return
        log = cast(HasChangeLog, model)  # entry.logged: probed once per model
        changed = None if entry.mark is None else log.changed_since(entry.mark)
        entry.mark = log.change_mark()
        flat.forget_rows(changed)

    @staticmethod
    def _reader(model: LearnedModel, entry: _Entry) -> Callable[[list[int]], None]:
        """What reads the rows of stale slots from the model into ``entry.flat``."""
        flat = entry.flat
        ids = flat.ids
        if entry.arrays:
            hands = cast(HasOutcomeArrays, model)  # entry.arrays: probed once per model
            gamma_of = float(model.gamma)
            actions_at, outcomes_at = model.actions, model.outcomes

            def read_arrays(slots: list[int]) -> None:
                if len(slots) > SMALL_READ:
                    flat.install(slots, hands.outcome_arrays([ids[i] for i in slots]))
                    return
                rows = []  # a few rows: numpy would cost more than they do
                for i in slots:
                    s = ids[i]
                    rows.append([(a, outcomes_at(s, a)) for a in actions_at(s)])
                flat.install_outcomes(slots, rows, gamma_of)

            return read_arrays
        gamma = float(model.gamma)
        actions_of, outcomes_of, is_terminal = model.actions, model.outcomes, model.is_terminal
        read = flat.read

        def read_outcomes(slots: list[int]) -> None:
            fresh = flat.fresh
            changed: list[int] = []
            acts_of: list[tuple[int, ...]] = []
            outs_of: list[tuple[Any, ...]] = []
            for slot in slots:
                s = ids[slot]
                acts = () if is_terminal(s) else tuple(actions_of(s))
                outs = tuple([outcomes_of(s, a) for a in acts])
                old = read.get(slot)
                if old is not None and old[0] == acts and old[1] == outs:
                    fresh[slot] = 1  # unchanged (tuples compare by identity first)
                    continue
                # Lists may be mutated later: keep copies, so the comparison stays exact.
                if not all(type(o) is tuple for o in outs):
                    outs = tuple(tuple(o) for o in outs)
                read[slot] = (acts, outs)
                changed.append(slot)
                acts_of.append(acts)
                outs_of.append(outs)
            if changed:
                flat.install(changed, arrays_from_outcomes(acts_of, outs_of, gamma))

        return read_outcomes

    def _compute(self, model: LearnedModel, entry: _Entry, roots: list[int]) -> _Solution:
        """Bring the kept rows up to date on the states reachable from ``roots`` and sweep."""
        self._catch_up(model, entry)
        flat = entry.flat
        order = flat.reachable([flat.slot(r) for r in roots], self._reader(model, entry))
        values = entry.values
        if len(values) < len(flat):
            values.extend([0.0] * (len(flat) - len(values)))
        s = self.settings
        ids = flat.ids
        states = [ids[i] for i in order]
        if len(order) <= SMALL_SYSTEM:
            active, slots, rows = flat.small_system(order)
            v, sweeps, delta, converged = sweep_small(
                rows, [values[x] for x in slots], s.max_delta, s.max_sweeps
            )
            q = q_small(rows, v)
            pair_action = [a for pairs in rows for a, _, _ in pairs]
            starts, at = [], 0
            for pairs in rows:
                starts.append(at)
                at += len(pairs)
        else:
            matrix, active_arr, slots_arr, actions_arr = flat.system(order)
            result = sweep(
                matrix, np.array([values[x] for x in slots_arr.tolist()]), s.max_delta, s.max_sweeps
            )
            v = result.v.tolist()
            sweeps, delta, converged = result.sweeps, result.max_delta, result.converged
            q = matrix.q(result.v).tolist()
            active, slots = active_arr.tolist(), slots_arr.tolist()
            pair_action, starts = actions_arr.tolist(), matrix.starts.tolist()
        for x, value in zip(slots, v, strict=True):
            values[x] = value
        report = PlanReport(len(order), sweeps, delta, converged, cached=False)
        return _Solution(states, active, pair_action, starts, q, v, report)


def _imagined_only(model: LearnedModel, state: int) -> list[float] | None:
    """The reward of each action of ``state`` when every one surely leads to ``IMAGINED``
    (each action unknown to R-MAX), else None: then nothing is reachable and Q is the
    reward, so a plan needs no sweep."""
    rewards = []
    outcomes = model.outcomes
    last: object = None  # the last outcome list found to qualify (R-MAX shares one)
    reward = 0.0
    for action in model.actions(state):
        outs = outcomes(state, action)
        if outs is not last:
            if len(outs) != 1:
                return None
            p, nxt, r, _ = outs[0]
            if nxt != IMAGINED or p != 1.0:
                return None
            last, reward = outs, float(r)
        rewards.append(reward)
    return rewards


#: ``_Entry.winners`` has no answer for this state yet
_UNSEEN: Any = object()


def _imagined_winners(model: LearnedModel, state: int, bound: float) -> tuple[int, ...] | None:
    """The actions of ``state`` a solve would tie as best whatever the values, if those are
    actions that surely lead to ``IMAGINED`` (R-MAX's unknown pairs), else None.

    Such an action's Q is its reward (nothing follows the imagined state); any other's is at
    most ``r + bound * sum(P gamma**k)`` over its real successors, where ``bound`` (the
    model's :class:`~palm_framework.protocols.BoundsValues`) caps every value a sweep can
    give.  Where every such cap is below the best imagined reward by more than the tie
    tolerance (and a margin for rounding), the best are the imagined actions within
    ``TIE_TOLERANCE`` of that reward, in action order, as ``_choice`` would tie them."""
    gamma = model.gamma
    imagined: list[tuple[int, float]] = []
    others = -math.inf  # the largest cap of an action that may reach a real state
    outcomes = model.outcomes
    for action in model.actions(state):
        outs = outcomes(state, action)
        if len(outs) == 1 and outs[0][1] == IMAGINED and outs[0][0] == 1.0:
            imagined.append((action, 0.0 + outs[0][2]))  # the kernel's q: W v (0) + r
            continue
        cap = 0.0
        for p, nxt, r, k in outs:
            cap += p * r if nxt == IMAGINED else p * (r + gamma**k * bound)
        others = max(others, cap)
    if not imagined:
        return None
    best = max(q for _, q in imagined)
    if others >= best - TIE_TOLERANCE - 1e-9 * max(1.0, abs(bound)):
        return None
    return tuple(a for a, q in imagined if q >= best - TIE_TOLERANCE)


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
