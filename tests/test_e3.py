"""E3: balanced wandering, exploit or explore per known state, the model the planner sees,
versions, saving, and PALM with E3 in every subtask on deterministic classic Taxi.

The learner is loaded through the real plugin machinery (``load_plugins(extra=...)``), so
these tests do not depend on its entry point being declared yet.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from palm_framework.abstract_space import AbstractSpace, Ending
from palm_framework.agent.palm import PalmAgent
from palm_framework.domains.taxi import TaxiDomain, TaxiOptions
from palm_framework.hierarchy.loader import check_hierarchy, read_json
from palm_framework.learners import e3 as e3_module
from palm_framework.learners.e3 import E3, Choice, E3Settings, StateValues
from palm_framework.planners.value_iteration import ValueIteration, ValueIterationSettings
from palm_framework.plugins import (
    PluginRegistry,
    describe,
    load_plugins,
    validate_settings,
)
from palm_framework.protocols import (
    IMAGINED,
    LearnedModel,
    LearnerContext,
    ModelLearner,
    Outcome,
    PseudoRewards,
)

HIERARCHIES = Path(__file__).resolve().parents[1] / "hierarchies"
REWARDS = PseudoRewards(goal=10.0, failure=-10.0, step=-1.0)
PRECISE = ValueIterationSettings(max_delta=1e-12, max_sweeps=100_000)


def make_e3(space: AbstractSpace, gamma: float = 0.9, **settings: object) -> E3:
    context = LearnerContext(space, gamma, REWARDS, np.random.default_rng(0))
    return E3(E3Settings(**settings), context)


def planner(seed: int = 0) -> ValueIteration:
    return ValueIteration(PRECISE, np.random.default_rng(seed))


# --------------------------------------------------------------------------- plugin


@pytest.fixture(scope="module")
def registry() -> PluginRegistry:
    """Taxi, value iteration and the hierarchies from their entry points, E3 directly."""
    found = load_plugins(only=("taxi", "value_iteration", "hierarchies"), extra=[("e3", e3_module)])
    assert found.problems == []
    return found


def test_registered_through_the_plugin_machinery_with_its_settings() -> None:
    registry = load_plugins(only=(), extra=[("e3", e3_module)])
    assert registry.problems == []
    assert list(registry.learners) == ["e3"]
    assert registry.learner("e3") is E3
    assert registry.learners["e3"].package == "(built in)"
    text = describe(registry)
    assert "  learner e3  (Settings: E3Settings)" in text
    assert "    m: int = 5  -- Tries of every action of a state before it is known." in text
    assert "    threshold_units: Literal['gap', 'goal_fraction', 'absolute'] = 'gap'" in text

    settings = validate_settings(E3, {"m": 2, "exploit_threshold": 0.5})
    assert settings == E3Settings(m=2, exploit_threshold=0.5)
    defaults = E3Settings()
    assert (defaults.m, defaults.exploit_threshold, defaults.threshold_units) == (5, 0.01, "gap")
    assert defaults.vmax is None
    for bad in ({"m": 0}, {"threshold_units": "percent"}, {"treshold": 1}):
        with pytest.raises(ValidationError):
            E3Settings(**bad)


def test_satisfies_the_protocols() -> None:
    space = AbstractSpace()
    space.observe("a", Ending.RUNNING, (0,))
    learner = make_e3(space)
    assert isinstance(learner, ModelLearner)
    assert isinstance(learner.model, LearnedModel)
    assert learner.model.gamma == 0.9


# --------------------------------------------------------------------------- wandering


def test_unknown_state_ranks_actions_by_fewest_tries() -> None:
    space = AbstractSpace()
    a = space.observe("a", Ending.RUNNING, (0, 1, 2))
    b = space.observe("b", Ending.RUNNING, (0,))
    learner = make_e3(space, m=3)
    for action, tries in ((0, 2), (2, 1)):
        for _ in range(tries):
            assert learner.update(a, action, b, -1.0, 1) is False
    model = learner.model
    assert [tuple(model.outcomes(a, x)) for x in (0, 1, 2)] == [
        (Outcome(1.0, IMAGINED, 1 / 3, 1),),
        (Outcome(1.0, IMAGINED, 1.0, 1),),
        (Outcome(1.0, IMAGINED, 2 / 3, 1),),
    ]
    assert learner.choice(a) is Choice.WANDER
    assert {planner(seed).plan(model, a) for seed in range(20)} == {1}


def test_balanced_wandering_tries_each_action_m_times_then_the_state_is_known() -> None:
    space = AbstractSpace()
    a = space.observe("a", Ending.RUNNING, (0, 1, 2))
    goal = space.observe("goal", Ending.GOAL, ())
    learner = make_e3(space, m=4)
    vi = planner(seed=3)
    picked = []
    for step in range(12):
        action = vi.plan(learner.model, a)
        tries = [learner.tries(a, x) for x in (0, 1, 2)]
        assert tries[action] == min(tries), (step, tries, action)
        if step % 3 == 0:  # rounds: every action tried equally often before each
            assert tries == [step // 3] * 3
        assert not learner.is_known_state(a)
        picked.append(action)
        # action 2 reaches the goal, the others come back: only the counts matter here
        learner.update(a, action, goal if action == 2 else a, 10.0 if action == 2 else -1.0, 1)
    assert sorted(picked) == [0] * 4 + [1] * 4 + [2] * 4
    assert learner.is_known_state(a) and learner.choice(a) is Choice.EXPLOIT
    assert vi.plan(learner.model, a) == 2  # now it exploits: the goal, not a loop
    assert learner.values(a) == StateValues(10.0, 10.0, 0.0)


def test_ties_between_least_tried_actions_are_broken_by_the_planner() -> None:
    space = AbstractSpace()
    a = space.observe("a", Ending.RUNNING, (0, 1, 2))
    learner = make_e3(space, m=2)
    learner.update(a, 2, a, 0.0, 1)
    chosen = {planner(seed).plan(learner.model, a) for seed in range(30)}
    assert chosen == {0, 1}


# --------------------------------------------------------------------------- known states

#   s0 --0--> s1 --0--> s2 --0--> G (goal, +10)
#   s0 --1--> U (unknown)   s1 --1--> s0   s2 --1--> s1      every other step -1, gamma 0.9
# exploitation:  V(s2) = 10, V(s1) = -1 + 9 = 8, V(s0) = max(-1 + 7.2, -1 + 0) = 6.2
# optimistic:    U worth vmax = 10, so V(s0) = max(6.2, -1 + 9) = 8; V(s1) = 8, V(s2) = 10
# exploration:   1 for reaching U: V(s0) = 0.9, V(s1) = 0.81, V(s2) = 0.729
CHAIN_VALUES = {
    "s0": StateValues(6.2, 8.0, 0.9),
    "s1": StateValues(8.0, 8.0, 0.81),
    "s2": StateValues(10.0, 10.0, 0.729),
}


def chain(gamma: float = 0.9, **settings: object) -> tuple[E3, dict[str, int]]:
    space = AbstractSpace()
    ids = {name: space.observe(name, Ending.RUNNING, (0, 1)) for name in ("s0", "s1", "s2", "U")}
    ids["G"] = space.observe("G", Ending.GOAL, ())
    learner = make_e3(space, gamma=gamma, m=1, **settings)
    edges = [
        ("s0", 0, "s1", -1.0),
        ("s0", 1, "U", -1.0),
        ("s1", 0, "s2", -1.0),
        ("s1", 1, "s0", -1.0),
        ("s2", 0, "G", 10.0),
        ("s2", 1, "s1", -1.0),
    ]
    for s, action, s2, r in edges:
        learner.update(ids[s], action, ids[s2], r, 1)
    return learner, ids


@pytest.mark.parametrize(
    ("settings", "choices"),
    [
        # gap: s0's exploitation is 1.8 below its optimistic value
        ({"exploit_threshold": 1.0}, "explore exploit exploit"),
        ({"exploit_threshold": 1.8}, "exploit exploit exploit"),
        ({"exploit_threshold": 2.0}, "exploit exploit exploit"),
        ({}, "explore exploit exploit"),
        ({"exploit_threshold": 6.2, "threshold_units": "absolute"}, "exploit exploit exploit"),
        ({"exploit_threshold": 6.5, "threshold_units": "absolute"}, "explore exploit exploit"),
        ({"exploit_threshold": 9.0, "threshold_units": "absolute"}, "explore explore exploit"),
        ({"exploit_threshold": 0.6, "threshold_units": "goal_fraction"}, "exploit exploit exploit"),
        (
            {"exploit_threshold": 0.65, "threshold_units": "goal_fraction"},
            "explore exploit exploit",
        ),
        (
            {"exploit_threshold": 0.81, "threshold_units": "goal_fraction"},
            "explore explore exploit",
        ),
    ],
)
def test_known_states_exploit_or_explore_by_their_computed_values(
    settings: dict[str, object], choices: str
) -> None:
    learner, ids = chain(**settings)
    for name, expected in CHAIN_VALUES.items():
        assert learner.values(ids[name]) == pytest.approx(expected, abs=1e-9)
    got = " ".join(learner.choice(ids[name]).value for name in ("s0", "s1", "s2"))
    assert got == choices
    assert learner.choice(ids["U"]) is Choice.WANDER
    assert learner.choice(ids["G"]) is Choice.END
    # the planner's greedy action and value at s0 are those of the MDP s0 chose
    vi = planner()
    _, values, q = vi.solve(learner.model, ids["s0"])
    if choices.startswith("explore"):
        assert vi.plan(learner.model, ids["s0"]) == 1
        assert values[0] == pytest.approx(0.9)
    else:
        assert vi.plan(learner.model, ids["s0"]) == 0
        assert values[0] == pytest.approx(6.2)
        assert q[ids["s0"]] == pytest.approx({0: 6.2, 1: -1.0})


def test_exposed_outcomes_fold_in_the_value_across_a_change_of_choice() -> None:
    learner, ids = chain(exploit_threshold=1.0)  # s0 explores, s1 and s2 exploit
    s0, s1, s2, u, g = (ids[n] for n in ("s0", "s1", "s2", "U", "G"))
    model = learner.model
    # s0 explores: no reward; s1 exploits, so going there pays 0.9 * V_explore(s1)
    assert tuple(model.outcomes(s0, 0)) == (Outcome(1.0, IMAGINED, pytest.approx(0.729), 1),)
    assert tuple(model.outcomes(s0, 1)) == (Outcome(1.0, IMAGINED, pytest.approx(0.9), 1),)
    # s1 exploits: back to the exploring s0 pays -1 + 0.9 * V_exploit(s0)
    assert tuple(model.outcomes(s1, 0)) == (Outcome(1.0, s2, -1.0, 1),)
    assert tuple(model.outcomes(s1, 1)) == (Outcome(1.0, IMAGINED, pytest.approx(4.58), 1),)
    assert tuple(model.outcomes(s2, 0)) == (Outcome(1.0, g, 10.0, 1),)
    assert tuple(model.outcomes(s2, 1)) == (Outcome(1.0, s1, -1.0, 1),)
    assert model.outcomes(u, 0) == (Outcome(1.0, IMAGINED, 1.0, 1),)
    low, high = model.reward_bounds()
    assert low == -10.0 and high == 10.0

    exploiting = chain(exploit_threshold=2.0)[0].model
    assert tuple(exploiting.outcomes(s0, 0)) == (Outcome(1.0, s1, -1.0, 1),)
    # an unknown successor is absorbing and worth nothing when exploiting
    assert tuple(exploiting.outcomes(s0, 1)) == (Outcome(1.0, IMAGINED, -1.0, 1),)


def test_learning_the_unknown_state_switches_to_exploiting_through_it() -> None:
    learner, ids = chain(exploit_threshold=100.0, threshold_units="absolute")
    s0, u, g = ids["s0"], ids["U"], ids["G"]
    vi = planner()
    assert learner.choice(s0) is Choice.EXPLORE and vi.plan(learner.model, s0) == 1
    version = learner.model.version
    learner.update(u, 0, g, 10.0, 1)
    assert learner.model.version != version
    assert learner.choice(s0) is Choice.EXPLORE  # U still has an untried action
    learner.update(u, 1, u, -1.0, 1)
    # nothing unknown is left: everyone exploits whatever the threshold
    assert {learner.choice(ids[n]) for n in ("s0", "s1", "s2", "U")} == {Choice.EXPLOIT}
    assert learner.values(s0) == pytest.approx(StateValues(8.0, 8.0, 0.0))
    assert learner.values(u) == pytest.approx(StateValues(10.0, 10.0, 0.0))
    assert vi.plan(learner.model, s0) == 1  # -1 + 0.9 * 10 = 8 beats 6.2 the long way


def test_undiscounted_values() -> None:
    learner, ids = chain(gamma=1.0)
    assert learner.values(ids["s0"]) == pytest.approx(StateValues(8.0, 9.0, 1.0))
    assert learner.values(ids["s2"]) == pytest.approx(StateValues(10.0, 10.0, 1.0))


# --------------------------------------------------------------------------- random models


def reference_q(
    fed: dict[tuple[int, int], list[tuple[int, float, int]]],
    known: set[int],
    terminal: set[int],
    gamma: float,
    vmax: float,
) -> dict[str, dict[tuple[int, int], float]]:
    """Q of the exploitation, optimistic and exploration MDPs, by plain value iteration on
    the transitions fed to the learner."""
    worth_unknown = {"exploit": 0.0, "optimistic": vmax, "explore": 1.0}
    pairs = {p: outs for p, outs in fed.items() if p[0] in known}
    out = {}
    for mdp, u in worth_unknown.items():
        v = dict.fromkeys(known, 0.0)
        for _ in range(5000):
            q = {}
            for (s, a), outs in pairs.items():
                total = 0.0
                for s2, r, k in outs:
                    reward = 0.0 if mdp == "explore" else r
                    later = 0.0 if s2 in terminal else v[s2] if s2 in known else u
                    total += (reward + gamma**k * later) / len(outs)
                q[(s, a)] = total
            v = {s: max(q[(s, a)] for (t, a) in pairs if t == s) for s in known}
        out[mdp] = q
    return out


@pytest.mark.parametrize("seed", range(12))
def test_planner_sees_each_known_state_with_the_q_values_of_its_own_choice(seed: int) -> None:
    rng = np.random.default_rng(seed)
    m, gamma = 4, 0.9
    space = AbstractSpace()
    running = [space.observe(("s", i), Ending.RUNNING, (0, 1)) for i in range(6)]
    goal = space.observe("goal", Ending.GOAL, ())
    fail = space.observe("fail", Ending.FAILURE, ())
    unknown = {running[4], running[5]}
    known = set(running) - unknown
    fed: dict[tuple[int, int], list[tuple[int, float, int]]] = {}
    for s in running:
        for a in (0, 1):
            n = m if s in known or a == 0 else m - 1  # the unknown states miss one try
            outs = []
            for _ in range(n):
                s2 = int(rng.choice([*running, goal, goal, fail]))
                r = 10.0 if s2 == goal else -10.0 if s2 == fail else -1.0
                outs.append((s2, r, int(rng.integers(1, 3))))
            fed[(s, a)] = outs
    probe = make_e3(space, gamma=gamma, m=m)
    for (s, a), outs in fed.items():
        for s2, r, k in outs:
            probe.update(s, a, s2, r, k)
    ref = reference_q(fed, known, {goal, fail}, gamma, vmax=10.0)
    exploit_values = sorted(max(ref["exploit"][(s, a)] for a in (0, 1)) for s in known)
    threshold = exploit_values[len(exploit_values) // 2]  # so that the choices mix
    learner = make_e3(
        space, gamma=gamma, m=m, exploit_threshold=threshold, threshold_units="absolute"
    )
    learner.load_counts(probe.export_counts())

    vi = planner(seed)
    assert {learner.choice(s) for s in known} == {Choice.EXPLOIT, Choice.EXPLORE}
    for s in sorted(known):
        expected = StateValues(*(max(ref[mdp][(s, a)] for a in (0, 1)) for mdp in ref))
        assert learner.values(s) == pytest.approx(expected, abs=1e-8)
        reaches = expected.explore > 0
        wanted = (
            Choice.EXPLOIT
            if expected.exploit >= threshold - 1e-9 or not reaches
            else Choice.EXPLORE
        )
        assert learner.choice(s) is wanted
        mdp = "exploit" if wanted is Choice.EXPLOIT else "explore"
        _, _, q = vi.solve(learner.model, s)
        assert q[s] == pytest.approx({a: ref[mdp][(s, a)] for a in (0, 1)}, abs=1e-8)
    for s in unknown:
        assert learner.choice(s) is Choice.WANDER
        assert vi.plan(learner.model, s) == 1  # the action with a try missing
    low, high = learner.model.reward_bounds()
    for s in running:
        for a in (0, 1):
            assert all(low <= o.reward <= high for o in learner.model.outcomes(s, a))


# --------------------------------------------------------------------------- bookkeeping


def snapshot(learner: E3) -> list[tuple[Outcome, ...]]:
    space = learner.space
    return [
        tuple(learner.model.outcomes(s, a))
        for s in range(space.num_states)
        for a in space.applicable[s]
    ]


def test_version_changes_exactly_when_the_shown_model_does() -> None:
    rng = np.random.default_rng(7)
    space = AbstractSpace()
    states = [space.observe(i, Ending.RUNNING, (0, 1, 2)) for i in range(5)]
    goal = space.observe("goal", Ending.GOAL, ())
    learner = make_e3(space, m=3, exploit_threshold=0.5)
    model = learner.model
    changes = 0
    for _ in range(80):
        before, version = snapshot(learner), model.version
        s, a = int(rng.choice(states)), int(rng.integers(3))
        s2 = int(rng.choice([*states, goal]))
        known = learner.is_known(s, a)
        assert learner.update(s, a, s2, 10.0 if s2 == goal else -1.0, 1) is known
        changed = snapshot(learner) != before
        assert (model.version != version) is changed
        assert changed is not known  # every counted try moves a wandering reward
        changes += changed
    assert 15 <= changes < 80
    version = model.version
    space.observe("new", Ending.RUNNING, (0,))
    assert model.version != version


def test_a_cached_plan_follows_the_model() -> None:
    space = AbstractSpace()
    a = space.observe("a", Ending.RUNNING, (0, 1))
    goal = space.observe("goal", Ending.GOAL, ())
    learner = make_e3(space, m=1)
    vi = planner()

    def take(action: int) -> None:  # action 1 reaches the goal, action 0 stays
        learner.update(a, action, goal if action else a, 10.0 if action else -1.0, 1)

    first = vi.plan(learner.model, a)
    assert vi.plan(learner.model, a) == first and vi.plans_reused == 1
    take(first)
    assert vi.plan(learner.model, a) == 1 - first  # replanned: the other is least tried
    take(1 - first)
    assert learner.choice(a) is Choice.EXPLOIT
    assert vi.plan(learner.model, a) == 1
    assert vi.plans_computed == 3


def test_update_checks_and_freezes_known_pairs() -> None:
    space = AbstractSpace()
    a = space.observe("a", Ending.RUNNING, (0, 1))
    b = space.observe("b", Ending.RUNNING, (0,))
    learner = make_e3(space, m=2)
    with pytest.raises(ValueError, match="k >= 1"):
        learner.update(a, 0, b, 0.0, 0)
    with pytest.raises(ValueError, match="real state id"):
        learner.update(a, 0, IMAGINED, 0.0, 1)
    assert [learner.update(a, 0, b, r, 2) for r in (1.0, 3.0)] == [False, False]
    assert learner.is_known(a, 0) and not learner.is_known(a, 1)
    assert not learner.is_known_state(a)
    for _ in range(3):
        assert learner.update(a, 0, a, 50.0, 1) is True
    assert learner.tries(a, 0) == 2 and learner.known_pairs() == 1
    learner.update(a, 1, b, 0.0, 1)
    learner.update(a, 1, b, 0.0, 1)
    assert learner.is_known_state(a)
    # the estimate of (a, 0) is the mean reward of its two counted tries
    assert learner.values(a).exploit == pytest.approx(2.0)
    # b is unknown and worth vmax = 10 optimistically: the gap 10.1 - 2 says explore, and
    # exploring pays gamma**k for reaching b
    assert learner.values(a) == pytest.approx(StateValues(2.0, 2.0 + 0.81 * 10, 0.9))
    assert learner.choice(a) is Choice.EXPLORE
    assert tuple(learner.model.outcomes(a, 0)) == (Outcome(1.0, IMAGINED, pytest.approx(0.81), 2),)
    assert tuple(learner.model.outcomes(a, 1)) == (Outcome(1.0, IMAGINED, 0.9, 1),)


def test_export_and_load_counts_round_trip() -> None:
    learner, ids = chain(exploit_threshold=1.0)
    data = json.loads(json.dumps(learner.export_counts()))
    assert data["format"] == "e3-counts/1" and data["m"] == 1 and len(data["pairs"]) == 6
    again = make_e3(learner.space, m=1, exploit_threshold=1.0)
    version = again.model.version
    again.load_counts(data)
    assert again.model.version != version
    assert snapshot(again) == snapshot(learner)
    assert [again.choice(s) for s in ids.values()] == [learner.choice(s) for s in ids.values()]
    stricter = make_e3(learner.space, m=2)
    stricter.load_counts(data)  # this learner's m rules: one try is not enough
    assert stricter.known_pairs() == 0 and stricter.choice(ids["s0"]) is Choice.WANDER
    with pytest.raises(ValueError, match="not E3 counts"):
        again.load_counts({"format": "rmax-counts/1", "pairs": []})
    data["pairs"][0]["n"] = 3
    with pytest.raises(ValueError, match="disagrees"):
        again.load_counts(data)


def test_loading_other_estimates_for_the_same_pairs_solves_again() -> None:
    learner, ids = chain(exploit_threshold=2.0)
    assert learner.values(ids["s2"]).exploit == pytest.approx(10.0)
    data = learner.export_counts()
    for entry in data["pairs"]:
        if (entry["state"], entry["action"]) == (ids["s2"], 0):
            entry["outcomes"][0]["reward_sum"] = 20.0
    learner.load_counts(data)
    assert learner.values(ids["s2"]).exploit == pytest.approx(20.0)
    assert learner.values(ids["s0"]).exploit == pytest.approx(-1 + 0.9 * (-1 + 0.9 * 20))


def test_a_successor_that_turns_out_terminal_is_solved_as_terminal() -> None:
    learner, ids = chain(exploit_threshold=100.0, threshold_units="absolute")
    s0, u = ids["s0"], ids["U"]
    assert learner.choice(s0) is Choice.EXPLORE
    version = learner.model.version
    learner.space.observe("U", Ending.GOAL, ())  # U was seen again, as the goal
    assert learner.model.version != version
    assert learner.choice(u) is Choice.END
    # nothing unknown is left to reach: exploit, with U's value 0 instead of vmax
    assert learner.values(s0) == pytest.approx(StateValues(6.2, 6.2, 0.0))
    assert learner.choice(s0) is Choice.EXPLOIT
    assert tuple(learner.model.outcomes(s0, 1)) == (Outcome(1.0, u, -1.0, 1),)


# --------------------------------------------------------------------------- PALM on Taxi


def e3_hierarchy(registry: PluginRegistry, name: str, params: dict[str, object]):
    path = HIERARCHIES / f"{name}.json"
    data = read_json(path)
    data.setdefault("defaults", {})["learner"] = {"name": "e3", "params": params}
    hierarchy = check_hierarchy(data, str(path), registry)
    assert {sub.learner.name for sub in hierarchy.subtasks.values()} == {"e3"}
    return hierarchy


def classic_task():
    return TaxiDomain().sample_task(TaxiOptions(layout="classic"), np.random.default_rng(0))


@pytest.mark.parametrize(
    ("hierarchy", "params", "episodes"),
    [
        ("taxi-expert", {"m": 5}, 45),
        ("taxi-expert", {"m": 5, "exploit_threshold": 0.9, "threshold_units": "goal_fraction"}, 45),
        ("taxi-flat", {"m": 5}, 25),
    ],
)
def test_palm_with_e3_everywhere_settles_on_15_steps(
    registry: PluginRegistry, hierarchy: str, params: dict[str, object], episodes: int
) -> None:
    h = e3_hierarchy(registry, hierarchy, params)
    task = classic_task()
    for seed in range(3):
        agent = PalmAgent(h, task, registry, seed)
        env = np.random.default_rng(100 + seed)
        steps = [agent.run_episode(env).steps for _ in range(episodes)]
        assert steps[0] > 15
        assert steps[-15:] == [15] * 15, (seed, steps)
        assert all(isinstance(model.learner, E3) for model in agent.models.values())


def test_reward_bounds_leave_out_the_failure_of_a_subtask_without_one() -> None:
    space = AbstractSpace()
    space.observe("s", Ending.RUNNING, (0,))
    context = LearnerContext(
        space, 0.9, REWARDS, np.random.default_rng(0), extra={"has_failure": False}
    )
    assert E3(E3Settings(), context).model.reward_bounds() == (-1.0, 10.0)
    assert make_e3(space).model.reward_bounds() == (-10.0, 10.0)
