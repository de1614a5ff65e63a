"""The ``palm`` command line, run as a user runs it: a subprocess of this Python."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

PALM = [sys.executable, "-m", "palm_framework.cli"]


def palm(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*PALM, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_run_writes_episodes_and_prints_a_summary(tmp_path) -> None:
    out = tmp_path / "run"
    done = palm(
        "run", "taxi-classic", "--trials", "2", "--episodes", "120", "--seed", "7",
        "--agents", "palm-et", "--out", str(out), "--quiet",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    with (out / "episodes.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert {"agent", "trial", "episode", "steps", "reward", "seconds"} <= set(rows[0])
    assert len(rows) == 240 and {r["agent"] for r in rows} == {"palm-et"}
    assert [int(r["steps"]) for r in rows if r["episode"] == "120"] == [15, 15]
    spec = json.loads((out / "experiment.json").read_text())
    assert (spec["trials"], spec["episodes"], spec["seed"]) == (2, 120, 7)
    summary = [line for line in done.stdout.splitlines() if line.startswith("palm-et")]
    assert len(summary) == 1 and "15.000 ± 0.000" in summary[0]
    assert "95% confidence" in done.stdout


def test_run_on_an_experiment_file_with_overrides(tmp_path) -> None:
    experiment = {
        "name": "small-check",
        "domain": "taxi",
        "options": {"layout": "small"},
        "agents": [
            {
                "label": "et-m2",
                "hierarchy": "taxi-expert",
                "overrides": {"defaults": {"learner": {"name": "rmax", "params": {"m": 2}}}},
            }
        ],
        "trials": 1,
        "episodes": 60,
    }
    path = tmp_path / "exp.json"
    path.write_text(json.dumps(experiment))
    done = palm("run", str(path), "--out", str(tmp_path / "out"), "--quiet")
    assert done.returncode == 0, done.stderr
    with (tmp_path / "out" / "episodes.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    # small layout: taxi at (0,4), passenger on B (0,1) to R (0,2): 3 south, pickup,
    # 1 north, putdown
    assert rows[-1]["steps"] == "6"


def test_run_rejects_a_bad_experiment_file_cleanly(tmp_path) -> None:
    path = tmp_path / "bad.json"
    path.write_text(
        json.dumps(
            {
                "name": "bad",
                "domain": "taxi",
                "options": {"layout": "round"},
                "agents": [{"label": "a", "hierarchy": "taxi-nonesuch"}],
                "trials": 0,
            }
        )
    )
    done = palm("run", str(path), "--out", str(tmp_path / "out"))
    assert done.returncode == 2
    assert "Traceback" not in done.stderr + done.stdout
    assert str(path) in done.stderr and "trials" in done.stderr
    assert not (tmp_path / "out").exists()


def test_unknown_preset_names_the_presets() -> None:
    done = palm("run", "taxi-clasic")
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "taxi-classic" in done.stderr


def test_presets_and_plugins_are_listed() -> None:
    presets = palm("presets")
    assert presets.returncode == 0
    for name in ("taxi-small", "taxi-classic", "taxi-classic-fickle", "taxi-classic-2-fickle"):
        assert name in presets.stdout
    plugins = palm("plugins")
    assert plugins.returncode == 0
    listed = plugins.stdout
    for name in ("taxi", "taxi-fuel", "value_iteration", "uct", "brtdp", "rmax", "e3"):
        assert f" {name}  (" in listed, name
    for setting in ("max_sweeps:", "rollouts:", "epsilon:", "vmax:", "refresh:", "m: int"):
        assert setting in listed, setting
    assert "palm-framework" in listed


def test_show_grounds_a_hierarchy_on_a_task() -> None:
    done = palm("show", "taxi-expert", "--option", "passengers=2")
    assert done.returncode == 0, done.stderr
    for label in ("get(p0)", "get(p1)", "put(p1)", "navigate(R)", "navigate(G)"):
        assert label in done.stdout


def test_play_renders_an_episode() -> None:
    done = palm("play", "taxi-classic", "--agent", "palm-et", "--train", "150")
    assert done.returncode == 0, done.stderr
    assert "15 steps" in done.stdout and "goal reached" in done.stdout
    assert done.stdout.count("taxi at") >= 15  # a rendering per step


def test_optimum_of_the_deterministic_classic_task() -> None:
    done = palm("optimum", "taxi-classic")
    assert done.returncode == 0, done.stderr
    assert "15" in done.stdout and "palm-et" in done.stdout


def test_a_hierarchy_that_strands_the_agent_ends_the_run_with_a_clear_error(tmp_path) -> None:
    hierarchy = {
        "name": "stuck",
        "domain": "taxi",
        "subtasks": {"root": {"state": "*", "children": [{"task": "north", "when": "taxi.y < 4"}]}},
    }
    (tmp_path / "stuck.json").write_text(json.dumps(hierarchy))
    experiment = {
        "name": "stuck",
        "domain": "taxi",
        "agents": [
            {"label": "et", "hierarchy": "taxi-expert"},
            {"label": "stuck", "hierarchy": "stuck.json"},
        ],
        "trials": 1,
        "episodes": 3,
    }
    (tmp_path / "exp.json").write_text(json.dumps(experiment))
    done = palm("run", str(tmp_path / "exp.json"), "--out", str(tmp_path / "out"), "--quiet")
    assert done.returncode == 1
    assert "Traceback" not in done.stderr
    assert "subtask root has no applicable child" in done.stderr
    with (tmp_path / "out" / "episodes.csv").open(newline="") as handle:
        assert [r["agent"] for r in csv.DictReader(handle)] == ["et"] * 3  # kept
