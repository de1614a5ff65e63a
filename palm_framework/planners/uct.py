"""UCT (Kocsis & Szepesvari 2006): Monte Carlo tree search with UCB1 on a learned SMDP.

The learned model is used as a generative sampler: a simulated step draws one outcome of the
chosen pair by its probabilities, so an unknown R-MAX pair draws its imagined transition (the
optimistic ``vmax``, then the absorbing imagined state) and R-MAX's optimism is kept.  A
simulation runs until an absorbing state (terminal, action-less or imagined) or for ``depth``
decisions; its return is discounted by ``gamma ** k`` per multi-time outcome and is 0 beyond
the depth limit.  Every state a simulation passes is expanded (its untried actions are tried
first, in a seeded random order), then UCB1 picks actions; the decision is the root action
of best mean return.

Nodes are not paths.  With ``transpositions="state"`` (the default) a node is a state, and
every visit of it, at any depth, feeds its statistics: on the cyclic models of PALM (a taxi
driving around) this learns far faster than a tree, at the price of mixing horizons.  With
``"state_and_depth"`` a node is a state and the decisions left, which is exactly the
depth-limited problem UCT's analysis speaks of; transpositions are still shared soundly.
Statistics live in flat lists indexed by node and pair rather than in node objects.

**Backups.**  With ``backup="return"`` a pair's value is the mean of the simulated returns
that passed it: classic UCT.  On a state node those returns start at different depths and
include the early, exploring simulations, so its mean is a mix of horizons and policies and
need not converge to the pair's value (on Taxi navigation about 94% of decisions were
optimal whatever the rollouts).  With ``backup="bellman"`` (the default) a pair's value is
recomputed on the way back up from the model's own outcome probabilities and the current
values of its successors, ``sum p (r + gamma**k max_a' Q(s', a'))``: a sampled, asynchronous
value iteration over the states the simulations reach.  It has no horizon to mix: once the
search has reached every state the optimal policy passes, its values are the model's exact
ones, and its decisions are optimal.

**What is cached.**  Statistics are valid while the model's version is unchanged, so with
``reuse_tree`` they persist across decisions and every decision adds ``rollouts`` more
simulations to them (a state decided again and again under a settled model keeps improving).
Decisions themselves are not cached: a UCT choice is a noisy estimate, and freezing one per
version can freeze a wrong one for good, such as driving into a wall forever.  A new version
drops the statistics; per-state samplers are kept and reused while the model hands out
equal outcomes.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from itertools import accumulate
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from palm_framework.hookspecs import hookimpl
from palm_framework.planners.model_cache import ModelCache
from palm_framework.protocols import IMAGINED, LearnedModel, Outcome
from palm_framework.util.draws import BufferedDraws


class UCTSettings(BaseModel):
    """Search budget and exploration of UCT."""

    model_config = ConfigDict(extra="forbid", strict=True)

    rollouts: int = Field(
        50,
        ge=1,
        description=(
            "Simulations from the decision state per decision (with reuse_tree they add to "
            "those of earlier decisions under the same model version)."
        ),
    )
    depth: int = Field(
        40,
        ge=1,
        description="Decisions per simulation at most; should exceed the decisions to the goal.",
    )
    exploration: float = Field(
        1.0,
        ge=0.0,
        allow_inf_nan=False,
        description=(
            "UCB1 bonus: exploration * (max - min of model.reward_bounds()) * "
            "sqrt(2 ln N / n); 1 is UCB1 for returns spanning one reward range."
        ),
    )
    transpositions: Literal["state", "state_and_depth"] = Field(
        "state",
        description=(
            "Nodes are states, shared by visits at any depth (fast on cyclic models), or "
            "(state, decisions left), the sound depth-limited search."
        ),
    )
    reuse_tree: bool = Field(
        True,
        description="Keep the search statistics across decisions while the model is unchanged.",
    )
    backup: Literal["return", "bellman"] = Field(
        "bellman",
        description=(
            "A pair's value: the mean of the simulated returns through it (classic UCT), or "
            "its Bellman backup from the model's outcomes and its successors' values "
            "(consistent on any node keys)."
        ),
    )


@dataclass(slots=True)
class SearchReport:
    """What the last ``plan`` did, for diagnostics and tests."""

    simulations: int
    root_visits: int
    nodes: int
    q: dict[int, float] = field(default_factory=dict)  # mean return of each tried root action


class _Sampler:
    """One pair's outcomes as a sampler: cumulative probabilities (None if only one)."""

    __slots__ = ("action", "cum", "nexts", "probs", "steps")

    def __init__(self, action: int, outcomes: Sequence[Outcome], gamma: float) -> None:
        self.action = action
        probs = [float(o[0]) for o in outcomes]
        self.nexts = [int(o[1]) for o in outcomes]
        #: (reward, gamma ** k) of each outcome
        self.steps = [(float(o[2]), gamma ** int(o[3])) for o in outcomes]
        for nxt in self.nexts:
            if nxt < 0 and nxt != IMAGINED:
                raise ValueError(f"an outcome names next state {nxt}; ids are >= 0 or IMAGINED")
        if not outcomes:
            raise ValueError(f"action {action} has no outcomes")
        total = sum(probs)
        if not total > 0:
            raise ValueError(f"action {action}: outcome probabilities sum to {total}")
        # Normalised so that a draw in [0, 1) always lands on an outcome.
        self.cum = None if len(probs) == 1 else [c / total for c in accumulate(probs)]
        self.probs = [p / total for p in probs]


