"""Taxi: walls, slippery and fickle distributions, rewards, optimal episodes, sampling."""

from __future__ import annotations

import math
import pickle
from collections import Counter, deque

import numpy as np
import pluggy
import pytest
from pydantic import ValidationError

from palm_framework import hookspecs
from palm_framework.domains import taxi as taxi_module
from palm_framework.domains.taxi import TaxiDomain, TaxiOptions, TaxiTask
from palm_framework.protocols import Domain, Task
from palm_framework.state import Action, State

NORTH, SOUTH, EAST, WEST = (Action(m) for m in ("north", "south", "east", "west"))
DELTA = {NORTH: (0, 1), SOUTH: (0, -1), EAST: (1, 0), WEST: (-1, 0)}
DEPOTS = ("R", "G", "B", "Y")


def make(layout: str = "classic", seed: int = 0, **options) -> TaxiTask:
    return TaxiDomain().sample_task(
        TaxiOptions(layout=layout, **options), np.random.default_rng(seed)
    )


def pickup(p: str = "p0") -> Action:
    return Action("pickup", (p,))


def putdown(p: str = "p0") -> Action:
    return Action("putdown", (p,))


def taxi_at(state: State, x: int, y: int) -> State:
    """``state`` with the taxi moved to (x, y); riders are not moved (use ``riding``)."""
    return state.replace([("taxi", "x", x), ("taxi", "y", y)])


def riding(task: TaxiTask, x: int, y: int, goal: str = "R", p: str = "p0", spent=False) -> State:
    """The initial state with the taxi on (x, y) and passenger ``p`` riding with ``goal``."""
    s = taxi_at(task.initial_state(), x, y)
    return s.replace(
        [
            (p, "x", x),
            (p, "y", y),
            (p, "in_taxi", True),
            (p, "goal", goal),
            (p, "fickle_spent", spent),
        ]
    )


def pos(state: State) -> tuple[int, int]:
    return state.get("taxi", "x"), state.get("taxi", "y")


def only(task: TaxiTask, state: State, action: Action) -> tuple[State, float]:
    """The single outcome of a deterministic transition."""
    outcomes = task.transitions(state, action)
    assert len(outcomes) == 1
    p, nxt, reward = outcomes[0]
    assert p == 1.0
    return nxt, reward


def dist(task: TaxiTask, state: State, action: Action) -> dict[State, float]:
    outcomes = task.transitions(state, action)
    states = [s for _, s, _ in outcomes]
    assert len(states) == len(set(states)), "next states must be merged"
    assert sum(p for p, _, _ in outcomes) == pytest.approx(1.0)
    return {s: p for p, s, _ in outcomes}


# --------------------------------------------------------------------------- options, protocol


def test_options_defaults_and_validation():
    o = TaxiOptions()
    assert (o.layout, o.passengers, o.correct_move_probability) == ("classic", 1, 1.0)
    assert (o.fickle_probability, o.fickle_mode, o.rewards, o.step_cap) == (
        0.0,
        "per_step",
        "palm",
        100000,
    )
    assert TaxiOptions(correct_move_probability=1.0, fickle_probability=1.0).fickle_probability == 1
    bad = [
        {"colour": "red"},
        {"layout": "huge"},
        {"passengers": 0},
        {"correct_move_probability": 0.0},
        {"correct_move_probability": 1.01},
        {"fickle_probability": -0.1},
        {"fickle_probability": 1.1},
        {"fickle_mode": "always"},
        {"rewards": "other"},
    ]
    for kwargs in bad:
        with pytest.raises(ValidationError):
            TaxiOptions(**kwargs)


def test_every_option_is_described_in_the_schema():
    props = TaxiOptions.model_json_schema()["properties"]
    assert set(props) == set(TaxiOptions.model_fields)
    assert all(props[name].get("description") for name in props)


