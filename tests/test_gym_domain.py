"""Gymnasium -> PALM (palm_framework.gym): a Gymnasium env as a PALM domain.

The adapters' classes and helpers against Gymnasium's own decoding, seeding, the split of
``terminated`` into goal and failure, truncation as the step cap, the exact model from the
``P`` table and the yardstick computed from it, a pure simulator through the generic
adapter, and short PALM runs that reach the goal."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from palm_framework.errors import ProblemsError, RunError  # noqa: E402
from palm_framework.experiments.config import check_experiment  # noqa: E402
from palm_framework.experiments.runner import (  # noqa: E402
    read_rows,
    run_experiment,
    trial_task,
)
from palm_framework.gym import GenericAdapter, GymTask, ModelGymTask  # noqa: E402
from palm_framework.gym.optimum import optimal_values, start_mean  # noqa: E402
from palm_framework.gym.toy_text import (  # noqa: E402
    CliffWalkingAdapter,
    FrozenLakeAdapter,
    TaxiAdapter,
)
from palm_framework.hierarchy.loader import check_hierarchy  # noqa: E402
from palm_framework.plugins import default_registry  # noqa: E402
from palm_framework.state import Action  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def task_of(env_id: str, seed: int = 0, **options) -> GymTask:
    domain_cls = default_registry().domain(f"gym:{env_id}")
    opts = domain_cls.Options.model_validate(options)
    return domain_cls().sample_task(opts, np.random.default_rng(seed))


# --------------------------------------------------------------------------- Corridor


class Corridor(gymnasium.Env):
    """A pure simulator (no P table): cells 0..n-1, action 1 right, 0 left; the right end
    terminates with reward 1, the left end (after the start) with -1.  Observations
    MultiDiscrete ([cell, steps taken capped at 3]) when ``multi``."""

    def __init__(self, n: int = 5, multi: bool = False) -> None:
        self.n, self.multi = n, multi
        self.action_space = gymnasium.spaces.Discrete(2)
        self.observation_space = (
            gymnasium.spaces.MultiDiscrete([n, 4]) if multi else gymnasium.spaces.Discrete(n)
        )

    def _obs(self):
        return np.array([self.cell, min(self.t, 3)]) if self.multi else self.cell

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.cell, self.t = 1 + int(self.np_random.integers(self.n - 2)), 0
        return self._obs(), {}

    def step(self, action):
        slip = self.np_random.random() < 0.1
        self.cell += (1 if action == 1 else -1) * (-1 if slip else 1)
        self.t += 1
        done = self.cell in (0, self.n - 1)
        reward = (1.0 if self.cell == self.n - 1 else -1.0) if done else 0.0
        return self._obs(), reward, done, False, {}


gymnasium.register("PalmTestCorridor-v0", entry_point=Corridor, max_episode_steps=50)

CORRIDOR_HIERARCHY = {
    "name": "corridor-flat",
    "domain": "gym:PalmTestCorridor-v0",
    "root": "root",
    "subtasks": {
        "root": {
            "goal": "obs.terminated and obs.value == 4",
            "failure": "obs.terminated and obs.value == 0",
            "state": "*",
            "children": [{"task": "a0"}, {"task": "a1"}],
        }
    },
}


# --------------------------------------------------------------------------- adapters


def test_taxi_adapter_decodes_every_state_as_gymnasium_does() -> None:
    task = task_of("Taxi-v4")
    adapter = task.adapter
    assert isinstance(adapter, TaxiAdapter) and isinstance(task, ModelGymTask)
    u = task.env.unwrapped
    names = ["R", "G", "Y", "B"]
    for s in range(500):
        row, col, pass_loc, dest = u.decode(s)
        state = adapter.state_of(s, False)
        assert state.get("taxi", "x") == col and state.get("taxi", "y") == 4 - row
        assert state.get("p0", "goal") == names[dest]
        assert state.get("p0", "in_taxi") == (pass_loc == 4)
        if pass_loc < 4:
            r, c = u.locs[pass_loc]
            assert (state.get("p0", "x"), state.get("p0", "y")) == (c, 4 - r)
        assert adapter.index(state) == s
        # the episode ends exactly where Gymnasium's drop-off terminates: passenger at goal
        assert adapter.is_terminal(state) == (pass_loc == dest)
    assert task.static_objects["depot"]["R"] == {"x": 0, "y": 4}
    assert task.static_objects["depot"]["B"] == {"x": 3, "y": 0}
    state = adapter.state_of(u.encode(4, 3, 4, 3), False)  # riding, on B, goal B
    assert task.helper("depot_at")(state, 3, 0) == "B"
    assert task.helper("depot_at")(state, 2, 2) is None
    assert not task.helper("passenger_at_goal")(state, "p0")
    nxt, reward, done = task.step(state, Action("putdown", ("p0",)), np.random.default_rng(0))
    assert (reward, done) == (20.0, True) and task.helper("passenger_at_goal")(nxt, "p0")
    assert "T" in task.render(task.initial_state())


def test_taxi_primitives_are_gymnasiums_actions() -> None:
    task = task_of("Taxi-v4")
    u = task.env.unwrapped
    start = task.adapter.state_of(u.encode(2, 2, 0, 1), False)
    rng = np.random.default_rng(0)
    moved = {a.name: task.step(start, a, rng) for a in task.actions(start)}
    assert moved["north"][0].get("taxi", "y") == 3 and moved["south"][0].get("taxi", "y") == 1
    assert moved["east"][0].get("taxi", "x") == 3 and moved["west"][0].get("taxi", "x") == 1
    assert moved["pickup"][1] == -10.0 and moved["putdown"][1] == -10.0  # both illegal here


def test_frozen_lake_and_cliff_walking_adapters() -> None:
    lake = task_of("FrozenLake-v1")
    assert isinstance(lake.adapter, FrozenLakeAdapter)
    tile = lake.helper("tile")
    start = lake.initial_state()
    assert start.as_dict() == {"agent": {"row": 0, "col": 0}}
    assert [tile(start, 1, c) for c in range(4)] == ["F", "H", "F", "H"]
    hole, goal = lake.adapter.state_of(5, True), lake.adapter.state_of(15, True)
    assert lake.is_terminal(hole) and lake.is_failure(hole)
    assert lake.is_terminal(goal) and not lake.is_failure(goal)
    assert not lake.is_terminal(start)
    cliff = task_of("CliffWalking-v1")
    assert isinstance(cliff.adapter, CliffWalkingAdapter)
    tile = cliff.helper("tile")
    s = cliff.initial_state()
    assert s.as_dict() == {"agent": {"row": 3, "col": 0}}
    assert (tile(s, 3, 0), tile(s, 3, 5), tile(s, 3, 11), tile(s, 0, 0)) == ("S", "C", "G", ".")
    nxt, reward, done = cliff.step(s, Action("east"), np.random.default_rng(0))
    assert (nxt, reward, done) == (s, -100.0, False)  # the cliff: back to the start
    assert cliff.step_cap == 100000  # no TimeLimit: the default cap


def test_generic_adapter_for_discrete_and_multidiscrete_observations() -> None:
    task = task_of("PalmTestCorridor-v0")
    assert isinstance(task.adapter, GenericAdapter) and type(task) is GymTask
    assert not hasattr(task, "transitions")  # a pure simulator
    domain = default_registry().domain("gym:PalmTestCorridor-v0")()
    assert list(domain.primitives) == ["a0", "a1"]
    assert dict(domain.classes["obs"].attributes) == {"value": "int", "terminated": "bool"}
    multi = task_of("PalmTestCorridor-v0", multi=True)
    assert multi.layout.attributes["obs"] == ("v0", "v1", "terminated")
    s = multi.initial_state()
    nxt, _, _ = multi.step(s, Action("a1"), np.random.default_rng(0))
    assert nxt.get("obs", "v1") == 1
    assert nxt.get("obs", "terminated") == (nxt.get("obs", "v0") in (0, 4))
    # the simulator steps only from its current state
    with pytest.raises(RunError, match="steps only from its current state"):
        multi.step(s, Action("a1"), np.random.default_rng(0))


def test_unknown_ids_options_and_spaces_are_clear_errors() -> None:
    registry = default_registry()
    with pytest.raises(LookupError, match="did you mean 'gym:Taxi-v4'"):
        registry.domain("gym:Taxi-v9")
    with pytest.raises(LookupError, match="Discrete or MultiDiscrete"):
        registry.domain("gym:Blackjack-v1")
    data = {
        "name": "bad",
        "domain": "gym:Taxi-v4",
        "options": {"is_rainyy": True},
        "agents": [{"label": "et", "hierarchy": "gym-taxi-et"}],
    }
    with pytest.raises(ProblemsError, match=r"takes no option 'is_rainyy'.*is_rainy"):
        check_experiment(data, "bad.json", registry)


# --------------------------------------------------------------------------- seeding


def test_tasks_and_their_steps_flow_from_the_seeds() -> None:
    a, b = (task_of("Taxi-v4", 3, is_rainy=True) for _ in range(2))
    assert a.initial_state() == b.initial_state()
    starts = {task_of("Taxi-v4", seed).initial_state() for seed in range(8)}
    assert len(starts) > 1  # the trial's seed draws its start
    assert a.initial_state() == a.initial_state()  # the same start every episode

    def walk(task: GymTask, seed: int) -> list:
        rng, state, out = np.random.default_rng(seed), task.initial_state(), []
        for _ in range(30):
            state, _, done = task.step(state, Action("north"), rng)
            out.append(state)
            if done:
                break
        return out

    assert walk(a, 1) == walk(b, 1)
    assert walk(a, 1) != walk(a, 2)  # the agent's environment stream decides the rain
    fresh = [a.sample_start(np.random.default_rng(9)) for _ in range(2)]
    assert fresh[0] == fresh[1]
    assert len({a.sample_start(np.random.default_rng(k)) for k in range(10)}) > 1


def test_truncation_is_the_step_cap() -> None:
    task = task_of("FrozenLake-v1", max_episode_steps=3)
    assert task.step_cap == 3
    state, rng = task.initial_state(), np.random.default_rng(0)
    for _ in range(3):
        state, _, done = task.step(state, Action("west"), rng)  # into the wall: never ends
        assert not done
    # FrozenLake's states can be restored, so a step past the truncation (a checker's or
    # Phase 1's repeated probe of one state) begins a new episode of the env, whose
    # TimeLimit counts anew
    counted = []
    for _ in range(4):
        state, _, done = task.step(state, Action("west"), rng)
        assert not done
        counted.append(task._steps)
    assert counted == [1, 2, 3, 1]
    task.initial_state()  # a reset starts a new episode
    task.step(task.initial_state(), Action("west"), rng)


def test_a_simulator_refuses_to_step_past_its_truncation() -> None:
    task = task_of("PalmTestCorridor-v0", max_episode_steps=2)
    assert task.step_cap == 2
    state, rng = task.initial_state(), np.random.default_rng(0)
    steps = 0
    while steps < 2:
        state, _, done = task.step(state, Action("a0" if steps % 2 else "a1"), rng)
        steps += 1
        if done:  # ended before the cap: draw another start
            state, steps = task.initial_state(), 0
    with pytest.raises(RunError, match="truncated the episode at step 2"):
        task.step(state, Action("a1"), rng)


# --------------------------------------------------------------------------- exact model


def test_transitions_are_the_p_table_and_dry_taxi_optimum() -> None:
    rainy = task_of("Taxi-v4", is_rainy=True)
    u = rainy.env.unwrapped
    s = u.encode(2, 2, 0, 1)
    outs = rainy.transitions(rainy.adapter.state_of(s, False), Action("north"))
    expected = {
        (u.encode(1, 2, 0, 1), 0.8),
        (u.encode(2, 1, 0, 1), 0.1),
        (u.encode(2, 3, 0, 1), 0.1),
    }
    assert {(rainy.adapter.index(n), round(p, 10)) for p, n, r in outs} == expected
    assert all(r == -1.0 for _, _, r in outs)
    starts = rainy.start_distribution()
    assert len(starts) == 300 and abs(sum(p for p, _ in starts) - 1.0) < 1e-12
    assert not task_of("Taxi-v4", fickle_passenger=True).adapter.has_exact_model()
    dry = gymnasium.make("Taxi-v4")
    assert round(start_mean(dry, optimal_values(dry.unwrapped.P)), 10) == 7.93


def test_optimal_values_on_a_tiny_table_with_a_known_answer() -> None:
    # state 0: 'go' costs 1 and reaches state 1, 'stay' costs 2; state 1: 'end' pays 10
    # and terminates, 'gamble' ends (reward 0) or returns to state 0, even odds.
    table = {
        0: {0: [(1.0, 1, -1.0, False)], 1: [(1.0, 0, -2.0, False)]},
        1: {0: [(1.0, 1, 10.0, True)], 1: [(0.5, 0, 0.0, False), (0.5, 1, 0.0, True)]},
    }
    assert np.allclose(optimal_values(table), [9.0, 10.0])
    assert np.allclose(optimal_values(table, horizon=1), [-1.0, 10.0])
    assert np.allclose(optimal_values(table, gamma=0.5), [4.0, 10.0])
    # success probability of FrozenLake within its TimeLimit, as Gymnasium's registry notes
    lake = gymnasium.make("FrozenLake-v1")
    within = optimal_values(lake.unwrapped.P, horizon=100, reward=lambda s, n, r, t: r)
    assert round(start_mean(lake, within), 2) == 0.74


# --------------------------------------------------------------------------- runs


def _run(tmp_path: Path, data: dict, name: str = "run") -> tuple[list[dict[str, str]], object]:
    registry = default_registry()
    experiment = check_experiment(data, str(tmp_path / f"{name}.json"), registry)
    return read_rows(run_experiment(experiment, registry, tmp_path / name)), experiment


def _rows(tmp_path: Path, data: dict, name: str = "run") -> list[dict[str, str]]:
    return _run(tmp_path, data, name)[0]


def _untimed(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if "seconds" not in k} for r in rows]


def test_palm_et_learns_gym_taxi_to_the_goal(tmp_path: Path) -> None:
    data = {
        "name": "gym-taxi-short",
        "domain": "gym:Taxi-v4",
        "agents": [{"label": "et", "hierarchy": "gym-taxi-et"}],
        "trials": 1,
        "episodes": 60,
    }
    rows, experiment = _run(tmp_path, data)
    task = trial_task(experiment, 0)
    env = gymnasium.make("Taxi-v4")
    best = optimal_values(env.unwrapped.P)[task.adapter.index(task.initial_state())]
    last = rows[-10:]
    assert all(r["reached_goal"] == "1" for r in last)
    # deterministic Taxi from one start: settled on the exact optimum of that start
    assert [float(r["reward"]) for r in last] == [best] * 10
    assert _untimed(_rows(tmp_path, data, "again")) == _untimed(rows)


def test_failure_written_in_the_hierarchy_splits_terminated(tmp_path: Path) -> None:
    hierarchy = check_hierarchy(CORRIDOR_HIERARCHY, "corridor", default_registry())
    assert hierarchy.subtasks["root"].failure is not None
    path = tmp_path / "corridor.json"
    path.write_text(json.dumps(CORRIDOR_HIERARCHY), encoding="utf-8")
    data = {
        "name": "corridor",
        "domain": "gym:PalmTestCorridor-v0",
        "agents": [{"label": "flat", "hierarchy": str(path)}],
        "trials": 1,
        "episodes": 60,
    }
    rows = _rows(tmp_path, data)
    # reached_goal is the task's: every termination counts (the generic adapter cannot
    # tell); the hierarchy's goal and failure make PALM prefer the right end
    late = rows[-20:]
    assert sum(float(r["reward"]) > 0 for r in late) >= 16
    assert all(int(r["steps"]) <= 50 for r in rows)


# --------------------------------------------------------------------------- run features


class Toll(gymnasium.Env):
    """From cell 0: ``a0`` pays a toll of -10 and lands on the goal (cell 3) at once; ``a1``
    walks one cell for -1.  Under pseudo-rewards alone the toll is the fastest way to the
    goal; under the task's reward it costs more than the walk."""

    def __init__(self) -> None:
        self.action_space = gymnasium.spaces.Discrete(2)
        self.observation_space = gymnasium.spaces.Discrete(4)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.cell = 0
        return self.cell, {}

    def step(self, action):
        if action == 0 and self.cell == 0:
            self.cell, reward = 3, -10.0
        else:
            self.cell, reward = min(self.cell + 1, 3), -1.0
        return self.cell, reward, self.cell == 3, False, {}


