"""An agent may run fewer trials than its experiment (a slow baseline next to fast agents)."""

from __future__ import annotations

import json

from palm_framework.cli import main
from palm_framework.experiments.runner import read_rows

EXPERIMENT = {
    "name": "fewer",
    "domain": "taxi",
    "options": {"layout": "small"},
    "trials": 3,
    "episodes": 4,
    "agents": [
        {"label": "palm-et", "hierarchy": "taxi-expert"},
        {"label": "flat", "hierarchy": "taxi-flat", "trials": 1},
        {"label": "capped", "hierarchy": "taxi-flat", "trials": 9},
    ],
}


def units(path) -> dict[str, set[int]]:
    out: dict[str, set[int]] = {}
    for row in read_rows(path / "episodes.csv"):
        out.setdefault(row["agent"], set()).add(int(row["trial"]))
    return out


def test_an_agent_runs_only_its_own_trials_and_resume_knows_it(tmp_path, capsys) -> None:
    file = tmp_path / "fewer.json"
    file.write_text(json.dumps(EXPERIMENT))
    out = tmp_path / "run"
    assert main(["run", str(file), "--quiet", "--jobs", "1", "--no-plot", "--out", str(out)]) == 0
    assert "(fewer for flat 1)" in capsys.readouterr().out
    # an agent asking for more trials than the experiment has gets the experiment's
    assert units(out) == {"palm-et": {0, 1, 2}, "flat": {0}, "capped": {0, 1, 2}}
    rows = (out / "episodes.csv").read_text()
    # nothing is missing, so a resume runs nothing and keeps every row
    assert main(["run", "--resume", str(out), "--quiet", "--jobs", "1", "--no-plot"]) == 0
    assert (out / "episodes.csv").read_text() == rows
    # --trials caps every agent
    capped = tmp_path / "capped"
    args = ["run", str(file), "--quiet", "--jobs", "1", "--no-plot", "--trials", "2"]
    assert main([*args, "--out", str(capped)]) == 0
    assert units(capped) == {"palm-et": {0, 1}, "flat": {0}, "capped": {0, 1}}


def test_several_experiments_and_folders_run_into_one_folder_each(tmp_path, capsys) -> None:
    folder = tmp_path / "figures"
    folder.mkdir()
    for name, layout in (("b-small", "small"), ("a-classic", "classic")):
        spec = {**EXPERIMENT, "name": name, "options": {"layout": layout}, "trials": 1}
        (folder / f"{name}.json").write_text(json.dumps(spec))
    out = tmp_path / "all"
    args = ["run", str(folder), "taxi-small", "--trials", "1", "--episodes", "2", "--quiet"]
    assert main([*args, "--jobs", "1", "--no-plot", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["a-classic", "b-small", "taxi-small"]
    assert units(out / "taxi-small") == {"palm-et": {0}, "palm-ht": {0}, "rmax-flat": {0}}
    assert "3 experiment(s) -> " in capsys.readouterr().out
    # one run folder only: --resume with several experiments is refused
    assert main(["run", str(folder), "--resume", str(out / "b-small")]) == 2
    assert "resumes one run folder" in capsys.readouterr().err


def test_a_batch_is_checked_whole_before_anything_runs(tmp_path, capsys) -> None:
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "same.json").write_text(json.dumps(EXPERIMENT))
    (tmp_path / "b" / "broken.json").write_text(json.dumps({"name": "broken"}))
    out = tmp_path / "out"
    args = ["run", str(tmp_path / "a" / "same.json"), str(tmp_path / "b"), "--out", str(out)]
    assert main([*args, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "broken.json: domain: missing required field 'domain'" in err
    assert "its run folder 'same' would be the one of" in err
    assert not out.exists()  # nothing ran
