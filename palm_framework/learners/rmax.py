"""R-MAX with multi-time (SMDP) transitions: one subtask's model learned from counts.

A pair (s, a) is unknown until it has been tried ``m`` times; until then the model promises
the optimistic ``vmax`` in one step to an absorbing imagined state, which drives exploration.
At ``m`` its empirical distribution over ``(s', k)`` with mean rewards becomes the model.

What happens to a known pair's later transitions is the ``refresh`` setting.  Classic R-MAX
freezes the estimate (``"never"``); but five samples of a stochastic outcome can be badly
off, and a frozen estimate is never corrected: on fickle Taxi a frozen model can believe that
bumping into a wall is a good way to make the passenger change its mind, and keep doing it.
The authors' code keeps counting and re-estimates after every sample (``"always"``), which
changes the model, and so invalidates any cached plan, at nearly every step of a stochastic
task.  The default ``"doubling"`` keeps counting but re-estimates only when a pair's count
reaches m, 2m, 4m, ...: estimates still converge, and replans stay logarithmic in the
samples.  An estimate that comes out unchanged (every deterministic pair) never bumps the
model's version.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal

from pydantic import BaseModel, Field

from palm_framework.abstract_space import AbstractSpace
from palm_framework.hookspecs import hookimpl
from palm_framework.learners.counts import CountsData, Pair, Tally, counts_data, read_counts
from palm_framework.protocols import (
    IMAGINED,
    LearnerContext,
    Outcome,
    OutcomeArrays,
    PseudoRewards,
    flatten_outcomes,
    pair_value_bound,
)

#: The counts format this learner exports and loads (see palm_framework.learners.counts).
COUNTS_FORMAT = "rmax-counts/1"


class RMaxSettings(BaseModel, extra="forbid"):
    """How many tries make a pair known, and how optimistic an unknown pair is."""

    m: int = Field(5, ge=1, description="Tries of a (state, action) pair before it is known.")
    vmax: float | None = Field(
        None,
        description="Reward promised by an unknown pair; None means the goal pseudo-reward.",
    )
    refresh: Literal["never", "doubling", "always"] = Field(
        "doubling",
        description=(
            "Re-estimating a known pair from its later samples: never (classic R-MAX), "
            "when its count doubles (m, 2m, 4m, ...), or after every sample (the authors' code)."
        ),
    )


#: A model's change log is started afresh (and older marks answer "everything") at this length.
CHANGE_LOG_LIMIT = 10_000


class RMaxModel:
    """The :class:`~palm_framework.protocols.LearnedModel` an :class:`RMax` learner keeps.

    ``version`` is the number of pairs made known (or loads) plus the space's version, so it
    moves exactly when an outcome list or an applicability changes.
    """

    __slots__ = (
        "__weakref__",
        "_changed",
        "_changes",
        "_known",
        "_log_epoch",
        "_max_seen",
        "_min_seen",
        "_unknown",
        "_value_bound",
        "failure_possible",
        "gamma",
        "rewards",
        "space",
        "vmax",
    )

    def __init__(
        self,
        space: AbstractSpace,
        gamma: float,
        rewards: PseudoRewards,
        vmax: float,
        failure_possible: bool = True,
    ) -> None:
        self.space = space
        #: whether the subtask has a failure, so that its pseudo-reward can be paid at all
        self.failure_possible = failure_possible
        self.gamma = gamma
        self.rewards = rewards
        self.vmax = vmax
        self._unknown: tuple[Outcome, ...] = (Outcome(1.0, IMAGINED, vmax, 1),)
        self._known: dict[Pair, tuple[Outcome, ...]] = {}
        self._changes = 0
        #: the state of every change of a pair since the log was last started, in order
        self._changed: list[int] = []
        self._log_epoch = 0  # how many times the log was started afresh
        self._min_seen = math.inf
        self._max_seen = -math.inf
        #: see value_bound: the unknown pairs' imagined step, and every known tuple since
        self._value_bound = max(0.0, vmax)

    @property
    def version(self) -> int:
        return self._changes + self.space.version

    def actions(self, state: int) -> Sequence[int]:
        return self.space.applicable[state]

    def is_terminal(self, state: int) -> bool:
        return self.space.is_terminal(state)

    def outcomes(self, state: int, action: int) -> Sequence[Outcome]:
        """The frozen outcome tuple of a known pair, else the shared imagined one."""
        return self._known.get((state, action), self._unknown)

    def change_mark(self) -> tuple[int, int, int]:
        """A mark of the model as it is now, for :meth:`changed_since`."""
        return self._log_epoch, len(self.space.changed), len(self._changed)

    def changed_since(self, mark: tuple[int, int, int]) -> list[int] | None:
        """The states whose actions, ending or outcomes changed after ``mark`` (new states
        included), or None when the whole model may have changed."""
        epoch, spaced, learned = mark
        if epoch != self._log_epoch:
            return None
        return [*self.space.changed[spaced:], *self._changed[learned:]]

    def _restart_log(self) -> None:
        """Forget the change log: every older mark now means "anything may have changed"."""
        self._changed = []
        self._log_epoch += 1

    def outcome_arrays(self, states: Sequence[int]) -> OutcomeArrays:
        """The rows of ``states`` in one go (:class:`~palm_framework.protocols.HasOutcomeArrays`):
        per applicable action its frozen outcomes, or the imagined step of an unknown pair."""
        known, unknown = self._known, self._unknown
        return flatten_outcomes(
            states, self.space.applicable, lambda s, a: known.get((s, a), unknown), self.gamma
        )

    def reward_bounds(self) -> tuple[float, float]:
        """Bounds over the pseudo-rewards the subtask can give (its failure's only if it has
        one), ``vmax`` and every reward the model carries."""
        r = self.rewards
        failure = r.failure if self.failure_possible else 0.0
        low = min(failure, r.step, 0.0, self._min_seen)
        high = max(self.vmax, r.goal, self._max_seen)
        return low, high

    def value_bound(self) -> float:
        """An upper bound on every value planned on this model, now or before
        (:class:`~palm_framework.protocols.BoundsValues`): ``vmax`` and every outcome tuple
        the model has had, each through :func:`~palm_framework.protocols.pair_value_bound`."""
        return self._value_bound

    def _set_known(self, pair: Pair, tally: Tally) -> None:
        """Make ``pair``'s empirical distribution its outcome tuple (a new version if it moved)."""
        total = sum(c for c, _ in tally.values())
        outs = tuple(
            Outcome(c / total, s2, rsum / c, k) for (s2, k), (c, rsum) in sorted(tally.items())
        )
        if self._known.get(pair) == outs:
            return
        for o in outs:
            self._min_seen = min(self._min_seen, o.reward)
            self._max_seen = max(self._max_seen, o.reward)
        self._value_bound = max(self._value_bound, pair_value_bound(outs, self.gamma))
        self._known[pair] = outs
        self._changed.append(pair[0])
        if len(self._changed) >= CHANGE_LOG_LIMIT:
            self._restart_log()
        self._changes += 1


