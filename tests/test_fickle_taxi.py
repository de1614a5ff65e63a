"""Classic Taxi with a fickle passenger (0.05 per step): PALM against the exact optima.

The yardsticks come from dynamic programming on the true ground model of the same task
(palm_framework.analysis.optimal): the flat optimum for flat R-MAX, and each hierarchy's
recursive optimum for PALM with it (ET's navigate drives on to its depot even when the goal
changes on the way, so ET cannot match the flat optimum).
"""

from __future__ import annotations

import numpy as np
import pytest

from palm_framework.analysis.optimal import flat_optimum, recursive_optimum
from palm_framework.experiments.config import load_experiment
from palm_framework.experiments.runner import read_rows, run_experiment, trial_task
from palm_framework.plugins import default_registry

TRIALS = 5
TOLERANCE = 0.05


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    registry = default_registry()
    experiment = load_experiment("taxi-classic-fickle", registry)
    assert experiment.spec.episodes == 300
    experiment.spec.trials = TRIALS
    rows = read_rows(run_experiment(experiment, registry, tmp_path_factory.mktemp("fickle")))
    steps = {}
    for agent in experiment.agents:
        mine = [r for r in rows if r["agent"] == agent.spec.label]
        steps[agent.spec.label] = np.array(
            [[int(r["steps"]) for r in mine if r["trial"] == str(t)] for t in range(TRIALS)],
            dtype=float,
        )
    return experiment, steps


@pytest.fixture(scope="module")
def optima(run):
    experiment, _ = run
    tasks = [trial_task(experiment, t) for t in range(TRIALS)]
    start = tasks[0].initial_state()
    assert all(t.initial_state() == start for t in tasks)  # one fixed start, as the authors
    task = tasks[0]
    out = {"flat": flat_optimum(task)}
    for agent in experiment.agents:
        out[agent.spec.label] = recursive_optimum(agent.hierarchy, task)
    return out


def test_the_optima_order(optima) -> None:
    assert optima["rmax-flat"] == pytest.approx(optima["flat"], abs=1e-9)
    assert optima["flat"] == pytest.approx(15.5317, abs=1e-4)
    assert optima["palm-et"] == pytest.approx(17.4978, abs=1e-4)
    assert optima["palm-ht"] == pytest.approx(optima["palm-et"], abs=1e-9)


@pytest.mark.parametrize("agent", ["palm-et", "palm-ht", "rmax-flat"])
def test_episodes_251_to_300_are_within_5_percent_of_the_optimum(run, optima, agent) -> None:
    """The typical settled episode is near the optimum, and long ones are rare.

    Under fickle goals R-MAX still meets a never-seen state now and then, late in a trial,
    and explores it for hundreds of steps; one such episode would swamp a plain mean of 250
    values.  So the yardstick is the median over episodes 251-300 of the mean over trials,
    and at most 4% of those episodes may take more than twice the optimum.
    """
    _, steps = run
    late = steps[agent][:, 250:300]
    typical = float(np.median(late.mean(axis=0)))
    assert typical >= optima[agent] * (1 - TOLERANCE), (agent, typical)  # never beats it
    assert typical <= optima[agent] * (1 + TOLERANCE), (agent, typical, optima[agent])
    assert (late > 2 * optima[agent]).mean() <= 0.04, (agent, np.sort(late.ravel())[-12:])


def settled_episode(steps: np.ndarray, optimum: float, window: int = 25, slack: float = 0.2):
    """First episode from which every ``window``-episode mean (over trials) stays within
    ``slack`` of ``optimum``."""
    curve = np.convolve(steps.mean(axis=0), np.ones(window) / window, mode="valid")
    above = np.flatnonzero(curve > optimum * (1 + slack))
    return int(above[-1]) + 2 if above.size else 1


def test_et_reaches_its_level_in_fewer_episodes_than_flat_rmax(run, optima) -> None:
    _, steps = run
    et = settled_episode(steps["palm-et"], optima["palm-et"])
    flat = settled_episode(steps["rmax-flat"], optima["rmax-flat"])
    assert et < flat, (et, flat)
    cumulative = {a: s.sum(axis=1).mean() for a, s in steps.items()}
    assert cumulative["palm-et"] < cumulative["rmax-flat"]
