"""The R-MAXQ baseline: it solves small Taxi optimally and beats PALM-ET there, trails ET and
HT on fickle classic Taxi (as the paper reports), its computed models agree with its values
and with the true returns, it repeats itself under one seed, and bad settings are reported
with their place.

The full fickle figure (20 trials x 300 episodes) is slow, so it runs only when asked:

    PALM_SLOW=1 python -m pytest -q tests/test_rmaxq.py
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections import defaultdict
from typing import Any

import numpy as np
import pytest

from palm_framework.baselines import RMaxQAgent, RMaxQSettings
from palm_framework.errors import ProblemsError
from palm_framework.experiments.config import check_experiment
from palm_framework.experiments.runner import early_and_cumulative, read_rows, run_experiment
from palm_framework.hierarchy.loader import load_hierarchy
from palm_framework.plugins import default_registry

TIMING = ("seconds", "plan_seconds")
SLOW = pytest.mark.skipif(
    not os.environ.get("PALM_SLOW"), reason="slow: set PALM_SLOW=1 to run the full figure"
)


@pytest.fixture(scope="module")
def registry():
    return default_registry()


def experiment(options: dict[str, Any], agents: list[dict[str, Any]], trials: int, episodes: int):
    return {
        "name": "rmaxq",
        "domain": "taxi",
        "options": options,
        "agents": agents,
        "trials": trials,
        "episodes": episodes,
        "seed": 0,
    }


RMAXQ = {"label": "rmaxq", "kind": "rmaxq", "hierarchy": "taxi-expert"}
ET = {"label": "palm-et", "hierarchy": "taxi-expert"}
HT = {"label": "palm-ht", "hierarchy": "taxi-hiergen"}
FICKLE = {"layout": "classic", "fickle_probability": 0.05}


def run(registry, tmp_path, data: dict[str, Any]) -> list[dict[str, str]]:
    return read_rows(run_experiment(check_experiment(data, "test", registry), registry, tmp_path))


def by_trial(rows: list[dict[str, str]], agent: str) -> dict[int, list[dict[str, str]]]:
    out: dict[int, list[dict[str, str]]] = defaultdict(list)
    for row in rows:
        if row["agent"] == agent:
            out[int(row["trial"])].append(row)
    return out


def test_small_taxi_optimal_and_ahead_of_palm_et(registry, tmp_path) -> None:
    rows = run(registry, tmp_path, experiment({"layout": "small"}, [RMAXQ, ET], 5, 100))
    for trial, episodes in by_trial(rows, "rmaxq").items():
        final = [int(r["steps"]) for r in episodes[-30:]]
        assert final == [6] * 30, (trial, final)  # the optimal episode
        assert all(r["reached_goal"] == "1" for r in episodes)
    cumulative = {a: total for a, (_, total) in early_and_cumulative(rows, 10).items()}
    rmaxq, et = cumulative["rmaxq"], cumulative["palm-et"]
    assert rmaxq.mean - rmaxq.half_width > et.mean + et.half_width, cumulative


def test_fickle_classic_taxi_trails_et_and_ht(registry, tmp_path) -> None:
    """A short version of the paper's figure: R-MAXQ explores every ground state's moves."""
    rows = run(registry, tmp_path, experiment(FICKLE, [RMAXQ, ET, HT], 3, 80))
    cumulative = {a: total.mean for a, (_, total) in early_and_cumulative(rows, 10).items()}
    assert cumulative["rmaxq"] < cumulative["palm-et"] - 30.0, cumulative
    assert cumulative["rmaxq"] < cumulative["palm-ht"] - 30.0, cumulative


@SLOW
def test_fickle_classic_taxi_full_figure(registry, tmp_path) -> None:
    rows = run(registry, tmp_path, experiment(FICKLE, [RMAXQ, ET, HT], 20, 300))
    figures = early_and_cumulative(rows, 10)
    rmaxq = figures["rmaxq"][1]
    for label in ("palm-et", "palm-ht"):
        other = figures[label][1]
        assert rmaxq.mean + rmaxq.half_width < other.mean - other.half_width, label


def test_same_seed_same_episodes(registry, tmp_path) -> None:
    data = experiment({"layout": "classic"}, [RMAXQ], 2, 20)
    first, again = (run(registry, tmp_path / name, data) for name in "ab")
    strip = [
        [{k: v for k, v in r.items() if k not in TIMING} for r in rows] for rows in (first, again)
    ]
    assert strip[0] == strip[1]
    other = run(registry, tmp_path / "c", {**data, "seed": 1})
    assert [r["steps"] for r in other] != [r["steps"] for r in first]


def test_the_run_folders_experiment_json_reruns_the_baselines(registry, tmp_path) -> None:
    """A run folder's experiment.json writes every field out (parallel workers and resumed
    runs read it back): the baselines' unused PALM fields must not be refused then."""
    tuned = {**RMAXQ, "params": {"m": 3}}
    q = {"label": "qlearning", "kind": "qlearning", "params": {"epsilon": 0.2}}
    first = run(registry, tmp_path / "a", experiment({"layout": "small"}, [tuned, q], 1, 10))
    written = json.loads((tmp_path / "a" / "experiment.json").read_text(encoding="utf-8"))
    again = run(registry, tmp_path / "b", written)
    strip = [
        [{k: v for k, v in r.items() if k not in TIMING} for r in rows] for rows in (first, again)
    ]
    assert strip[0] == strip[1]
    (_, qlearning) = check_experiment(written, "written", registry).agents
    assert qlearning.hierarchy is None and qlearning.spec.params.epsilon == 0.2