class RMax:
    """R-MAX learner for one (possibly shared) subtask model; see the module docstring."""

    Settings = RMaxSettings

    def __init__(self, settings: RMaxSettings, context: LearnerContext) -> None:
        self.settings = settings
        self.context = context
        self.m = settings.m
        vmax = context.rewards.goal if settings.vmax is None else settings.vmax
        self._model = RMaxModel(
            context.space,
            context.gamma,
            context.rewards,
            vmax,
            bool(context.extra.get("has_failure", True)),
        )
        self._tries: dict[Pair, int] = {}
        self._tally: dict[Pair, Tally] = {}

    @property
    def model(self) -> RMaxModel:
        return self._model

    def update(self, state: int, action: int, next_state: int, reward: float, k: int) -> bool:
        """Count one transition; return whether its pair was already known."""
        pair = (state, action)
        known = pair in self._model._known
        if known and self.settings.refresh == "never":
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
        if n == self.m or (known and self._refresh_due(n)):
            self._model._set_known(pair, tally)
        return known

    def _refresh_due(self, n: int) -> bool:
        """Whether a known pair's ``n``-th sample re-estimates it (see the module docstring)."""
        if self.settings.refresh == "always":
            return True
        ratio, rest = divmod(n, self.m)
        return rest == 0 and ratio & (ratio - 1) == 0

    def is_known(self, state: int, action: int) -> bool:
        return (state, action) in self._model._known

    def known_pairs(self) -> int:
        """How many pairs are known."""
        return len(self._model._known)

    def tries(self, state: int, action: int) -> int:
        """How many transitions of ``(state, action)`` were counted (at most ``m`` if frozen)."""
        return self._tries.get((state, action), 0)

    def export_counts(self) -> CountsData:
        """Every pair's counts in JSON-able form (state and action ids of this space)."""
        return counts_data(COUNTS_FORMAT, self.m, self._model.vmax, self._tries, self._tally)

    def load_counts(self, data: Mapping[str, Any]) -> None:
        """Replace all counts by exported ones; pairs with ``n >= m`` (this learner's) are known,
        estimated from all their counts.

        ``m`` and ``vmax`` stored in ``data`` are informational: this learner's settings rule.
        """
        tries, tallies = read_counts(data, COUNTS_FORMAT, "R-MAX counts")
        model = self._model
        self._tries, self._tally = tries, tallies
        model._known.clear()
        model._min_seen, model._max_seen = math.inf, -math.inf
        for pair, tally in sorted(tallies.items()):
            if tries[pair] >= self.m:
                model._set_known(pair, tally)
        model._restart_log()
        model._changes += 1


@hookimpl
def register_learners(register: Callable[[str, Any], None]) -> None:
    """Offer R-MAX as the learner ``rmax``."""
    register("rmax", RMax)
