"""Sweeps: points, their settings and seeds, a run folder each, resuming, the summary."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from palm_framework.cli import main
from palm_framework.errors import ProblemsError
from palm_framework.experiments.config import check_experiment
from palm_framework.experiments.runner import read_rows, run_experiment
from palm_framework.experiments.sweeps import combinations, point_names, point_seed
from palm_framework.plugins import default_registry

TIMING = ("seconds", "plan_seconds")
FICKLE = {"layout": "classic", "fickle_probability": 0.05, "fickle_mode": "per_step"}


def without_timing(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def sweep_file(folder: Path, sweep: dict, **changes) -> Path:
    data = {
        "name": "m-sweep",
        "domain": "taxi",
        "options": dict(FICKLE),
        "agents": [{"label": "palm-et", "hierarchy": "taxi-expert"}],
        "trials": 1,
        "episodes": 12,
        "seed": 3,
        "summary_episodes": 5,
        "sweep": sweep,
        **changes,
    }
    path = folder / "sweep.json"
    path.write_text(json.dumps(data))
    return path


def test_a_grid_and_zipped_lists() -> None:
    a, b, c = "agents.x.learner.a", "options.b", "options.c"
    points = combinations({a: [1, 2], "zip": {b: [10, 20, 30], c: ["x", "y", "z"]}})
    assert points == [
        ((a, i), (b, j), (c, k)) for i in (1, 2) for j, k in ((10, "x"), (20, "y"), (30, "z"))
    ]
    assert point_names(points[:2], [a, b, c]) == ["a-1_b-10_c-x", "a-1_b-20_c-y"]


def test_a_points_seed_follows_its_settings_not_its_place(tmp_path) -> None:
    assert point_seed(0, (("options.p", 1),)) == point_seed(0, (("options.p", 1),))
    assert point_seed(0, (("options.p", 1),)) != point_seed(1, (("options.p", 1),))
    registry = default_registry()
    data = json.loads(sweep_file(tmp_path, {"agents.palm-et.learner.m": [2, 5]}).read_text())
    short = check_experiment(data, "f", registry).points
    data["sweep"] = {"agents.palm-et.learner.m": [1, 2, 5]}
    longer = check_experiment(data, "f", registry).points
    assert [p.seed for p in short] == [p.seed for p in longer[1:]]
    assert len({p.seed for p in longer}) == 3


def test_a_learner_setting_reaches_every_subtask_and_options_the_domain(tmp_path) -> None:
    registry = default_registry()
    path = sweep_file(
        tmp_path,
        {"agents.palm-et.learner.m": [1, 20], "options.fickle_probability": [0.0, 0.2]},
    )
    experiment = check_experiment(json.loads(path.read_text()), str(path), registry)
    assert [p.name for p in experiment.points] == [
        "m-1_fickle_probability-0.0",
        "m-1_fickle_probability-0.2",
        "m-20_fickle_probability-0.0",
        "m-20_fickle_probability-0.2",
    ]
    for point in experiment.points:
        settings = dict(point.settings)
        checked = check_experiment(point.data, str(path), registry)
        hierarchy = checked.agents[0].hierarchy
        assert {s.learner.settings.m for s in hierarchy.subtasks.values()} == {
            settings["agents.palm-et.learner.m"]
        }
        assert checked.options.fickle_probability == settings["options.fickle_probability"]
        assert checked.spec.seed == point.seed and "sweep" not in point.data


@pytest.mark.parametrize(
    ("sweep", "message"),
    [
        ({"agents.palm-ht.learner.m": [1]}, "a swept path starts with 'options.' or one of"),
        ({"learner.m": [1]}, "a swept path starts with"),
        ({"agents.palm-et.learner.gamma_x": [1]}, "has a setting 'gamma_x'"),
        ({"agents.palm-et.subtasks.nav.learner.m": [1]}, "has no subtask 'nav'"),
        ({"agents.palm-et.learner.m": [5, 0]}, "greater than or equal to 1"),
        ({"agents.palm-et.learner.m": []}, "expected a non-empty list of values"),
        ({"zip": {"options.a": [1, 2], "options.b": [1]}}, "they have 1, 2"),
        ({"options.layout": ["classic", "clasic"]}, "in the sweep's point options.layout = clasic"),
    ],
)
def test_bad_sweeps_are_clear_errors(tmp_path, capsys, sweep, message) -> None:
    path = sweep_file(tmp_path, sweep)
    assert main(["validate", str(path)]) == 2
    assert message in capsys.readouterr().err
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    """A sweep of m over 2 trials x 12 episodes, run in this process."""
    folder = tmp_path_factory.mktemp("sweep")
    path = sweep_file(folder, {"agents.palm-et.learner.m": [1, 20]}, trials=2)
    assert main(["run", str(path), "--out", str(folder / "out"), "--jobs", "1", "--quiet"]) == 0
    return folder / "out"


def test_each_point_is_the_run_of_its_own_experiment(swept, tmp_path) -> None:
    registry = default_registry()
    record = json.loads((swept / "sweep.json").read_text())
    assert [p["name"] for p in record["points"]] == ["m-1", "m-20"]
    for point in record["points"]:
        m = point["settings"]["agents.palm-et.learner.m"]
        # the same experiment written by hand: m for the hierarchy's learner, the point's seed
        by_hand = {
            "name": "by-hand",
            "domain": "taxi",
            "options": dict(FICKLE),
            "agents": [
                {
                    "label": "palm-et",
                    "hierarchy": "taxi-expert",
                    "overrides": {"defaults": {"learner": {"name": "rmax", "params": {"m": m}}}},
                }
            ],
            "trials": 2,
            "episodes": 12,
            "seed": point["seed"],
        }
        experiment = check_experiment(by_hand, "by-hand", registry)
        rows = read_rows(run_experiment(experiment, registry, tmp_path / str(m)))
        assert without_timing(read_rows(swept / point["name"] / "episodes.csv")) == (
            without_timing(rows)
        )
    assert (swept / "points" / "m-1.json").is_file() and (swept / "sweep-plot.png").is_file()


def test_the_sweep_summary_holds_each_points_figures(swept) -> None:
    with (swept / "sweep-summary.csv").open() as handle:
        table = list(csv.DictReader(handle))
    assert [(r["point"], r["agents.palm-et.learner.m"], r["agent"]) for r in table] == [
        ("m-1", "1", "palm-et"),
        ("m-20", "20", "palm-et"),
    ]
    for row in table:
        rows = read_rows(swept / row["point"] / "episodes.csv")
        totals = [sum(int(r["steps"]) for r in rows if r["trial"] == t) for t in ("0", "1")]
        assert float(row["cumulative_steps"]) == pytest.approx(sum(totals) / 2)
        last = [
            sum(int(r["steps"]) for r in rows if r["trial"] == t and int(r["episode"]) > 7) / 5
            for t in ("0", "1")
        ]
        assert float(row["last_steps"]) == pytest.approx(sum(last) / 2)
    assert "| 20 | palm-et | 2 |" in (swept / "sweep-summary.md").read_text()


def test_a_sweep_cut_short_resumes_as_a_whole(swept, tmp_path) -> None:
    """As a kill leaves it: the first point half-written, the second not started."""
    folder = tmp_path / "killed"
    shutil.copytree(swept, folder)
    shutil.rmtree(folder / "m-20")
    lines = (swept / "m-1" / "episodes.csv").read_text().splitlines(keepends=True)
    (folder / "m-1" / "episodes.csv").write_text("".join(lines[:18]) + lines[18][:7])
    assert main(["run", "--resume", str(folder), "--quiet", "--no-plot"]) == 0
    for name in ("m-1", "m-20"):
        got = read_rows(folder / name / "episodes.csv")
        assert without_timing(got) == without_timing(read_rows(swept / name / "episodes.csv"))
    assert (
        read_rows(folder / "m-1" / "episodes.csv")[:12]
        == read_rows(swept / "m-1" / "episodes.csv")[:12]
    )  # the finished trial kept as written


def test_resuming_a_sweep_refuses_other_settings(swept, capsys) -> None:
    assert main(["run", "--resume", str(swept), "--trials", "3"]) == 2
    assert "--trials: conflicts with --resume" in capsys.readouterr().err
    assert main(["run", str(swept.parent / "sweep.json"), "--out", str(swept), "--quiet"]) == 2
    assert f"is not empty; palm run --resume {swept} finishes it" in capsys.readouterr().err


def test_plot_and_summary_of_a_sweeps_folder(swept, tmp_path, capsys) -> None:
    out = tmp_path / "reward.png"
    assert main(["plot", str(swept), "--measure", "last_reward", "--out", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert main(["plot", str(swept), "--measure", "speed"]) == 2
    assert "unknown measure speed" in capsys.readouterr().err
    assert main(["summary", str(swept)]) == 0
    assert "# m-sweep: sweep summary" in capsys.readouterr().out


def test_the_documented_m_sweep_checks() -> None:
    path = Path(__file__).resolve().parent.parent / "docs" / "examples" / "sweep-m-fickle.json"
    experiment = check_experiment(json.loads(path.read_text()), str(path), default_registry())
    assert [p.name for p in experiment.points] == ["m-1", "m-2", "m-5", "m-10", "m-20"]
    with pytest.raises(ProblemsError):
        data = json.loads(path.read_text())
        data["sweep"] = {"zip": {}}
        check_experiment(data, str(path), default_registry())


def test_a_sweep_with_a_bad_executor_makes_no_folder(tmp_path, capsys) -> None:
    path = sweep_file(tmp_path, {"agents.palm-et.learner.m": [1, 2]})
    out = tmp_path / "out"
    assert main(["run", str(path), "--executor", "dask", "--out", str(out)]) == 2
    assert "unknown executor 'dask'" in capsys.readouterr().err and not out.exists()


def test_a_sweep_folder_in_use_is_refused(swept, capsys) -> None:
    import subprocess
    import sys

    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\n"
         "from pathlib import Path\n"
         "from palm_framework.experiments.folder_lock import hold\n"
         "with hold(Path(sys.argv[1])):\n"
         "    print('held', flush=True); time.sleep(60)\n", str(swept)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert holder.stdout.readline() == "held\n"
        assert main(["run", "--resume", str(swept), "--quiet"]) == 2
        assert f"is in use by another palm run (pid {holder.pid})" in capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait()
