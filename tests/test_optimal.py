"""Exact optima on the true model: flat and recursive, against answers found independently."""

from __future__ import annotations

import copy
import json
from collections import deque
from pathlib import Path

import numpy as np
import pytest

from palm_framework.abstract_space import Ending
from palm_framework.analysis.optimal import (
    GroundModel,
    components,
    flat_optimum,
    optimum_report,
    reachable_states,
    recursive_optimum,
    recursive_solution,
)
from palm_framework.domains.taxi import LAYOUTS, TaxiDomain, TaxiOptions, TaxiTask, blocked_moves
from palm_framework.experiments.config import load_experiment
from palm_framework.experiments.runner import trial_task
from palm_framework.hierarchy.loader import Hierarchy, check_hierarchy
from palm_framework.plugins import default_registry
from palm_framework.protocols import Task
from palm_framework.state import Action, State

HIERARCHIES = Path(__file__).resolve().parents[1] / "hierarchies"
MOVES = {"north": (0, 1), "south": (0, -1), "east": (1, 0), "west": (-1, 0)}


@pytest.fixture(scope="module")
def registry():
    return default_registry()


@pytest.fixture(scope="module")
def hierarchies(registry) -> dict[str, Hierarchy]:
    """ET, HT and flat by their experiment labels, as the taxi presets load them."""
    return {a.spec.label: a.hierarchy for a in load_experiment("taxi-classic", registry).agents}


def preset_task(registry, name: str) -> Task:
    return trial_task(load_experiment(name, registry), 0)


def taxi(layout: str = "classic", **options) -> TaxiTask:
    return TaxiDomain().sample_task(TaxiOptions(layout=layout, **options), np.random.default_rng(0))


def hierarchy_from(registry, name: str, change) -> Hierarchy:
    """A shipped hierarchy with ``change(data)`` applied to its JSON."""
    data = copy.deepcopy(json.loads((HIERARCHIES / f"{name}.json").read_text()))
    change(data)
    return check_hierarchy(data, f"{name} (changed)", registry)


# --------------------------------------------------------------------------- independent


def bfs_steps(task: Task) -> int:
    """Fewest primitive steps to a terminal state of a deterministic task, by search."""
    start = task.initial_state()
    dist = {start: 0}
    queue = deque([start])
    while queue:
        state = queue.popleft()
        if task.is_terminal(state):
            return dist[state]
        for action in task.actions(state):
            ((p, nxt, _),) = task.transitions(state, action)
            assert p == 1.0
            if nxt not in dist:
                dist[nxt] = dist[state] + 1
                queue.append(nxt)
    raise AssertionError("no terminal state is reachable")


def plain_value_iteration(task: Task) -> float:
    """Least expected steps by textbook value iteration on dense transition matrices."""
    states = [task.initial_state()]
    index = {states[0]: 0}
    outcomes: list[list[list[tuple[int, float]]]] = []
    pos = 0
    while pos < len(states):
        rows = []
        if not task.is_terminal(states[pos]):
            for action in task.actions(states[pos]):
                row = []
                for p, nxt, _ in task.transitions(states[pos], action):
                    if nxt not in index:
                        index[nxt] = len(states)
                        states.append(nxt)
                    row.append((index[nxt], p))
                rows.append(row)
        outcomes.append(rows)
        pos += 1
    n, n_actions = len(states), max(len(r) for r in outcomes)
    live = [i for i in range(n) if outcomes[i]]
    p = np.zeros((n_actions, n, n))
    for i in live:
        for a, row in enumerate(outcomes[i]):
            for j, prob in row:
                p[a, i, j] += prob
    v = np.zeros(n)
    for _ in range(100000):
        new = np.zeros(n)
        new[live] = 1.0 + (p @ v).min(axis=0)[live]
        if np.max(np.abs(new - v)) < 1e-13:
            return float(new[0])
        v = new
    raise AssertionError("value iteration did not converge")


def depot_distance(layout: str, start: tuple[int, int], goal: tuple[int, int]) -> int:
    """Moves between two cells of a layout, by breadth-first search on its walls."""
    grid = LAYOUTS[layout]
    blocked = blocked_moves(grid.width, grid.height, grid.walls)
    dist = {start: 0}
    queue = deque([start])
    while queue:
        x, y = queue.popleft()
        for m, (dx, dy) in enumerate(MOVES.values()):
            nxt = (x + dx, y + dy)
            if (x, y, m) not in blocked and nxt not in dist:
                dist[nxt] = dist[(x, y)] + 1
                queue.append(nxt)
    return dist[goal]


