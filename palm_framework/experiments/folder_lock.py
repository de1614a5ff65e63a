"""A folder in use by one run at a time: an OS file lock, released on any exit.

Two runs writing one episodes.csv (or one models folder) lose and mix rows silently, so a
run holds an exclusive ``flock`` on ``FOLDER/.palm-lock`` while it uses the folder; a
second run is refused with the holder's pid.  The kernel drops the lock when the holder's
file descriptor closes, however the process ends (kill -9 included), so there is nothing
stale to clean up.  Within one process the lock is re-entrant, since the command line and
:func:`~palm_framework.experiments.runner.run_experiment` both hold the run folder.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import time
from collections.abc import Iterator
from pathlib import Path

from palm_framework.errors import Problem, ProblemsError

LOCK_NAME = ".palm-lock"

#: resolved folder -> (descriptor, holds) of the locks this process holds
_held: dict[Path, list[int]] = {}


@contextlib.contextmanager
def hold(folder: Path, flag: str = "--out") -> Iterator[None]:
    """Hold ``folder`` (made if missing) for this process; ProblemsError naming the holder's
    pid if another process holds it, or naming the OS's reason if it cannot be made."""
    key = _make(folder, flag).resolve()
    entry = _held.get(key)
    if entry is not None:
        entry[1] += 1
    else:
        _held[key] = [_lock(key, flag), 1]
    try:
        yield
    finally:
        entry = _held[key]
        entry[1] -= 1
        if entry[1] == 0:
            del _held[key]
            with contextlib.suppress(OSError):
                os.ftruncate(entry[0], 0)
            os.close(entry[0])


def _make(folder: Path, flag: str) -> Path:
    if folder.exists() and not folder.is_dir():
        raise ProblemsError(
            [Problem("command line", flag, f"{folder} is a file, not a folder", str(folder))]
        )
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ProblemsError(
            [
                Problem(
                    "command line",
                    flag,
                    f"cannot make the folder {folder}: {err.strerror or err}",
                    str(folder),
                )
            ]
        ) from None
    return folder


def _lock(folder: Path, flag: str) -> int:
    path = folder / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o644)
    except OSError as err:
        raise ProblemsError(
            [
                Problem(
                    "command line",
                    flag,
                    f"cannot write into {folder}: {err.strerror or err}",
                    str(folder),
                )
            ]
        ) from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = _holder(fd)
        os.close(fd)
        raise ProblemsError(
            [
                Problem(
                    "command line",
                    flag,
                    f"{folder} is in use by another palm run (pid {holder}); wait for it to "
                    "end or choose another folder",
                    str(folder),
                )
            ]
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd


def _holder(fd: int) -> str:
    """The pid the holder wrote (only digits are shown: the file is not the user's input)."""
    for _ in range(50):  # the holder writes its pid just after it takes the lock
        text = os.pread(fd, 32, 0).decode("ascii", errors="replace").strip()
        if text.isdigit():
            return text
        time.sleep(0.01)
    return "unknown"
