"""The Ray executor on a local Ray instance of 2 CPUs: the rows of ``--jobs 2``, and a run
killed mid-way resumes to them.  Skipped where Ray is not installed (the ``ray`` extra)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from palm_framework.cli import main  # noqa: E402
from palm_framework.errors import RunError  # noqa: E402
from palm_framework.experiments.config import check_experiment  # noqa: E402
from palm_framework.experiments.ray_executor import RayExecutor  # noqa: E402
from palm_framework.experiments.runner import read_rows, run_experiment  # noqa: E402
from palm_framework.plugins import default_registry  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SWEEP = ROOT / "docs" / "examples" / "sweep-m-fickle.json"  # the m-sweep, shortened below
POINTS = ["m-1", "m-2", "m-5", "m-10", "m-20"]
SHORT = ["--trials", "3", "--episodes", "30", "--quiet", "--no-plot"]
TIMING = ("seconds", "plan_seconds")


def without_timing(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def pool_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pool") / "sweep"
    assert main(["run", str(SWEEP), *SHORT, "--jobs", "2", "--out", str(out)]) == 0
    return out


def test_ray_gives_the_rows_of_the_process_pool(pool_run, tmp_path) -> None:
    out = tmp_path / "sweep"
    status = main(
        ["run", str(SWEEP), *SHORT, "--executor", "ray", "--jobs", "2", "--out", str(out)]
    )
    assert status == 0
    assert ray.cluster_resources()["CPU"] == 2
    for name in POINTS:
        ours = read_rows(out / name / "episodes.csv")
        assert len(ours) == 90
        assert without_timing(ours) == without_timing(read_rows(pool_run / name / "episodes.csv"))
    table = (out / "sweep-summary.csv").read_text()
    assert table.split("\n")[1:] != [] and table == (pool_run / "sweep-summary.csv").read_text()


def _session(pid: int) -> list[int]:
    """The processes of the session ``pid`` leads: the run and every Ray process it started."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[3]) == pid and fields[0] != "Z":
                found.append(int(entry.name))
    return found


def _complete_trials(path: Path) -> int:
    if not path.is_file():
        return 0
    return max(0, len(path.read_text().splitlines()) - 1) // 30


def test_a_ray_run_killed_mid_way_resumes_losing_nothing(pool_run, tmp_path) -> None:
    out = tmp_path / "sweep"
    command = [sys.executable, "-m", "palm_framework.cli", "run", str(SWEEP), *SHORT,
               "--executor", "ray", "--jobs", "2", "--out", str(out)]  # fmt: skip
    env = {**os.environ, "PALM_REPORT": "0"}
    # cwd elsewhere: the run imports the palm_framework this test does (installed or not)
    run = subprocess.Popen(command, env=env, start_new_session=True, cwd=tmp_path,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 240
        while _complete_trials(out / "m-2" / "episodes.csv") < 1:
            assert run.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.02)
    finally:
        for _ in range(100):  # SIGKILL, as a crash would: the run and its Ray processes
            alive = _session(run.pid)
            if not alive:
                break
            for pid in alive:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
            time.sleep(0.1)
        run.wait()
    kept = {name: read_rows(out / name / "episodes.csv") for name in POINTS[:2]}
    assert len(kept["m-1"]) == 90 and _complete_trials(out / "m-20" / "episodes.csv") < 3
    assert main(["run", "--resume", str(out), "--executor", "ray", "--jobs", "2", *SHORT[4:]]) == 0
    for name in POINTS:
        rows = read_rows(out / name / "episodes.csv")
        assert without_timing(rows) == without_timing(read_rows(pool_run / name / "episodes.csv"))
    assert read_rows(out / "m-1" / "episodes.csv") == kept["m-1"]  # kept as written, not rerun
    resumed = read_rows(out / "m-2" / "episodes.csv")
    assert kept["m-2"] and all(row in resumed for row in kept["m-2"])  # timing too: not rerun


def test_a_trial_that_fails_on_ray_keeps_the_finished_ones(tmp_path) -> None:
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
        run_experiment(experiment, registry, tmp_path / "out", executor=RayExecutor(2))
    rows = read_rows(tmp_path / "out" / "episodes.csv")
    # batches of one trial each here: the stuck trials start once both of et's have ended
    assert [(r["agent"], r["trial"]) for r in rows] == [("et", "0")] * 5 + [("et", "1")] * 5


def test_the_actors_are_kept_for_the_next_run(tmp_path) -> None:
    from palm_framework.experiments import ray_executor

    registry = default_registry()
    data = {
        "name": "small",
        "domain": "taxi",
        "options": {"layout": "small"},
        "agents": [{"label": "et", "hierarchy": "taxi-expert"}],
        "trials": 2,
        "episodes": 3,
    }
    handles = []
    for seed in (1, 2):  # two experiments, as two points of a sweep
        experiment = check_experiment({**data, "seed": seed}, "small.json", registry)
        run_experiment(experiment, registry, tmp_path / str(seed), executor=RayExecutor(2))
        handles.append(list(ray_executor._ACTORS["handles"]))
    assert len(handles[0]) == 2 and handles[1] == handles[0]
