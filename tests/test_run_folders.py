"""Run folders that never lose or mix results (issue 13, items 1-3, 9 and 10).

A folder is locked while a run uses it; a folder that holds files is refused (or, with
``--force``, used without replacing any of them); ``--resume`` refuses inputs edited since
the run started; labels and names cannot lead a written path out of its folder; and what
the operating system refuses is one message, exit 2, with nothing half-written left.
"""

from __future__ import annotations

import io
import json
import multiprocessing
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from palm_framework.cli import main
from palm_framework.errors import ProblemsError
from palm_framework.experiments.runner import model_folder

SMALL = ["--agents", "palm-et", "--trials", "1", "--quiet", "--no-plot", "--jobs", "1"]
PAIRS = int(os.environ.get("PALM_CONCURRENCY_PAIRS", "20"))


def run(capsys, *args: str) -> tuple[int, str, str]:
    code = main(["run", *args])
    out = capsys.readouterr()
    return code, out.out, out.err


def small_run(capsys, out: Path, episodes: int = 5, *extra: str) -> tuple[int, str, str]:
    return run(capsys, "taxi-small", *SMALL, "--episodes", str(episodes), "--out", str(out), *extra)


def experiment_file(tmp_path: Path, **changes) -> Path:
    data = {
        "name": "small",
        "domain": "taxi",
        "options": {"layout": "small"},
        "agents": [{"label": "palm-et", "hierarchy": "taxi-expert"}],
        "trials": 2,
        "episodes": 5,
        **changes,
    }
    path = tmp_path / "small.json"
    path.write_text(json.dumps(data))
    return path


# --------------------------------------------------------------------------- 1. locks


def _cli_in_child(argv: list[str], log: str) -> None:
    """A forked `palm` whose output goes to ``log``; it exits with palm's status."""
    with open(log, "w") as handle:
        os.dup2(handle.fileno(), 1)
        os.dup2(handle.fileno(), 2)
        sys.stdout, sys.stderr = io.TextIOWrapper(os.fdopen(1, "wb", 0)), sys.__stderr__
        try:
            code = main(argv)
        except BaseException:
            import traceback

            traceback.print_exc()
            code = 99
        sys.stdout.flush()
        os._exit(code)


def test_two_runs_started_together_on_one_folder_one_is_refused_every_time(tmp_path) -> None:
    """The concurrency test: PAIRS pairs of runs on one folder each (forked, so both reach
    the lock within milliseconds); exactly one is refused, naming the other's pid, and the
    other's episodes.csv holds every episode."""
    context = multiprocessing.get_context("fork")
    episodes = 150
    for pair in range(PAIRS):
        out = tmp_path / f"pair-{pair}"
        argv = ["run", "taxi-small", *SMALL, "--episodes", str(episodes), "--out", str(out)]
        logs = [str(tmp_path / f"pair-{pair}-{i}.log") for i in range(2)]
        children = [context.Process(target=_cli_in_child, args=(argv, log)) for log in logs]
        for child in children:
            child.start()
        for child in children:
            child.join(120)
        codes = sorted((c.exitcode, i) for i, c in enumerate(children))
        assert [code for code, _ in codes] == [0, 2], (pair, codes)
        winner, loser = children[codes[0][1]], children[codes[1][1]]
        refused = Path(logs[codes[1][1]]).read_text()
        assert f"in use by another palm run (pid {winner.pid})" in refused, refused
        assert loser.pid != winner.pid
        lines = (out / "episodes.csv").read_text().splitlines()
        assert len(lines) == 1 + episodes
        assert [int(line.split(",")[2]) for line in lines[1:]] == list(range(1, episodes + 1))


def _hold_until_set(folder: Path, held, release) -> None:
    from palm_framework.experiments.folder_lock import hold

    with hold(folder, "--save-models"):
        held.set()
        release.wait(60)
    os._exit(0)


def test_a_save_models_folder_in_use_is_refused(tmp_path, capsys) -> None:
    context = multiprocessing.get_context("fork")
    models = tmp_path / "models"
    held, release = context.Event(), context.Event()
    holder = context.Process(target=_hold_until_set, args=(models, held, release))
    holder.start()
    try:
        assert held.wait(30)
        code, _, err = small_run(capsys, tmp_path / "a", 5, "--save-models", str(models))
    finally:
        release.set()
        holder.join(30)
    assert code == 2
    assert f"in use by another palm run (pid {holder.pid})" in err
    assert not (models / "palm-et").exists()


