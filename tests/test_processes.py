"""No process of a run outlives it (issue 13, item 4): the kill test and SIGTERM.

Each run starts in its own session, so its processes (the main one, the workers, the
resource tracker) are exactly those of its process group.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

ARGS = [
    "run",
    "taxi-classic-fickle",
    "--agents",
    "palm-et",
    "--trials",
    "6",
    "--episodes",
    "3000",
    "--jobs",
    "2",
    "--quiet",
    "--no-plot",
]


def group_members(group: int) -> list[int]:
    """The live (not zombie) processes of process group ``group``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2 :].split()
        if int(fields[2]) == group and fields[0] != "Z":
            found.append(int(entry.name))
    return found


def start(out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "palm_framework.cli", *ARGS, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def wait_for(condition, seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


def kill_group(group: int) -> None:
    for pid in group_members(group):
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


def test_after_sigkill_of_the_main_process_no_process_of_the_run_is_alive(tmp_path) -> None:
    """The kill test: workers (and the resource tracker) go within 5 s of the main one."""
    run = start(tmp_path / "run")
    try:
        # the main process, two workers and the resource tracker
        assert wait_for(lambda: len(group_members(run.pid)) >= 4, 60), group_members(run.pid)
        assert wait_for(lambda: (tmp_path / "run" / "episodes.csv").exists(), 30)
        os.kill(run.pid, signal.SIGKILL)
        run.wait(10)
        assert wait_for(lambda: not group_members(run.pid), 5), group_members(run.pid)
    finally:
        kill_group(run.pid)


def test_sigterm_is_an_interrupt_that_keeps_finished_trials(tmp_path) -> None:
    out = tmp_path / "run"
    run = start(out)
    try:

        def one_trial_done() -> bool:
            path = out / "episodes.csv"
            return path.exists() and len(path.read_text().splitlines()) > 3000

        assert wait_for(one_trial_done, 120)
        os.kill(run.pid, signal.SIGTERM)
        _, err = run.communicate(timeout=30)
        assert run.returncode == 143, err
        assert "terminated" in err and f"palm run --resume {out}" in err
        assert "Traceback" not in err
        assert wait_for(lambda: not group_members(run.pid), 5), group_members(run.pid)
        rows = (out / "episodes.csv").read_text().splitlines()[1:]
        per_trial = Counter(row.split(",")[1] for row in rows)
        assert 3000 in per_trial.values()  # a finished trial kept whole
    finally:
        kill_group(run.pid)
