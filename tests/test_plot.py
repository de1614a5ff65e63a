"""Learning curves: the numbers drawn are the hand-computed means and t intervals, and the
picture is a real PNG."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from palm_framework.cli import main
from palm_framework.experiments.plot import curves, default_metric, plot_run
from palm_framework.experiments.run_folder import read_run
from palm_framework.experiments.runner import COLUMNS

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def write_run(folder: Path, domain: str, episodes: dict[tuple[str, int], list[float]]) -> Path:
    """A run folder whose episode ``i`` of each (agent, trial) has steps ``10 * (i + 1)``
    and the given rewards."""
    folder.mkdir(parents=True, exist_ok=True)
    labels = list(dict.fromkeys(agent for agent, _ in episodes))
    spec = {
        "name": "hand",
        "domain": domain,
        "agents": [{"label": label, "hierarchy": "taxi-expert"} for label in labels],
        "trials": 3,
        "episodes": 3,
        "summary_episodes": 2,
    }
    (folder / "experiment.json").write_text(json.dumps(spec))
    with (folder / "episodes.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        for (agent, trial), rewards in episodes.items():
            for i, reward in enumerate(rewards):
                writer.writerow(
                    {
                        "agent": agent,
                        "trial": trial,
                        "episode": i + 1,
                        "steps": 10 * (i + 1),
                        "reward": reward,
                        "seconds": "0.001000",
                        "plan_seconds": "0.000500",
                        "decisions": 1,
                        "reached_goal": 1,
                    }
                )
    return folder


HAND = {
    ("b", 0): [1.0, 2.0, 3.0],  # cumulative 1, 3, 6
    ("b", 1): [2.0, 2.0, 2.0],  # cumulative 2, 4, 6
    ("b", 2): [0.0, 2.0, 4.0],  # cumulative 0, 2, 6
    ("a", 0): [5.0, 5.0, 5.0],  # a single trial
}


def test_curves_are_the_mean_and_t_interval_of_cumulative_sums(tmp_path) -> None:
    run = read_run(write_run(tmp_path, "taxi", HAND))
    assert run.labels == ["b", "a"]  # the experiment's order
    b, a = curves(run.rows, run.labels, "reward")
    assert (b.agent, b.trials, b.episodes) == ("b", 3, [1, 2, 3])
    assert b.mean == pytest.approx([1.0, 3.0, 6.0])
    # standard deviation 1 at episodes 1 and 2 (values 1,2,0 and 3,4,2), 0 at episode 3
    half = 4.303 * 1 / math.sqrt(3)
    assert b.half_width == pytest.approx([half, half, 0.0])
    assert a.mean == pytest.approx([5.0, 10.0, 15.0]) and all(math.isinf(h) for h in a.half_width)
    (steps,) = curves(run.rows, ["b"], "steps")
    assert steps.mean == pytest.approx([10.0, 30.0, 60.0]) and steps.half_width == [0, 0, 0]


def test_the_metric_follows_the_domain() -> None:
    assert default_metric("taxi") == "reward" == default_metric("taxi-fuel")
    assert default_metric("cleanup") == "steps" == default_metric("four-rooms")


def test_plot_writes_a_png(tmp_path) -> None:
    from matplotlib.image import imread

    run = read_run(write_run(tmp_path / "run", "cleanup", HAND))
    path = plot_run(run)
    assert path == tmp_path / "run" / "plot.png"
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    height, width, _ = imread(path).shape
    assert (width, height) == (850, 600)  # one paper column, 3.4 x 2.4 inches at 250 dpi


def test_palm_plot_and_summary_on_the_command_line(tmp_path, capsys) -> None:
    folder = write_run(tmp_path / "run", "taxi", HAND)
    out = tmp_path / "pictures" / "steps.png"
    assert main(["plot", str(folder), "--metric", "steps", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == PNG_SIGNATURE
    assert (folder / "summary.csv").is_file() and (folder / "summary.md").is_file()
    capsys.readouterr()
    assert main(["summary", str(folder)]) == 0
    printed = capsys.readouterr().out
    assert printed.startswith("# hand: summary") and "| b | 3 | 3 |" in printed


def test_plot_of_a_folder_palm_did_not_write_is_a_clear_error(tmp_path, capsys) -> None:
    assert main(["plot", str(tmp_path)]) == 2
    assert "has no experiment.json" in capsys.readouterr().err
