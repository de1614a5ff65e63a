"""Taxi with fuel: the rules of the tank, the fuel hierarchy, and starting it from ET's models."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from palm_framework.domains.taxi import FuelTaxiDomain, FuelTaxiOptions, TaxiDomain, TaxiOptions
from palm_framework.experiments.config import load_experiment
from palm_framework.experiments.runner import read_rows, run_experiment, settled_episodes
from palm_framework.hierarchy.loader import load_hierarchy
from palm_framework.plugins import default_registry
from palm_framework.state import Action, State
from palm_framework.transfer.signature import subtask_signature

ROOT = Path(__file__).resolve().parent.parent
RNG = np.random.default_rng(0)


def classic(**options) -> object:
    opts = FuelTaxiOptions(layout="classic", **options)
    return FuelTaxiDomain().sample_task(opts, np.random.default_rng(0))


def at(task, x: int, y: int, fuel: int) -> State:
    values = list(task.initial_state().values)
    values[0:3] = [x, y, fuel]
    return State(task.layout, tuple(values))


def test_the_state_carries_the_fuel_and_plain_taxi_is_unchanged() -> None:
    task = classic(fuel=14, fuel_start=8)
    assert task.initial_state().values == (0, 3, 8, 3, 0, False, "R", False)
    assert task.static_objects["station"] == {"F": {"x": 2, "y": 2, "capacity": 14}}
    plain = TaxiDomain().sample_task(TaxiOptions(layout="classic"), np.random.default_rng(0))
    assert plain.initial_state().values == (0, 3, 3, 0, False, "R", False)
    assert Action("refuel") not in plain.actions(plain.initial_state())
    assert Action("refuel") in task.actions(task.initial_state())
    assert "station" not in plain.static_objects


def test_every_move_uses_fuel_even_into_a_wall() -> None:
    task = classic(fuel=14)
    state, reward, done = task.step(at(task, 0, 3, 5), Action("south"), RNG)
    assert (state.values[:3], reward, done) == ((0, 2, 4), -0.05, False)
    state, reward, done = task.step(at(task, 0, 4, 5), Action("north"), RNG)  # the border
    assert (state.values[:3], reward, done) == ((0, 4, 4), -0.05, False)


def test_an_empty_tank_ends_the_episode_as_a_failure() -> None:
    task = classic(fuel=14)
    state, reward, done = task.step(at(task, 0, 3, 1), Action("south"), RNG)
    assert (state.values[:3], reward, done) == ((0, 2, 0), -0.55, True)
    assert task.is_terminal(state) and task.is_failure(state)
    assert not task.is_failure(task.initial_state())


def test_refuel_fills_the_tank_on_the_station_only() -> None:
    task = classic(fuel=14)
    state, reward, done = task.step(at(task, 2, 2, 3), Action("refuel"), RNG)
    assert (state.values[:3], reward, done) == ((2, 2, 14), -0.05, False)
    before = at(task, 1, 2, 3)
    state, reward, done = task.step(before, Action("refuel"), RNG)
    assert (state, reward, done) == (before, -0.55, False)


def test_transitions_agree_with_step_when_moves_slip() -> None:
    task = classic(fuel=3, correct_move_probability=0.8)
    start = at(task, 0, 2, 1)
    exact = {s.values: (p, r) for p, s, r in task.transitions(start, Action("east"))}
    assert exact == {
        (1, 2, 0, 3, 0, False, "R", False): (pytest.approx(0.8), -0.55),
        (0, 3, 0, 3, 0, False, "R", False): (pytest.approx(0.1), -0.55),
        (0, 1, 0, 3, 0, False, "R", False): (pytest.approx(0.1), -0.55),
    }
    rng = np.random.default_rng(1)
    for _ in range(50):
        state, reward, done = task.step(start, Action("east"), rng)
        assert state.values in exact and reward == exact[state.values][1] and done


def test_render_shows_the_station_and_the_fuel() -> None:
    task = classic(fuel=14, fuel_start=8)
    text = task.render(task.initial_state())
    assert "taxi at (0, 3), fuel 8/14" in text
    assert "F  " in text.splitlines()[3]  # row y = 2, the station at x = 2


def test_options_are_checked() -> None:
    with pytest.raises(ValidationError, match="fuel_start 20 exceeds the tank's 14"):
        FuelTaxiOptions(fuel=14, fuel_start=20)
    with pytest.raises(ValidationError, match=r"fuel_station \(7, 1\) is off the 5 x 5 grid"):
        FuelTaxiOptions(layout="classic", fuel_station=(7, 1))
    assert FuelTaxiOptions(layout="large").station == (10, 8)


def test_the_fuel_hierarchy_is_et_plus_get_fuel() -> None:
    registry = default_registry()
    fuel = load_hierarchy("taxi-fuel-expert", registry)
    et = load_hierarchy("taxi-expert", registry)
    assert set(fuel.subtasks) == {*et.subtasks, "get_fuel"}
    for name in ("get", "put", "navigate"):
        assert subtask_signature(fuel, name) == subtask_signature(et, name), name
    assert subtask_signature(fuel, "root") != subtask_signature(et, "root")
    data = json.loads((ROOT / "hierarchies" / "taxi-fuel-expert.json").read_text())
    children = [c["task"] for c in data["subtasks"]["root"]["children"]]
    assert children == ["get", "put", "get_fuel"]


def test_starting_from_ets_models_settles_sooner_than_from_scratch(tmp_path) -> None:
    """The short version of the taxi-fuel preset (10 x 1500 there)."""
    registry = default_registry()
    experiment = load_experiment("taxi-fuel", registry)
    experiment.spec.trials, experiment.spec.episodes = 3, 200
    rows = read_rows(run_experiment(experiment, registry, tmp_path))
    settled = settled_episodes(rows)
    assert all(e <= 150 for e in settled["palm-et-fuel-from-et"]), settled
    assert settled["palm-et-fuel"] == [201, 201, 201], settled  # not settled by episode 200
    final = {r["agent"]: r["steps"] for r in rows if r["episode"] == "200"}
    # 16 steps: fetch (6 moves, pickup), refuel on the way back (3, refuel), deliver (4,
    # putdown); refuelling first (3, refuel, 3, pickup, 7, putdown) is as short.
    assert final["palm-et-fuel-from-et"] == "16"
