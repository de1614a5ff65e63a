"""Bounded work on any input (issue 13, item 5).

Each command estimates the size of what it would build before building it and refuses past
a documented limit, giving the estimate and the option that raises the limit.  The commands
run in a process whose memory is capped, so a command that built first would fail there
(MemoryError or a kill) instead of eating the machine.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from palm_framework.domains.cleanup import CleanupDomain, CleanupOptions
from palm_framework.domains.taxi import TaxiDomain, TaxiOptions

CAP = 1536 * 2**20  # bytes of address space; importing numpy and matplotlib fits


def _cap_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (CAP, CAP))


def palm(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "palm_framework.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=_cap_memory,
        cwd=cwd,
    )


def experiment(tmp_path: Path, domain: str, options: dict, **extra) -> Path:
    hierarchy = "taxi-expert" if domain == "taxi" else "cleanup-expert"
    data = {
        "name": "big",
        "domain": domain,
        "options": options,
        "agents": [{"label": "a", "hierarchy": hierarchy}],
        "trials": 1,
        "episodes": 5,
        **extra,
    }
    path = tmp_path / "big.json"
    path.write_text(json.dumps(data))
    return path


def refused(done: subprocess.CompletedProcess, option: str) -> str:
    assert done.returncode == 2, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    assert option in done.stderr
    return done.stderr


def test_optimum_of_taxi_with_20_passengers_is_refused(tmp_path) -> None:
    path = experiment(tmp_path, "taxi", {"layout": "classic", "passengers": 20})
    err = refused(palm("optimum", str(path)), "--max-states")
    assert "about 2.6e+27 ground states" in err


def test_optimum_of_cleanup_200_by_200_is_refused(tmp_path) -> None:
    path = experiment(tmp_path, "cleanup", {"width": 200, "height": 200})
    refused(palm("optimum", str(path)), "--max-states")


@pytest.mark.parametrize("command", ["validate", "run"])
def test_cleanup_of_100000_by_100000_is_refused(tmp_path, command) -> None:
    path = experiment(tmp_path, "cleanup", {"width": 100000, "height": 100000})
    args = [command, str(path)] + (["--out", str(tmp_path / "out")] if command == "run" else [])
    err = refused(palm(*args), "--max-states")
    assert "10000000000 cells" in err
    assert not (tmp_path / "out").exists()


def test_a_billion_trials_are_refused(tmp_path) -> None:
    err = refused(
        palm("run", "taxi-small", "--trials", "1000000000", "--out", str(tmp_path / "o")),
        "--max-episodes",
    )
    assert "900000000000 episodes" in err
    assert not (tmp_path / "o").exists()


def test_pretraining_episodes_count_towards_the_limit(tmp_path) -> None:
    path = experiment(tmp_path, "taxi", {"layout": "small"})
    data = json.loads(path.read_text())
    data["agents"][0]["pretrain"] = {"episodes": 10**9, "tasks": 3, "subtasks": ["navigate"]}
    path.write_text(json.dumps(data))
    err = refused(palm("run", str(path), "--out", str(tmp_path / "o")), "--max-episodes")
    assert "3000000005 episodes" in err


def test_the_limit_can_be_raised(tmp_path) -> None:
    done = palm(
        "run",
        "taxi-small",
        "--agents",
        "palm-et",
        "--trials",
        "2",
        "--episodes",
        "3",
        "--max-episodes",
        "5",
        "--out",
        str(tmp_path / "o"),
        "--quiet",
    )
    refused(done, "--max-episodes")
    done = palm(
        "run",
        "taxi-small",
        "--agents",
        "palm-et",
        "--trials",
        "2",
        "--episodes",
        "3",
        "--max-episodes",
        "6",
        "--out",
        str(tmp_path / "o"),
        "--quiet",
        "--no-plot",
    )
    assert done.returncode == 0, done.stderr


def test_state_estimates_bound_the_reachable_states() -> None:
    from palm_framework.analysis.optimal import reachable_states

    taxi = TaxiDomain()
    import numpy as np

    for options in (TaxiOptions(layout="classic"), TaxiOptions(layout="small", passengers=2)):
        task = taxi.sample_task(options, np.random.default_rng(0))
        assert len(reachable_states(task)) <= taxi.estimated_states(options)
    cleanup = CleanupDomain()
    options = CleanupOptions()
    task = cleanup.sample_task(options, np.random.default_rng(0))
    assert len(reachable_states(task)) <= cleanup.estimated_states(options)
