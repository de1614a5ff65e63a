"""The summary table: every figure checked against a hand computation on a small CSV."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from palm_framework.experiments.run_folder import read_run
from palm_framework.experiments.runner import COLUMNS
from palm_framework.experiments.summary import run_summary, summary_rows, write_summary

T95_1 = 12.706  # Student's t, 1 degree of freedom (two trials)

# (steps, reward, seconds) per episode
TRIALS = {
    ("a", 0): [(10, -1.0, 0.004), (8, -0.5, 0.003), (6, 0.0, 0.002), (4, 1.0, 0.001)],
    ("a", 1): [(12, -2.0, 0.006), (10, -1.0, 0.004), (6, 0.0, 0.002), (2, 1.0, 0.002)],
    ("z", 0): [(3, 0.0, 0.001), (5, 0.0, 0.001), (7, 0.0, 0.003), (9, 0.0, 0.001)],
}


def write_folder(folder: Path) -> Path:
    folder.mkdir()
    spec = {
        "name": "hand",
        "domain": "taxi",
        "agents": [{"label": "z", "hierarchy": "x"}, {"label": "a", "hierarchy": "x"}],
        "trials": 2,
        "episodes": 4,
        "summary_episodes": 2,
    }
    (folder / "experiment.json").write_text(json.dumps(spec))
    with (folder / "episodes.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        for (agent, trial), episodes in TRIALS.items():
            for i, (steps, reward, seconds) in enumerate(episodes):
                writer.writerow(
                    {
                        "agent": agent,
                        "trial": trial,
                        "episode": i + 1,
                        "steps": steps,
                        "reward": reward,
                        "seconds": seconds,
                        "plan_seconds": 0,
                        "decisions": 1,
                        "reached_goal": 1,
                    }
                )
    return folder


def test_summary_rows_match_a_hand_computation(tmp_path) -> None:
    run = read_run(write_folder(tmp_path / "run"))
    a, z = summary_rows(run.rows, ["a", "z"], last=2, first=2)
    assert (a.agent, a.trials, a.episodes, a.first_episodes, a.last_episodes) == ("a", 2, 4, 2, 2)
    # cumulative steps 28 and 30: mean 29, sd sqrt(2), half-width t * sd / sqrt(2) = t
    assert (a.cumulative_steps.mean, a.cumulative_steps.half_width) == pytest.approx((29, T95_1))
    # cumulative rewards -0.5 and -2: mean -1.25, sd 0.75 * sqrt(2)
    assert (a.cumulative_reward.mean, a.cumulative_reward.half_width) == pytest.approx(
        (-1.25, T95_1 * 0.75)
    )
    # first two episodes: trial means 9 and 11; last two: 5 and 4
    assert (a.first_steps.mean, a.first_steps.half_width) == pytest.approx((10, T95_1))
    assert (a.last_steps.mean, a.last_steps.half_width) == pytest.approx((4.5, T95_1 * 0.5))
    # median wall time: of 4, 3, 6, 4 ms and of 2, 1, 2, 2 ms
    assert (a.first_ms, a.last_ms) == pytest.approx((4.0, 2.0))
    # a single trial: cumulative figures have no interval, means one over its episodes
    assert z.trials == 1 and z.cumulative_steps.mean == 24
    assert math.isinf(z.cumulative_steps.half_width)
    assert (z.last_steps.mean, z.last_steps.half_width) == pytest.approx((8, T95_1 * 1))
    assert z.last_ms == pytest.approx(2.0)


def test_the_files_hold_the_figures_in_the_experiments_agent_order(tmp_path) -> None:
    run = read_run(write_folder(tmp_path / "run"))
    csv_path, md_path = write_summary(run, run_summary(run))
    with csv_path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["agent"] for r in rows] == ["z", "a"]
    a = rows[1]
    # summary_episodes is 2; the first 10 episodes are all 4 here: trial means 7 and 7.5
    assert (a["first_episodes"], a["last_episodes"]) == ("4", "2")
    assert float(a["first_steps"]) == pytest.approx(7.25)
    assert float(a["first_steps_ci"]) == pytest.approx(T95_1 * 0.25)
    assert float(a["first_ms"]) == pytest.approx(2.5)  # median of 1, 2, 2, 2, 3, 4, 4, 6
    assert float(a["cumulative_reward"]) == pytest.approx(-1.25)
    assert rows[0]["cumulative_steps_ci"] == "inf"
    text = md_path.read_text()
    assert "| a | 2 | 4 | 29.0 ± 12.7 | -1.25 ± 9.53 | 7.250 ± 3.176 | 4.500 ± 6.353 |" in text
    assert "steps, first 4 | steps, last 2" in text


def test_trials_of_different_lengths_are_compared_over_the_episodes_all_have(tmp_path) -> None:
    """An interrupted run: trial 1 of agent a stopped after 3 episodes."""
    run = read_run(write_folder(tmp_path / "run"))
    rows = [
        r for r in run.rows if not (r["agent"] == "a" and r["trial"] == "1" and r["episode"] == "4")
    ]
    (a,) = summary_rows(rows, ["a"], last=2, first=2)
    assert a.episodes == 3
    # cumulative steps over 3 episodes: 24 and 28
    assert (a.cumulative_steps.mean, a.cumulative_steps.half_width) == pytest.approx(
        (26, T95_1 * 2)
    )
    # the last two of those three: means 7 and 8
    assert a.last_steps.mean == pytest.approx(7.5)