gymnasium.register("PalmTestToll-v0", entry_point=Toll, max_episode_steps=20)

TOLL_HIERARCHY = {
    "name": "toll-flat",
    "domain": "gym:PalmTestToll-v0",
    "root": "root",
    "defaults": {"learner": {"name": "rmax", "params": {"m": 1, "vmax": 20}}},
    "subtasks": {
        "root": {"state": "*", "children": [{"task": "a0"}, {"task": "a1"}]},
    },
}


def test_reward_task_optimises_the_environments_penalties(tmp_path: Path) -> None:
    path = tmp_path / "toll.json"
    path.write_text(json.dumps(TOLL_HIERARCHY), encoding="utf-8")
    task_reward = {"subtasks": {"root": {"reward": "task"}}}
    data = {
        "name": "toll",
        "domain": "gym:PalmTestToll-v0",
        "agents": [
            {"label": "pseudo", "hierarchy": str(path)},
            {"label": "task", "hierarchy": str(path), "overrides": task_reward},
        ],
        "trials": 1,
        "episodes": 15,
    }
    rows = _rows(tmp_path, data)
    last = {r["agent"]: float(r["reward"]) for r in rows if r["episode"] == "15"}
    assert last == {"pseudo": -10.0, "task": -3.0}
    assert "evaluation" not in rows[0] and "optimum" not in rows[0]  # the columns of old


