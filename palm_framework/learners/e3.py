"""E3 (Kearns & Singh 2002), "explicit explore or exploit", for one subtask's SMDP model.

A state is known once every action applicable in it was tried ``m`` times; a pair's estimate
(its empirical distribution over ``(s', k)`` with mean rewards) is frozen at ``m`` tries.

The planner only ever sees the model, so E3's three behaviours are written into the model
it exposes, state by state:

* an unknown state offers each action as one imagined step whose reward is
  ``(m - tries) / m``: the greedy choice is the least-tried action (balanced wandering,
  ties broken by the planner);
* a known state whose exploitation value is high enough (see ``exploit_threshold``) shows
  the *exploitation MDP*: the learned outcomes, with unknown states absorbing and worth 0;
* any other known state from which an unknown state can be reached shows the *exploration
  MDP*: no reward but 1 for reaching an unknown state, so its value is the expected
  ``gamma**T`` of the primitive steps ``T`` it takes to get there.

The decision is made per known state, so two neighbouring known states may choose
differently.  Where an outcome crosses from a state of one choice to a state of the other,
it is shown as a step into the imagined state carrying the crossing's reward plus
``gamma**k`` times the successor's value in the MDP of the state it leaves.  Within each
choice the planner therefore sees a true sub-MDP, and at every state its greedy action and
value are exactly those of the MDP that state chose.  (Kearns & Singh commit to a choice
for T steps; a model cannot know the time, so here the choice is re-made at each state.)

The exploitation, optimistic and exploration values come from this module's own value
iteration over the known states; they are solved again only when the set of known states
or the space changes, and read by :meth:`E3.values`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from enum import Enum
from typing import Any, Literal, NamedTuple

import numpy as np
from pydantic import BaseModel, Field

from palm_framework.abstract_space import AbstractSpace, Ending
from palm_framework.hookspecs import hookimpl
from palm_framework.learners.counts import CountsData, Pair, Tally, counts_data, read_counts
from palm_framework.protocols import (
    IMAGINED,
    LearnerContext,
    Outcome,
    OutcomeArrays,
    PseudoRewards,
    flatten_outcomes,
)

#: The counts format this learner exports and loads (see palm_framework.learners.counts).
COUNTS_FORMAT = "e3-counts/1"

#: The error in the values of this module's value iteration over the known states.
SOLVE_TOLERANCE = 1e-10
#: ... or after this many sweeps (only an undiscounted model can need them).
SOLVE_MAX_SWEEPS = 10_000
#: The change log is started afresh (older marks then answer "everything") at this length.
CHANGE_LOG_LIMIT = 10_000
#: Values this close count as equal when comparing with the exploitation threshold.
COMPARE_TOLERANCE = 1e-9


class E3Settings(BaseModel, extra="forbid"):
    """When a state is known, what an unknown state is worth, and when to exploit."""

    m: int = Field(5, ge=1, description="Tries of every action of a state before it is known.")
    exploit_threshold: float = Field(
        0.01,
        description=(
            "When a known state exploits rather than explores; its units are threshold_units."
        ),
    )
    threshold_units: Literal["gap", "goal_fraction", "absolute"] = Field(
        "gap",
        description=(
            "gap: exploit when the exploitation value is at most exploit_threshold below the "
            "optimistic value (unknown states worth vmax), an upper bound on the optimum; "
            "goal_fraction: exploit when it is at least exploit_threshold times the goal "
            "pseudo-reward; absolute: when it is at least exploit_threshold."
        ),
    )
    vmax: float | None = Field(
        None,
        description=(
            "What an unknown state is worth to the optimistic value of the gap test; "
            "None means the goal pseudo-reward."
        ),
    )


class Choice(Enum):
    """What a state shows the planner."""

    WANDER = "wander"  # unknown: balanced wandering
    EXPLOIT = "exploit"
    EXPLORE = "explore"
    END = "end"  # terminal: no actions


class StateValues(NamedTuple):
    """A known state's values in the three MDPs E3 solves (0 where not known)."""

    exploit: float
    optimistic: float
    explore: float


