"""A planner per subtask, from JSON alone: the mixed hierarchy and per-agent overrides."""

from __future__ import annotations

import json

import numpy as np
import pytest

from palm_framework.agent.palm import PalmAgent
from palm_framework.analysis.optimal import recursive_optimum
from palm_framework.experiments.config import check_experiment, load_experiment
from palm_framework.experiments.runner import read_rows, run_experiment, trial_task
from palm_framework.planners.brtdp import BRTDP
from palm_framework.planners.uct import UCT
from palm_framework.planners.value_iteration import ValueIteration
from palm_framework.plugins import default_registry

FICKLE = {"layout": "classic", "fickle_probability": 0.05}


@pytest.fixture(scope="module")
def registry():
    return default_registry()


def experiment_with(registry, agents: list[dict], trials: int = 5, episodes: int = 300):
    data = {
        "name": "planners",
        "domain": "taxi",
        "options": FICKLE,
        "agents": agents,
        "trials": trials,
        "episodes": episodes,
    }
    return check_experiment(json.loads(json.dumps(data)), "planners.json", registry)


def test_the_mixed_hierarchy_runs_each_subtask_on_its_own_planner(registry) -> None:
    experiment = experiment_with(registry, [{"label": "m", "hierarchy": "taxi-expert-mixed"}])
    agent = PalmAgent(experiment.agents[0].hierarchy, trial_task(experiment, 0), registry, 0)
    agent.run_episode(np.random.default_rng(0))
    kinds = {key[0]: type(model.planner) for key, model in agent.models.items()}
    assert kinds == {
        "root": UCT,
        "get": BRTDP,
        "put": BRTDP,
        "navigate": ValueIteration,
    }
    assert agent.models[("root", ())].planner.settings.rollouts == 200


def test_an_experiment_overrides_one_subtasks_planner(registry) -> None:
    experiment = experiment_with(
        registry,
        [
            {
                "label": "et-uct-nav",
                "hierarchy": "taxi-expert",
                "overrides": {
                    "subtasks": {"navigate": {"planner": {"name": "uct", "params": {"depth": 12}}}}
                },
            }
        ],
    )
    hierarchy = experiment.agents[0].hierarchy
    assert hierarchy.subtasks["navigate"].planner.name == "uct"
    assert hierarchy.subtasks["navigate"].planner.settings.depth == 12
    assert hierarchy.subtasks["root"].planner.name == "value_iteration"


@pytest.fixture(scope="module")
def fickle_runs(registry, tmp_path_factory):
    experiment = experiment_with(
        registry,
        [
            {"label": "mixed", "hierarchy": "taxi-expert-mixed"},
            {
                "label": "brtdp",
                "hierarchy": "taxi-expert",
                "overrides": {"defaults": {"planner": {"name": "brtdp"}}},
            },
        ],
    )
    rows = read_rows(run_experiment(experiment, registry, tmp_path_factory.mktemp("planners")))
    et = load_experiment("taxi-classic-fickle", registry, agents=["palm-et"])
    optimum = recursive_optimum(et.agents[0].hierarchy, trial_task(et, 0))
    return rows, optimum


@pytest.mark.parametrize("agent", ["mixed", "brtdp"])
def test_fickle_taxi_within_10_percent_of_ets_recursive_optimum(fickle_runs, agent) -> None:
    rows, optimum = fickle_runs
    late = [int(r["steps"]) for r in rows if r["agent"] == agent and int(r["episode"]) > 250]
    assert len(late) == 5 * 50
    assert abs(np.mean(late) / optimum - 1) <= 0.10, (agent, np.mean(late), optimum)
