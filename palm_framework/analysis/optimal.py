"""Exact optima on a task's true model: the flat optimum and each hierarchy's recursive one.

Both are computed by dynamic programming on the ground states reachable from the task's start,
with the task's own ``transitions``; nothing is sampled or learned.

* The **flat optimum** is the least expected number of primitive steps from the start to a
  terminal state, over all policies (a stochastic shortest path problem).
* The **recursive optimum** of a hierarchy is the expected number of primitive steps of the
  episode under the policy its structure converges to under PALM: bottom up, every grounded
  subtask follows a policy that is optimal for its *own* objective (its pseudo-rewards and its
  ``gamma``, discounted by ``gamma**k`` over a child lasting ``k`` steps, as PALM's models do),
  given its children's policies, which are already fixed.  A child's effect is its exact
  multi-time option model at the ground level.  A call ends when its subtask reaches its goal
  or failure, or when the task is terminal; children that have already ended are not offered.
  So an expert hierarchy's navigation keeps driving to its depot while a fickle passenger
  changes goal, and its parent can react only once it arrives: worse than flat.

Ties between children equally good for a subtask's objective go to the one with fewer
expected steps until the call ends, then to the first offered (see ``_RecursiveSolver._solve``);
PALM's planner draws among ties at random, so where tied children end in different ground
states the figure may depend on this choice.

Assumptions, stated where they matter: every subtask is solved on the ground states, so the
result is what PALM converges to only if each subtask's abstraction is *safe*, i.e. one child
is optimal at every ground state sharing an abstract state; :class:`AbstractionCheck` tests
that on the states the composed policy visits.  The step cap is ignored.
"""

from __future__ import annotations

import time
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from palm_framework.abstract_space import Ending
from palm_framework.errors import RunError
from palm_framework.hierarchy.grounding import ChildRef, GroundedSubtask, Grounder
from palm_framework.hierarchy.loader import Hierarchy
from palm_framework.planners.kernel import SweepMatrix, ranges
from palm_framework.protocols import HasTransitions, OutcomeArrays, Task, discounts
from palm_framework.state import Action, State
from palm_framework.util.ties import TIE_TOLERANCE

#: Value iteration stops once no value changes by more than this in a sweep.
VI_TOLERANCE = 1e-9
#: ... or after this many sweeps; policy iteration then makes the values exact.
VI_MAX_SWEEPS = 2000
PI_MAX_ITERATIONS = 500
#: A strongly connected set of states that keeps at least 1 - this of its mass never ends.
CLOSED_SLACK = 1e-12

#: A sparse row of multi-time outcomes: ground state indices and weights (discounts x states).
Row = tuple[np.ndarray, np.ndarray]


# --------------------------------------------------------------------------- ground model


class GroundModel:
    """The states reachable from a task's start, indexed, with each action's exact outcomes.

    Terminal states are reached but not expanded: the episode ends there.  The outcomes are
    kept as one :class:`~palm_framework.protocols.OutcomeArrays` over every reachable state
    (``arrays``: per state its pairs in ``actions`` order, per pair its next states, merged
    where the task lists one twice, with their probabilities), filled from the task's
    ``transitions`` without an array or an object per outcome; ``pair_state`` is the state of
    each pair.  A ground step lasts one step (``discount`` 1): each subtask's own ``gamma``
    is applied by the solver.
    """

    def __init__(self, task: Task) -> None:
        if not isinstance(task, HasTransitions):
            raise RunError(
                f"the {task.domain} task has no exact transitions (it lacks HasTransitions): "
                "an exact analysis needs them"
            )
        self.task = task
        start = task.initial_state()
        states: list[State] = [start]
        index: dict[State, int] = {start: 0}
        self.states = states
        self.index = index
        self.actions: list[tuple[Action, ...]] = []
        self._extra: dict[tuple[int, Action], tuple[np.ndarray, np.ndarray]] = {}
        action_id: dict[Action, int] = {}
        terminal: list[bool] = []
        pair_start, pair_action, outcome_start = [0], [], [0]
        nexts: list[int] = []
        probs: list[float] = []
        rewards: list[float] = []
        transitions, is_terminal = task.transitions, task.is_terminal
        pos = 0
        while pos < len(states):
            state = states[pos]
            ended = is_terminal(state)
            terminal.append(ended)
            acts = () if ended else tuple(task.actions(state))
            self.actions.append(acts)
            for action in acts:
                row: list[int] = []
                row_p: list[float] = []
                row_r: list[float] = []
                for p, nxt, r in transitions(state, action):
                    if p <= 0.0:
                        continue
                    j = index.get(nxt)
                    if j is None:
                        j = index[nxt] = len(states)
                        states.append(nxt)
                    if j in row:  # the same next state twice: one outcome, summed in order
                        at = row.index(j)
                        row_r[at] = (row_r[at] * row_p[at] + r * p) / (row_p[at] + p)
                        row_p[at] += p
                    else:
                        row.append(j)
                        row_p.append(p)
                        row_r.append(r)
                nexts += row
                probs += row_p
                rewards += row_r
                outcome_start.append(len(nexts))
                pair_action.append(action_id.setdefault(action, len(action_id)))
            pair_start.append(len(outcome_start) - 1)
            pos += 1
        self.terminal = np.array(terminal, dtype=bool)
        #: the distinct actions, in order of first use: ``arrays.action`` indexes them
        self.action_list: list[Action] = list(action_id)
        self.arrays = OutcomeArrays(
            np.array(pair_start, dtype=np.int64),
            np.array(pair_action, dtype=np.int64),
            np.array(outcome_start, dtype=np.int64),
            np.array(nexts, dtype=np.int64),
            np.array(probs, dtype=np.float64),
            np.array(rewards, dtype=np.float64),
            discounts(1.0, np.ones(len(nexts))),
        )
        self.pair_state = np.repeat(
            np.arange(len(states), dtype=np.int64), np.diff(self.arrays.pair_start)
        )

    def __len__(self) -> int:
        return len(self.states)

    def pair(self, i: int, action: Action) -> int:
        """The pair of ``action`` in state ``i`` (ValueError where it is not applicable)."""
        return int(self.arrays.pair_start[i]) + self.actions[i].index(action)

    def row(self, i: int, action: Action) -> tuple[np.ndarray, np.ndarray]:
        """Next-state indices and probabilities of ``action`` in state ``i`` (views into
        ``arrays``: not to be written to)."""
        if action in self.actions[i]:
            a = self.arrays
            j = self.pair(i, action)
            lo, hi = int(a.outcome_start[j]), int(a.outcome_start[j + 1])
            return a.next_state[lo:hi], a.probability[lo:hi]
        found = self._extra.get((i, action))
        if found is None:
            found = self._extra[(i, action)] = self._outcomes(i, action)
        return found

    def _outcomes(self, i: int, action: Action) -> tuple[np.ndarray, np.ndarray]:
        """The row of an action the task does not offer in state ``i`` (a hierarchy may
        still name it); it must stay among the reachable states."""
        assert isinstance(self.task, HasTransitions)  # checked when built
        merged: dict[int, float] = {}
        for p, nxt, _ in self.task.transitions(self.states[i], action):
            if p <= 0.0:
                continue
            j = self.index.get(nxt)
            if j is None:
                raise ValueError(
                    f"{action} leads outside the states reachable with the task's actions"
                )
            merged[j] = merged.get(j, 0.0) + p
        return np.fromiter(merged, np.int64, len(merged)), np.fromiter(
            merged.values(), np.float64, len(merged)
        )


