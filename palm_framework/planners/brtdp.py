"""Bounded RTDP (McMahan, Likhachev & Gordon 2005) on a learned SMDP.

Each state carries an upper bound ``U >= V*`` and a lower bound ``L <= V*``; terminal,
action-less and imagined states are worth exactly 0.  A trial starts at the decision state,
backs up both bounds there, takes the action greedy by ``U`` and moves to a successor drawn
with weight ``P(s', k) gamma**k (U(s') - L(s'))``; it ends where that weighted gap has fallen
below the start's gap over ``tau``, or after ``trial_depth`` steps, and then backs up both
bounds in reverse along its path.  Trials run until the start's gap is below ``epsilon`` or
``max_trials`` were run; the decision is greedy by the lower bound (whose greedy policy is
worth at least ``L``, so it is ``epsilon``-optimal once converged) or by the upper one (then
trials go on until that action's own gap is closed, which makes it ``epsilon``-optimal too).

**Initial bounds.**  Rewards are at most ``a`` on transitions between live states and at most
``b`` on a transition into an absorbing state, and each transition lasts ``k >= 1`` steps, so
every return is at most ``max(a+ / (1 - gamma), b+)`` (``x+ = max(x, 0)``), and likewise at
least ``min(a- / (1 - gamma), b-)``.  With ``initial_bounds="reachable"`` ``a`` and ``b`` are
read off the states reachable from those planned at (one pass per model version); for a PALM
subtask, whose step pseudo-reward is 0, that gives the goal and failure pseudo-rewards
themselves.  ``"reward_bounds"`` touches no state and uses ``model.reward_bounds()`` for both
``a`` and ``b`` (``+-vmax / (1 - gamma)``: far looser, so far more trials).  Either constant
``C`` satisfies ``C >= T C`` for the Bellman operator ``T``, and every backup keeps
``U >= T U`` and ``L <= T L``; such bounds are valid, because ``U >= T U`` gives
``U >= T^n U -> V*``.

**Keeping bounds when the model changes.**  Resetting only the states whose outcomes changed
is not safe: a predecessor's bound was computed from the old values and may now be wrong.
What is checked instead is the property that makes bounds valid: after a version change,
every remembered state whose actions or outcomes changed is tested for ``U >= T U`` and
``L <= T L`` under the new model; a state that fails has that bound reset to the constant,
which can break the property at its predecessors, so they are tested in turn.  States whose
rows are unchanged and whose successors kept their bounds still satisfy it.  Then every
bound is clamped to the new constants (a minimum of valid upper bounds is valid), unless the
constants loosened, in which case all bounds restart from them.  When an R-MAX pair becomes
known its optimistic value usually drops, so the upper bounds mostly survive and the lower
bounds are reset only where they relied on the old optimism.

**What is cached.**  Bounds, rows and predecessor links per model, and the decision of every
state whose trials converged, until the version changes: within a version ``V*`` stays put,
so a decision proven ``epsilon``-optimal stays so, and deciding there again is a lookup.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from palm_framework.hookspecs import hookimpl
from palm_framework.planners.model_cache import ModelCache
from palm_framework.protocols import IMAGINED, HasChangeLog, LearnedModel, Outcome
from palm_framework.util.draws import BufferedDraws
from palm_framework.util.ties import TIE_TOLERANCE

#: A bound violating ``U >= T U`` by less than this (relative to the bounds' scale) is kept;
#: the error this allows is at most that over ``1 - gamma``.
REPAIR_TOLERANCE = 1e-10


class BRTDPSettings(BaseModel):
    """When trials stop, and which bound the decision follows."""

    model_config = ConfigDict(extra="forbid", strict=True)

    epsilon: float = Field(
        1e-3,
        gt=0.0,
        allow_inf_nan=False,
        description=(
            "Stop the trials when the decision is this close to optimal: U - L at the state "
            "(act_on lower), or Q_U - Q_L of the U-greedy action (upper)."
        ),
    )
    tau: float = Field(
        10.0,
        gt=1.0,
        allow_inf_nan=False,
        description="A trial ends where the successors' weighted gap is below the start's / tau.",
    )
    trial_depth: int = Field(200, ge=1, description="Steps of a trial at most.")
    max_trials: int = Field(
        10_000, ge=1, description="Trials per decision at most, even if the gap is not closed."
    )
    act_on: Literal["lower", "upper"] = Field(
        "lower",
        description="Act greedily by the lower bound (epsilon-optimal) or the upper (optimistic).",
    )
    initial_bounds: Literal["reachable", "reward_bounds"] = Field(
        "reachable",
        description=(
            "Initial bounds from the rewards of the reachable transitions (tight, one pass per "
            "model version) or from model.reward_bounds() over 1 - gamma (no pass, loose)."
        ),
    )


@dataclass(frozen=True, slots=True)
class BoundsReport:
    """What the last ``plan``/``bounds`` did, for diagnostics and tests."""

    trials: int
    lower: float
    upper: float
    converged: bool
    states: int  # states with a row (whose outcomes were read)
    cached: bool = False  # the decision of an earlier converged plan at this state


class _Row:
    """A live state's actions with, per action, its expected reward and merged successors.

    ``succ`` of an action lists ``(sum of P gamma**k, next state)`` per real successor; the
    imagined state contributes only its reward.  ``order`` is a seeded shuffle of the action
    positions, so ties in a trial's greedy choice fall randomly.
    """

    __slots__ = ("actions", "order", "outcomes", "rewards", "succ")

    def __init__(
        self,
        actions: tuple[int, ...],
        outcomes: tuple[Sequence[Outcome], ...],
        gamma: float,
        order: list[int],
    ) -> None:
        self.actions = actions
        self.outcomes = tuple(o if type(o) is tuple else tuple(o) for o in outcomes)
        self.rewards: list[float] = []
        self.succ: list[list[tuple[float, int]]] = []
        for outs in self.outcomes:
            if not outs:
                raise ValueError("an action has no outcomes")
            r_bar = 0.0
            merged: dict[int, float] = {}
            for o in outs:
                if len(o) != 4:
                    raise ValueError("an outcome is (probability, next_state, reward, k)")
                p, nxt = float(o[0]), int(o[1])
                r_bar += p * float(o[2])
                if nxt >= 0:
                    merged[nxt] = merged.get(nxt, 0.0) + p * gamma ** int(o[3])
                elif nxt != IMAGINED:
                    raise ValueError(
                        f"outcome {o!r} names next state {nxt}; ids are >= 0 or IMAGINED"
                    )
            self.rewards.append(r_bar)
            self.succ.append([(w, y) for y, w in merged.items()])
        self.order = order

    def successors(self) -> set[int]:
        return {y for succ in self.succ for _, y in succ}


class _Entry:
    """One model's bounds, rows and predecessor links, and the version they are valid for."""

    __slots__ = (
        "decisions",
        "gamma",
        "high_abs",
        "high_live",
        "lo",
        "lo0",
        "low_abs",
        "low_live",
        "mark",
        "preds",
        "ref",
        "rows",
        "scanned",
        "up",
        "up0",
        "version",
    )

    def __init__(self) -> None:
        self.forget_all()

    def forget_all(self) -> None:
        """Back to a first sight of the model."""
        self.version: int | None = None
        #: the model's change mark when its rows were last brought up to date (HasChangeLog)
        self.mark: Any = None
        self.gamma = 1.0
        #: state -> its row, or False for an absorbing state (bounds 0)
        self.rows: dict[int, _Row | bool] = {IMAGINED: False}
        #: bounds that differ from the constants up0 / lo0
        self.up: dict[int, float] = {IMAGINED: 0.0}
        self.lo: dict[int, float] = {IMAGINED: 0.0}
        self.up0 = math.inf
        self.lo0 = -math.inf
        self.preds: dict[int, set[int]] = {}
        # initial_bounds="reachable": what was scanned this version and its reward extremes
        self.scanned: set[int] = set()
        self.high_live = self.high_abs = -math.inf
        self.low_live = self.low_abs = math.inf
        #: converged decisions of this version (see BRTDP.plan)
        self.decisions: dict[int, int] = {}

    def restart_values(self) -> None:
        """Every bound back to the constants (absorbing states stay at 0)."""
        zeros = [s for s, row in self.rows.items() if row is False]
        self.up = dict.fromkeys(zeros, 0.0)
        self.lo = dict.fromkeys(zeros, 0.0)