def test_domain_declares_classes_primitives_and_helpers():
    d = TaxiDomain()
    assert isinstance(d, Domain)
    assert d.name == "taxi" and d.Options is TaxiOptions
    assert dict(d.classes["taxi"].attributes) == {"x": "int", "y": "int"}
    assert dict(d.classes["passenger"].attributes) == {
        "x": "int",
        "y": "int",
        "in_taxi": "bool",
        "goal": "depot",
        "fickle_spent": "bool",
    }
    assert d.classes["depot"].static and not d.classes["taxi"].static
    assert not d.classes["passenger"].static
    assert {n: p.params for n, p in d.primitives.items()} == {
        "north": (),
        "south": (),
        "east": (),
        "west": (),
        "pickup": ("passenger",),
        "putdown": ("passenger",),
    }
    assert {n: h.params for n, h in d.helpers.items()} == {
        "depot_at": ("x", "y"),
        "passenger_at_goal": ("p",),
    }


def test_task_satisfies_protocol_and_exposes_statics():
    task = make(step_cap=77, passengers=2)
    assert isinstance(task, Task)
    assert task.domain == "taxi" and task.step_cap == 77
    assert task.static_objects == {
        "depot": {
            "R": {"x": 0, "y": 4},
            "G": {"x": 4, "y": 4},
            "B": {"x": 3, "y": 0},
            "Y": {"x": 0, "y": 0},
        }
    }
    assert list(task.layout.objects) == ["taxi", "passenger"]
    assert task.layout.objects["passenger"] == ("p0", "p1")
    assert task.layout.size == 2 + 2 * 5
    actions = task.actions(task.initial_state())
    assert list(actions) == [
        NORTH,
        SOUTH,
        EAST,
        WEST,
        pickup("p0"),
        pickup("p1"),
        putdown("p0"),
        putdown("p1"),
    ]
    assert all(isinstance(a, Action) for a in actions)


def test_classic_initial_state():
    s = make().initial_state()
    assert s.as_dict() == {
        "taxi": {"x": 0, "y": 3},
        "p0": {"x": 3, "y": 0, "in_taxi": False, "goal": "R", "fickle_spent": False},
    }


def test_unknown_action_and_helper_raise():
    task = make()
    s = task.initial_state()
    for bad in (Action("fly"), Action("pickup"), Action("pickup", ("p9",))):
        with pytest.raises(ValueError):
            task.step(s, bad, np.random.default_rng(0))
    with pytest.raises(KeyError):
        task.helper("nope")


def test_task_pickles():
    task = make(correct_move_probability=0.85, passengers=2)
    clone = pickle.loads(pickle.dumps(task))
    assert clone.initial_state() == task.initial_state()
    assert clone.transitions(clone.initial_state(), NORTH)[0][0] == pytest.approx(0.85)


def test_hook_registers_the_domains():
    seen = []
    taxi_module.register_domains(lambda name, cls: seen.append((name, cls)))
    assert seen == [("taxi", TaxiDomain), ("taxi-fuel", taxi_module.FuelTaxiDomain)]
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    pm.register(taxi_module)
    seen.clear()
    pm.hook.register_domains(register=lambda name, cls: seen.append((name, cls)))
    assert seen == [("taxi", TaxiDomain), ("taxi-fuel", taxi_module.FuelTaxiDomain)]


# --------------------------------------------------------------------------- walls


def move_from(task: TaxiTask, x: int, y: int, action: Action) -> tuple[int, int]:
    nxt, reward = only(task, taxi_at(task.initial_state(), x, y), action)
    assert reward == pytest.approx(-0.05)
    return pos(nxt)


def assert_blocked(task: TaxiTask, x: int, y: int, action: Action) -> None:
    assert move_from(task, x, y, action) == (x, y), f"{action} from {(x, y)} should be blocked"


def assert_open(task: TaxiTask, x: int, y: int, action: Action) -> None:
    dx, dy = DELTA[action]
    assert move_from(task, x, y, action) == (x + dx, y + dy), f"{action} from {(x, y)} is open"


