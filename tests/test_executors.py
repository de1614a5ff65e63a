"""Executors behind one interface: the process pool, a plugin's executor, Ray's absence.

None of these needs Ray (tests/test_ray.py has the Ray executor's own tests).
"""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import pytest

from palm_framework.cli import main
from palm_framework.experiments.config import load_experiment
from palm_framework.experiments.executors import ProcessExecutor, executor_factories
from palm_framework.experiments.ray_executor import batch_size
from palm_framework.experiments.runner import read_rows, run_experiment
from palm_framework.plugins import default_registry

TIMING = ("seconds", "plan_seconds")

#: A third executor as a plugin package would ship it: trials one after another, here.
PLUGIN = """
from palm_framework.experiments.config import check_experiment
from palm_framework.experiments.runner import run_trial

CALLS = []


class InlineExecutor:
    name = "inline"

    def slots(self, units):
        return 1

    def run(self, job, units, on_trial, on_episode=None):
        registry = job.recipe.build()
        experiment = check_experiment(job.spec, job.source, registry)
        agents = {a.spec.label: a for a in experiment.agents}
        for label, trial in units:
            CALLS.append((label, trial))
            rows = list(run_trial(experiment, agents[label], trial, registry))
            on_trial((label, trial), rows)


def make(jobs, address):
    return InlineExecutor()
"""


def without_timing(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def small(registry):
    experiment = load_experiment("taxi-classic-fickle", registry, ["palm-et", "palm-ht"])
    experiment.spec.trials, experiment.spec.episodes = 2, 15
    return experiment


@pytest.fixture
def inline_plugin(tmp_path, monkeypatch):
    """An installed distribution with an entry point in ``palm_framework.executors``."""
    (tmp_path / "inline_executor.py").write_text(PLUGIN)
    info = tmp_path / "inline_executor-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: inline-executor\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(
        textwrap.dedent(
            """\
            [palm_framework.executors]
            inline = inline_executor:make
            """
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    yield
    sys.modules.pop("inline_executor", None)


def test_a_plugin_executor_runs_the_trials_and_gives_the_same_rows(inline_plugin, tmp_path) -> None:
    assert "inline" in executor_factories()
    registry = default_registry()
    serial = read_rows(run_experiment(small(registry), registry, tmp_path / "serial"))
    out = tmp_path / "inline"
    args = ["--trials", "2", "--episodes", "15", "--agents", "palm-et,palm-ht", "--quiet"]
    assert main(["run", "taxi-classic-fickle", *args, "--no-plot", "--executor", "inline",
                 "--out", str(out)]) == 0  # fmt: skip
    assert [(a, t) for a in ("palm-et", "palm-ht") for t in (0, 1)] == sys.modules[
        "inline_executor"
    ].CALLS
    assert without_timing(read_rows(out / "episodes.csv")) == without_timing(serial)


def test_the_process_pool_is_an_executor_too(tmp_path) -> None:
    registry = default_registry()
    serial = read_rows(run_experiment(small(registry), registry, tmp_path / "serial"))
    pool = ProcessExecutor(2)
    assert pool.slots(5) == 2 and pool.slots(1) == 1
    rows = read_rows(run_experiment(small(registry), registry, tmp_path / "pool", executor=pool))
    assert without_timing(rows) == without_timing(serial)


def test_without_ray_the_ray_executor_says_how_to_install_it(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if it were not installed
    out = tmp_path / "run"
    assert main(["run", "taxi-small", "--executor", "ray", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "not installed; install it with: pip install 'palm-framework[ray]'" in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--executor", "dask"], "unknown executor 'dask'; known: "),
        (["--address", "127.0.0.1:6379"], "--address: needs --executor"),
        (["--executor", "process", "--address", "x:1"], "--address: is for --executor ray"),
    ],
)
def test_bad_executor_arguments_are_clear_errors(tmp_path, capsys, args, message) -> None:
    out = tmp_path / "run"
    assert main(["run", "taxi-small", *args, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_ray_batches_shrink_as_the_work_runs_out() -> None:
    left, sizes = 60, []
    while left:
        sizes.append(batch_size(left, 2))
        left -= sizes[-1]
    assert sizes == [15, 12, 9, 6, 5, 4, 3, 2, 1, 1, 1, 1]
    assert batch_size(1, 8) == 1


def test_an_executor_plugin_that_fails_to_load_is_reported(tmp_path, monkeypatch, capsys):
    info = tmp_path / "broken_executor-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-executor\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[palm_framework.executors]\nbroken = no_such_mod:x\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["run", "taxi-small", "--executor", "broken", "--out", str(tmp_path / "o")]) == 2
    assert "the executor plugin 'broken' (no_such_mod:x) failed to load" in (
        capsys.readouterr().err
    )
    assert not Path(tmp_path / "o").exists()
