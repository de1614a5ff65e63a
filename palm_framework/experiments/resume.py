"""What an interrupted run already did: the complete (agent, trial) groups of its episodes.csv.

A trial is complete when the file holds each of its episodes 1..E exactly once; anything
else (a trial cut short, a last line cut mid-write by a kill, an agent or trial the
experiment does not have) is dropped and run again, so a resumed run's rows are those of an
uninterrupted one.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from palm_framework.errors import Problem, ProblemsError
from palm_framework.experiments.config import Experiment, agent_trials
from palm_framework.experiments.evaluation import is_evaluation
from palm_framework.hierarchy.loader import MAX_MAGNITUDE, read_bytes

#: How each number column of episodes.csv parses.
CELLS: dict[str, type] = {"trial": int, "episode": int, "steps": float, "reward": float,
                          "seconds": float, "plan_seconds": float, "decisions": float,
                          "reached_goal": float}  # fmt: skip


def bad_cell(row: dict[str, str], cells: dict[str, type]) -> str | None:
    """The first column of ``cells`` whose value in ``row`` is not a number of its kind
    within MAX_MAGNITUDE (past it, sums overflow), or None."""
    for column, kind in cells.items():
        try:
            value = kind(row[column])
            if not (math.isfinite(value) and abs(value) <= MAX_MAGNITUDE):
                return column
        except (KeyError, TypeError, ValueError):
            return column
    return None


#: Bounds of an episodes.csv's header and of one of its rows, in bytes (a label is at most
#: 100 characters; the numbers take well under 100 more).
HEADER_BYTES = 4096
ROW_BYTES = 256

Unit = tuple[str, int]


@dataclass
class Finished:
    """The rows of complete trials (in canonical order) and what was dropped."""

    rows: list[dict[str, str]] = field(default_factory=list)
    units: set[Unit] = field(default_factory=set)
    dropped_rows: int = 0


def finished_trials(path: Path, experiment: Experiment, columns: tuple[str, ...]) -> Finished:
    """The complete trials in ``path`` (none if it does not exist); ProblemsError if it is
    not an episodes.csv with ``columns``."""
    if not path.exists() and not path.is_symlink():
        return Finished()
    labels = [a.spec.label for a in experiment.agents]
    trials = {a.spec.label: agent_trials(experiment, a) for a in experiment.agents}
    episodes = experiment.spec.episodes
    evaluate = getattr(experiment.spec, "evaluate", None)
    evaluations = (episodes // evaluate.every) * evaluate.episodes if evaluate else 0
    # No row of this experiment is longer than ROW_BYTES: a larger file is not its own.
    limit = HEADER_BYTES + ROW_BYTES * (episodes + evaluations) * sum(trials.values())
    raw = read_bytes(path, limit)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ProblemsError(
            [
                Problem(
                    str(path),
                    "",
                    f"not UTF-8 text (bad byte at offset {err.start}): "
                    "not the episodes.csv of a palm run",
                )
            ]
        ) from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a line cut mid-write
    reader = csv.DictReader(io.StringIO(text, newline=""))
    try:
        header = reader.fieldnames
    except csv.Error:
        header = []
    if header is not None and tuple(header) != columns:
        # Its first line is not shown: the file may not be the user's (a symlink to one).
        raise ProblemsError(
            [
                Problem(
                    str(path),
                    "",
                    "not the episodes.csv of a palm run: its first line is not the header "
                    f"{','.join(columns)}",
                )
            ]
        )
    groups: dict[Unit, list[dict[str, str]]] = {}
    total = 0
    rows_read = _rows(reader, path)
    for row in rows_read:
        total += 1
        try:
            unit = (row["agent"], int(row["trial"]))
            int(row["episode"])
        except (TypeError, ValueError):
            continue
        if None in row.values() or None in row or bad_cell(row, CELLS) is not None:
            continue  # too few or too many fields, or a cell that is not its number
        groups.setdefault(unit, []).append(row)
    kept: dict[Unit, list[dict[str, str]]] = {}
    for unit, rows in groups.items():
        numbers = sorted(int(r["episode"]) for r in rows if not is_evaluation(r))
        if (
            unit[0] in labels
            and 0 <= unit[1] < trials[unit[0]]
            and numbers == list(range(1, episodes + 1))
            and len(rows) - len(numbers) == evaluations
        ):
            # stable: a round's evaluation rows keep their order, after its learning row
            kept[unit] = sorted(rows, key=lambda r: (int(r["episode"]), is_evaluation(r)))
    order = sorted(kept, key=lambda u: (labels.index(u[0]), u[1]))
    rows = [r for unit in order for r in kept[unit]]
    return Finished(rows, set(kept), total - len(rows))


def _rows(reader: csv.DictReader, path: Path) -> Iterator[dict[str, str]]:
    """The reader's rows; a line the csv module cannot parse ends them as a problem."""
    try:
        yield from reader
    except csv.Error as err:
        raise ProblemsError(
            [Problem(str(path), f"line {reader.line_num}", f"not CSV: {err}")]
        ) from None