# --------------------------------------------------------------------------- 2. overwriting


def test_a_folder_that_holds_files_is_refused_and_left_as_it_was(tmp_path, capsys) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes\n")
    (out / "episodes.csv").write_text("agent,trial\n" + "x,1\n" * 300)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    code, _, err = small_run(capsys, out)
    assert code == 2 and "already holds files" in err and "--force" in err
    code, _, err = small_run(capsys, out, 5, "--force")
    assert code == 2 and "episodes.csv" in err and "would replace" in err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.name in before} == before
    (out / "episodes.csv").unlink()
    code, _, err = small_run(capsys, out, 5, "--force")
    assert code == 0, err
    assert (out / "notes.txt").read_text() == "my notes\n"
    assert len((out / "episodes.csv").read_text().splitlines()) == 6


def test_a_folder_of_the_same_experiment_says_resume(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert small_run(capsys, out)[0] == 0
    rows = (out / "episodes.csv").read_text()
    code, _, err = small_run(capsys, out)
    assert code == 2 and f"palm run --resume {out}" in err
    assert (out / "episodes.csv").read_text() == rows


def test_save_models_never_replaces_a_trials_models(tmp_path, capsys) -> None:
    models = tmp_path / "models"
    assert small_run(capsys, tmp_path / "a", 5, "--save-models", str(models))[0] == 0
    saved = {p: p.read_bytes() for p in models.rglob("*.model.json")}
    code, _, err = small_run(capsys, tmp_path / "b", 5, "--seed", "3", "--save-models", str(models))
    assert code == 2 and "palm-et/trial-0" in err
    assert {p: p.read_bytes() for p in models.rglob("*.model.json")} == saved


# --------------------------------------------------------------------------- 3. edited inputs


def test_resume_refuses_an_edited_hierarchy_naming_it(tmp_path, capsys) -> None:
    hierarchy = tmp_path / "et.json"
    expert = Path(__file__).resolve().parent.parent / "hierarchies" / "taxi-expert.json"
    hierarchy.write_text(expert.read_text())
    path = experiment_file(
        tmp_path, agents=[{"label": "palm-et", "hierarchy": str(hierarchy)}], trials=1
    )
    out = tmp_path / "run"
    assert run(capsys, str(path), "--quiet", "--no-plot", "--jobs", "1", "--out", str(out))[0] == 0
    data = json.loads(hierarchy.read_text())
    data["defaults"]["gamma"] = 0.9
    hierarchy.write_text(json.dumps(data))
    code, _, err = run(capsys, "--resume", str(out), "--quiet", "--no-plot")
    assert code == 2 and str(hierarchy) in err and "changed since the run started" in err


def test_resume_refuses_an_edited_experiment_json(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert small_run(capsys, out)[0] == 0
    data = json.loads((out / "experiment.json").read_text())
    data["summary_episodes"] = 3
    (out / "experiment.json").write_text(json.dumps(data))
    code, _, err = run(capsys, "--resume", str(out), "--quiet", "--no-plot")
    assert code == 2 and "experiment.json changed since the run started" in err


# --------------------------------------------------------------------------- 9. paths


@pytest.mark.parametrize(
    ("change", "where"),
    [
        ({"agents": [{"label": "../../../x", "hierarchy": "taxi-expert"}]}, "agents[0].label"),
        ({"name": ".."}, "name"),
        ({"name": "../../escaped"}, "name"),
        ({"name": "/tmp/abs"}, "name"),
    ],
)
def test_labels_and_names_that_would_leave_their_folder_are_refused(
    tmp_path, capsys, change, where
) -> None:
    path = experiment_file(tmp_path, **change)
    code, _, err = run(
        capsys,
        str(path),
        "--quiet",
        "--no-plot",
        "--jobs",
        "1",
        "--save-models",
        str(tmp_path / "m" / "models"),
    )
    assert code == 2 and f"{where}: " in err
    assert not (tmp_path / "x").exists() and not (tmp_path / "escaped").exists()
    assert not Path("/tmp/abs").exists() or not any(Path("/tmp/abs").glob("*/episodes.csv"))


def test_a_model_folder_is_always_inside_its_root(tmp_path) -> None:
    assert model_folder(tmp_path, "palm-et", 2) == tmp_path / "palm-et" / "trial-2"
    with pytest.raises(ValueError, match="outside"):
        model_folder(tmp_path, "../../x", 0)


# --------------------------------------------------------------------------- 10. OS errors


def test_out_that_is_a_file_or_cannot_be_made_is_one_message(tmp_path, capsys) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    code, _, err = small_run(capsys, afile)
    assert code == 2 and "is a file, not a folder" in err
    code, _, err = small_run(capsys, afile / "below")
    assert code == 2 and "cannot make the folder" in err


def test_save_models_that_cannot_be_written_is_refused_before_the_run(tmp_path, capsys) -> None:
    afile = tmp_path / "afile"
    afile.write_text("x")
    out = tmp_path / "run"
    code, _, err = small_run(capsys, out, 5, "--save-models", str(afile / "models"))
    assert code == 2 and "--save-models" in err
    assert not (out / "episodes.csv").exists()


def _limit_file_size() -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


def test_a_full_disk_is_one_message_and_leaves_no_partial_file(tmp_path) -> None:
    """A file-size limit stands for a full disk: the write fails with an OSError."""
    out = tmp_path / "run"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "palm_framework.cli",
            "run",
            "taxi-small",
            *SMALL,
            "--episodes",
            "200",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=_limit_file_size,
    )
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr and "cannot write" in done.stderr
    assert not list(out.glob("*.partial"))


def test_resume_of_a_non_utf8_or_oversize_episodes_csv_is_one_message(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert small_run(capsys, out)[0] == 0
    (out / "episodes.csv").write_bytes(b"agent,trial\n\xff\xfe\n")
    code, _, err = run(capsys, "--resume", str(out), "--quiet", "--no-plot")
    assert code == 2 and "not UTF-8" in err
    with (out / "episodes.csv").open("wb") as handle:
        handle.truncate(3 * 2**30)  # sparse: 3 GiB of nothing
    code, _, err = run(capsys, "--resume", str(out), "--quiet", "--no-plot")
    assert code == 2 and "larger than" in err


@pytest.mark.parametrize("command", ["plot", "summary"])
def test_a_non_numeric_cell_is_one_message(tmp_path, capsys, command) -> None:
    out = tmp_path / "run"
    assert small_run(capsys, out)[0] == 0
    lines = (out / "episodes.csv").read_text().splitlines()
    cells = lines[3].split(",")
    cells[3] = "many"
    lines[3] = ",".join(cells)
    (out / "episodes.csv").write_text("\n".join(lines) + "\n")
    assert main([command, str(out)]) == 2
    err = capsys.readouterr().err
    assert "line 4" in err and "steps" in err and "many" in err


@pytest.mark.parametrize(
    "argv",
    [
        ["show", "taxi-expert", "--seed", "-1"],
        ["optimum", "taxi-small", "--trial", "-1"],
        ["play", "taxi-small", "--seed", "-2"],
        ["demos", "taxi-small", "--seed", "-1", "--out", "x.jsonl"],
        ["run", "taxi-small", "--seed", "-1"],
    ],
)
def test_negative_seeds_and_trials_are_one_message(argv, capsys) -> None:
    with pytest.raises(SystemExit) as caught:
        code = main(argv)
        raise SystemExit(code)
    assert caught.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and ("at least 0" in err or "must be" in err)


def test_errors_do_not_echo_files_that_are_not_the_users_input(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert small_run(capsys, out)[0] == 0
    secret = tmp_path / "shadow"
    secret.write_text("root:$6$SECRETHASH:19000:0:99999:7:::\n")
    (out / "episodes.csv").unlink()
    (out / "episodes.csv").symlink_to(secret)
    code, _, err = run(capsys, "--resume", str(out), "--quiet", "--no-plot")
    assert code == 2 and "SECRETHASH" not in err
    (out / "episodes.csv").unlink()
    (out / "experiment.json").unlink()
    (out / "experiment.json").symlink_to(secret)
    code, _, err = run(capsys, "--resume", str(out), "--quiet", "--no-plot")
    assert code == 2 and "SECRETHASH" not in err


def test_a_problems_error_is_never_lost_on_the_way(tmp_path) -> None:
    """ProblemsError keeps its problems through pickling (a worker hands errors back so)."""
    import pickle

    from palm_framework.errors import Problem

    err = ProblemsError([Problem("f.json", "a.b", "bad", "x")])
    again = pickle.loads(pickle.dumps(err))
    assert again.problems == err.problems