class _Row:
    """A live state's actions and their samplers; reused while the model returns equal ones."""

    __slots__ = ("actions", "outcomes", "samplers")

    def __init__(
        self, actions: tuple[int, ...], outcomes: tuple[Sequence[Outcome], ...], gamma: float
    ) -> None:
        self.actions = actions
        self.outcomes = tuple(o if type(o) is tuple else tuple(o) for o in outcomes)
        self.samplers = [_Sampler(a, o, gamma) for a, o in zip(actions, outcomes, strict=True)]


class _Entry:
    """One model's search graph for one version, and the rows it was built from.

    A node is a ``(state, remaining depth)`` (or a state) and owns a run of consecutive
    pairs; node and pair statistics are parallel lists, not objects.
    """

    __slots__ = (
        "gamma",
        "node_base",
        "node_n",
        "node_of",
        "node_size",
        "node_tried",
        "node_v",
        "old_rows",
        "pair_isq",
        "pair_mean",
        "pair_n",
        "pair_sampler",
        "pair_w",
        "ref",
        "rows",
        "version",
    )

    def __init__(self) -> None:
        self.version: int | None = None
        self.gamma = 1.0
        #: state -> its row this version, or False for an absorbing state
        self.rows: dict[int, _Row | bool] = {}
        #: rows of earlier versions, reused if the model still returns equal outcomes
        self.old_rows: dict[int, _Row | bool] = {}
        self.clear_graph()

    def clear_graph(self) -> None:
        #: node key -> node, or -1 for an absorbing state
        self.node_of: dict[int, int] = {}
        self.node_n: list[int] = []  # visits
        self.node_tried: list[int] = []  # pairs tried so far (they are tried in order)
        self.node_base: list[int] = []  # first pair
        self.node_size: list[int] = []  # number of pairs
        self.node_v: list[float] = []  # best value of its tried pairs (bellman backups)
        self.pair_n: list[int] = []  # visits
        self.pair_w: list[float] = []  # summed return
        self.pair_mean: list[float] = []  # pair_w / pair_n as of the last backup
        self.pair_isq: list[float] = []  # 1 / sqrt(pair_n)
        self.pair_sampler: list[_Sampler] = []