@pytest.mark.parametrize(
    ("wall_x", "rows", "open_rows"),
    [(1, (0, 1), (2, 3, 4)), (3, (0, 1), (2, 3, 4)), (2, (3, 4), (0, 1, 2))],
)
def test_classic_vertical_walls_block_both_sides(wall_x, rows, open_rows):
    task = make()
    for y in rows:
        assert_blocked(task, wall_x - 1, y, EAST)
        assert_blocked(task, wall_x, y, WEST)
    for y in open_rows:
        assert_open(task, wall_x - 1, y, EAST)
        assert_open(task, wall_x, y, WEST)


def test_classic_border_and_open_moves():
    task = make()
    for i in range(5):
        assert_blocked(task, i, 4, NORTH)
        assert_blocked(task, i, 0, SOUTH)
        assert_blocked(task, 4, i, EAST)
        assert_blocked(task, 0, i, WEST)
    for action in DELTA:
        assert_open(task, 2, 2, action)
    # 20 border moves, 3 walls x 2 rows x 2 sides: nothing else is blocked.
    assert len(task.blocked) == 20 + 12


def test_large_layout_walls():
    task = make("large")
    assert (task.width, task.height) == (20, 20)
    assert pos(task.initial_state()) == (0, 12)
    # vertical (5,0,10), (15,0,10): rows 0..9; (10,10,10): rows 10..19
    for wall_x, rows in ((5, range(10)), (15, range(10)), (10, range(10, 20))):
        for y in (rows[0], rows[-1]):
            assert_blocked(task, wall_x - 1, y, EAST)
            assert_blocked(task, wall_x, y, WEST)
    assert_open(task, 4, 10, EAST)
    assert_open(task, 15, 10, WEST)
    assert_open(task, 9, 9, EAST)
    # horizontal (8,6,5), (0,15,5), (8,15,5): columns x..x+4; (16,15,5) clipped to 16..19
    for start_x, wall_y, last_x in ((8, 6, 12), (0, 15, 4), (8, 15, 12), (16, 15, 19)):
        for x in (start_x, last_x):
            assert_blocked(task, x, wall_y - 1, NORTH)
            assert_blocked(task, x, wall_y, SOUTH)
    for x, wall_y in ((7, 6), (13, 6), (5, 15), (7, 15), (13, 15), (15, 15)):
        assert_open(task, x, wall_y - 1, NORTH)
        assert_open(task, x, wall_y, SOUTH)
    # border 4 x 20; vertical 3 x 10 x 2; horizontal (5 + 5 + 5 + 4) x 2
    assert len(task.blocked) == 80 + 60 + 38


def test_small_and_medium_layouts():
    small = make("small")
    assert (small.width, small.height) == (1, 5)
    assert small.depots == {"Y": (0, 0), "B": (0, 1), "R": (0, 2), "G": (0, 3)}
    assert len(small.blocked) == 5 * 2 + 2  # east and west everywhere, plus top and bottom
    medium = make("medium")
    assert (medium.width, medium.height) == (4, 4)
    assert medium.depots == {"R": (0, 3), "G": (3, 3), "Y": (0, 0), "B": (3, 0)}
    assert pos(medium.initial_state()) == (1, 1)
    assert len(medium.blocked) == 16


# --------------------------------------------------------------------------- slippery, fickle


def test_slippery_move_distribution():
    task = make(correct_move_probability=0.85)
    s = taxi_at(task.initial_state(), 2, 2)
    d = {pos(n): p for n, p in dist(task, s, NORTH).items()}
    assert d == pytest.approx({(2, 3): 0.85, (3, 2): 0.075, (1, 2): 0.075})
    d = {pos(n): p for n, p in dist(task, s, EAST).items()}
    assert d == pytest.approx({(3, 2): 0.85, (2, 3): 0.075, (2, 1): 0.075})
    assert all(r == pytest.approx(-0.05) for _, _, r in task.transitions(s, NORTH))


