"""PALM Phase 3 on real Taxi tasks: convergence, the KWIK signal, failure, caps, sharing."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from palm_framework.agent.palm import PalmAgent, PalmSettings
from palm_framework.domains.taxi import TaxiDomain, TaxiOptions
from palm_framework.experiments.config import load_experiment
from palm_framework.experiments.runner import read_rows, run_experiment
from palm_framework.hierarchy.loader import check_hierarchy, load_hierarchy, read_json
from palm_framework.plugins import default_registry

HIERARCHIES = Path(__file__).resolve().parents[1] / "hierarchies"


@pytest.fixture(scope="module")
def registry():
    return default_registry()


def classic_task(**options):
    options = TaxiOptions(layout="classic", **options)
    return TaxiDomain().sample_task(options, np.random.default_rng(0))


def agent_for(registry, hierarchy: str, task, seed: int = 0, **settings) -> PalmAgent:
    return PalmAgent(
        load_hierarchy(hierarchy, registry), task, registry, seed, PalmSettings(**settings)
    )


def test_deterministic_classic_every_agent_settles_on_15_steps(registry, tmp_path) -> None:
    experiment = load_experiment("taxi-classic", registry)
    experiment.spec.episodes = 200
    rows = read_rows(run_experiment(experiment, registry, tmp_path))
    assert experiment.spec.trials == 20
    for agent in ("palm-et", "palm-ht", "rmax-flat"):
        for trial in range(20):
            steps = [
                int(r["steps"])
                for r in rows
                if r["agent"] == agent and int(r["trial"]) == trial and int(r["episode"]) > 180
            ]
            assert steps == [15] * 20, (agent, trial, steps)
    first = [int(r["steps"]) for r in rows if r["agent"] == "palm-et" and r["episode"] == "1"]
    assert min(first) > 15  # it did have to learn


def test_same_seed_same_episodes_csv(registry, tmp_path) -> None:
    def run(seed: int, out: Path) -> list[dict[str, str]]:
        experiment = load_experiment("taxi-classic-fickle", registry)
        experiment.spec.trials, experiment.spec.episodes, experiment.spec.seed = 2, 20, seed
        rows = read_rows(run_experiment(experiment, registry, out))
        return [{k: v for k, v in r.items() if k not in ("seconds", "plan_seconds")} for r in rows]

    first, again, other = run(3, tmp_path / "a"), run(3, tmp_path / "b"), run(4, tmp_path / "c")
    assert len(first) == 3 * 2 * 20
    assert first == again
    assert first != other


def test_an_agent_does_not_depend_on_the_others_in_the_file(registry, tmp_path) -> None:
    both = load_experiment("taxi-classic-fickle", registry)
    alone = load_experiment("taxi-classic-fickle", registry, agents=["palm-ht"])
    for experiment in (both, alone):
        experiment.spec.trials, experiment.spec.episodes = 1, 30
    rows_both = read_rows(run_experiment(both, registry, tmp_path / "both"))
    rows_alone = read_rows(run_experiment(alone, registry, tmp_path / "alone"))
    ht = [r["steps"] for r in rows_both if r["agent"] == "palm-ht"]
    assert ht == [r["steps"] for r in rows_alone]


def test_a_failing_child_returns_control_to_its_parent(registry) -> None:
    task = classic_task()
    agent = agent_for(registry, "taxi-expert", task)
    log: list[tuple[tuple[str, ...], str, bool, bool]] = []

    def record(stack, action, state, reward) -> None:
        passenger = state.get("p0", "in_taxi"), task.helper("passenger_at_goal")(state, "p0")
        log.append((tuple(stack), action.name, *passenger))

    agent.on_step = record
    env = np.random.default_rng(1)
    for _ in range(5):
        agent.run_episode(env)
    failures = [
        i
        for i, (stack, name, in_taxi, at_goal) in enumerate(log)
        if name == "putdown" and not in_taxi and not at_goal
    ]
    assert failures, "an exploring put(p0) drops the passenger at a wrong depot early on"
    for i in failures:
        assert log[i][0][:2] == ("root", "put(p0)")
        if i + 1 < len(log) and log[i + 1][0]:
            # put(p0) failed: the root plans again and, the passenger being out, calls get
            assert log[i + 1][0][1] == "get(p0)"


def test_wait_for_children_keeps_the_root_from_learning_on_unknown_children(registry) -> None:
    task = classic_task()
    waiting = agent_for(registry, "taxi-expert", task, wait_for_children=True)
    eager = agent_for(registry, "taxi-expert", task, wait_for_children=False)
    for agent in (waiting, eager):
        agent.run_episode(np.random.default_rng(0))
    root_w, root_e = waiting.models[("root", ())], eager.models[("root", ())]
    # The root's start (taxi on the road) is never seen again: every later root state has the
    # taxi on a depot.  Its first child had to learn navigation on the way, so the waiting
    # root must not have learned from that transition, and the eager root must have.
    tries = [sum(m.learner.tries(0, a) for a in m.space.applicable[0]) for m in (root_w, root_e)]
    assert root_w.space.state_keys[0] == root_e.space.state_keys[0]
    assert root_w.space.state_keys[0][0] is None  # no depot under the taxi
    assert tries[0] == 0
    assert tries[1] > 0
    # navigation, whose children are primitives (always known), did learn
    assert sum(m.learner.known_pairs() for k, m in waiting.models.items() if k[0] == "navigate")


def test_the_step_cap_ends_episodes_and_truncated_options_are_not_learned(registry) -> None:
    task = classic_task()
    agent = agent_for(registry, "taxi-expert", task, step_cap=7)
    env = np.random.default_rng(0)
    results = [agent.run_episode(env) for _ in range(3)]
    assert [r.steps for r in results] == [7, 7, 7]
    assert not any(r.reached_goal for r in results)
    # seven steps never complete a navigate from the start: the root and get learned nothing
    for key in (("root", ()), ("get", ())):
        model = agent.models[key]
        assert model.learner.known_pairs() == 0
        assert all(
            model.learner.tries(s, a) == 0
            for s in range(model.space.num_states)
            for a in model.space.applicable[s]
        )


def test_groundings_share_a_model_only_where_the_hierarchy_says(registry, tmp_path) -> None:
    task = TaxiDomain().sample_task(
        TaxiOptions(layout="classic", passengers=2), np.random.default_rng(5)
    )
    shared = agent_for(registry, "taxi-expert", task)
    env = np.random.default_rng(0)
    for _ in range(3):
        shared.run_episode(env)
    get_models = [m for k, m in shared.models.items() if k[0] == "get"]
    assert len(get_models) == 1 and get_models[0].groundings == {"get(p0)", "get(p1)"}

    data = read_json(HIERARCHIES / "taxi-expert.json")
    for name in ("get", "put"):
        del data["subtasks"][name]["share_model_across"]
    path = tmp_path / "unshared.json"
    path.write_text(json.dumps(data))
    separate = PalmAgent(check_hierarchy(data, str(path), registry), task, registry, 0)
    env = np.random.default_rng(0)
    for _ in range(3):
        separate.run_episode(env)
    keys = sorted(k for k in separate.models if k[0] == "get")
    assert keys == [("get", ("p0",)), ("get", ("p1",))]


def test_two_passengers_are_both_delivered(registry) -> None:
    task = TaxiDomain().sample_task(
        TaxiOptions(layout="classic", passengers=2), np.random.default_rng(2)
    )
    agent = agent_for(registry, "taxi-expert", task)
    env = np.random.default_rng(0)
    results = [agent.run_episode(env) for _ in range(150)]
    assert all(r.reached_goal for r in results)
    settled = {r.steps for r in results[-10:]}
    assert len(settled) == 1  # deterministic task: one settled episode length


def test_a_crash_mid_run_keeps_the_finished_episodes(registry, tmp_path, monkeypatch) -> None:
    experiment = load_experiment("taxi-classic", registry, agents=["palm-et"])
    experiment.spec.trials, experiment.spec.episodes = 2, 10
    calls = {"n": 0}
    original = PalmAgent.play

    def failing(self, state, episode):
        calls["n"] += 1
        if calls["n"] == 14:
            raise RuntimeError("disk on fire")
        return original(self, state, episode)

    monkeypatch.setattr(PalmAgent, "play", failing)
    with pytest.raises(RuntimeError, match="disk on fire"):
        run_experiment(experiment, registry, tmp_path)
    with (tmp_path / "episodes.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [(r["trial"], r["episode"]) for r in rows] == [("0", str(e)) for e in range(1, 11)] + [
        ("1", str(e)) for e in range(1, 4)
    ]