def expert_on_fickle(fickle: float) -> float:
    """ET's expected steps on fickle classic Taxi, from a chain over (depot, goal).

    The taxi drives the shortest way to the passenger (B), picks up, then drives to the
    goal it has at the start of each leg; every move re-rolls the goal.  At a depot it puts
    down if the goal is there, else it starts a new leg.  T(d, g) solves that chain.
    """
    grid = LAYOUTS["classic"]
    depots = {name: (x, y) for name, x, y in grid.depots}
    names = list(depots)
    roll = np.full((4, 4), fickle / 3)
    np.fill_diagonal(roll, 1.0 - fickle)
    legs = [(d, g) for d in names for g in names if d != g]
    at = {leg: i for i, leg in enumerate(legs)}
    a, b = np.eye(len(legs)), np.zeros(len(legs))
    for (d, g), i in at.items():
        moves = depot_distance("classic", depots[d], depots[g])
        after = np.linalg.matrix_power(roll, moves)[names.index(g)]
        b[i] = moves + after[names.index(g)]  # plus the putdown when the goal stayed
        for h, chance in zip(names, after, strict=True):
            if h != g:
                a[i, at[(g, h)]] -= chance
    legs_steps = np.linalg.solve(a, b)
    to_passenger = depot_distance("classic", grid.taxi_start, depots["B"])
    return to_passenger + 1 + float(legs_steps[at[("B", "R")]])


def call_stack_steps(result, task: Task, root: str) -> float:
    """Expected steps of the composed policy, by a chain over (ground state, call stack).

    Only the subtasks' chosen children are read from ``result``: the option models are not.
    """
    ground = GroundModel(task)
    solutions = result.solutions

    def settle(i: int, stack: tuple[str, ...]) -> tuple[int, tuple[str, ...]] | None:
        while stack:
            sol = solutions[stack[-1]]
            ended = sol.choices.node.ending(ground.states[i]) is not Ending.RUNNING
            if ended or ground.terminal[i]:
                stack = stack[:-1]
                continue
            child = sol.chosen(i)
            if child.action is not None:
                return i, stack
            stack = (*stack, child.subtask.label)
        return None

    first = settle(0, (root,))
    index = {first: 0}
    order = [first]
    edges = []
    for i, stack in order:
        action = solutions[stack[-1]].chosen(i).action
        row = []
        for p, nxt, _ in task.transitions(ground.states[i], action):
            after = settle(ground.index[nxt], stack)
            if after is not None:
                if after not in index:
                    index[after] = len(order)
                    order.append(after)
                row.append((index[after], p))
        edges.append(row)
    m = np.eye(len(order))
    for k, row in enumerate(edges):
        for j, p in row:
            m[k, j] -= p
    return float(np.linalg.solve(m, np.ones(len(order)))[0])


# --------------------------------------------------------------------------- tests


def test_components_are_listed_after_every_component_they_reach() -> None:
    succ = [[1], [2], [1, 3], [], [0, 5], [4]]
    assert [sorted(c) for c in components(succ)] == [[3], [1, 2], [0], [4, 5]]


def test_reachable_states_of_classic_taxi_counted_by_hand() -> None:
    # Waiting at B, riding, or left at G or Y: taxi anywhere (25 each); delivered at R: 1.
    states = reachable_states(taxi())
    assert len(states) == len(set(states)) == 4 * 25 + 1
    assert states[0] == taxi().initial_state()
    # Fickle: riding with any of 4 goals (100), left at a depot that is not the goal
    # (4 depots x 3 goals x 25), delivered at each goal depot (4).
    assert len(reachable_states(taxi(fickle_probability=0.05))) == 100 + 12 * 25 + 4


class _Halved(TaxiTask):
    """Taxi listing each next state twice, with half its probability each time."""

    def transitions(self, state: State, action: Action) -> list[tuple[float, State, float]]:
        listed = super().transitions(state, action)
        return [(p / 2, s, r) for p, s, r in listed] + [(p / 2, s, r) for p, s, r in listed]