def test_slippery_outcomes_that_coincide_are_merged():
    task = make(correct_move_probability=0.85)
    corner = taxi_at(task.initial_state(), 0, 0)
    # west is the border, south is the border: both leave the taxi in place
    d = {pos(n): p for n, p in dist(task, corner, WEST).items()}
    assert d == pytest.approx({(0, 0): 0.925, (0, 1): 0.075})
    # north from (1, 0): west slips into the wall at x = 1
    d = {pos(n): p for n, p in dist(task, taxi_at(task.initial_state(), 1, 0), NORTH).items()}
    assert d == pytest.approx({(1, 1): 0.85, (2, 0): 0.075, (1, 0): 0.075})
    # small layout: east and west are both walls, so they merge with each other
    small = make("small", correct_move_probability=0.85)
    d = {pos(n): p for n, p in dist(small, taxi_at(small.initial_state(), 0, 2), NORTH).items()}
    assert d == pytest.approx({(0, 3): 0.85, (0, 2): 0.15})


def goals(d: dict[State, float], p: str = "p0") -> dict[str, float]:
    out: Counter[str] = Counter()
    for s, prob in d.items():
        out[s.get(p, "goal")] += prob
    return dict(out)


@pytest.mark.parametrize(("x", "y"), [(2, 2), (2, 4)])  # open move, then blocked by the border
def test_fickle_per_step_changes_goal_after_any_move(x, y):
    task = make(fickle_probability=0.05)
    d = dist(task, riding(task, x, y, goal="R"), NORTH)
    assert goals(d) == pytest.approx({"R": 0.95, "G": 0.05 / 3, "B": 0.05 / 3, "Y": 0.05 / 3})
    target = (x, min(y + 1, 4))
    for s in d:
        assert pos(s) == target and (s.get("p0", "x"), s.get("p0", "y")) == target
        assert s.get("p0", "in_taxi") and not s.get("p0", "fickle_spent")


def test_fickle_needs_a_rider_and_a_move():
    task = make(fickle_probability=0.05)
    nxt, _ = only(task, taxi_at(task.initial_state(), 2, 2), NORTH)
    assert nxt.get("p0", "goal") == "R"
    on_b = taxi_at(task.initial_state(), 3, 0)
    nxt, _ = only(task, on_b, pickup())
    assert nxt.get("p0", "goal") == "R"
    nxt, _ = only(task, riding(task, 2, 2), putdown())  # illegal: road
    assert nxt.get("p0", "goal") == "R"


def test_fickle_per_step_touches_only_the_first_rider():
    task = make(fickle_probability=0.05, passengers=2)
    both = riding(task, 2, 2, goal="R").replace(
        [("p1", "x", 2), ("p1", "y", 2), ("p1", "in_taxi", True), ("p1", "goal", "G")]
    )
    d = dist(task, both, NORTH)
    assert len(d) == 4 and goals(d, "p1") == pytest.approx({"G": 1.0})
    assert goals(d, "p0")["R"] == pytest.approx(0.95)
    only_p1 = riding(task, 2, 2, goal="G", p="p1")
    d = dist(task, only_p1, NORTH)
    assert goals(d, "p1") == pytest.approx({"G": 0.95, "R": 0.05 / 3, "B": 0.05 / 3, "Y": 0.05 / 3})
    assert goals(d, "p0") == pytest.approx({"R": 1.0})


def test_slippery_and_fickle_combine_as_a_product():
    task = make(correct_move_probability=0.85, fickle_probability=0.05)
    d = dist(task, riding(task, 2, 2, goal="R"), NORTH)
    assert len(d) == 12
    for s, p in d.items():
        p_move = 0.85 if pos(s) == (2, 3) else 0.075
        p_goal = 0.95 if s.get("p0", "goal") == "R" else 0.05 / 3
        assert p == pytest.approx(p_move * p_goal)