#: columns of the solved value table
_EXPLOIT, _OPTIMISTIC, _EXPLORE = range(3)


class _Solution:
    """The known states, their values and choices, and the outcomes they show."""

    __slots__ = ("choice", "high", "low", "position", "shown", "values")

    def __init__(self) -> None:
        self.position: dict[int, int] = {}  # known running state -> row of ``values``
        self.values = np.zeros((0, 3))
        self.choice: dict[int, Choice] = {}
        self.shown: dict[Pair, tuple[Outcome, ...]] = {}
        self.low = math.inf
        self.high = -math.inf


class E3Model:
    """The :class:`~palm_framework.protocols.LearnedModel` an :class:`E3` learner exposes.

    ``version`` counts the tries that changed a shown outcome (every counted try of an
    unknown state changes its wandering rewards), plus the space's version; the solved
    part of the model only changes with those, so a plan cached per version stays right.
    """

    __slots__ = ("__weakref__", "_learner", "gamma")

    def __init__(self, learner: E3, gamma: float) -> None:
        self._learner = learner
        self.gamma = gamma

    @property
    def version(self) -> int:
        return self._learner._changes + self._learner.space.version

    def actions(self, state: int) -> Sequence[int]:
        return self._learner.space.applicable[state]

    def is_terminal(self, state: int) -> bool:
        return self._learner.space.is_terminal(state)

    def outcomes(self, state: int, action: int) -> Sequence[Outcome]:
        learner = self._learner
        shown = learner._solved().shown.get((state, action))
        if shown is not None:
            return shown
        return learner._wander[min(learner._tries.get((state, action), 0), learner.m)]

    def change_mark(self) -> tuple[int, int, int, int]:
        """A mark of the model as it is now, for :meth:`changed_since`
        (:class:`~palm_framework.protocols.HasChangeLog`)."""
        learner = self._learner
        learner._solved()
        return learner._log_epoch, learner._solves, len(learner.space.changed), len(learner._tried)

    def changed_since(self, mark: tuple[int, int, int, int]) -> list[int] | None:
        """The states whose shown outcomes, actions or ending changed after ``mark``, or None
        when E3 solved its known states again since (any shown outcome may have moved)."""
        learner = self._learner
        learner._solved()
        epoch, solves, spaced, tried = mark
        if epoch != learner._log_epoch or solves != learner._solves:
            return None
        return [*learner.space.changed[spaced:], *learner._tried[tried:]]

    def outcome_arrays(self, states: Sequence[int]) -> OutcomeArrays:
        """The shown outcomes of ``states`` in one go
        (:class:`~palm_framework.protocols.HasOutcomeArrays`)."""
        return flatten_outcomes(states, self._learner.space.applicable, self.outcomes, self.gamma)

    def reward_bounds(self) -> tuple[float, float]:
        """Bounds over the pseudo-rewards the subtask can give (its failure's only if it has
        one), wandering's and exploring's [0, 1], and the shown rewards."""
        learner = self._learner
        solution = learner._solved()
        r = learner.rewards
        failure = r.failure if learner.context.extra.get("has_failure", True) else 0.0
        low = min(failure, r.step, 0.0, solution.low)
        high = max(r.goal, 1.0, solution.high)
        return low, high


