"""What an interrupted run already did: the complete (agent, trial) groups of its episodes.csv.

A trial is complete when the file holds each of its episodes 1..E exactly once; anything
else (a trial cut short, a last line cut mid-write by a kill, an agent or trial the
experiment does not have) is dropped and run again, so a resumed run's rows are those of an
uninterrupted one.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

from palm_framework.errors import Problem, ProblemsError
from palm_framework.experiments.config import Experiment, agent_trials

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
    if not path.exists():
        return Finished()
    text = path.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a line cut mid-write
    reader = csv.DictReader(io.StringIO(text, newline=""))
    if reader.fieldnames is not None and tuple(reader.fieldnames) != columns:
        raise ProblemsError(
            [
                Problem(
                    str(path),
                    "",
                    "not the episodes.csv of a palm run: its columns are "
                    f"{', '.join(reader.fieldnames)}; expected {', '.join(columns)}",
                )
            ]
        )
    labels = [a.spec.label for a in experiment.agents]
    trials = {a.spec.label: agent_trials(experiment, a) for a in experiment.agents}
    episodes = experiment.spec.episodes
    groups: dict[Unit, list[dict[str, str]]] = {}
    total = 0
    for row in reader:
        total += 1
        try:
            unit = (row["agent"], int(row["trial"]))
            int(row["episode"])
        except (TypeError, ValueError):
            continue
        if None in row.values() or None in row:
            continue  # too few or too many fields
        groups.setdefault(unit, []).append(row)
    kept: dict[Unit, list[dict[str, str]]] = {}
    for unit, rows in groups.items():
        numbers = sorted(int(r["episode"]) for r in rows)
        if (
            unit[0] in labels
            and 0 <= unit[1] < trials[unit[0]]
            and numbers == list(range(1, episodes + 1))
        ):
            kept[unit] = sorted(rows, key=lambda r: int(r["episode"]))
    order = sorted(kept, key=lambda u: (labels.index(u[0]), u[1]))
    rows = [r for unit in order for r in kept[unit]]
    return Finished(rows, set(kept), total - len(rows))