class BRTDP:
    """Bounded RTDP with bounds kept per model; see the module docstring."""

    Settings = BRTDPSettings

    def __init__(self, settings: BRTDPSettings, rng: np.random.Generator) -> None:
        self.settings = settings
        self.rng = rng
        self.last_report: BoundsReport | None = None
        self.trials = 0
        self._models: ModelCache[_Entry] = ModelCache(_Entry)
        self._draws = BufferedDraws(rng)

    # ------------------------------------------------------------------ public

    def plan(self, model: LearnedModel, state: int) -> int:
        """The action greedy by the chosen bound at ``state``, after closing its gap.

        A decision made with the gap closed is kept until the model's version changes (see
        the module docstring), so deciding there again is a dictionary lookup.
        """
        entry = self._models.get(model)
        if entry is not None and entry.version == model.version:
            action = entry.decisions.get(state)
            if action is not None:
                low, up = entry.lo[state], entry.up[state]
                self.last_report = BoundsReport(0, low, up, True, len(entry.rows) - 1, True)
                return action
        actions = self._check_root(model, state)
        if len(actions) == 1:  # nothing to choose: no trials
            self.last_report = None
            return int(actions[0])
        entry, row, greedy_up = self._solve(model, state)
        if self.settings.act_on == "upper":
            action = row.actions[greedy_up]  # the action whose own gap the trials closed
        else:
            lo, lo0 = entry.lo, entry.lo0
            qs = [
                r + sum(w * lo.get(y, lo0) for w, y in succ)
                for r, succ in zip(row.rewards, row.succ, strict=True)
            ]
            best = max(qs)
            tied = [i for i, q in enumerate(qs) if q >= best - TIE_TOLERANCE]
            pick = tied[0] if len(tied) == 1 else tied[int(self._draws.draw() * len(tied))]
            action = row.actions[pick]
        if self.last_report is not None and self.last_report.converged:
            entry.decisions[state] = action
        return action

    def bounds(self, model: LearnedModel, state: int) -> tuple[float, float]:
        """``(L, U)`` at ``state`` after running trials there as ``plan`` would."""
        self._check_root(model, state)
        entry, _, _ = self._solve(model, state)
        return entry.lo[state], entry.up[state]

    def known_bounds(self, model: LearnedModel) -> dict[int, tuple[float, float]]:
        """``(L, U)`` of every state this planner holds bounds for under ``model``."""
        entry = self._models.get(model)
        if entry is None:
            return {}
        states = (set(entry.up) | set(entry.lo) | set(entry.rows)) - {IMAGINED}
        return {s: (entry.lo.get(s, entry.lo0), entry.up.get(s, entry.up0)) for s in states}

    # ------------------------------------------------------------------ solving

    @staticmethod
    def _check_root(model: LearnedModel, state: int) -> Sequence[int]:
        if model.is_terminal(state):
            raise ValueError(f"state {state} is terminal: there is nothing to plan there")
        actions = model.actions(state)
        if not actions:
            raise ValueError(f"state {state} has no applicable actions: cannot plan there")
        return actions

    def _solve(self, model: LearnedModel, state: int) -> tuple[_Entry, _Row, int]:
        """Bring the entry to the model's version, then run trials from ``state``.

        Returns the entry, the state's row and its U-greedy action (a row position).
        Trials stop when the decision is ``epsilon``-optimal: with ``act_on="lower"`` when
        ``U - L`` at the state is below ``epsilon`` (the L-greedy action is worth at least
        ``L``); with ``"upper"`` when the U-greedy action's own ``Q_U - Q_L`` is (a closed gap
        at the state says nothing of an action whose optimism was never checked).
        """
        entry = self._models.entry(model)
        if entry.version != model.version:
            self._new_version(entry, model, state)
        elif self.settings.initial_bounds == "reachable" and state not in entry.scanned:
            self._extend_scan(entry, model, [state])
        row = entry.rows.get(state)
        if not isinstance(row, _Row):
            row = self._build(entry, model, state)
            assert isinstance(row, _Row)  # _check_root saw actions
        eps = self.settings.epsilon
        by_upper = self.settings.act_on == "upper"
        up, lo = entry.up, entry.lo
        trials, cap = 0, self.settings.max_trials
        greedy = self._backup(entry, state, row)
        while True:
            if by_upper:
                q_lo = row.rewards[greedy] + sum(
                    w * lo.get(y, entry.lo0) for w, y in row.succ[greedy]
                )
                done = up[state] - q_lo < eps
            else:
                done = up[state] - lo[state] < eps
            if done or trials >= cap:
                break
            self._trial(entry, model, state)
            trials += 1
            greedy = self._backup(entry, state, row)
        self.trials += trials
        self.last_report = BoundsReport(trials, lo[state], up[state], done, len(entry.rows) - 1)
        return entry, row, greedy

    def _backup(self, entry: _Entry, state: int, row: _Row) -> int:
        """Set both bounds of ``state`` to their Bellman backups; return the U-greedy action."""
        up, lo, up0, lo0 = entry.up, entry.lo, entry.up0, entry.lo0
        best_u = best_l = -math.inf
        best = 0
        rewards, succs = row.rewards, row.succ
        for i in row.order:
            qu = ql = rewards[i]
            for w, y in succs[i]:
                qu += w * up.get(y, up0)
                ql += w * lo.get(y, lo0)
            if qu > best_u:
                best_u, best = qu, i
            if ql > best_l:
                best_l = ql
        up[state] = best_u
        lo[state] = best_l
        return best

    def _trial(self, entry: _Entry, model: LearnedModel, start: int) -> None:
        """One trial from ``start``: down greedily by U, sampling by gap; back up in reverse."""
        rows, up, lo, up0, lo0 = entry.rows, entry.up, entry.lo, entry.up0, entry.lo0
        tau = self.settings.tau
        path: list[tuple[int, _Row]] = []
        s = start
        stop = 0.0
        for step in range(self.settings.trial_depth):
            row = rows.get(s)
            if row is None:
                row = self._build(entry, model, s)
            if not isinstance(row, _Row):  # False: an absorbing state
                break
            path.append((s, row))
            i = self._backup(entry, s, row)
            if step == 0:
                stop = (up[start] - lo[start]) / tau
            succ = row.succ[i]
            total = 0.0
            gaps = []
            for w, y in succ:
                g = w * (up.get(y, up0) - lo.get(y, lo0))
                total += g
                gaps.append(g)
            if total <= stop or total <= 0.0:
                break
            u = self._draws.draw() * total
            nxt = succ[-1][1]
            for g, (_, y) in zip(gaps, succ, strict=True):
                u -= g
                if u < 0.0:
                    nxt = y
                    break
            s = nxt
        for s, row in reversed(path):
            self._backup(entry, s, row)

    # ------------------------------------------------------------------ rows and versions

    def _read(self, model: LearnedModel, state: int) -> tuple[tuple[int, ...], tuple[Any, ...]]:
        """The model's actions of ``state`` (none if terminal) and their outcomes."""
        acts = () if model.is_terminal(state) else tuple(model.actions(state))
        return acts, tuple([model.outcomes(state, a) for a in acts])

    def _build(self, entry: _Entry, model: LearnedModel, state: int) -> _Row | bool:
        """Read ``state`` from the model into a row (False if absorbing) and link its successors."""
        acts, outs = self._read(model, state)
        return self._install(entry, model, state, acts, outs)

    def _install(
        self,
        entry: _Entry,
        model: LearnedModel,
        state: int,
        acts: tuple[int, ...],
        outs: tuple[Any, ...],
    ) -> _Row | bool:
        if not acts:
            entry.rows[state] = False
            entry.up[state] = entry.lo[state] = 0.0
            return False
        row = _Row(acts, outs, entry.gamma, self._draws.shuffled(len(acts)))
        entry.rows[state] = row
        rows, up, lo, preds = entry.rows, entry.up, entry.lo, entry.preds
        for y in row.successors():
            preds.setdefault(y, set()).add(state)
            if y not in rows and (model.is_terminal(y) or not model.actions(y)):
                rows[y] = False  # absorbing successors are known to be worth 0 right away
                up[y] = lo[y] = 0.0
        return row

    def _new_version(self, entry: _Entry, model: LearnedModel, root: int) -> None:
        """Re-read every remembered state; keep the bounds that are still valid (see above)."""
        gamma = float(model.gamma)
        if gamma != entry.gamma and entry.version is not None:  # nothing carries over
            entry.forget_all()
        entry.gamma = gamma
        entry.version = model.version
        entry.decisions = {}
        # A model with a change log says which states to read again: every other row is as
        # it was, so it would compare equal below (the same rows in the same order, so the
        # same shuffles drawn).  Without one, or when its log restarted, every row is read.
        stale: set[int] | None = None
        if isinstance(model, HasChangeLog):
            if entry.mark is not None:
                logged = model.changed_since(entry.mark)
                stale = None if logged is None else set(logged)
            entry.mark = model.change_mark()
        changed: list[int] = []
        for s, old in list(entry.rows.items()):
            if s == IMAGINED or (stale is not None and s not in stale):
                continue
            acts, outs = self._read(model, s)
            if old is False:
                if not acts:
                    continue
                entry.up.pop(s, None)  # it was worth exactly 0; now it has actions
                entry.lo.pop(s, None)
                changed.extend(entry.preds.get(s, ()))
            elif isinstance(old, _Row) and old.actions == acts and old.outcomes == outs:
                continue
            if not acts:
                changed.extend(entry.preds.get(s, ()))  # now absorbing: worth 0
            changed.append(s)
            self._install(entry, model, s, acts, outs)
        up0, lo0 = self._constants(entry, model, root)
        if up0 > entry.up0 or lo0 < entry.lo0:
            entry.restart_values()
        else:
            self._repair(entry, changed)
            entry.up = {s: min(u, up0) for s, u in entry.up.items()}
            entry.lo = {s: max(v, lo0) for s, v in entry.lo.items()}
        entry.up0, entry.lo0 = up0, lo0

    def _repair(self, entry: _Entry, work: list[int]) -> None:
        """Reset bounds that lost ``U >= T U`` / ``L <= T L``, and test their predecessors."""
        up, lo, up0, lo0, rows, preds = (
            entry.up,
            entry.lo,
            entry.up0,
            entry.lo0,
            entry.rows,
            entry.preds,
        )
        tol = REPAIR_TOLERANCE * (1.0 + max(abs(up0), abs(lo0)))
        while work:
            s = work.pop()
            row = rows.get(s)
            if not isinstance(row, _Row) or (s not in up and s not in lo):
                continue  # absorbing, or already at the constants (which pass)
            best_u = best_l = -math.inf
            for r, succ in zip(row.rewards, row.succ, strict=True):
                qu = ql = r
                for w, y in succ:
                    qu += w * up.get(y, up0)
                    ql += w * lo.get(y, lo0)
                best_u = max(best_u, qu)
                best_l = max(best_l, ql)
            broken = False
            if s in up and best_u > up[s] + tol:
                del up[s]
                broken = True
            if s in lo and best_l < lo[s] - tol:
                del lo[s]
                broken = True
            if broken:
                work.extend(preds.get(s, ()))

    def _constants(self, entry: _Entry, model: LearnedModel, root: int) -> tuple[float, float]:
        """The constant bounds for this version (scanning the reachable states if so set)."""
        if self.settings.initial_bounds == "reward_bounds":
            low, high = (float(x) for x in model.reward_bounds())
            return self._combine(entry.gamma, high, high, low, low)
        entry.scanned = set()
        entry.high_live = entry.high_abs = -math.inf
        entry.low_live = entry.low_abs = math.inf
        seeds = [root, *(s for s, row in entry.rows.items() if isinstance(row, _Row))]
        return self._scan(entry, model, seeds)

    def _extend_scan(self, entry: _Entry, model: LearnedModel, seeds: list[int]) -> None:
        """A new decision state under the same version: widen the constants if it needs."""
        up0, lo0 = self._scan(entry, model, seeds)
        if up0 > entry.up0 or lo0 < entry.lo0:
            entry.up0, entry.lo0 = up0, lo0
            entry.restart_values()

    def _scan(self, entry: _Entry, model: LearnedModel, seeds: list[int]) -> tuple[float, float]:
        """Reward extremes on live and absorbing transitions of everything reachable."""
        rows, scanned = entry.rows, entry.scanned
        todo = [s for s in seeds if s not in scanned]
        scanned.update(todo)
        while todo:
            s = todo.pop()
            row = rows.get(s)
            if row is None:
                row = self._build(entry, model, s)
            if not isinstance(row, _Row):
                continue
            for outs in row.outcomes:
                for o in outs:
                    nxt, reward = int(o[1]), float(o[2])
                    if nxt not in rows and (model.is_terminal(nxt) or not model.actions(nxt)):
                        rows[nxt] = False  # (a successor first met in an earlier version)
                        entry.up[nxt] = entry.lo[nxt] = 0.0
                    if rows.get(nxt) is False:
                        entry.high_abs = max(entry.high_abs, reward)
                        entry.low_abs = min(entry.low_abs, reward)
                    else:
                        entry.high_live = max(entry.high_live, reward)
                        entry.low_live = min(entry.low_live, reward)
                        if nxt not in scanned:
                            scanned.add(nxt)
                            todo.append(nxt)
        return self._combine(
            entry.gamma, entry.high_live, entry.high_abs, entry.low_live, entry.low_abs
        )

    @staticmethod
    def _combine(
        gamma: float, high_live: float, high_abs: float, low_live: float, low_abs: float
    ) -> tuple[float, float]:
        """``max(a+ / (1 - gamma), b+)`` and ``min(a- / (1 - gamma), b-)``; see the docstring."""

        def forever(x: float) -> float:  # x + gamma x + gamma^2 x + ...
            if x == 0.0:
                return 0.0
            return x / (1.0 - gamma) if gamma < 1.0 else math.copysign(math.inf, x)

        up0 = max(forever(max(high_live, 0.0)), high_abs, 0.0)
        lo0 = min(forever(min(low_live, 0.0)), low_abs, 0.0)
        if not (math.isfinite(up0) and math.isfinite(lo0)):
            raise ValueError(
                "no finite value bounds: with gamma = 1 rewards between live states must be 0"
            )
        return up0, lo0


@hookimpl
def register_planners(register: Callable[[str, Any], None]) -> None:
    """Offer bounded RTDP as the planner ``brtdp``."""
    register("brtdp", BRTDP)
