"""An agent's step cap above a Gymnasium env's TimeLimit is refused when the experiment is
checked: past the TimeLimit the env's episode is over, and the toy-text tasks (which can be
restored) would start a new one unseen, so the agent would play on into another episode."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from palm_framework.errors import ProblemsError
from palm_framework.experiments.config import check_experiment
from palm_framework.plugins import default_registry

FILE = "step-cap.json"


def advice(cap: int, limit: int, env: str = "gym:Taxi-v4") -> str:
    """The refusal's text after the agent's label (one copy here, checked in full below)."""
    return (
        f"step_cap {cap} is more than {env}'s TimeLimit of {limit} steps, where the env ends "
        "its episode (a step past it would begin a new one); lower the step_cap to at most "
        f"{limit}, or raise the option max_episode_steps to at least {cap}"
    )


def experiment(cap: int | None, options: dict[str, Any] | None = None, **extra: Any) -> dict:
    """gym:Taxi-v4 with a PALM agent without a step cap, then one with ``cap``."""
    capped: dict[str, Any] = {"label": "capped", "hierarchy": "gym-taxi-et", **extra}
    if cap is not None:
        capped["step_cap"] = cap
    return {
        "name": "gym-step-cap",
        "domain": "gym:Taxi-v4",
        "options": options or {},
        "agents": [{"label": "free", "hierarchy": "gym-taxi-et"}, capped],
        "trials": 1,
        "episodes": 2,
    }


def problems(data: dict) -> list[str]:
    with pytest.raises(ProblemsError) as err:
        check_experiment(data, FILE, default_registry())
    return [str(p) for p in err.value.problems]


def test_a_step_cap_above_the_time_limit_is_refused() -> None:
    assert problems(experiment(201)) == [
        f"{FILE}: agents[1].step_cap: agent 'capped': {advice(201, 200)}\n    text: 201"
    ]


@pytest.mark.parametrize("cap", [None, 1, 199, 200])
def test_a_step_cap_at_or_below_the_time_limit_is_accepted(cap: int | None) -> None:
    found = check_experiment(experiment(cap), FILE, default_registry())
    assert [a.spec.step_cap for a in found.agents] == [None, cap]


def test_raising_max_episode_steps_accepts_a_larger_cap() -> None:
    found = check_experiment(experiment(250, {"max_episode_steps": 250}), FILE, default_registry())
    assert found.agents[1].spec.step_cap == 250
    task = found.domain.sample_task(found.options, np.random.default_rng(0))
    assert task.step_cap == 250
    assert problems(experiment(251, {"max_episode_steps": 250})) == [
        f"{FILE}: agents[1].step_cap: agent 'capped': {advice(251, 250)}\n    text: 251"
    ]


def test_lowering_max_episode_steps_refuses_a_cap_the_default_allows() -> None:
    assert problems(experiment(150, {"max_episode_steps": 100})) == [
        f"{FILE}: agents[1].step_cap: agent 'capped': {advice(150, 100)}\n    text: 150"
    ]


def test_every_kind_and_every_env_is_checked() -> None:
    data = {
        "name": "gym-step-cap-lake",
        "domain": "gym:FrozenLake-v1",
        "agents": [{"label": "q", "kind": "qlearning", "step_cap": 101}],
    }
    assert problems(data) == [
        f"{FILE}: agents[0].step_cap: agent 'q': {advice(101, 100, 'gym:FrozenLake-v1')}"
        "\n    text: 101"
    ]


def test_the_pretraining_tasks_time_limit_is_checked_too() -> None:
    pretrain = {"episodes": 1, "subtasks": ["navigate"], "options": {"max_episode_steps": 50}}
    assert problems(experiment(60, pretrain=pretrain)) == [
        f"{FILE}: agents[1].step_cap: agent 'capped' on its pretraining tasks: "
        f"{advice(60, 50)}\n    text: 60"
    ]
    pretrain["options"] = {"max_episode_steps": 60}
    check_experiment(experiment(60, pretrain=pretrain), FILE, default_registry())


def test_a_sweep_point_above_the_time_limit_is_refused() -> None:
    data = experiment(None)
    data["sweep"] = {"agents.capped.step_cap": [100, 300]}
    assert problems(data) == [
        f"{FILE}: agents[1].step_cap: agent 'capped': {advice(300, 200)} (in the sweep's "
        "point agents.capped.step_cap = 300)\n    text: 300"
    ]


def test_palm_validate_reports_it(tmp_path: Path) -> None:
    path = tmp_path / "gym-step-cap.json"
    path.write_text(json.dumps(experiment(500)))
    done = subprocess.run(
        [sys.executable, "-m", "palm_framework.cli", "validate", str(path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr == (
        f"error: {path}: agents[1].step_cap: agent 'capped': {advice(500, 200)}\n    text: 500\n"
    )
    assert "Traceback" not in done.stderr
    path.write_text(json.dumps(experiment(200)))
    done = subprocess.run(
        [sys.executable, "-m", "palm_framework.cli", "validate", str(path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert (done.returncode, done.stdout) == (0, f"ok: {path} (experiment)\n"), done.stderr


def test_an_option_on_the_command_line_that_lowers_the_time_limit_is_refused(
    tmp_path: Path,
) -> None:
    # `palm run FILE --option max_episode_steps=100` with a step cap of 150 in FILE: the
    # options from the command line go through the same check (they once skipped it)
    path = tmp_path / FILE
    path.write_text(json.dumps(experiment(150)))
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "palm_framework.cli",
            "run",
            str(path),
            "--jobs",
            "1",
            "--option",
            "max_episode_steps=100",
            "--out",
            str(tmp_path / "run"),
        ],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2, done.stdout + done.stderr
    assert "Traceback" not in done.stderr
    assert f"agents[1].step_cap: agent 'capped': {advice(150, 100)}" in done.stderr
    assert not (tmp_path / "run" / "episodes.csv").exists()