def test_ground_arrays_hold_the_task_transitions_merged_in_order() -> None:
    plain = taxi("small", correct_move_probability=0.8, fickle_probability=0.2)
    task = copy.copy(plain)
    task.__class__ = _Halved
    ground, expected = GroundModel(task), GroundModel(plain)
    assert ground.states == expected.states
    a, b = ground.arrays, expected.arrays
    for field in ("pair_start", "action", "outcome_start", "next_state", "probability"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert np.allclose(a.reward, b.reward) and np.all(a.discount == 1.0)
    listed = sum(
        len(task.transitions(s, x))
        for s, acts in zip(ground.states, ground.actions, strict=True)
        for x in acts
    )
    assert a.outcome_start[-1] == len(a.next_state) < listed
    for i, state in enumerate(expected.states):
        for action in expected.actions[i]:
            j = ground.pair(i, action)
            assert ground.pair_state[j] == i and ground.action_list[a.action[j]] == action
            idx, prob = ground.row(i, action)
            listed = plain.transitions(state, action)
            assert idx.tolist() == [ground.index[s] for _, s, _ in listed]
            assert prob.tolist() == [p for p, _, _ in listed]
    assert flat_optimum(task, ground) == flat_optimum(plain, expected) > 0


def test_deterministic_classic_takes_15_steps_flat_and_recursively(registry, hierarchies):
    task = preset_task(registry, "taxi-classic")
    # 6 moves to B round the wall, pickup, 7 moves to R, putdown.
    assert bfs_steps(task) == 15
    assert flat_optimum(task) == 15.0
    for label, hierarchy in hierarchies.items():
        assert recursive_optimum(hierarchy, task) == 15.0, label


def test_small_layout_takes_6_steps(registry, hierarchies):
    task = preset_task(registry, "taxi-small")
    start = task.initial_state()
    assert start.values[:2] == (0, 4)
    assert (start.get("p0", "x"), start.get("p0", "y"), start.get("p0", "goal")) == (0, 1, "R")
    # Down the column from y=4 to B at y=1 (3 moves), pickup, up to R at y=2, putdown.
    assert bfs_steps(task) == 3 + 1 + 1 + 1
    assert flat_optimum(task) == 6.0
    for label, hierarchy in hierarchies.items():
        assert recursive_optimum(hierarchy, task) == 6.0, label


@pytest.mark.parametrize(("correct", "steps"), [(0.8, 7.0), (0.5, 10.0)])
def test_slippery_small_layout_matches_its_closed_form(hierarchies, correct, steps):
    # In a 1-wide column a slip hits the border, so a move succeeds with probability p:
    # 4 cells to travel take 4/p moves, plus pickup and putdown.
    assert 4 / correct + 2 == steps
    task = taxi("small", correct_move_probability=correct)
    assert flat_optimum(task) == pytest.approx(steps, abs=1e-9)
    for label, hierarchy in hierarchies.items():
        assert recursive_optimum(hierarchy, task) == pytest.approx(steps, abs=1e-9), label


def test_fickle_classic_flat_beats_the_expert_which_cannot_react_while_driving(
    registry, hierarchies
):
    task = preset_task(registry, "taxi-classic-fickle")
    ground = GroundModel(task)
    flat = flat_optimum(task, ground)
    assert flat == pytest.approx(plain_value_iteration(task), abs=1e-9)
    assert flat > 15.0
    assert recursive_optimum(hierarchies["rmax-flat"], task, ground) == pytest.approx(
        flat, abs=1e-9
    )
    expert = recursive_optimum(hierarchies["palm-et"], task, ground)
    assert expert == pytest.approx(expert_on_fickle(0.05), abs=1e-9)
    assert expert > flat + 1.0
    # HierGen's navigation also fixes its target cell when called: the same policy.
    assert recursive_optimum(hierarchies["palm-ht"], task, ground) == pytest.approx(
        expert, abs=1e-9
    )


@pytest.mark.parametrize("label", ["palm-et", "palm-ht", "rmax-flat"])
def test_option_models_agree_with_the_call_stack_chain(hierarchies, label):
    # Slips and fickle goals together make loops inside and between subtasks.
    task = taxi(correct_move_probability=0.8, fickle_probability=0.2)
    hierarchy = hierarchies[label]
    result = recursive_solution(hierarchy, task)
    assert result.finish_probability == pytest.approx(1.0, abs=1e-12)
    assert result.expected_steps == pytest.approx(
        call_stack_steps(result, task, hierarchy.root), rel=1e-10
    )
    assert result.expected_steps >= flat_optimum(task) - 1e-9


def test_each_subtask_optimises_its_own_objective_not_the_step_count(registry):
    # With slips and fickle goals, maximising E[0.99**T] is not minimising E[T]: the flat
    # hierarchy settles a little above the flat optimum.  Under gamma = 1 every route that
    # finishes is worth the goal reward alike, and the tie goes to the fewest steps.
    def gamma(value):
        return lambda data: data.setdefault("defaults", {}).update(gamma=value)

    task = taxi(correct_move_probability=0.8, fickle_probability=0.2)
    ground = GroundModel(task)
    flat = flat_optimum(task, ground)
    discounted = hierarchy_from(registry, "taxi-flat", gamma(0.99))
    undiscounted = hierarchy_from(registry, "taxi-flat", gamma(1.0))
    assert recursive_optimum(discounted, task, ground) > flat + 1e-3
    assert recursive_optimum(undiscounted, task, ground) == pytest.approx(flat, abs=1e-9)


def test_a_start_that_is_already_terminal_takes_no_steps(hierarchies):
    task = TaxiTask(LAYOUTS["classic"], [("R", "R")])
    assert flat_optimum(task) == 0.0
    assert recursive_optimum(hierarchies["palm-et"], task) == 0.0


def test_a_hierarchy_that_cannot_finish_takes_forever(registry):
    def moves_only(data):
        data["subtasks"]["root"]["children"] = [{"task": m} for m in MOVES]

    result = recursive_solution(hierarchy_from(registry, "taxi-flat", moves_only), taxi())
    assert result.expected_steps == np.inf
    assert result.finish_probability == 0.0


def test_the_abstraction_check_finds_a_navigation_blind_to_y(registry, hierarchies):
    def blind(data):
        data["subtasks"]["navigate"]["state"] = {"x": "taxi.x"}

    task = taxi()
    result = recursive_solution(hierarchy_from(registry, "taxi-expert", blind), task)
    checks = {c.subtask: c for c in result.checks}
    assert not result.abstraction_safe
    assert [name for name, c in checks.items() if not c.safe] == ["navigate(R)"]
    # From B to R the taxi passes (3, 0) and (3, 1), where only north is best, and (3, 2),
    # where only west is: no single move suits column 3.
    assert checks["navigate(R)"].conflicts == ((3,),)
    # Towards B, column 0 is met at (0, 3) (south and east tie; south is taken) and at
    # (0, 2) (only east): east would suit both, but the choices differ.
    assert (checks["navigate(B)"].conflicts, checks["navigate(B)"].mixed) == ((), 1)
    assert result.expected_steps == 15.0  # the ground policy itself is still optimal
    assert recursive_solution(hierarchies["palm-et"], task).abstraction_safe


def at_cell(task: Task, x: int, y: int) -> int:
    """Index of the start state with the taxi moved to (x, y)."""
    moved = State(task.layout, (x, y, *task.initial_state().values[2:]))
    return GroundModel(task).index[moved]


@pytest.mark.parametrize(
    ("cell", "tied", "taken"),
    [
        ((0, 3), ["south", "east"], "south"),  # 6 moves either way round the walls
        ((4, 4), ["south", "west"], "south"),  # 5 moves down column 4 or 3
        ((1, 2), ["east"], "east"),
    ],
)
def test_children_tied_for_the_objective_go_to_the_first_offered(hierarchies, cell, tied, taken):
    task = taxi()
    navigate = recursive_solution(hierarchies["palm-et"], task).solutions["navigate(B)"]
    i = at_cell(task, *cell)
    assert [ref.label for ref in navigate.optimal_children(i)] == tied
    assert navigate.chosen(i).action == Action(taken)


def test_report_lists_the_flat_optimum_and_every_agent(registry, hierarchies):
    report = optimum_report(hierarchies, preset_task(registry, "taxi-classic"))
    lines = report.splitlines()
    assert lines[0].startswith("TaxiTask(5x5, passengers=1): 101 reachable ground states")
    rows = {line.split()[0]: line.split() for line in lines[4:8]}
    assert rows["flat"][3] == "15.0000"
    for label, name in [
        ("palm-et", "taxi-expert"),
        ("palm-ht", "taxi-hiergen"),
        ("rmax-flat", "taxi-flat"),
    ]:
        assert rows[label][1:4] == [name, "15.0000", "+0.0000"]
        assert rows[label][6] == "safe"


def test_a_subtask_whose_goal_holds_nowhere_is_named(registry, hierarchies):
    # navigate's goal can never hold on a 5 x 5 grid; a static check cannot see it (both
    # sides are ints), the exact analysis can: each grounding is named by palm optimum.
    def off_the_grid(data):
        data["subtasks"]["navigate"]["goal"] = "taxi.x == d.x + 10 and taxi.y == d.y"

    broken = hierarchy_from(registry, "taxi-expert", off_the_grid)
    task = preset_task(registry, "taxi-classic")
    result = recursive_solution(broken, task)
    assert result.expected_steps == np.inf
    assert result.goal_never_reached == tuple(f"navigate({d})" for d in "BGRY")
    assert recursive_solution(hierarchies["palm-et"], task).goal_never_reached == ()
    report = optimum_report({"et": broken}, task)
    assert "et: navigate(R) can never reach its goal: it holds at none of the 101" in report
