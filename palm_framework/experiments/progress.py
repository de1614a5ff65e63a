"""What ``palm run`` shows while it runs: bars on a terminal, one line per trial elsewhere.

The runner reports three things, whichever process ran the trial: a trial's episodes as they
end (from workers, every :data:`~palm_framework.experiments.parallel.REPORT_INTERVAL`
seconds), a trial done, and the end.  Progress goes to standard error, so standard output
holds only the results.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Protocol, TextIO

Row = dict[str, Any]


class Progress(Protocol):
    """Receives the runner's reports; every method is called in the main process."""

    def start(self, total: int, done: int, episodes: int, slots: int) -> None:
        """``total`` trials, ``done`` of them already (resumed), ``slots`` running at once."""

    def episode(self, agent: str, trial: int, episode: int) -> None:
        """Episode ``episode`` of ``agent``'s trial ``trial`` has ended."""

    def trial_done(self, agent: str, trial: int, rows: list[Row]) -> None:
        """The trial has ended; ``rows`` are its episodes (a trial run in this process
        hands its last one only, so that long trials run in flat memory)."""

    def close(self) -> None:
        """The run has ended, or stopped."""


def make_progress(quiet: bool, stream: TextIO | None = None) -> Progress | None:
    """Bars when ``stream`` (standard error by default) is a terminal, lines otherwise,
    nothing when ``quiet``."""
    stream = stream if stream is not None else sys.stderr
    if quiet:
        return None
    isatty = getattr(stream, "isatty", None)
    return BarProgress(stream) if callable(isatty) and isatty() else LineProgress(stream)


class LineProgress:
    """One line per finished trial: for logs, where bars would be noise."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.started = time.perf_counter()
        self.total = self.done = 0

    def start(self, total: int, done: int, episodes: int, slots: int) -> None:
        self.started = time.perf_counter()
        self.total, self.done = total, done

    def episode(self, agent: str, trial: int, episode: int) -> None:
        pass

    def trial_done(self, agent: str, trial: int, rows: list[Row]) -> None:
        self.done += 1
        steps = rows[-1]["steps"] if rows else "?"
        print(
            f"  {agent} trial {trial}: last episode {steps} steps, "
            f"{time.perf_counter() - self.started:.1f} s so far ({self.done}/{self.total} trials)",
            file=self.stream,
            flush=True,
        )

    def close(self) -> None:
        pass


class BarProgress:
    """A bar of trials done of the total, and one bar of episodes per running trial."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.trials: Any = None
        self.slots: list[Any] = []
        self.free: list[int] = []
        self.where: dict[tuple[str, int], int] = {}
        self.finished: set[tuple[str, int]] = set()
        self.episodes = 0

    def start(self, total: int, done: int, episodes: int, slots: int) -> None:
        from tqdm import tqdm

        self.episodes = episodes
        self.trials = tqdm(
            total=total, initial=done, desc="trials", unit="trial", position=0, file=self.stream
        )
        self.slots = [
            tqdm(total=episodes, desc="", unit="ep", position=i + 1, leave=False, file=self.stream)
            for i in range(slots)
        ]
        self.free = list(range(slots))

    def _slot(self, unit: tuple[str, int]) -> Any:
        if unit in self.finished:
            return None
        if unit not in self.where:
            if not self.free:
                return None
            self.where[unit] = self.free.pop(0)
            bar = self.slots[self.where[unit]]
            bar.reset(total=self.episodes)
            bar.set_description(f"{unit[0]} trial {unit[1]}", refresh=False)
        return self.slots[self.where[unit]]

    def episode(self, agent: str, trial: int, episode: int) -> None:
        bar = self._slot((agent, trial))
        if bar is not None and episode > bar.n:
            bar.update(episode - bar.n)

    def trial_done(self, agent: str, trial: int, rows: list[Row]) -> None:
        unit = (agent, trial)
        self.finished.add(unit)
        slot = self.where.pop(unit, None)
        if slot is not None:
            self.slots[slot].reset()
            self.slots[slot].set_description("", refresh=False)
            self.free = sorted([*self.free, slot])
        if self.trials is not None:
            self.trials.update(1)

    def close(self) -> None:
        for bar in self.slots:
            bar.close()
        if self.trials is not None:
            self.trials.close()
        self.slots, self.trials = [], None