def test_fickle_once_changes_goal_only_at_first_move_after_pickup():
    task = make(fickle_probability=0.3, fickle_mode="once")
    d = dist(task, riding(task, 2, 4, goal="R"), NORTH)  # a blocked move counts
    assert goals(d) == pytest.approx({"R": 0.7, "G": 0.1, "B": 0.1, "Y": 0.1})
    assert all(s.get("p0", "fickle_spent") and pos(s) == (2, 4) for s in d)
    spent = riding(task, 2, 2, goal="G", spent=True)
    nxt, _ = only(task, spent, NORTH)
    assert nxt.get("p0", "goal") == "G" and nxt.get("p0", "fickle_spent")
    # no rider: nothing is rolled, fickle_spent stays False
    nxt, _ = only(task, taxi_at(task.initial_state(), 2, 2), NORTH)
    assert not nxt.get("p0", "fickle_spent")
    # a spent passenger put down and picked up again keeps its goal
    s, _ = only(task, riding(task, 4, 4, goal="R", spent=True), putdown())
    s, _ = only(task, s, pickup())
    assert s.get("p0", "fickle_spent")
    nxt, _ = only(task, s, SOUTH)
    assert nxt.get("p0", "goal") == "R"


def test_fickle_once_rolls_for_every_fresh_rider():
    task = make(fickle_probability=0.3, fickle_mode="once", passengers=2)
    both = riding(task, 2, 2, goal="R").replace(
        [("p1", "x", 2), ("p1", "y", 2), ("p1", "in_taxi", True), ("p1", "goal", "G")]
    )
    d = dist(task, both, NORTH)
    assert len(d) == 16
    assert goals(d, "p0")["R"] == pytest.approx(0.7) and goals(d, "p1")["G"] == pytest.approx(0.7)
    assert all(s.get("p0", "fickle_spent") and s.get("p1", "fickle_spent") for s in d)


def test_fickle_spent_stays_false_in_per_step_mode():
    task = make(fickle_probability=0.5)
    for s in dist(task, riding(task, 2, 2), NORTH):
        assert not s.get("p0", "fickle_spent")


def test_riding_passenger_moves_with_the_taxi():
    task = make()
    nxt, _ = only(task, riding(task, 2, 2), WEST)
    assert pos(nxt) == (1, 2) and (nxt.get("p0", "x"), nxt.get("p0", "y")) == (1, 2)
    waiting, _ = only(task, taxi_at(task.initial_state(), 2, 2), WEST)
    assert (waiting.get("p0", "x"), waiting.get("p0", "y")) == (3, 0)


# --------------------------------------------------------------------------- rewards, terminal


@pytest.mark.parametrize(
    ("scheme", "step", "illegal", "complete"),
    [("palm", -0.05, -0.55, 0.95), ("dietterich", -1.0, -10.0, 20.0)],
)
def test_pickup_and_putdown_rewards(scheme, step, illegal, complete):
    task = make(rewards=scheme)
    rng = np.random.default_rng(0)
    start = task.initial_state()
    # illegal pickup: not on the passenger's cell; the state is unchanged
    nxt, r = only(task, start, pickup())
    assert nxt == start and r == pytest.approx(illegal)
    assert task.step(start, pickup(), rng) == (start, pytest.approx(illegal), False)
    # illegal putdown: passenger not in the taxi
    on_b = taxi_at(start, 3, 0)
    nxt, r = only(task, on_b, putdown())
    assert nxt == on_b and r == pytest.approx(illegal)
    # legal pickup
    aboard, r = only(task, on_b, pickup())
    assert aboard.get("p0", "in_taxi") and r == pytest.approx(step)
    # illegal: picking up a rider again
    nxt, r = only(task, aboard, pickup())
    assert nxt == aboard and r == pytest.approx(illegal)
    # illegal putdown on the road
    road = riding(task, 2, 2)
    nxt, r = only(task, road, putdown())
    assert nxt == road and r == pytest.approx(illegal)
    # putdown at the wrong depot is legal: the passenger stays there
    at_g, r = only(task, riding(task, 4, 4, goal="R"), putdown())
    assert r == pytest.approx(step) and not task.is_terminal(at_g)
    assert at_g.get("p0", "in_taxi") is False
    assert (at_g.get("p0", "x"), at_g.get("p0", "y")) == (4, 4)
    again, r = only(task, at_g, pickup())
    assert again.get("p0", "in_taxi") and r == pytest.approx(step)
    # delivery finishes the task
    done, r = only(task, riding(task, 0, 4, goal="R"), putdown())
    assert r == pytest.approx(complete) and task.is_terminal(done)
    assert task.step(riding(task, 0, 4), putdown(), rng) == (done, pytest.approx(complete), True)
    # moves cost a step
    assert task.step(start, NORTH, rng)[1] == pytest.approx(step)