class UCT:
    """UCT on a learned SMDP; see the module docstring.  All randomness comes from ``rng``."""

    Settings = UCTSettings

    def __init__(self, settings: UCTSettings, rng: np.random.Generator) -> None:
        self.settings = settings
        self.rng = rng
        self.last_report: SearchReport | None = None
        self.simulations = 0
        self._models: ModelCache[_Entry] = ModelCache(_Entry)
        #: one uniform draw per stochastic step and per shuffle swap
        self._draws = BufferedDraws(rng)

    # ------------------------------------------------------------------ public

    def plan(self, model: LearnedModel, state: int) -> int:
        """The action of best mean simulated return at ``state``."""
        if model.is_terminal(state):
            raise ValueError(f"state {state} is terminal: there is nothing to plan there")
        actions = model.actions(state)
        if not actions:
            raise ValueError(f"state {state} has no applicable actions: cannot plan there")
        if len(actions) == 1:  # nothing to choose: no search
            self.last_report = SearchReport(0, 0, 0)
            return int(actions[0])
        entry = self._models.entry(model)
        if entry.version != model.version or not self.settings.reuse_tree:
            self._new_version(entry, model)
        todo = self.settings.rollouts
        self._simulate(entry, model, state, todo)
        self.simulations += todo
        root = entry.node_of[self._key(state, self.settings.depth)]
        base, size = entry.node_base[root], entry.node_size[root]
        q = {}
        best, best_q = -1, -math.inf
        for j in range(base, base + size):  # pairs are in a shuffled order: ties are random
            if entry.pair_n[j]:
                value = entry.pair_mean[j]
                q[entry.pair_sampler[j].action] = value
                if value > best_q:
                    best, best_q = j, value
        self.last_report = SearchReport(todo, entry.node_n[root], len(entry.node_n), q)
        return entry.pair_sampler[best].action

    # ------------------------------------------------------------------ internals

    @staticmethod
    def _new_version(entry: _Entry, model: LearnedModel) -> None:
        """Forget the statistics; keep the rows to reuse where the model still agrees."""
        entry.clear_graph()
        if entry.version != model.version:
            entry.old_rows.update(entry.rows)
            entry.rows = {}
            entry.version = model.version
            entry.gamma = float(model.gamma)

    def _row(self, entry: _Entry, model: LearnedModel, state: int) -> _Row | bool:
        """``state``'s row for this version (False if absorbing), reusing an equal old one."""
        acts = () if model.is_terminal(state) else tuple(model.actions(state))
        if not acts:
            row: _Row | bool = False
        else:
            outs = tuple([model.outcomes(state, a) for a in acts])
            old = entry.old_rows.pop(state, None)
            if isinstance(old, _Row) and old.actions == acts and old.outcomes == outs:
                row = old
            else:
                row = _Row(acts, outs, entry.gamma)
        entry.rows[state] = row
        return row

    def _key(self, state: int, depth: int) -> int:
        """The node key of ``state`` with ``depth`` decisions left (ids are >= 0)."""
        if self.settings.transpositions == "state":
            return state
        return state * (self.settings.depth + 1) + depth

    def _expand(self, entry: _Entry, model: LearnedModel, state: int, key: int) -> int:
        """A new node for ``key`` (-1 if ``state`` is absorbing), its actions shuffled."""
        row = entry.rows.get(state)
        if row is None:
            row = self._row(entry, model, state)
        if not isinstance(row, _Row):  # False: an absorbing state
            entry.node_of[key] = -1
            return -1
        node = len(entry.node_n)
        entry.node_of[key] = node
        entry.node_n.append(0)
        entry.node_tried.append(0)
        entry.node_v.append(0.0)
        entry.node_base.append(len(entry.pair_n))
        samplers = row.samplers
        entry.node_size.append(len(samplers))
        for i in self._draws.shuffled(len(samplers)):
            entry.pair_sampler.append(samplers[i])
            entry.pair_n.append(0)
            entry.pair_w.append(0.0)
            entry.pair_mean.append(0.0)
            entry.pair_isq.append(0.0)
        return node

    def _simulate(self, entry: _Entry, model: LearnedModel, root: int, count: int) -> None:
        """Run ``count`` simulations from ``root``, expanding every node they pass."""
        low, high = model.reward_bounds()
        span = float(high) - float(low)
        c = self.settings.exploration * (span if span > 0 else 1.0) * math.sqrt(2.0)
        depth = self.settings.depth
        by_state = self.settings.transpositions == "state"
        stride = depth + 1
        node_of = entry.node_of
        node_n, node_tried, node_base, node_size = (
            entry.node_n,
            entry.node_tried,
            entry.node_base,
            entry.node_size,
        )
        pair_n, pair_w, pair_mean, pair_isq, pair_sampler = (
            entry.pair_n,
            entry.pair_w,
            entry.pair_mean,
            entry.pair_isq,
            entry.pair_sampler,
        )
        log, sqrt = math.log, math.sqrt
        bellman = self.settings.backup == "bellman"
        path: list[int] = []  # pairs taken
        nodes: list[int] = []  # their nodes (bellman backups)
        steps: list[tuple[float, float]] = []  # their (reward, discount)
        buffer = self._draws
        draws, at = buffer.values, buffer.at
        for _ in range(count):
            s, d = root, depth
            while d > 0 and s >= 0:  # IMAGINED is the only negative id
                key = s if by_state else s * stride + d
                node = node_of.get(key)
                if node is None:
                    buffer.at = at  # expanding shuffles with the same stream
                    node = self._expand(entry, model, s, key)
                    draws, at = buffer.values, buffer.at
                if node < 0:
                    break
                base, tried = node_base[node], node_tried[node]
                if tried < node_size[node]:  # untried actions first, in the shuffled order
                    j = base + tried
                    node_tried[node] = tried + 1
                else:
                    # Counts are taken on the way down, so a state met again within one
                    # simulation (transpositions="state") already sees this visit.
                    bonus = c * sqrt(log(node_n[node]))
                    j, best = base, -math.inf
                    for i in range(base, base + tried):
                        value = pair_mean[i] + bonus * pair_isq[i]
                        if value > best:
                            j, best = i, value
                node_n[node] += 1
                n = pair_n[j] + 1
                pair_n[j] = n
                pair_isq[j] = 1.0 / sqrt(n)
                sampler = pair_sampler[j]
                cum = sampler.cum
                if cum is None:
                    o = 0
                else:
                    if at >= len(draws):
                        draws, at = buffer.refill(), 0
                    o = bisect_right(cum, draws[at])
                    at += 1
                    if o >= len(cum):
                        o = len(cum) - 1
                path.append(j)
                if bellman:
                    nodes.append(node)
                steps.append(sampler.steps[o])
                s = sampler.nexts[o]
                d -= 1
            if bellman:
                self._bellman_backup(entry, path, nodes, depth - len(path) + 1)
                path.clear()
                nodes.clear()
                steps.clear()
                continue
            ret = 0.0
            for i in range(len(path) - 1, -1, -1):
                reward, discount = steps[i]
                ret = reward + discount * ret
                j = path[i]
                w = pair_w[j] + ret
                pair_w[j] = w
                pair_mean[j] = w / pair_n[j]
            path.clear()
            steps.clear()
        buffer.at = at

    def _bellman_backup(
        self, entry: _Entry, path: list[int], nodes: list[int], last_depth: int
    ) -> None:
        """Back up each pair of ``path`` (last first) from its outcomes' current values.

        A successor's value is the best value among its node's tried pairs; an absorbing,
        imagined or not yet expanded successor is worth 0 beyond its transition's reward.
        State nodes have no horizon, so where a simulation stopped at its depth limit does
        not matter; depth nodes are the depth-limited problem, 0 once no decision is left
        (``last_depth`` is the decisions left at the path's last pair).
        """
        by_state = self.settings.transpositions == "state"
        stride = self.settings.depth + 1
        node_of, node_base, node_tried = entry.node_of, entry.node_base, entry.node_tried
        node_v, pair_mean, pair_sampler = entry.node_v, entry.pair_mean, entry.pair_sampler
        d = last_depth
        for i in range(len(path) - 1, -1, -1):
            j = path[i]
            sampler = pair_sampler[j]
            q = 0.0
            for p, nxt, (reward, discount) in zip(
                sampler.probs, sampler.nexts, sampler.steps, strict=True
            ):
                if nxt >= 0 and (by_state or d > 1):
                    node = node_of.get(nxt if by_state else nxt * stride + d - 1)
                    if node is not None and node >= 0:
                        reward += discount * node_v[node]
                q += p * reward
            pair_mean[j] = q
            node = nodes[i]
            base = node_base[node]
            node_v[node] = max(pair_mean[base : base + node_tried[node]])
            d += 1


@hookimpl
def register_planners(register: Callable[[str, Any], None]) -> None:
    """Offer UCT as the planner ``uct``."""
    register("uct", UCT)