def test_discounted_reward_of_a_child() -> None:
    from palm_framework.agent.palm import _discounted

    assert _discounted([-1.0], 0.5) == -1.0
    assert _discounted([-1.0, -1.0, 20.0], 0.5) == -1.0 - 0.5 + 5.0


def test_sampled_starts_are_shared_and_scored_against_their_optimum(tmp_path: Path) -> None:
    data = {
        "name": "gym-taxi-starts",
        "domain": "gym:Taxi-v4",
        "starts": "sample",
        "agents": [
            {"label": "et", "hierarchy": "gym-taxi-et"},
            {"label": "q", "kind": "qlearning", "params": {"learning_rate": 0.1}},
        ],
        "trials": 1,
        "episodes": 250,
    }
    rows = _rows(tmp_path, data)
    env = gymnasium.make("Taxi-v4")
    values = optimal_values(env.unwrapped.P)
    starts = {
        round(float(values[s]), 10) for s in np.flatnonzero(env.unwrapped.initial_state_distrib)
    }
    et = [r for r in rows if r["agent"] == "et"]
    q = [r for r in rows if r["agent"] == "q"]
    assert [r["optimum"] for r in et] == [r["optimum"] for r in q]  # the same starts
    assert {float(r["optimum"]) for r in et} <= starts and len({r["optimum"] for r in et}) > 5
    regret = [float(r["optimum"]) - float(r["reward"]) for r in et[-50:]]
    assert min(regret) >= 0.0 and float(np.mean(regret)) < 0.5  # dry Taxi: no luck to have


