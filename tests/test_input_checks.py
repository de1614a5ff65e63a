"""Inputs that validated and then crashed (issue 13, items 6, 7 and 8).

Expressions: what the checker can see is refused at load time (a literal zero divisor, a
helper given None, a lookalike of an ASCII name, a loop over a nest no one could read);
what it cannot see is a run-time error naming the file, JSON path, expression, subtask and
state, from workers too.  Numbers: NaN, Infinity and magnitudes past 1e12 are refused in
every file, option and setting.  Model files: their content must agree with their name,
the task's objects and their own counts; devices and FIFOs are refused unread.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from palm_framework.cli import main
from palm_framework.domains.taxi import TaxiDomain
from palm_framework.errors import ProblemsError
from palm_framework.hierarchy.expressions import ExpressionError, Scope, parse

ROOT = Path(__file__).resolve().parent.parent
EXPERT = json.loads((ROOT / "hierarchies" / "taxi-expert.json").read_text())
TAXI = TaxiDomain()
SCOPE = Scope(TAXI.classes, TAXI.helpers, {"p": "passenger", "d": "depot"})


def with_root_when(text: str) -> dict:
    data = copy.deepcopy(EXPERT)
    data.pop("$schema", None)
    data["subtasks"]["root"]["children"][0]["when"] = text
    return data


def write(tmp_path: Path, name: str, data: dict | str) -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def validate(capsys, path: Path) -> tuple[int, str]:
    code = main(["validate", str(path)])
    return code, capsys.readouterr().err


def experiment_with(tmp_path: Path, hierarchy: Path, trials: int = 1) -> Path:
    data = {
        "name": "x",
        "domain": "taxi",
        "options": {"layout": "small"},
        "agents": [{"label": "a", "hierarchy": str(hierarchy)}],
        "trials": trials,
        "episodes": 3,
    }
    return write(tmp_path, "experiment.json", data)


# --------------------------------------------------------------------------- 6. expressions


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("not p.in_taxi and taxi.x / 0 == 1", "divides by zero"),
        ("not p.in_taxi and taxi.x % (2 - 2) == 1", "divides by zero"),
        ("not p.in_taxi and passenger_at_goal(None)", "passenger_at_goal() cannot take None"),
        ("not p.in_taxi and \uff54\uff41\uff58\uff49.x == 1", "plain ASCII"),
        ("not p.in_taxi and \U0001d42d\U0001d41a\U0001d431\U0001d422.x == 1", "plain ASCII"),
    ],
)
def test_what_the_checker_can_see_is_refused_at_load_time(tmp_path, capsys, text, message):
    code, err = validate(capsys, write(tmp_path, "h.json", with_root_when(text)))
    assert code == 2 and message in err and "subtasks.root.children[0].when" in err


def test_a_long_quantifier_over_a_deep_nest_is_a_problem_not_a_recursion_error() -> None:
    text = "all(q for q in " + "-" * 1900 + "p)"
    with pytest.raises(ExpressionError, match="loops run over an object class"):
        parse(text, SCOPE)
    text = "all(q for q in " + "-" * 3900 + "p)"  # the 3915 characters of the report
    with pytest.raises(ExpressionError):
        parse(text, SCOPE)
    text = "all(q.x for q in passenger for r in " + "not " * 900 + "r)"
    with pytest.raises(ExpressionError):
        parse(text, SCOPE)


@pytest.mark.parametrize("jobs", ["1", "2"])
@pytest.mark.parametrize(
    ("text", "cause"),
    [
        ("not p.in_taxi and 1 / (taxi.x - taxi.x) > 0", "division by zero"),
        ("not p.in_taxi and (1 if taxi.x > 9 else 'a') < 2", "not supported"),
    ],
)
def test_run_time_failures_name_file_path_expression_subtask_and_state(
    tmp_path, text, cause, jobs
) -> None:
    hierarchy = write(tmp_path, "h.json", with_root_when(text))
    path = experiment_with(tmp_path, hierarchy, trials=2)
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "palm_framework.cli",
            "run",
            str(path),
            "--jobs",
            jobs,
            "--quiet",
            "--no-plot",
            "--out",
            str(tmp_path / "out"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    err = done.stderr
    assert done.returncode == 1, err
    assert "Traceback" not in err
    assert str(hierarchy) in err and ": subtasks.root.children[0].when (subtask root)" in err
    assert text in err and "subtask root" in err and "state" in err and cause in err


# --------------------------------------------------------------------------- 7. numbers


@pytest.mark.parametrize("number", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_nan_and_infinity_are_refused_in_settings(tmp_path, capsys, number) -> None:
    text = json.dumps(EXPERT).replace('"params": {"m": 5}', '"params": {"m": 5, "vmax": 7}')
    text = text.replace('"vmax": 7', f'"vmax": {number}')
    code, err = validate(capsys, write(tmp_path, "h.json", text))
    assert code == 2 and "not a finite number" in err


def test_huge_settings_are_refused(tmp_path, capsys) -> None:
    data = copy.deepcopy(EXPERT)
    data["defaults"]["learner"]["params"]["vmax"] = 1e308
    code, err = validate(capsys, write(tmp_path, "h.json", data))
    assert code == 2 and "defaults.learner.params.vmax" in err and "1e+12" in err


def test_nan_in_experiment_options_and_on_the_command_line_is_refused(tmp_path, capsys) -> None:
    text = json.dumps(
        {
            "name": "x",
            "domain": "taxi",
            "agents": [{"label": "a", "hierarchy": "taxi-expert"}],
            "options": {"fickle_probability": 0.5},
        }
    )
    code, err = validate(capsys, write(tmp_path, "e.json", text.replace("0.5", "NaN")))
    assert code == 2 and "not a finite number" in err
    assert main(["show", "taxi-expert", "--option", "correct_move_probability=NaN"]) == 2
    assert "not a finite number" in capsys.readouterr().err


def test_gamma_one_without_a_step_cost_warns(tmp_path, capsys) -> None:
    data = copy.deepcopy(EXPERT)
    data["defaults"]["gamma"] = 1
    code = main(["validate", str(write(tmp_path, "h.json", data))])
    err = capsys.readouterr().err
    assert code == 0
    assert "warning:" in err and "gamma = 1" in err and "proper goal or a step cost" in err
    data["defaults"]["pseudo_rewards"]["step"] = -0.1
    assert main(["validate", str(write(tmp_path, "h.json", data))]) == 0
    assert "gamma" not in capsys.readouterr().err


# --------------------------------------------------------------------------- 8. model files


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("saved")
    code = main(
        [
            "run",
            "taxi-small",
            "--agents",
            "palm-et",
            "--trials",
            "1",
            "--episodes",
            "20",
            "--jobs",
            "1",
            "--quiet",
            "--no-plot",
            "--out",
            str(root / "run"),
            "--save-models",
            str(root / "models"),
        ]
    )
    assert code == 0
    return root / "models" / "palm-et" / "trial-0"


def load(capsys, folder: Path, tmp_path: Path) -> tuple[int, str]:
    code = main(
        [
            "run",
            "taxi-small",
            "--agents",
            "palm-et",
            "--trials",
            "1",
            "--episodes",
            "2",
            "--jobs",
            "1",
            "--quiet",
            "--no-plot",
            "--out",
            str(tmp_path / "loaded"),
            "--load-models",
            str(folder),
        ]
    )
    return code, capsys.readouterr().err


def copy_of(saved: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "models"
    shutil.copytree(saved, folder)
    return folder


def test_a_model_saved_under_another_models_name_is_refused(saved, tmp_path, capsys) -> None:
    folder = copy_of(saved, tmp_path)
    shutil.copy(folder / "navigate(G).model.json", folder / "navigate(R).model.json")
    code, err = load(capsys, folder, tmp_path)
    assert code == 2 and "navigate(R).model.json" in err and "navigate(G)" in err
    assert "file name" in err


def test_a_model_of_objects_the_task_does_not_have_is_refused(saved, tmp_path, capsys) -> None:
    folder = copy_of(saved, tmp_path)
    data = json.loads((folder / "navigate(R).model.json").read_text())
    data["args"], data["label"] = ["Q"], "navigate(Q)"
    (folder / "navigate(R).model.json").unlink()
    write(folder, "navigate(Q).model.json", data)
    code, err = load(capsys, folder, tmp_path)
    assert code == 2 and "'Q'" in err and "depot" in err


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d["counts"].update(vmax=1e308), "counts.vmax"),
        (lambda d: d["counts"]["pairs"][0]["outcomes"][0].update(reward_sum=1e300), "reward_sum"),
        (lambda d: d["counts"]["pairs"][0].update(n=d["counts"]["pairs"][0]["n"] + 1), "n"),
        (lambda d: d["counts"].update(m=0), "counts.m"),
    ],
)
def test_model_numbers_are_range_checked(saved, tmp_path, capsys, change, message) -> None:
    folder = copy_of(saved, tmp_path)
    data = json.loads((folder / "navigate(R).model.json").read_text())
    change(data)
    write(folder, "navigate(R).model.json", data)
    code, err = load(capsys, folder, tmp_path)
    assert code == 2 and "navigate(R).model.json" in err and message in err


def test_nan_in_a_model_file_is_refused(saved, tmp_path, capsys) -> None:
    folder = copy_of(saved, tmp_path)
    path = folder / "navigate(R).model.json"
    text = path.read_text()
    path.write_text(text.replace('"reward_sum": 0.0', '"reward_sum": NaN', 1))
    code, err = load(capsys, folder, tmp_path)
    assert code == 2 and "not a finite number" in err


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_a_fifo_or_a_device_is_refused_unread(saved, tmp_path, kind) -> None:
    folder = copy_of(saved, tmp_path)
    path = folder / "navigate(R).model.json"
    path.unlink()
    if kind == "fifo":
        os.mkfifo(path)
    else:
        path.symlink_to("/dev/zero")
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "palm_framework.cli",
            "run",
            "taxi-small",
            "--agents",
            "palm-et",
            "--trials",
            "1",
            "--episodes",
            "2",
            "--quiet",
            "--no-plot",
            "--out",
            str(tmp_path / "o"),
            "--load-models",
            str(folder),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2 and "not a regular file" in done.stderr


def test_a_model_of_another_domain_in_the_folder_is_reported(saved, tmp_path, capsys) -> None:
    folder = copy_of(saved, tmp_path)
    data = json.loads((folder / "root.model.json").read_text())
    data["domain"], data["subtask"], data["label"] = "cleanup", "clean", "clean"
    write(folder, "clean.model.json", data)
    code, err = load(capsys, folder, tmp_path)
    assert code == 0
    assert "clean.model.json" in err and "domain 'cleanup'" in err


def test_two_files_of_one_model_are_refused(saved, tmp_path, capsys) -> None:
    folder = copy_of(saved, tmp_path)
    shutil.copy(folder / "root.model.json", folder / "root-copy.model.json")
    code, err = load(capsys, folder, tmp_path)
    assert code == 2 and "root-copy.model.json" in err


def test_reading_models_raises_only_problems(saved, tmp_path) -> None:
    from palm_framework.transfer.store import read_model_file

    folder = copy_of(saved, tmp_path)
    path = folder / "get.model.json"
    path.write_text('{"format": "palm-model/1", "counts": {"vmax": Infinity}}')
    with pytest.raises(ProblemsError):
        read_model_file(path)
