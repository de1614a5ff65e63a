"""The plugin's own agent kind, SARSA: registered through ``register_agents`` like the
built-in kinds, run from the experiment file the plugin ships, with no change to the core."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from palm_framework.errors import ProblemsError
from palm_framework.experiments.config import check_experiment
from palm_framework.experiments.runner import read_rows, run_experiment
from palm_framework.plugins import PluginRegistry, load_plugins

from palm_example.sarsa import SarsaAgent, SarsaSettings

EXPERIMENT = Path(__file__).resolve().parent.parent / "experiments" / "four-rooms-sarsa.json"
TIMING = {"seconds", "plan_seconds"}


@pytest.fixture(scope="module")
def registry() -> PluginRegistry:
    found = load_plugins(
        only=("value_iteration", "rmax", "hierarchies", "palm", "qlearning", "palm_example")
    )
    assert found.problems == []
    return found


def shipped(**changes: Any) -> dict[str, Any]:
    data = json.loads(EXPERIMENT.read_text(encoding="utf-8"))
    data.update(changes)
    return data


def sarsa_rows(registry: PluginRegistry, out: Path, **changes: Any) -> list[dict[str, str]]:
    data = shipped(**changes)
    data["agents"] = [a for a in data["agents"] if a.get("kind") == "sarsa"]
    experiment = check_experiment(data, str(EXPERIMENT), registry)
    rows = read_rows(run_experiment(experiment, registry, out))
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def test_registered_as_an_agent_kind(registry: PluginRegistry) -> None:
    assert registry.agent("sarsa") is SarsaAgent
    record = registry.get("agent", "sarsa")
    assert (record.plugin, record.package) == ("palm_example", "palm-example 0.1.0")


def test_the_shipped_experiment_loads_with_its_settings(registry: PluginRegistry) -> None:
    experiment = check_experiment(shipped(), str(EXPERIMENT), registry)
    sarsa = next(a for a in experiment.agents if a.spec.kind == "sarsa")
    assert sarsa.kind is SarsaAgent and sarsa.hierarchy is None
    assert sarsa.spec.params == SarsaSettings(alpha=0.5, epsilon=0.05)
    assert sarsa.spec.step_cap == 500


@pytest.mark.parametrize(
    ("change", "path", "message"),
    [
        ({"params": {"alpha": "0.5"}}, "agents[1].params.alpha", "expected a number"),
        ({"params": {"alpah": 0.5}}, "agents[1].params.alpah", "did you mean 'alpha'"),
        ({"params": {"epsilon": 2}}, "agents[1].params.epsilon", "less than or equal to 1"),
        ({"hierarchy": "four-rooms"}, "agents[1].hierarchy", "not of kind sarsa"),
    ],
)
def test_a_bad_setting_is_reported_at_its_place(
    registry: PluginRegistry, change: dict[str, Any], path: str, message: str
) -> None:
    data = shipped()
    data["agents"][1] = {"label": "sarsa", "kind": "sarsa", **change}
    with pytest.raises(ProblemsError) as caught:
        check_experiment(data, "exp.json", registry)
    (problem,) = caught.value.problems
    assert problem.path == path
    assert message in problem.message


def test_runs_end_to_end_learns_and_repeats_under_its_seed(
    registry: PluginRegistry, tmp_path: Path
) -> None:
    rows = sarsa_rows(registry, tmp_path / "a", trials=2, episodes=120)
    assert [(r["trial"], r["episode"]) for r in rows] == [
        (str(t), str(e)) for t in range(2) for e in range(1, 121)
    ]
    steps = [int(r["steps"]) for r in rows]
    assert all(1 <= s <= 500 for s in steps)  # the agent's step cap holds
    # one decision per step, and a step the goal ends reports it
    assert all(r["decisions"] == r["steps"] for r in rows)
    assert all(r["reached_goal"] == "1" for r in rows if int(r["steps"]) < 500)
    # it learns: the last 20 episodes of each trial are far shorter than the first 10
    for t in range(2):
        mine = steps[120 * t : 120 * (t + 1)]
        assert sum(mine[-20:]) / 20 < 0.5 * sum(mine[:10]) / 10
    assert min(steps) >= 20  # never shorter than the optimum
    assert sarsa_rows(registry, tmp_path / "b", trials=2, episodes=120) == rows
    other = sarsa_rows(registry, tmp_path / "c", trials=2, episodes=120, seed=1)
    assert [r["steps"] for r in other] != [r["steps"] for r in rows]


def test_evaluation_of_a_kind_that_cannot_freeze_its_learning_is_refused_by_name(
    registry: PluginRegistry, tmp_path: Path
) -> None:
    # SARSA declares no 'learning' switch (palm_framework.protocols.FreezesLearning), so
    # evaluation episodes, which a frozen copy plays, cannot be run for it.
    from palm_framework.errors import RunError

    with pytest.raises(RunError, match=r"'sarsa' \(kind sarsa\) cannot freeze its learning"):
        sarsa_rows(registry, tmp_path, episodes=4, trials=1, evaluate={"every": 2, "episodes": 1})