@pytest.mark.parametrize(
    ("scheme", "first", "second"), [("palm", -0.05, 0.95), ("dietterich", 20, 20)]
)
def test_delivery_rewards_with_two_passengers(scheme, first, second):
    task = make(rewards=scheme, passengers=2)
    s = riding(task, 0, 4, goal="R").replace(
        [("p1", "x", 0), ("p1", "y", 4), ("p1", "in_taxi", True), ("p1", "goal", "R")]
    )
    s, r = only(task, s, putdown("p0"))
    assert r == pytest.approx(first) and not task.is_terminal(s)
    s, r = only(task, s, putdown("p1"))
    assert r == pytest.approx(second) and task.is_terminal(s)


def test_terminal_requires_every_passenger_out_on_its_goal():
    task = make(passengers=2, seed=3)
    assert not task.is_terminal(task.initial_state())
    one_done = task.initial_state().replace([("p0", "x", 0), ("p0", "y", 4)])
    assert not task.is_terminal(one_done)
    goal1 = task.static_objects["depot"][task.initial_state().get("p1", "goal")]
    both = one_done.replace([("p1", "x", goal1["x"]), ("p1", "y", goal1["y"])])
    assert task.is_terminal(both)
    assert not task.is_terminal(both.replace([("p1", "in_taxi", True)]))
    single = make()
    assert not single.is_terminal(riding(single, 0, 4, goal="R"))
    assert single.is_terminal(single.initial_state().replace([("p0", "x", 0), ("p0", "y", 4)]))
    # stepping on from a finished task stays finished, with no bonus
    finished = single.initial_state().replace([("p0", "x", 0), ("p0", "y", 4)])
    _, r, done = single.step(finished, SOUTH, np.random.default_rng(0))
    assert done and r == pytest.approx(-0.05)


def test_helpers():
    task = make()
    s = task.initial_state()
    depot_at = task.helper("depot_at")
    assert [depot_at(s, *xy) for xy in ((0, 4), (4, 4), (3, 0), (0, 0))] == list("RGBY")
    assert depot_at(s, 2, 2) is None
    at_goal = task.helper("passenger_at_goal")
    assert not at_goal(s, "p0")
    assert at_goal(s.replace([("p0", "x", 0), ("p0", "y", 4)]), "p0")
    assert not at_goal(riding(task, 0, 4, goal="R"), "p0")


# --------------------------------------------------------------------------- optimal episodes


def shortest_episode(task: TaxiTask) -> list[float]:
    """Breadth-first search over the deterministic task: the rewards of a shortest episode."""
    start = task.initial_state()
    parent: dict[State, tuple[State, float] | None] = {start: None}
    queue = deque([start])
    while queue:
        s = queue.popleft()
        if task.is_terminal(s):
            rewards = []
            while parent[s] is not None:
                s, r = parent[s]
                rewards.append(r)
            return rewards[::-1]
        for a in task.actions(s):
            nxt, r = only(task, s, a)
            if nxt not in parent:
                parent[nxt] = (s, r)
                queue.append(nxt)
    raise AssertionError("goal unreachable")


@pytest.mark.parametrize(
    ("layout", "scheme", "steps", "total"),
    [
        ("classic", "palm", 15, 14 * -0.05 + 0.95),
        ("classic", "dietterich", 15, 14 * -1 + 20),
        ("small", "palm", 6, 5 * -0.05 + 0.95),
    ],
)
def test_optimal_episode_length(layout, scheme, steps, total):
    rewards = shortest_episode(make(layout, rewards=scheme))
    assert len(rewards) == steps
    assert sum(rewards) == pytest.approx(total)