def trained(registry, hierarchy: str, options: dict[str, Any], episodes: int) -> RMaxQAgent:
    domain = registry.domain("taxi")()
    task = domain.sample_task(domain.Options.model_validate(options), np.random.default_rng(0))
    agent = RMaxQAgent(load_hierarchy(hierarchy, registry), task, registry, 3)
    env = np.random.default_rng(4)
    for _ in range(episodes):
        agent.run_episode(env)
    return agent


@pytest.mark.parametrize(
    ("hierarchy", "episodes"), [("taxi-expert", 25), ("taxi-hiergen", 25), ("taxi-flat", 6)]
)
def test_option_models_agree_with_the_values(registry, hierarchy: str, episodes: int) -> None:
    """At every state of every subtask, the option model of its greedy policy (solved as a
    linear system) is worth what value iteration says: R + vmax Z + sum P V(end)."""
    agent = trained(registry, hierarchy, FICKLE, episodes)
    checked = 0
    for solver in agent.solvers.all:
        solver.ensure(solver.domain[:1])
        solver.evaluate(solver.domain)
        for state in solver.domain:
            row = solver.ready_row(state)
            worth = row.reward + solver.vmax * row.imagined
            worth += sum(
                w * solver.terminal_value(int(x))  # type: ignore[operator]
                for x, w in zip(row.ends, row.weights, strict=True)
            )
            assert worth == pytest.approx(solver.value(state), abs=1e-4)
            checked += 1
    assert checked > 100


def test_settled_root_value_is_the_discounted_return(registry) -> None:
    """Once nothing is left to learn on deterministic classic Taxi, the root's value at the
    start, composed through three levels of computed models, is the episode's discounted
    return of the task's own reward (15 steps, 14 of -0.05 then +0.95)."""
    agent = trained(registry, "taxi-expert", {"layout": "classic"}, 30)
    rewards: list[float] = []
    stacks: list[tuple[str, ...]] = []

    def observe(stack: list[str], action: Any, state: Any, reward: float) -> None:
        rewards.append(reward)
        stacks.append(tuple(stack))

    agent.on_step = observe
    known = agent.primitives.known_pairs()
    result = agent.run_episode(np.random.default_rng(9))
    assert result.steps == 15 and result.reached_goal
    assert agent.primitives.known_pairs() == known
    gamma = agent.settings.gamma
    assert gamma == 0.99
    discounted = sum(r * gamma**t for t, r in enumerate(rewards))
    root = agent.solvers.solver(agent.grounder.root)
    start = agent.primitives.index[agent.task.initial_state()]
    assert root.value(start) == pytest.approx(discounted, abs=1e-9)
    assert stacks[0] == ("root", "get(p0)", "navigate(B)")
    assert ("root", "put(p0)") in stacks


def test_settings_come_from_the_hierarchy_unless_given(registry) -> None:
    tuned = {
        **RMAXQ,
        "overrides": {"defaults": {"learner": {"name": "rmax", "params": {"m": 3}}}},
    }
    data = experiment({"layout": "small"}, [tuned], 1, 1)
    (agent,) = check_experiment(data, "test", registry).agents
    assert (agent.spec.params.m, agent.spec.params.gamma, agent.spec.params.refresh) == (
        3,
        0.99,
        "doubling",
    )
    data["agents"][0]["params"] = {"m": 7, "gamma": 0.9, "refresh": "never", "vmax": 1}
    (agent,) = check_experiment(data, "test", registry).agents
    assert agent.spec.params == RMaxQSettings(m=7, gamma=0.9, refresh="never", vmax=1)


@pytest.mark.parametrize(
    ("change", "path", "message"),
    [
        ({"params": {"mm": 3}}, "agents[0].params.mm", "did you mean 'm'"),
        ({"params": {"m": 0}}, "agents[0].params.m", "greater than or equal to 1"),
        ({"params": {"refresh": "sometimes"}}, "agents[0].params.refresh", "doubling"),
        ({"params": {"gamma": 1.0}}, "agents[0].params.gamma", "less than 1"),
        (
            {"overrides": {"defaults": {"gamma": 1.0}}},
            "agents[0].params.gamma",
            "needs gamma < 1",
        ),
        ({"hierarchy": None}, "agents[0].hierarchy", "missing required field 'hierarchy'"),
        (
            {"given_models": ["navigate"]},
            "agents[0].given_models",
            "a field of kind palm, not of kind rmaxq",
        ),
    ],
)
def test_bad_settings_are_reported_with_their_place(registry, change, path, message) -> None:
    data = experiment({"layout": "small"}, [{**RMAXQ, **change}], 1, 1)
    with pytest.raises(ProblemsError) as caught:
        check_experiment(data, "exp.json", registry)
    (problem,) = caught.value.problems
    assert (problem.file, problem.path) == ("exp.json", path)
    assert message in problem.message


def test_palm_validate_reports_bad_params_without_a_traceback(tmp_path) -> None:
    bad = experiment(
        {"layout": "small"},
        [
            {**RMAXQ, "params": {"m": "five"}},
            {"label": "q", "kind": "qlearning", "params": {"alpha": 1}},
        ],
        1,
        1,
    )
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad), encoding="utf-8")
    done = subprocess.run(
        [sys.executable, "-m", "palm_framework.cli", "validate", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert f"{path}: agents[0].params.m: expected an integer" in done.stderr
    assert f"{path}: agents[1].params.alpha: unknown field 'alpha'" in done.stderr