class E3:
    """E3 learner for one (possibly shared) subtask model; see the module docstring."""

    Settings = E3Settings

    def __init__(self, settings: E3Settings, context: LearnerContext) -> None:
        self.settings = settings
        self.context = context
        self.m = settings.m
        self.space: AbstractSpace = context.space
        self.gamma = context.gamma
        self.rewards: PseudoRewards = context.rewards
        self.vmax = context.rewards.goal if settings.vmax is None else settings.vmax
        self._tries: dict[Pair, int] = {}
        self._tally: dict[Pair, Tally] = {}
        self._known: dict[Pair, tuple[Outcome, ...]] = {}  # frozen estimates
        self._changes = 0
        #: the state of every counted try since the change log was last started
        self._tried: list[int] = []
        self._log_epoch = 0  # how many times the change log was started afresh
        self._solves = 0  # how many times the known states were solved
        self._wander = tuple(
            (Outcome(1.0, IMAGINED, (self.m - t) / self.m, 1),) for t in range(self.m + 1)
        )
        self._known_changes = 0  # pairs made known, and loads
        self._known_states: set[int] = set()
        self._solution = _Solution()
        self._solved_key: tuple[int, int] | None = None
        self._endings: list[Ending] = []  # the space's endings when last solved
        self._model = E3Model(self, context.gamma)

    @property
    def model(self) -> E3Model:
        return self._model

    # ------------------------------------------------------------------ learning

    def update(self, state: int, action: int, next_state: int, reward: float, k: int) -> bool:
        """Count one transition of a pair not yet known; return whether it was known."""
        pair = (state, action)
        if pair in self._known:
            return True
        if k < 1:
            raise ValueError(f"a transition lasts k >= 1 primitive steps, got k={k}")
        if next_state < 0:
            raise ValueError(f"next_state must be a real state id, got {next_state}")
        tally = self._tally.setdefault(pair, {})
        cell = tally.setdefault((next_state, int(k)), [0, 0.0])
        cell[0] += 1
        cell[1] += float(reward)
        n = self._tries[pair] = self._tries.get(pair, 0) + 1
        if n >= self.m:
            self._known[pair] = _estimate(tally)
            self._known_changes += 1
            if self.is_known_state(state) and not self.space.is_terminal(state):
                self._known_states.add(state)
        self._changes += 1
        self._tried.append(state)  # its wandering reward, or its estimate, moved
        if len(self._tried) >= CHANGE_LOG_LIMIT:
            self._tried = []
            self._log_epoch += 1
        return False

    def is_known(self, state: int, action: int) -> bool:
        """Whether the pair was tried ``m`` times (its estimate is final)."""
        return (state, action) in self._known

    def is_known_state(self, state: int) -> bool:
        """Whether every applicable action of ``state`` is known (terminal states are)."""
        return all((state, a) in self._known for a in self.space.applicable[state])

    def tries(self, state: int, action: int) -> int:
        """How many transitions of the pair were counted (at most ``m``)."""
        return self._tries.get((state, action), 0)

    def known_pairs(self) -> int:
        return len(self._known)

    # ------------------------------------------------------------------ inspection

    def choice(self, state: int) -> Choice:
        """What ``state`` shows the planner under the current model."""
        if self.space.is_terminal(state):
            return Choice.END
        return self._solved().choice.get(state, Choice.WANDER)

    def values(self, state: int) -> StateValues:
        """``state``'s exploitation, optimistic and exploration values (0 if not known)."""
        solution = self._solved()
        row = solution.position.get(state)
        if row is None:
            return StateValues(0.0, 0.0, 0.0)
        return StateValues(*(float(v) for v in solution.values[row]))

    # ------------------------------------------------------------------ saving

    def export_counts(self) -> CountsData:
        """Every pair's counts in JSON-able form (state and action ids of this space)."""
        return counts_data(COUNTS_FORMAT, self.m, self.vmax, self._tries, self._tally)

    def load_counts(self, data: Mapping[str, Any]) -> None:
        """Replace all counts by exported ones; pairs with ``n >= m`` (this learner's m) are
        known.  ``m`` and ``vmax`` stored in ``data`` are informational."""
        tries, tallies = read_counts(data, COUNTS_FORMAT, "E3 counts")
        self._tries, self._tally = tries, tallies
        self._known = {p: _estimate(t) for p, t in sorted(tallies.items()) if tries[p] >= self.m}
        self._changes += 1
        self._known_changes += 1
        self._log_epoch += 1  # every older mark now means "anything may have changed"
        self._solved_key = None  # rescan which states are known ...
        self._solution = _Solution()  # ... and solve again: the estimates changed

    # ------------------------------------------------------------------ solving

    def _solved(self) -> _Solution:
        """The solution for the current model, solved again if what it rests on changed:
        the known states, their actions, or whether a state ends the subtask."""
        key = (self._known_changes, self.space.version)
        if key == self._solved_key:
            return self._solution
        space = self.space
        stale = self._known_states != self._solution.position.keys()
        if self._solved_key is None or key[1] != self._solved_key[1]:
            # The space changed: a state's actions or ending may have.  States it added are
            # new, so no known pair leads to them yet.
            self._known_states = {
                s
                for s in range(space.num_states)
                if not space.is_terminal(s) and self.is_known_state(s)
            }
            endings, seen = space.endings, self._endings
            stale = (
                stale
                or self._known_states != self._solution.position.keys()
                or endings[: len(seen)] != seen
                or self._structure_changed()
            )
            self._endings = list(endings)
        self._solved_key = key
        if stale:
            self._solution = self._solve(sorted(self._known_states))
            self._solves += 1
        return self._solution

    def _structure_changed(self) -> bool:
        """Whether a known state's applicable actions differ from those last solved."""
        shown = self._solution.shown
        applicable = self.space.applicable
        count = 0
        for s in self._known_states:
            actions = applicable[s]
            count += len(actions)
            if any((s, a) not in shown for a in actions):
                return True
        return count != len(shown)

    def _solve(self, known: list[int]) -> _Solution:
        """Value-iterate the exploitation, optimistic and exploration MDPs over ``known``."""
        solution = _Solution()
        position = solution.position = {s: i for i, s in enumerate(known)}
        if not known:
            return solution
        space, gamma = self.space, self.gamma
        pair_state: list[int] = []
        o_pair: list[int] = []
        o_prob: list[float] = []
        o_reward: list[float] = []
        o_discount: list[float] = []
        o_next: list[int] = []  # row of a known successor, -1 terminal, -2 unknown
        pairs: list[Pair] = []
        for s in known:
            for a in space.applicable[s]:
                for o in self._known[(s, a)]:
                    o_pair.append(len(pairs))
                    o_prob.append(o.probability)
                    o_reward.append(o.reward)
                    o_discount.append(gamma**o.k)
                    if o.next_state in position:
                        o_next.append(position[o.next_state])
                    elif space.is_terminal(o.next_state):
                        o_next.append(-1)
                    else:
                        o_next.append(-2)
                pairs.append((s, a))
                pair_state.append(position[s])
        n_pairs = len(pairs)
        pair_of = np.asarray(o_pair)
        prob, reward = np.asarray(o_prob), np.asarray(o_reward)
        discount, nxt = np.asarray(o_discount), np.asarray(o_next)
        into_unknown = prob * discount * (nxt == -2)
        # The part of each pair's Q that does not depend on values: the reward (none when
        # exploring) and what unknown successors are worth (0 exploiting, vmax optimistic,
        # 1 exploring).
        base = np.zeros((n_pairs, 3))
        base[:, _EXPLOIT] = np.bincount(pair_of, prob * reward, n_pairs)
        base[:, _EXPLORE] = np.bincount(pair_of, into_unknown, n_pairs)
        base[:, _OPTIMISTIC] = base[:, _EXPLOIT] + self.vmax * base[:, _EXPLORE]
        inner = nxt >= 0
        in_pair, in_next = pair_of[inner], nxt[inner]
        in_weight = (prob * discount)[inner]
        starts = np.flatnonzero(np.diff(np.asarray(pair_state), prepend=-1))
        # From 0, so a deterministic task converges exactly; the stopping rule bounds the
        # error by SOLVE_TOLERANCE when discounting.
        stop = SOLVE_TOLERANCE * (1.0 - gamma) if gamma < 1.0 else SOLVE_TOLERANCE
        v = np.zeros((len(known), 3))
        for _ in range(SOLVE_MAX_SWEEPS):
            q = base.copy()
            for column in range(3):
                q[:, column] += np.bincount(in_pair, in_weight * v[in_next, column], n_pairs)
            v_new = np.maximum.reduceat(q, starts, axis=0)
            delta = float(np.max(np.abs(v_new - v)))
            v = v_new
            if delta <= stop:
                break
        # Where no unknown state can be reached, exploring is worthless and optimism is
        # exploitation: exactly, not to the solver's tolerance.
        cut_off = ~self._reaches_unknown(known, position, pairs, pair_of, nxt, prob)
        v[cut_off, _EXPLORE] = 0.0
        v[cut_off, _OPTIMISTIC] = v[cut_off, _EXPLOIT]
        solution.values = v
        choice = solution.choice
        for s in known:
            row = position[s]
            choice[s] = Choice.EXPLOIT if cut_off[row] else self._decide(v[row])
        self._show(solution, pairs)
        return solution

    @staticmethod
    def _reaches_unknown(
        known: list[int],
        position: dict[int, int],
        pairs: list[Pair],
        pair_of: np.ndarray,
        nxt: np.ndarray,
        prob: np.ndarray,
    ) -> np.ndarray:
        """Per known state, whether some policy reaches an unknown state with probability > 0."""
        predecessors: dict[int, set[int]] = {}
        frontier: list[int] = []
        reach = np.zeros(len(known), dtype=bool)
        for o_pair, o_next, o_prob in zip(
            pair_of.tolist(), nxt.tolist(), prob.tolist(), strict=True
        ):
            if o_prob <= 0.0:
                continue
            row = position[pairs[o_pair][0]]
            if o_next == -2 and not reach[row]:
                reach[row] = True
                frontier.append(row)
            elif o_next >= 0:
                predecessors.setdefault(o_next, set()).add(row)
        while frontier:
            for row in predecessors.get(frontier.pop(), ()):
                if not reach[row]:
                    reach[row] = True
                    frontier.append(row)
        return reach

    def _decide(self, values: np.ndarray) -> Choice:
        """Exploit if the exploitation value is high enough (an unknown state is reachable)."""
        exploit, optimistic, _ = (float(x) for x in values)
        threshold, units = self.settings.exploit_threshold, self.settings.threshold_units
        if units == "gap":
            bar = optimistic - threshold
        elif units == "goal_fraction":
            bar = threshold * self.rewards.goal
        else:
            bar = threshold
        return Choice.EXPLOIT if exploit >= bar - COMPARE_TOLERANCE else Choice.EXPLORE

    def _show(self, solution: _Solution, pairs: list[Pair]) -> None:
        """The outcome tuples each known pair shows under its state's choice."""
        position, values, choice = solution.position, solution.values, solution.choice
        terminal, gamma = self.space.is_terminal, self.gamma
        low, high = math.inf, -math.inf
        for s, a in pairs:
            mine = choice[s]
            column = _EXPLOIT if mine is Choice.EXPLOIT else _EXPLORE
            shown = []
            for p, s2, r, k in self._known[(s, a)]:
                r = r if mine is Choice.EXPLOIT else 0.0
                row = position.get(s2)
                if terminal(s2) or (row is not None and choice[s2] is mine):
                    shown.append(Outcome(p, s2, r, k))
                elif row is not None:  # the successor chose the other MDP: fold its value in
                    shown.append(Outcome(p, IMAGINED, r + gamma**k * float(values[row, column]), k))
                elif mine is Choice.EXPLOIT:  # an unknown successor is worth 0
                    shown.append(Outcome(p, IMAGINED, r, k))
                else:  # reaching an unknown state is what exploration is paid for
                    shown.append(Outcome(p, IMAGINED, gamma**k, k))
            solution.shown[(s, a)] = outs = tuple(shown)
            for o in outs:
                low, high = min(low, o.reward), max(high, o.reward)
        solution.low, solution.high = low, high


def _estimate(tally: Tally) -> tuple[Outcome, ...]:
    """A pair's empirical distribution over ``(s', k)`` with mean rewards."""
    total = sum(c for c, _ in tally.values())
    return tuple(
        Outcome(c / total, s2, rsum / c, k) for (s2, k), (c, rsum) in sorted(tally.items())
    )


@hookimpl
def register_learners(register: Callable[[str, Any], None]) -> None:
    """Offer E3 as the learner ``e3``."""
    register("e3", E3)
