"""PALM with EC, AC and HC on the paper's 7 x 5 three-room Cleanup task, 5 trials x 300
episodes, against the exact optimum of each trial's task (breadth-first search: Cleanup is
deterministic, so the fewest steps to the goal is the optimum)."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from palm_framework.analysis.optimal import flat_optimum, recursive_optimum
from palm_framework.experiments.config import load_experiment
from palm_framework.experiments.runner import read_rows, run_experiment, trial_task
from palm_framework.plugins import default_registry
from palm_framework.protocols import Task

TRIALS = 5
AGENTS = ("palm-ec", "palm-ac", "palm-hc")


def shortest_path(task: Task) -> int:
    """Breadth-first search from the start to the nearest goal state."""
    start = task.initial_state()
    depth, todo = {start: 0}, deque([start])
    rng = np.random.default_rng(0)
    while todo:
        state = todo.popleft()
        for action in task.actions(state):
            nxt, _, done = task.step(state, action, rng)
            if nxt not in depth:
                depth[nxt] = depth[state] + 1
                if done:
                    return depth[nxt]
                todo.append(nxt)
    raise AssertionError("the goal cannot be reached")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    registry = default_registry()
    experiment = load_experiment("cleanup-3rooms-7x5", registry)
    assert experiment.spec.episodes == 300
    experiment.spec.trials = TRIALS
    rows = read_rows(run_experiment(experiment, registry, tmp_path_factory.mktemp("cleanup")))
    table = {}
    for label in AGENTS:
        mine = [r for r in rows if r["agent"] == label]
        table[label] = {
            key: np.array(
                [[int(r[key]) for r in mine if r["trial"] == str(t)] for t in range(TRIALS)]
            )
            for key in ("steps", "reached_goal")
        }
    tasks = [trial_task(experiment, t) for t in range(TRIALS)]
    optima = np.array([shortest_path(t) for t in tasks], dtype=float)
    return experiment, tasks, table, optima


def test_each_trial_samples_its_own_task(run) -> None:
    _, tasks, _, optima = run
    assert len({t.initial_state() for t in tasks}) == TRIALS
    assert flat_optimum(tasks[0]) == pytest.approx(optima[0])  # two exact methods agree


@pytest.mark.parametrize("agent", AGENTS)
def test_from_episode_51_every_episode_reaches_the_goal(run, agent) -> None:
    _, _, table, optima = run
    reached, steps = table[agent]["reached_goal"], table[agent]["steps"]
    assert reached[:, 50:].all()
    assert (steps[:, 50:] < 10000).all()
    # Cleanup is deterministic: no episode can be shorter than the shortest path
    assert (steps >= optima[:, None]).all()


def test_flat_hc_settles_within_5_percent_of_the_optimum(run) -> None:
    _, _, table, optima = run
    late = table["palm-hc"]["steps"][:, 250:].mean()
    assert late <= optima.mean() * 1.05, (late, optima.mean())


@pytest.mark.parametrize("agent", ["palm-ec", "palm-ac"])
def test_hierarchies_settle_on_their_recursive_optimum(run, agent) -> None:
    """EC and AC may cost steps over the flat optimum only where their structure does: each
    settles (last 50 episodes) within 5% of its recursive optimum on each trial's task."""
    experiment, tasks, table, optima = run
    hierarchy = next(a.hierarchy for a in experiment.agents if a.spec.label == agent)
    recursive = np.array([recursive_optimum(hierarchy, t) for t in tasks])
    assert (recursive >= optima - 1e-9).all()
    late = table[agent]["steps"][:, 250:].mean(axis=1)
    assert (late <= recursive * 1.05).all(), (late, recursive)


def test_the_papers_order_of_cumulative_steps(run) -> None:
    """AC needs the fewest steps, then HC, then EC (the paper's Figure on Cleanup)."""
    _, _, table, _ = run
    cumulative = {a: table[a]["steps"].sum(axis=1).mean() for a in AGENTS}
    assert cumulative["palm-ac"] < cumulative["palm-hc"] < cumulative["palm-ec"], cumulative


@pytest.mark.parametrize(
    "preset",
    ["cleanup-3rooms-7x7", "cleanup-2rooms-5x5-1target", "cleanup-2rooms-5x5-2targets"],
)
def test_the_other_presets_run(preset, tmp_path) -> None:
    """A short run of each other preset: every agent's episodes are valid and never shorter
    than the shortest path (their full runs are reported in docs/cleanup.md)."""
    registry = default_registry()
    experiment = load_experiment(preset, registry)
    assert [a.spec.label for a in experiment.agents] == ["palm-ec", "palm-ac", "palm-hc"]
    experiment.spec.trials, experiment.spec.episodes = 1, 15
    rows = read_rows(run_experiment(experiment, registry, tmp_path))
    optimum = shortest_path(trial_task(experiment, 0))
    assert len(rows) == 3 * 15
    assert all(int(r["steps"]) >= optimum for r in rows)
    assert all(r["reached_goal"] == "1" for r in rows if int(r["episode"]) > 10)
