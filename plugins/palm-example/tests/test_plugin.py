"""The installed plugin as palm-framework sees it: found through its entry point, its
hierarchy checked, PALM learning the four-rooms task, and ``palm plugins`` listing it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from palm_framework.agent.palm import PalmAgent
from palm_framework.hierarchy.loader import load_hierarchy
from palm_framework.plugins import PluginRegistry, load_plugins

from palm_example.four_rooms import FourRoomsDomain, FourRoomsOptions
from palm_example.policy_iteration import PolicyIteration

#: palm-framework's own plugins this one builds on (R-MAX learns every subtask's model).
BUILT_INS = ("taxi", "value_iteration", "rmax", "hierarchies", "palm")


@pytest.fixture(scope="module")
def registry() -> PluginRegistry:
    """This plugin through its entry point, beside the built-ins (and nothing else)."""
    found = load_plugins(only=(*BUILT_INS, "palm_example"))
    assert found.problems == []
    return found


def test_found_through_its_entry_point(registry: PluginRegistry) -> None:
    info = registry.plugins["palm_example"]
    assert info.loaded and info.package == "palm-example 0.1.0"
    assert registry.planner("policy_iteration") is PolicyIteration
    assert registry.domain("four_rooms") is FourRoomsDomain
    assert [r.name for r in registry.registered_by("palm_example")] == [
        "four_rooms",
        "policy_iteration",
        "four-rooms",
        "sarsa",
    ]
    assert registry.hierarchy("four-rooms").name == "four-rooms.json"


def test_the_hierarchy_is_checked_against_the_domain(registry: PluginRegistry) -> None:
    hierarchy = load_hierarchy("four-rooms", registry)
    assert hierarchy.domain_name == "four_rooms"
    assert set(hierarchy.subtasks) == {"root", "go_to_room", "go_to_goal"}
    assert {s.planner.name for s in hierarchy.subtasks.values()} == {"policy_iteration"}
    assert hierarchy.order.index("go_to_room") < hierarchy.order.index("root")


def test_palm_learns_four_rooms_to_its_optimal_20_steps(registry: PluginRegistry) -> None:
    hierarchy = load_hierarchy("four-rooms", registry)
    task = FourRoomsDomain().sample_task(FourRoomsOptions(), np.random.default_rng(0))
    for seed in range(3):
        agent = PalmAgent(hierarchy, task, registry, seed)
        env = np.random.default_rng(seed)
        steps = [agent.run_episode(env).steps for _ in range(200)]
        assert steps[0] > 20
        assert steps[-30:] == [20] * 30, (seed, steps)
        rooms = {("go_to_room", (r,)) for r in ("NE", "NW", "SE", "SW")}
        assert {("root", ()), ("go_to_goal", ()), ("go_to_room", ("SE",))} <= set(agent.models)
        assert set(agent.models) <= {("root", ()), ("go_to_goal", ()), *rooms}


def palm_command() -> list[str]:
    """This interpreter's ``palm`` script, or the module it runs."""
    script = Path(sys.executable).with_name("palm")
    return [str(script)] if script.exists() else [sys.executable, "-m", "palm_framework.cli"]


def test_palm_plugins_lists_the_planner_and_the_domain_with_settings() -> None:
    result = subprocess.run(
        [*palm_command(), "plugins"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PALM_PLUGINS": ",".join((*BUILT_INS, "palm_example"))},
    )
    assert result.returncode == 0, result.stderr
    text = result.stdout
    assert "palm_example  (palm-example 0.1.0)" in text
    assert "  planner policy_iteration  (Settings: PolicyIterationSettings)" in text
    assert "    max_iterations: int = 1000  -- Improvement rounds at most" in text
    assert "  domain four_rooms  (Options: FourRoomsOptions)" in text
    assert "    layout: Literal['sutton', 'small'] = 'sutton'" in text
    assert "    correct_move_probability: float = 1.0" in text
    assert "  hierarchy four-rooms: " in text
    assert "Problems" not in text


def test_the_shipped_experiment_file_validates() -> None:
    experiment = Path(__file__).resolve().parents[1] / "experiments" / "four-rooms.json"
    result = subprocess.run(
        [*palm_command(), "validate", str(experiment)],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PALM_PLUGINS": ",".join((*BUILT_INS, "palm_example"))},
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.startswith("ok: ")