# --------------------------------------------------------------------------- sampling


def assert_frequencies_match(task: TaxiTask, state: State, action: Action, n: int = 40000):
    rng = np.random.default_rng(12345)
    expected = dist(task, state, action)
    counts = Counter(task.step(state, action, rng)[0] for _ in range(n))
    assert set(counts) <= set(expected)
    for s, p in expected.items():
        tolerance = 4.5 * math.sqrt(p * (1 - p) / n) + 1e-9
        assert abs(counts[s] / n - p) <= tolerance, (s, counts[s] / n, p)


def test_step_frequencies_match_transitions_per_step():
    task = make(correct_move_probability=0.85, fickle_probability=0.05)
    assert_frequencies_match(task, riding(task, 1, 0, goal="R"), NORTH)  # includes a merge


def test_step_frequencies_match_transitions_once():
    task = make(correct_move_probability=0.7, fickle_probability=0.3, fickle_mode="once")
    assert_frequencies_match(task, riding(task, 0, 0, goal="B"), WEST)


def test_step_is_reproducible_from_the_seed():
    task = make(correct_move_probability=0.85, fickle_probability=0.05)
    moves = [NORTH, EAST, SOUTH, WEST] * 10

    def run(seed: int) -> list[State]:
        rng, s, out = np.random.default_rng(seed), riding(task, 2, 2), []
        for a in moves:
            s = task.step(s, a, rng)[0]
            out.append(s)
        return out

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_sample_task_is_seeded():
    def draw(seed: int) -> State:
        return make("medium", seed=seed, passengers=3).initial_state()

    assert draw(5) == draw(5)
    assert len({draw(seed) for seed in range(20)}) > 1


def test_medium_passenger_is_random_with_a_different_goal():
    starts = Counter()
    for seed in range(200):
        task = make("medium", seed=seed)
        s = task.initial_state()
        xy = (s.get("p0", "x"), s.get("p0", "y"))
        start = task.helper("depot_at")(s, *xy)
        assert start is not None and start != s.get("p0", "goal")
        assert not s.get("p0", "in_taxi") and pos(s) == (1, 1)
        starts[start] += 1
    assert set(starts) == set(DEPOTS)


def test_extra_passengers_start_on_a_depot_with_another_goal():
    pairs = Counter()
    for seed in range(100):
        task = make(seed=seed, passengers=4)
        s = task.initial_state()
        assert (s.get("p0", "x"), s.get("p0", "y"), s.get("p0", "goal")) == (3, 0, "R")
        for p in ("p1", "p2", "p3"):
            start = task.helper("depot_at")(s, s.get(p, "x"), s.get(p, "y"))
            assert start is not None and start != s.get(p, "goal")
            pairs[(start, s.get(p, "goal"))] += 1
    assert len(pairs) == 12  # every ordered pair of distinct depots turns up


# --------------------------------------------------------------------------- rendering


def test_render_shows_grid_depots_taxi_and_passengers():
    task = make()
    text = task.render(task.initial_state())
    lines = text.splitlines()
    for letter in DEPOTS:
        assert letter in text
    assert lines[0] == "+-------------------+" and lines[6] == lines[0]
    assert lines[1] == "|R  :   |   :   :G  |"
    assert lines[2] == "| T :   |   :   :   |"
    assert lines[5] == "|Y  |   :   |B 0:   |"
    assert "p0: at B (3, 0), goal R" in lines
    assert "p0: in taxi, goal R" in task.render(riding(task, 2, 2))


def test_render_draws_horizontal_walls():
    task = make("large")
    lines = task.render(task.initial_state()).splitlines()
    wall_lines = [line for line in lines if "---" in line and not line.startswith("+")]
    assert len(wall_lines) == 2  # between rows 15/14 and 6/5
    assert all(len(line) == len(lines[0]) for line in lines[:23])