def test_sampled_starts_on_a_built_in_domain(tmp_path: Path) -> None:
    data = {
        "name": "taxi-small-starts",
        "domain": "taxi",
        "options": {"layout": "small"},
        "starts": "sample",
        "agents": [{"label": "flat", "hierarchy": "taxi-flat"}],
        "trials": 1,
        "episodes": 60,
    }
    rows = _rows(tmp_path, data)
    assert len({r["optimum"] for r in rows}) > 3  # starts among the reachable states
    late = rows[-10:]
    assert all(r["reached_goal"] == "1" for r in late)
    assert all(float(r["reward"]) <= float(r["optimum"]) + 1e-9 for r in rows)


def test_evaluation_episodes_are_frozen_greedy_and_apart(tmp_path: Path) -> None:
    lake = {
        "name": "lake",
        "domain": "gym:FrozenLake-v1",
        "agents": [
            {"label": "flat", "hierarchy": "gym-frozenlake"},
            {"label": "q", "kind": "qlearning", "params": {"learning_rate": 0.1}},
        ],
        "trials": 1,
        "episodes": 40,
    }
    plain = _rows(tmp_path, lake, "plain")
    evaluated = _rows(tmp_path, {**lake, "evaluate": {"every": 20, "episodes": 3}}, "evaluated")
    for agent in ("flat", "q"):
        mine = [r for r in evaluated if r["agent"] == agent]
        flags = [(r["episode"], r["evaluation"]) for r in mine if r["episode"] in ("20", "21")]
        assert flags == [("20", "0"), ("20", "1"), ("20", "1"), ("20", "1"), ("21", "0")]
        assert len([r for r in mine if r["evaluation"] == "1"]) == 6
    # evaluation episodes are played by a frozen copy: the learning episodes are those of
    # the run without evaluation
    learning = [r for r in evaluated if r["evaluation"] == "0"]
    assert _untimed([{k: v for k, v in r.items() if k != "evaluation"} for r in learning]) == (
        _untimed(plain)
    )
    # summaries and plots read the learning episodes; the evaluation ones apart
    from palm_framework.experiments.run_folder import read_run
    from palm_framework.experiments.runner import summarize, summarize_evaluation

    run = read_run(tmp_path / "evaluated")
    assert len(run.rows) == 80 and len(run.evaluation) == 12
    assert [s.episodes for s in summarize(evaluated, 10)] == [10, 10]
    assert [s.episodes for s in summarize_evaluation(evaluated, 40, 10)] == [3, 3]
    from palm_framework.experiments.plot import evaluation_curves, plot_run

    rounds = evaluation_curves(run.evaluation, run.labels, "reward")
    assert [c.episodes for c in rounds] == [[20, 40], [20, 40]]
    plot_run(run)
    assert (tmp_path / "evaluated" / "plot-evaluation.png").is_file()


