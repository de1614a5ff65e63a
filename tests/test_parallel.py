"""Trials in worker processes, and resuming a run: neither changes a single result.

The timing columns aside, episodes.csv must be the same, row for row and in the same order,
whether the trials ran in this process or in workers, in one go or resumed after a stop.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from palm_framework.cli import main
from palm_framework.errors import ProblemsError, RunError
from palm_framework.experiments.config import check_experiment, load_experiment
from palm_framework.experiments.parallel import registry_recipe
from palm_framework.experiments.resume import finished_trials
from palm_framework.experiments.runner import COLUMNS, read_rows, run_experiment
from palm_framework.plugins import default_registry, load_plugins

TIMING = ("seconds", "plan_seconds")


def without_timing(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def small_fickle(registry):
    """Fickle passengers, so the environment's generator matters too: 2 agents x 2 x 20."""
    experiment = load_experiment("taxi-classic-fickle", registry, ["palm-et", "palm-ht"])
    experiment.spec.trials, experiment.spec.episodes = 2, 20
    return experiment


@pytest.fixture(scope="module")
def serial_folder(tmp_path_factory) -> Path:
    registry = default_registry()
    out = tmp_path_factory.mktemp("serial")
    run_experiment(small_fickle(registry), registry, out, jobs=1)
    return out


@pytest.fixture
def serial(serial_folder) -> list[dict[str, str]]:
    return read_rows(serial_folder / "episodes.csv")


def test_two_jobs_write_the_rows_one_job_writes(serial, tmp_path) -> None:
    registry = default_registry()
    rows = read_rows(run_experiment(small_fickle(registry), registry, tmp_path, jobs=2))
    assert without_timing(rows) == without_timing(serial)  # same order too: canonical
    assert [(r["agent"], r["trial"]) for r in serial[::20]] == [
        (a, t) for a in ("palm-et", "palm-ht") for t in ("0", "1")
    ]


class StopAfter:
    """A progress reporter that interrupts the run, as Ctrl-C would, after some trials."""

    def __init__(self, trials: int) -> None:
        self.left = trials

    def start(self, total: int, done: int, episodes: int, slots: int) -> None:
        pass

    def episode(self, agent: str, trial: int, episode: int) -> None:
        pass

    def trial_done(self, agent: str, trial: int, rows: list) -> None:
        self.left -= 1
        if self.left == 0:
            raise KeyboardInterrupt

    def close(self) -> None:
        pass


@pytest.mark.parametrize("jobs", [1, 2])
def test_an_interrupted_run_resumes_to_the_rows_of_an_uninterrupted_one(
    serial, tmp_path, jobs
) -> None:
    """Stopped with ``jobs`` processes, resumed with the other number."""
    registry = default_registry()
    with pytest.raises(KeyboardInterrupt):
        run_experiment(small_fickle(registry), registry, tmp_path, StopAfter(2), jobs=jobs)
    kept = read_rows(tmp_path / "episodes.csv")
    assert len(kept) == 40 and {(r["agent"], r["trial"]) for r in kept} <= {
        (r["agent"], r["trial"]) for r in serial
    }
    experiment = load_experiment(str(tmp_path / "experiment.json"), registry)
    finished = finished_trials(tmp_path / "episodes.csv", experiment, COLUMNS)
    assert len(finished.units) == 2 and finished.dropped_rows == 0
    rows = read_rows(run_experiment(experiment, registry, tmp_path, jobs=3 - jobs, resume=finished))
    assert without_timing(rows) == without_timing(serial)
    assert [r for r in rows if r in kept] == kept  # finished trials kept as written, not rerun


def test_resume_drops_a_trial_cut_short_and_a_line_cut_mid_write(
    serial_folder, serial, tmp_path
) -> None:
    registry = default_registry()
    source = serial_folder
    folder = tmp_path / "killed"
    shutil.copytree(source, folder)
    lines = (source / "episodes.csv").read_text().splitlines(keepends=True)
    # header, palm-et trial 0 (20 rows), 7 rows of trial 1, then half of the 8th
    (folder / "episodes.csv").write_text("".join(lines[:28]) + lines[28][:9])
    experiment = load_experiment(str(folder / "experiment.json"), registry)
    finished = finished_trials(folder / "episodes.csv", experiment, COLUMNS)
    assert finished.units == {("palm-et", 0)} and finished.dropped_rows == 7
    rows = read_rows(run_experiment(experiment, registry, folder, jobs=1, resume=finished))
    assert without_timing(rows) == without_timing(serial)
    assert rows[:20] == serial[:20]