def reachable_states(task: Task) -> list[State]:
    """Every ground state reachable from the start (breadth first, the start first)."""
    return GroundModel(task).states


# --------------------------------------------------------------------------- solver


@dataclass
class _Problem:
    """A finite MDP to maximise: per choice a reward and weighted successors among states.

    Choices (pairs) are grouped by state in order; weight left out of a pair's outcomes is
    mass that leaves the problem (an exit, worth 0 here: its reward is in ``reward``).
    """

    n: int
    pair_state: np.ndarray
    reward: np.ndarray
    o_pair: np.ndarray
    o_next: np.ndarray
    o_weight: np.ndarray
    #: value of a state with no choice, and of a set of states that never ends
    stuck: float

    def __post_init__(self) -> None:
        # The sweep kernel's system: the pairs' outcomes in CSR form over the states that
        # have pairs (``pair_state`` and ``o_pair`` are sorted); the others keep ``stuck``.
        self._has = np.flatnonzero(np.bincount(self.pair_state, minlength=self.n) > 0)
        self._matrix = SweepMatrix(
            np.searchsorted(self.o_pair, np.arange(self.n_pairs + 1)),
            self.o_next,
            self.o_weight,
            self.reward,
            np.searchsorted(self.pair_state, self._has),
        )

    @property
    def n_pairs(self) -> int:
        return len(self.pair_state)

    def q(self, v: np.ndarray) -> np.ndarray:
        """Every pair's reward plus its weighted successors' values (the kernel's product)."""
        return self._matrix.q(v)

    def best(self, q: np.ndarray) -> np.ndarray:
        """Per state, the largest ``q`` of its pairs (``stuck`` where it has none)."""
        v = np.full(self.n, self.stuck)
        if len(self._has):
            v[self._has] = np.maximum.reduceat(q, self._matrix.starts)
        return v

    def sweep(self, v: np.ndarray) -> np.ndarray:
        """One Bellman sweep, ``best(q(v))``, by the kernel (one product, one maximum)."""
        new = np.full(self.n, self.stuck)
        if len(self._has):
            new[self._has] = self._matrix.best(v)
        return new

    def restricted(self, keep: np.ndarray, reward: np.ndarray, weight: np.ndarray) -> _Problem:
        """The problem with only the pairs in ``keep`` (a mask), with new rewards and weights."""
        new_id = np.cumsum(keep) - 1
        o_keep = keep[self.o_pair]
        return _Problem(
            self.n,
            self.pair_state[keep],
            reward[keep],
            new_id[self.o_pair[o_keep]],
            self.o_next[o_keep],
            weight[o_keep],
            self.stuck,
        )


def _tolerance(v: np.ndarray) -> np.ndarray:
    return TIE_TOLERANCE * np.maximum(1.0, np.abs(np.where(np.isfinite(v), v, 0.0)))