def test_a_resumed_run_keeps_its_evaluation_rows(tmp_path: Path) -> None:
    from palm_framework.experiments.resume import finished_trials
    from palm_framework.experiments.runner import columns_of

    data = {
        "name": "lake",
        "domain": "gym:FrozenLake-v1",
        "starts": "sample",
        "evaluate": {"every": 5, "episodes": 2},
        "agents": [{"label": "q", "kind": "qlearning"}],
        "trials": 2,
        "episodes": 10,
    }
    rows, experiment = _run(tmp_path, data)
    assert columns_of(experiment)[-2:] == ("evaluation", "optimum")
    assert len(rows) == 2 * (10 + 4)
    done = finished_trials(tmp_path / "run" / "episodes.csv", experiment, columns_of(experiment))
    assert done.units == {("q", 0), ("q", 1)} and done.dropped_rows == 0
    assert done.rows == rows


def test_a_model_learned_from_the_task_reward_fits_only_such_a_subtask() -> None:
    from palm_framework.transfer.signature import differences, subtask_signature

    registry = default_registry()
    pseudo = check_hierarchy(TOLL_HIERARCHY, "toll", registry)
    data = json.loads(json.dumps(TOLL_HIERARCHY))
    data["subtasks"]["root"]["reward"] = "task"
    task = check_hierarchy(data, "toll-task", registry)
    assert "reward" not in subtask_signature(pseudo, "root")  # older files' signatures hold
    assert differences(subtask_signature(task, "root"), subtask_signature(pseudo, "root")) == [
        "learned from the task reward, but this subtask learns from the pseudo"
    ]
    assert differences(subtask_signature(task, "root"), subtask_signature(task, "root")) == []


