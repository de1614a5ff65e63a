"""Experiment files: the run folder's copy runs again to the same results."""

from __future__ import annotations

import json

from palm_framework.experiments.config import load_experiment
from palm_framework.experiments.runner import read_rows, run_experiment
from palm_framework.plugins import default_registry

TIMING = ("seconds", "plan_seconds")


def without_timing(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def test_the_written_experiment_json_reruns_to_the_same_rows(tmp_path) -> None:
    registry = default_registry()
    hierarchy = tmp_path / "h" / "mine.json"
    hierarchy.parent.mkdir()
    hierarchy.write_text(
        (registry.hierarchy("taxi-expert").read_text()).replace(
            '"$schema": "../docs/hierarchy.schema.json",', ""
        )
    )
    source = tmp_path / "exp" / "experiment.json"
    source.parent.mkdir()
    source.write_text(
        json.dumps(
            {
                "$schema": "../docs/experiment.schema.json",
                "name": "rerun",
                "domain": "taxi",
                "options": {"layout": "classic", "fickle_probability": 0.05},
                "agents": [
                    {
                        "label": "mine",
                        "hierarchy": "../h/mine.json",
                        "overrides": {"subtasks": {"navigate": {"gamma": 0.95}}},
                    },
                    {"label": "ht", "hierarchy": "taxi-hiergen"},
                ],
                "trials": 2,
                "episodes": 15,
                "seed": 11,
            }
        )
    )
    first = run_experiment(load_experiment(str(source), registry), registry, tmp_path / "a")
    written = tmp_path / "a" / "experiment.json"
    data = json.loads(written.read_text())
    assert data["agents"][0]["hierarchy"] == str(hierarchy.resolve())
    assert data["agents"][0]["overrides"]["subtasks"] == {"navigate": {"gamma": 0.95}}
    again = run_experiment(load_experiment(str(written), registry), registry, tmp_path / "b")
    assert without_timing(read_rows(first)) == without_timing(read_rows(again))
    assert json.loads((tmp_path / "b" / "experiment.json").read_text()) == data


def test_only_the_agents_run_are_written(tmp_path) -> None:
    registry = default_registry()
    experiment = load_experiment("taxi-small", registry, agents=["palm-ht"])
    experiment.spec.trials, experiment.spec.episodes = 1, 5
    run_experiment(experiment, registry, tmp_path)
    data = json.loads((tmp_path / "experiment.json").read_text())
    assert [a["label"] for a in data["agents"]] == ["palm-ht"]
    assert data["agents"][0]["hierarchy"] == "taxi-hiergen"