def _tied(problem: _Problem, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Mask of the pairs within tolerance of their state's best value."""
    best = v[problem.pair_state]
    return (q >= best - _tolerance(best)) | (q == best)


def _first_tied(problem: _Problem, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Per state, the first tied pair in order (-1 for a state without choices)."""
    choice = np.full(problem.n, -1, dtype=np.int64)
    tied = np.flatnonzero(_tied(problem, q, v))
    states, first = np.unique(problem.pair_state[tied], return_index=True)
    choice[states] = tied[first]
    return choice


def _improve(problem: _Problem, q: np.ndarray, choice: np.ndarray) -> np.ndarray:
    """Greedy pairs, keeping the current one while it is tied with the best (so PI stops)."""
    v = problem.best(q)
    new = _first_tied(problem, q, v)
    has = choice >= 0
    current = np.zeros(problem.n, dtype=bool)
    current[has] = _tied(problem, q, v)[choice[has]]
    return np.where(current, choice, new)


def _value_iteration(problem: _Problem, sweeps: int) -> np.ndarray:
    v = problem.best(np.zeros(problem.n_pairs))
    for _ in range(sweeps):
        new = problem.sweep(v)
        change = np.where(new == v, 0.0, np.abs(new - v))
        v = new
        if not np.any(change > VI_TOLERANCE):
            break
    return v


def _policy_iteration(
    problem: _Problem, choice: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact values of the optimal policy found from ``choice``: (values, q, choice)."""
    for _ in range(PI_MAX_ITERATIONS):
        v = _evaluate(problem, choice)
        q = problem.q(v)
        new = _improve(problem, q, choice)
        if np.array_equal(new, choice):
            return v, q, choice
        choice = new
    raise RuntimeError("policy iteration did not settle")


def _solve(problem: _Problem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Optimal (values, q, choice): value iteration to get close, then policy iteration."""
    q = problem.q(_value_iteration(problem, VI_MAX_SWEEPS))
    return _policy_iteration(problem, _first_tied(problem, q, problem.best(q)))


def _policy_graph(
    problem: _Problem, choice: np.ndarray
) -> tuple[list[list[int]], list[list[float]]]:
    """Successor states and weights of each state's chosen pair."""
    starts = np.searchsorted(problem.o_pair, np.arange(problem.n_pairs + 1)).tolist()
    nexts, weights = problem.o_next.tolist(), problem.o_weight.tolist()
    succ: list[list[int]] = []
    wts: list[list[float]] = []
    for j in choice.tolist():
        lo, hi = (starts[j], starts[j + 1]) if j >= 0 else (0, 0)
        succ.append(nexts[lo:hi])
        wts.append(weights[lo:hi])
    return succ, wts


def components(succ: Sequence[Sequence[int]]) -> list[list[int]]:
    """Strongly connected components, each listed after every one it reaches (Tarjan)."""
    n = len(succ)
    index = [-1] * n
    low = [0] * n
    on_stack = [False] * n
    stack: list[int] = []
    out: list[list[int]] = []
    counter = 0
    for root in range(n):
        if index[root] >= 0:
            continue
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack[root] = True
        work = [(root, 0)]
        while work:
            v, i = work[-1]
            if i < len(succ[v]):
                work[-1] = (v, i + 1)
                w = succ[v][i]
                if index[w] < 0:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack[w] = True
                    work.append((w, 0))
                elif on_stack[w] and index[w] < low[v]:
                    low[v] = index[w]
                continue
            work.pop()
            if work and low[v] < low[work[-1][0]]:
                low[work[-1][0]] = low[v]
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack[w] = False
                    comp.append(w)
                    if w == v:
                        break
                out.append(comp)
    return out


def _evaluate(problem: _Problem, choice: np.ndarray) -> np.ndarray:
    """Exact values of a fixed policy, solving one strongly connected set at a time.

    A set whose mass never leaves it gets ``problem.stuck`` if that is -inf (steps that
    never end); for a discounted objective (``stuck`` 0) only when its rewards are all 0.
    """
    succ, wts = _policy_graph(problem, choice)
    reward = problem.reward.tolist()
    rewards = [reward[j] if j >= 0 else problem.stuck for j in choice.tolist()]
    u = [0.0] * problem.n
    for comp in components(succ):
        if len(comp) == 1:
            p = comp[0]
            own = sum(w for q, w in zip(succ[p], wts[p], strict=True) if q == p)
            rest = sum(w * u[q] for q, w in zip(succ[p], wts[p], strict=True) if q != p)
            if choice[p] < 0:
                u[p] = problem.stuck
            elif own >= 1.0 - CLOSED_SLACK:
                u[p] = _never_ending(problem, [rewards[p]])
            else:
                u[p] = (rewards[p] + rest) / (1.0 - own)
            continue
        values = _solve_component(problem, comp, succ, wts, rewards, u)
        for p, value in zip(comp, values, strict=True):
            u[p] = value
    return np.array(u)


def _never_ending(problem: _Problem, rewards: Sequence[float]) -> float:
    if problem.stuck == -np.inf or all(r == 0.0 for r in rewards):
        return problem.stuck
    raise ValueError("a gamma = 1 subtask loops forever with nonzero rewards: no finite value")


def _solve_component(
    problem: _Problem,
    comp: list[int],
    succ: list[list[int]],
    wts: list[list[float]],
    rewards: list[float],
    u: list[float],
) -> list[float]:
    """Values of one strongly connected set whose successors outside are solved."""
    where = {p: i for i, p in enumerate(comp)}
    m = np.zeros((len(comp), len(comp)))
    b = np.array([rewards[p] for p in comp], dtype=np.float64)
    for i, p in enumerate(comp):
        for q, w in zip(succ[p], wts[p], strict=True):
            if q in where:
                m[i, where[q]] += w
            else:
                b[i] += w * u[q]
    if not np.all(np.isfinite(b)):  # every member reaches a state that never ends
        return [-np.inf] * len(comp)
    if np.all(m.sum(axis=1) >= 1.0 - CLOSED_SLACK):
        return [_never_ending(problem, b.tolist())] * len(comp)
    return np.linalg.solve(np.eye(len(comp)) - m, b).tolist()


# --------------------------------------------------------------------------- flat optimum


def flat_optimum(task: Task, ground: GroundModel | None = None) -> float:
    """The least expected number of primitive steps from the start to a terminal state.

    Value iteration from 0 until no value moves by a whole step makes the greedy policy
    proper (a loop that never ends would have to gain a step on every step), and policy
    iteration from there is exact.  ``inf`` when the goal cannot be reached surely.
    """
    ground = ground or GroundModel(task)
    if ground.terminal[0]:
        return 0.0
    return float(flat_values(ground)[0])


def flat_values(ground: GroundModel, goals: np.ndarray | None = None) -> np.ndarray:
    """Per reachable ground state, the least expected number of steps to a goal state.

    ``goals`` (a mask over ``ground.states``, default every terminal state) says which
    terminal states end the episode well; the others (a failure, such as an empty tank)
    are dead ends worth ``inf``, so a policy greedy in these values never heads for them.
    Goals are worth 0, and ``inf`` marks a state from which no policy surely reaches one.
    """
    goals = ground.terminal if goals is None else goals & ground.terminal
    out = np.where(goals, 0.0, np.inf)
    live, problem = flat_problem(ground, goals)
    if problem is None:
        return out
    with np.errstate(invalid="ignore"):  # -inf minus -inf, where both are dead ends
        v, _, _ = _solve(problem)
    out[live] = -v[: len(live)]
    return out


def flat_problem(ground: GroundModel, goals: np.ndarray) -> tuple[np.ndarray, _Problem | None]:
    """The states that can reach a goal (``live``) and their problem, in steps to maximise
    (-1 a step); states that cannot follow as dead ends (no choices, value -inf).  None when
    no state is live.  Built from the ground model's arrays, with no loop per state."""
    # States with no path to a goal are dead ends too; leaving them out keeps value
    # iteration from counting their endless loops one step a sweep.
    hopeful = _can_reach(ground, goals) & ~ground.terminal
    live = np.flatnonzero(hopeful)
    if len(live) == 0:
        return live, None
    dead = np.flatnonzero(~hopeful & ~goals)
    local = np.full(len(ground), -1, dtype=np.int64)
    local[live] = np.arange(len(live))
    local[dead] = len(live) + np.arange(len(dead))  # no choices there: value -inf
    # Every live state's pairs and, of their outcomes, those that stay live or dead (the
    # others reach a goal, worth 0), read from the ground model's arrays in their order.
    arrays = ground.arrays
    pair_live = hopeful[ground.pair_state]
    o_pair_all = np.repeat(np.arange(len(pair_live)), np.diff(arrays.outcome_start))
    nxt = local[arrays.next_state]
    keep = pair_live[o_pair_all] & (nxt >= 0)
    renumber = np.cumsum(pair_live) - 1
    problem = _Problem(
        len(live) + len(dead),
        local[ground.pair_state[pair_live]],
        -np.ones(int(pair_live.sum())),
        renumber[o_pair_all[keep]],
        nxt[keep],
        arrays.probability[keep],
        stuck=-np.inf,
    )
    return live, problem


def _can_reach(ground: GroundModel, goals: np.ndarray) -> np.ndarray:
    """Mask of the ground states from which some path leads to a goal state (a breadth-first
    search back along the ground model's outcomes, a layer a step)."""
    arrays = ground.arrays
    source = np.repeat(ground.pair_state, np.diff(arrays.outcome_start))
    by_target = np.argsort(arrays.next_state, kind="stable")
    before = source[by_target]  # the states leading into each state, grouped by state
    first = np.zeros(len(ground) + 1, dtype=np.int64)
    np.cumsum(np.bincount(arrays.next_state, minlength=len(ground)), out=first[1:])
    reach = goals.copy()
    frontier = np.flatnonzero(goals)
    while len(frontier):
        came = before[ranges(first[frontier], first[frontier + 1])]
        frontier = np.unique(came[~reach[came]])
        reach[frontier] = True
    return reach


# --------------------------------------------------------------------------- hierarchy


@dataclass
class _Choices:
    """One grounded subtask on its running states: every offered child's option model."""

    node: GroundedSubtask
    dom: np.ndarray  # ground indices of the states where it runs
    local: np.ndarray  # ground index -> position in ``dom``, -1 where it does not run
    pair_state: np.ndarray
    pair_child: list[ChildRef]
    pair_k: np.ndarray  # expected primitive steps of each child
    pair_reward: np.ndarray  # expected pseudo-reward of the subtask at the child's end
    o_pair: np.ndarray
    o_ground: np.ndarray
    o_next: np.ndarray  # position of the outcome in ``dom``, -1 where the subtask ended
    o_weight: np.ndarray  # (discounts, outcomes): E[beta**k] of ending the child there

    def __post_init__(self) -> None:
        self.pair_start = np.searchsorted(self.pair_state, np.arange(len(self.dom) + 1))
        self.o_start = np.searchsorted(self.o_pair, np.arange(len(self.pair_state) + 1))

    def outcomes(self, j: int) -> slice:
        return slice(int(self.o_start[j]), int(self.o_start[j + 1]))


@dataclass
class SubtaskSolution:
    """A grounded subtask's recursively optimal policy and its exact option model."""

    choices: _Choices
    choice: np.ndarray  # chosen pair per running state, -1 where none is offered
    optimal: np.ndarray  # mask of pairs optimal for the subtask's own objective
    value: np.ndarray  # the subtask's objective per running state
    rows: list[Row]  # where it ends, per running state
    steps: np.ndarray  # expected primitive steps until it ends, per running state

    @property
    def label(self) -> str:
        return self.choices.node.label

    def _position(self, i: int) -> int:
        p = int(self.choices.local[i])
        if p < 0:
            raise KeyError(f"{self.label} does not run in ground state {i}")
        return p

    def option(self, i: int) -> tuple[Row, float]:
        """The option model at ground state ``i``: (ending states and weights, steps)."""
        p = self._position(i)
        return self.rows[p], float(self.steps[p])

    def chosen(self, i: int) -> ChildRef | None:
        """The child the policy runs at ground state ``i`` (None where none is offered)."""
        j = int(self.choice[self._position(i)])
        return self.choices.pair_child[j] if j >= 0 else None

    def optimal_children(self, i: int) -> list[ChildRef]:
        """The children tied for the best objective at ground state ``i``, in offered order."""
        p = self._position(i)
        pairs = range(int(self.choices.pair_start[p]), int(self.choices.pair_start[p + 1]))
        return [self.choices.pair_child[j] for j in pairs if self.optimal[j]]


@dataclass(frozen=True)
class AbstractionCheck:
    """Whether one grounded subtask's ground policy fits its state abstraction.

    ``conflicts`` are abstract states (at decision states the composed policy visits) where no
    child is optimal at all their ground states: PALM, which chooses per abstract state, cannot
    follow the ground policy there.  ``mixed`` counts abstract states where one child is
    optimal everywhere but ties gave their ground states different children: the same
    objective, though not always the same episode length, as PALM's single choice.
    """

    subtask: str
    abstract_states: int
    ground_states: int
    conflicts: tuple[Hashable, ...]
    mixed: int

    @property
    def safe(self) -> bool:
        return not self.conflicts


@dataclass
class RecursiveResult:
    """A hierarchy's recursive optimum on one task, with what it took."""

    expected_steps: float
    finish_probability: float
    solved_states: int  # (grounded subtask, running ground state) pairs solved
    decision_states: int  # of those, the ones the composed policy visits from the start
    checks: list[AbstractionCheck]
    solutions: dict[str, SubtaskSolution]
    #: grounded subtasks (labels) whose goal holds at none of the task's reachable states:
    #: they can never reach it, whatever they do
    goal_never_reached: tuple[str, ...] = ()

    @property
    def abstraction_safe(self) -> bool:
        return all(c.safe for c in self.checks)


class _RecursiveSolver:
    """Solves the grounded subtasks of one hierarchy bottom up, each once, on demand."""

    def __init__(self, hierarchy: Hierarchy, task: Task, ground: GroundModel) -> None:
        self.ground = ground
        self.grounder = Grounder(hierarchy, task)
        gammas = {s.gamma for s in hierarchy.subtasks.values()} - {1.0}
        self.betas = np.array([1.0, *sorted(gammas)])
        self._beta_index = {float(b): i for i, b in enumerate(self.betas)}
        self._primitive: dict[tuple[int, Action], Row] = {}
        self._weights: np.ndarray | None = None  # (discounts, ground outcomes)
        self.solved: dict[GroundedSubtask, SubtaskSolution] = {}
        #: per grounded subtask, at how many reachable ground states its goal holds
        self.goal_states: dict[GroundedSubtask, int] = {}

    def solution(self, node: GroundedSubtask) -> SubtaskSolution:
        found = self.solved.get(node)
        if found is None:
            found = self.solved[node] = self._solve(self._choices(node))
        return found

    # building -------------------------------------------------------------------------

    def _child(self, ref: ChildRef, i: int) -> tuple[Row, float]:
        """A child's option model at ground state ``i``; a primitive lasts one step."""
        if ref.subtask is not None:
            return self.solution(ref.subtask).option(i)
        action = ref.action
        assert action is not None  # a child runs a subtask or a primitive action
        key = (i, action)
        row = self._primitive.get(key)
        if row is None:
            ground = self.ground
            if action in ground.actions[i]:  # a view of the table of discounted weights
                if self._weights is None:
                    self._weights = np.outer(self.betas, ground.arrays.probability)
                j = ground.pair(i, action)
                lo, hi = ground.arrays.outcome_start[j : j + 2].tolist()
                row = (ground.arrays.next_state[lo:hi], self._weights[:, lo:hi])
            else:
                idx, prob = ground.row(i, action)
                row = (idx, np.outer(self.betas, prob))
            self._primitive[key] = row
        return row, 1.0

    def _choices(self, node: GroundedSubtask) -> _Choices:
        """Flatten every child the subtask offers on every reachable state where it runs.

        All of them, not just those its parents reach, so each subtask is solved once.
        """
        ground = self.ground
        endings = np.array([node.ending(s) for s in ground.states], dtype=np.int64)
        self.goal_states[node] = int(np.count_nonzero(endings == Ending.GOAL))
        running = (endings == Ending.RUNNING) & ~ground.terminal
        dom = np.flatnonzero(running)
        local = np.full(len(ground), -1, dtype=np.int64)
        local[dom] = np.arange(len(dom))
        r = node.spec.rewards
        reward_at = np.where(
            endings == Ending.GOAL, r.goal, np.where(endings == Ending.FAILURE, r.failure, r.step)
        )
        pair_state, pair_child, pair_k, idxs, weights = [], [], [], [], []
        for p, i in enumerate(dom.tolist()):
            for ref in node.children(ground.states[i]):
                (idx, w), k = self._child(ref, i)
                pair_state.append(p)
                pair_child.append(ref)
                pair_k.append(k)
                idxs.append(idx)
                weights.append(w)
        lengths = [len(x) for x in idxs]
        o_ground = np.concatenate(idxs) if idxs else np.zeros(0, dtype=np.int64)
        o_weight = np.concatenate(weights, axis=1) if weights else np.zeros((len(self.betas), 0))
        o_pair = np.repeat(np.arange(len(pair_state)), lengths)
        pair_reward = np.bincount(
            o_pair, o_weight[0] * reward_at[o_ground], minlength=len(pair_state)
        )
        return _Choices(
            node,
            dom,
            local,
            np.array(pair_state, dtype=np.int64),
            pair_child,
            np.array(pair_k),
            pair_reward,
            o_pair,
            o_ground,
            local[o_ground],
            o_weight,
        )

    # solving --------------------------------------------------------------------------

    def _problem(self, ch: _Choices, reward: np.ndarray, beta: int, stuck: float) -> _Problem:
        keep = ch.o_next >= 0
        return _Problem(
            len(ch.dom),
            ch.pair_state,
            reward,
            ch.o_pair[keep],
            ch.o_next[keep],
            ch.o_weight[beta][keep],
            stuck,
        )

    def _solve(self, ch: _Choices) -> SubtaskSolution:
        """Choose lexicographically: the subtask's objective (ties within TIE_TOLERANCE),
        then the fewest expected primitive steps until this call ends, then the first child
        in the order the subtask offers them (its file's order, loops in object order).

        PALM's planner breaks ties at random instead.  Children tied on both counts can still
        end in different ground states, and so change the episode's steps: the order decides.
        """
        beta = self._beta_index[float(ch.node.spec.gamma)]
        primary = self._problem(ch, ch.pair_reward, beta, 0.0)
        value, q, choice = _solve(primary)
        optimal = _tied(primary, q, value)
        steps = self._problem(ch, -ch.pair_k, 0, -np.inf)
        secondary = steps.restricted(optimal, -ch.pair_k, steps.o_weight)
        if optimal.any():
            # Start from policy iteration's own choice: under gamma = 1 a child that loops
            # back ties, and a start that never ends would stall the search for fewer steps.
            renumber = np.cumsum(optimal) - 1
            v2, q2, _ = _policy_iteration(secondary, np.where(choice >= 0, renumber[choice], -1))
            picked = _first_tied(secondary, q2, v2)
            choice = np.where(picked >= 0, np.flatnonzero(optimal)[picked], -1)
        rows, steps_to_end = self._compose(ch, choice)
        return SubtaskSolution(ch, choice, optimal, value, rows, steps_to_end)

    def _compose(self, ch: _Choices, choice: np.ndarray) -> tuple[list[Row], np.ndarray]:
        """The option model of the fixed policy at every running state: where it ends, steps.

        States are solved one strongly connected set at a time, successors first, so each
        set is a small linear system over the ending states of what it leads to.
        """
        succ = []
        for j in choice.tolist():
            nxt = ch.o_next[ch.outcomes(j)] if j >= 0 else ch.o_next[:0]
            succ.append(nxt[nxt >= 0].tolist())
        rows: list[Row] = [_empty_row(len(self.betas))] * len(ch.dom)
        steps = np.full(len(ch.dom), np.inf)
        for comp in components(succ):
            members = {p: i for i, p in enumerate(comp)}
            folded = [_fold(ch, int(choice[p]), members, rows, steps) for p in comp]
            if len(comp) == 1:
                _close_singleton(comp[0], folded[0], rows, steps)
            else:
                _close_component(comp, folded, rows, steps)
        return rows, steps


#: A state's chosen child with its solved successors folded in: the row of where it ends so
#: far, the steps so far, and (discounts, members) weights of moving within its component.
_Folded = tuple[Row, float, np.ndarray]


def _empty_row(n_betas: int) -> Row:
    return np.zeros(0, dtype=np.int64), np.zeros((n_betas, 0))


def _merge(idx: list[np.ndarray], w: list[np.ndarray], n_betas: int) -> Row:
    """The sum of sparse rows."""
    if len(idx) == 1:
        return idx[0], w[0]
    if not idx:
        return _empty_row(n_betas)
    flat_idx = np.concatenate(idx)
    flat_w = np.concatenate(w, axis=1)
    uniq, inverse = np.unique(flat_idx, return_inverse=True)
    out = np.zeros((flat_w.shape[0], len(uniq)))
    for b in range(flat_w.shape[0]):
        out[b] = np.bincount(inverse, flat_w[b], minlength=len(uniq))
    return uniq, out


def _fold(
    ch: _Choices, j: int, members: dict[int, int], rows: list[Row], steps: np.ndarray
) -> _Folded:
    """Fold pair ``j``'s outcomes outside the component ``members`` into its row and steps."""
    n_b = ch.o_weight.shape[0]
    loop = np.zeros((n_b, len(members)))
    if j < 0:
        return _empty_row(n_b), np.inf, loop
    sl = ch.outcomes(j)
    nxt, w, ground = ch.o_next[sl], ch.o_weight[:, sl], ch.o_ground[sl]
    exits = nxt < 0
    idx, wts = ([ground[exits]], [w[:, exits]]) if exits.any() else ([], [])
    k = float(ch.pair_k[j])
    for q, wq in zip(nxt.tolist(), w.T, strict=True):
        if q < 0:
            continue
        if q in members:
            loop[:, members[q]] += wq
            continue
        idx.append(rows[q][0])
        wts.append(wq[:, None] * rows[q][1])
        k += wq[0] * steps[q]
    return _merge(idx, wts, n_b), k, loop


def _close_singleton(p: int, folded: _Folded, rows: list[Row], steps: np.ndarray) -> None:
    (idx, w), k, loop = folded
    own = loop[:, 0]
    if own[0] >= 1.0 - CLOSED_SLACK:  # it only ever returns to itself
        return
    rows[p] = idx, w / (1.0 - own)[:, None]
    steps[p] = k / (1.0 - own[0])


def _close_component(
    comp: list[int], folded: list[_Folded], rows: list[Row], steps: np.ndarray
) -> None:
    """Solve a strongly connected set: X = B + M X per discount, and its expected steps."""
    m = np.stack([f[2] for f in folded], axis=1)  # (discounts, members, members)
    if np.all(m[0].sum(axis=1) >= 1.0 - CLOSED_SLACK):  # no mass ever leaves it
        return
    cols = np.unique(np.concatenate([f[0][0] for f in folded]))
    n_b, n = m.shape[0], len(comp)
    rhs = np.zeros((n_b, n, len(cols)))
    for i, f in enumerate(folded):
        rhs[:, i, np.searchsorted(cols, f[0][0])] = f[0][1]
    eye = np.eye(n)
    x = np.stack([np.linalg.solve(eye - m[b], rhs[b]) for b in range(n_b)])
    k = np.array([f[1] for f in folded])
    k_all = np.linalg.solve(eye - m[0], k) if np.all(np.isfinite(k)) else np.full(n, np.inf)
    for i, p in enumerate(comp):
        nonzero = np.any(x[:, i, :] != 0.0, axis=0)
        rows[p] = cols[nonzero], x[:, i, nonzero]
        steps[p] = k_all[i]


# --------------------------------------------------------------------------- composed policy


def _top_down(solver: _RecursiveSolver, root: GroundedSubtask) -> list[GroundedSubtask]:
    """The solved subtasks the root's policy may call, each before any subtask it calls."""
    order: list[GroundedSubtask] = []
    seen: set[GroundedSubtask] = set()

    def visit(node: GroundedSubtask) -> None:
        seen.add(node)
        sol = solver.solved[node]
        used = dict.fromkeys(sol.choices.pair_child[j].subtask for j in sol.choice if j >= 0)
        for child in used:  # in order of first use, so the report's order is fixed
            if child is not None and child not in seen:
                visit(child)
        order.append(node)

    visit(root)
    return order[::-1]


def _decision_states(
    solver: _RecursiveSolver, root: GroundedSubtask
) -> dict[GroundedSubtask, set[int]]:
    """Per subtask, the ground states where it chooses a child under the composed policy."""
    entries: dict[GroundedSubtask, set[int]] = {root: {0}}
    visits: dict[GroundedSubtask, set[int]] = {}
    for node in _top_down(solver, root):
        sol = solver.solved[node]
        ch = sol.choices
        seen = set(entries.get(node, ()))
        todo = list(seen)
        while todo:
            i = todo.pop()
            j = int(sol.choice[ch.local[i]])
            if j < 0:
                continue
            child = ch.pair_child[j].subtask
            if child is not None:
                entries.setdefault(child, set()).add(i)
            sl = ch.outcomes(j)
            for x in ch.o_ground[sl][ch.o_next[sl] >= 0].tolist():
                if x not in seen:
                    seen.add(x)
                    todo.append(x)
        visits[node] = seen
    return visits


def check_abstraction(
    solution: SubtaskSolution, states: Sequence[State], visited: set[int]
) -> AbstractionCheck:
    """Whether one child is optimal at all visited ground states of each abstract state."""
    groups: dict[Hashable, list[int]] = {}
    for i in sorted(visited):
        if solution.chosen(i) is not None:
            groups.setdefault(solution.choices.node.abstract(states[i]), []).append(i)
    conflicts: list[Hashable] = []
    mixed = 0
    for key, members in groups.items():
        common: set[Hashable] | None = None
        chosen = set()
        for i in members:
            best = {ref.key for ref in solution.optimal_children(i)}
            common = best if common is None else common & best
            picked = solution.chosen(i)
            assert picked is not None  # the subtask runs at its members: a child is offered
            chosen.add(picked.key)
        if not common:
            conflicts.append(key)
        elif len(chosen) > 1:
            mixed += 1
    return AbstractionCheck(
        solution.label, len(groups), sum(map(len, groups.values())), tuple(conflicts), mixed
    )


def recursive_solution(
    hierarchy: Hierarchy, task: Task, ground: GroundModel | None = None
) -> RecursiveResult:
    """Solve every grounded subtask the hierarchy offers, then evaluate from the start.

    The episode's expected steps are the root's option model's at the start state; ``inf``
    when the composed policy fails to end with probability 1 (the root may also end on its
    own goal or failure before the task does, as a PALM episode would).
    """
    ground = ground or GroundModel(task)
    solver = _RecursiveSolver(hierarchy, task, ground)
    root = solver.grounder.root
    if ground.terminal[0] or root.ending(ground.states[0]) is not Ending.RUNNING:
        return RecursiveResult(0.0, 1.0, 0, 0, [], {})
    (_, weights), steps = solver.solution(root).option(0)
    finish = float(weights[0].sum())
    visits = _decision_states(solver, root)
    checks = [
        check_abstraction(solver.solved[node], ground.states, states)
        for node, states in visits.items()
        if states
    ]
    return RecursiveResult(
        steps if finish >= 1.0 - 1e-9 else np.inf,
        finish,
        sum(len(s.choices.dom) for s in solver.solved.values()),
        sum(map(len, visits.values())),
        checks,
        {node.label: sol for node, sol in solver.solved.items()},
        tuple(sorted(node.label for node, n in solver.goal_states.items() if n == 0)),
    )


def recursive_optimum(hierarchy: Hierarchy, task: Task, ground: GroundModel | None = None) -> float:
    """Expected primitive steps of the policy the hierarchy's structure converges to."""
    return recursive_solution(hierarchy, task, ground).expected_steps


# --------------------------------------------------------------------------- report


def optimum_report(hierarchies: Mapping[str, Hierarchy], task: Task) -> str:
    """A table: the flat optimum and each hierarchy's recursive optimum, in expected steps."""
    began = time.perf_counter()
    ground = GroundModel(task)
    built = time.perf_counter() - began
    began = time.perf_counter()
    flat = flat_optimum(task, ground)
    lines = [
        f"{task!r}: {len(ground)} reachable ground states ({int(ground.terminal.sum())} "
        f"terminal), enumerated in {built:.2f} s",
        "expected primitive steps from the start, exact on the true model",
        "",
        f"{'':<24} {'hierarchy':<16} {'steps':>10} {'vs flat':>9} {'states':>8} "
        f"{'visited':>8}  {'abstraction':<11} {'seconds':>7}",
        f"{'flat optimum':<24} {'-':<16} {flat:>10.4f} {'':>9} {len(ground):>8} {'':>8}  "
        f"{'-':<11} {time.perf_counter() - began:>7.2f}",
    ]
    notes = []
    for label, hierarchy in hierarchies.items():
        began = time.perf_counter()
        result = recursive_solution(hierarchy, task, ground)
        seconds = time.perf_counter() - began
        safe = "safe" if result.abstraction_safe else "UNSAFE"
        lines.append(
            f"{label:<24} {hierarchy.name:<16} {result.expected_steps:>10.4f} "
            f"{result.expected_steps - flat:>+9.4f} {result.solved_states:>8} "
            f"{result.decision_states:>8}  {safe:<11} {seconds:>7.2f}"
        )
        notes += [
            f"  {label}: {c.subtask}: no child optimal at all ground states of "
            f"{len(c.conflicts)} of {c.abstract_states} abstract states"
            for c in result.checks
            if not c.safe
        ]
        if result.finish_probability < 1.0 - 1e-9:
            notes.append(f"  {label}: ends with probability {result.finish_probability:.6f}")
        notes += [
            f"  {label}: {name} can never reach its goal: it holds at none of the "
            f"{len(ground)} reachable ground states"
            for name in result.goal_never_reached
        ]
    lines += [
        "",
        "states: (subtask, ground state) pairs solved; visited: those where a subtask chooses "
        "a child under the composed policy",
    ]
    if notes:
        lines += ["", *notes]
    return "\n".join(lines)