def test_a_copied_agent_keeps_its_planners_work() -> None:
    """The frozen copy of evaluation episodes plans as the agent did: a planner's cache
    follows the copies of its models (deepcopy), rather than staying with the originals."""
    import copy

    from palm_framework.planners.model_cache import ModelCache

    class Model:  # weakly referable, as the learners' models are
        pass

    model, cache = Model(), ModelCache(dict)
    cache.entry(model)["plan"] = 1
    twin = copy.deepcopy({"model": model, "cache": cache})
    assert twin["cache"].get(twin["model"]) == {"plan": 1}
    assert twin["cache"].get(model) is None and cache.get(model) == {"plan": 1}
    twin["cache"].entry(twin["model"])["plan"] = 2
    assert cache.get(model) == {"plan": 1}  # the original's work is its own


@pytest.mark.parametrize("env_id", ["Taxi-v4", "FrozenLake-v1"])
def test_the_toy_text_adapters_pass_the_domain_checker(env_id: str) -> None:
    # The checker samples each (state, action) hundreds of times from one state: more steps
    # than the env's TimeLimit, which a restorable env counts per probe, not in total.
    from palm_framework.testing import check_domain

    report = check_domain(default_registry().domain(f"gym:{env_id}"), states=4, samples=120)
    assert report.ok, "\n".join(report.lines())