def test_resume_refuses_a_file_that_is_not_an_episodes_csv(tmp_path) -> None:
    registry = default_registry()
    experiment = small_fickle(registry)
    (tmp_path / "episodes.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ProblemsError) as caught:
        finished_trials(tmp_path / "episodes.csv", experiment, COLUMNS)
    assert "not the episodes.csv of a palm run" in str(caught.value)


def test_a_failing_trial_in_a_worker_keeps_the_finished_ones(tmp_path) -> None:
    stuck = {
        "name": "stuck",
        "domain": "taxi",
        "subtasks": {"root": {"state": "*", "children": [{"task": "north", "when": "taxi.y < 4"}]}},
    }
    (tmp_path / "stuck.json").write_text(json.dumps(stuck))
    data = {
        "name": "stuck",
        "domain": "taxi",
        "options": {"layout": "small"},
        "agents": [
            {"label": "et", "hierarchy": "taxi-expert"},
            {"label": "stuck", "hierarchy": str(tmp_path / "stuck.json")},
        ],
        "trials": 2,
        "episodes": 5,
    }
    registry = default_registry()
    experiment = check_experiment(data, "stuck.json", registry)
    with pytest.raises(RunError, match="no applicable child"):
        run_experiment(experiment, registry, tmp_path / "out", jobs=2)
    rows = read_rows(tmp_path / "out" / "episodes.csv")
    assert [(r["agent"], r["trial"]) for r in rows] == [("et", "0")] * 5 + [("et", "1")] * 5


def test_workers_rebuild_the_registry_they_were_given() -> None:
    registry = load_plugins(only=["taxi", "rmax", "value_iteration", "hierarchies", "palm"])
    recipe = registry_recipe(registry)
    assert recipe is not None
    rebuilt = recipe.build()
    assert sorted(rebuilt.planners) == ["value_iteration"] == sorted(registry.planners)

    class MadeHere:  # a plugin no worker can import: such a registry runs in-process
        pass

    local = load_plugins(only=["taxi"], extra=[("here", MadeHere)])
    assert registry_recipe(local) is None


def test_resume_on_the_command_line(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    common = ["--trials", "1", "--episodes", "10", "--agents", "palm-et", "--quiet", "--no-plot"]
    assert main(["run", "taxi-small", *common, "--out", str(out)]) == 0
    before = (out / "episodes.csv").read_text()
    capsys.readouterr()
    assert main(["run", "--resume", str(out), "--quiet", "--no-plot", "--trials", "1"]) == 0
    assert "1 of 1 trial(s) complete; 0 to run" in capsys.readouterr().out
    assert (out / "episodes.csv").read_text() == before
    assert (out / "summary.md").is_file() and not (out / "plot.png").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--resume", "{missing}"], "has no experiment.json"),
        (["--resume", "{run}", "--trials", "3"], "--trials: conflicts with --resume"),
        (["taxi-small", "--resume", "{run}"], "EXPERIMENT: conflicts with --resume"),
        (["--resume", "{run}", "--agents", "palm-ht"], "--agents: conflicts with --resume"),
        (["--jobs", "0"], "--jobs: must be at least 1"),
    ],
)
def test_bad_resume_and_jobs_arguments_are_clear_errors(
    tmp_path: Path, capsys, args: list[str], message: str
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "experiment.json").write_text(
        json.dumps(
            {
                "name": "x",
                "domain": "taxi",
                "options": {"layout": "small"},
                "agents": [{"label": "palm-et", "hierarchy": "taxi-expert"}],
                "trials": 1,
                "episodes": 2,
            }
        )
    )
    filled = [a.format(missing=tmp_path / "nothing", run=run) for a in args]
    assert main(["run", *filled]) == 2
    assert message in capsys.readouterr().err
    assert not (run / "episodes.csv").exists()
