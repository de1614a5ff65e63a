"""Reading a run folder back (experiment.json and episodes.csv) for plots and summaries.

Only the JSON is read, not checked against the plugins: a folder stays readable after the
hierarchies or plugins that made it have changed or gone.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from palm_framework.errors import Problem, ProblemsError, shown_text
from palm_framework.experiments.evaluation import evaluation_rows, learning_rows
from palm_framework.experiments.resume import HEADER_BYTES, ROW_BYTES, bad_cell
from palm_framework.hierarchy.loader import MAX_MAGNITUDE, read_bytes
from palm_framework.limits import current


@dataclass(frozen=True)
class RunFolder:
    """What plots and summaries need of a run: its name, domain, agents and episodes."""

    folder: Path
    name: str
    domain: str
    labels: list[str]  # the agents in the experiment's order
    episodes: int
    summary_episodes: int
    rows: list[dict[str, str]]  # the learning episodes'
    #: the evaluation episodes' rows (``"evaluate"``), read apart from the learning ones
    evaluation: list[dict[str, str]] = field(default_factory=list)


def experiment_json(folder: Path, flag: str = "") -> dict[str, Any]:
    """``folder/experiment.json`` as JSON; ProblemsError if it is missing or unreadable."""
    path = folder / "experiment.json"
    if not path.is_file():
        raise ProblemsError(
            [
                Problem(
                    "command line" if flag else str(folder),
                    flag,
                    f"{folder} has no experiment.json: it is not a folder palm run wrote",
                    str(folder) if flag else None,
                )
            ]
        )
    raw = read_bytes(path, 1 << 24)
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as err:
        # The reason only, never the text: the file may not be the user's (a symlink).
        reason = err.msg if isinstance(err, json.JSONDecodeError) else type(err).__name__
        raise ProblemsError([Problem(str(path), "", f"cannot read it: {reason}")]) from None
    if not isinstance(data, dict):
        raise ProblemsError([Problem(str(path), "", "expected a JSON object")])
    return data


def read_run(folder: Path) -> RunFolder:
    """The run in ``folder``; ProblemsError if it has no experiment.json or no episodes."""
    data = experiment_json(folder)
    path = folder / "episodes.csv"
    if not path.is_file():
        raise ProblemsError([Problem(str(folder), "", "no episodes.csv: the run wrote no rows")])
    every = _checked_rows(path)
    rows = learning_rows(every)
    if not rows:
        raise ProblemsError([Problem(str(path), "", "no episodes in it")])
    listed = data.get("agents")
    agents = listed if isinstance(listed, list) else []
    labels = [str(a.get("label")) for a in agents if isinstance(a, dict)]
    labels += sorted({r["agent"] for r in rows} - set(labels))
    present = {r["agent"] for r in rows}
    return RunFolder(
        folder,
        str(data.get("name", folder.name)),
        str(data.get("domain", "")),
        [label for label in labels if label in present],
        _count(data.get("episodes"), 0),
        _count(data.get("summary_episodes"), 50) or 50,
        rows,
        evaluation_rows(every),
    )


def _count(value: object, default: int) -> int:
    """A count experiment.json holds, or ``default`` if it holds something else."""
    if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return value
    return default


#: The columns plots and summaries read, and how each cell must parse.
NUMBERS = {"trial": int, "episode": int, "steps": float, "reward": float, "seconds": float}


def _checked_rows(path: Path) -> list[dict[str, str]]:
    """episodes.csv's complete rows; a cell that is not a number where one belongs is a
    problem naming its line and column (rows cut short by a kill are left out)."""
    limit = HEADER_BYTES + ROW_BYTES * current().episodes
    try:
        text = read_bytes(path, limit).decode("utf-8")
    except UnicodeDecodeError as err:
        raise ProblemsError(
            [Problem(str(path), "", f"not UTF-8 text (bad byte at offset {err.start})")]
        ) from None
    reader = csv.DictReader(io.StringIO(text, newline=""))
    try:
        missing = [c for c in ("agent", *NUMBERS) if c not in (reader.fieldnames or ())]
        if missing:
            raise ProblemsError(
                [
                    Problem(
                        str(path),
                        "line 1",
                        "not the episodes.csv of a palm run: no column " + ", ".join(missing),
                    )
                ]
            )
        rows = []
        for row in reader:
            if None in row.values() or None in row:
                continue
            column = bad_cell(row, NUMBERS)
            if column is not None:
                kind = "an integer" if NUMBERS[column] is int else "a number"
                expected = f"{kind} of magnitude at most {MAX_MAGNITUDE:.0e}"
                raise ProblemsError(
                    [
                        Problem(
                            str(path),
                            f"line {reader.line_num}",
                            f"column {column}: expected {expected}",
                            shown_text(row[column]),
                        )
                    ]
                )
            rows.append(row)
    except csv.Error as err:
        raise ProblemsError(
            [Problem(str(path), f"line {reader.line_num}", f"not CSV: {err}")]
        ) from None
    return rows


def by_trial(rows: list[dict[str, str]], agent: str) -> list[list[dict[str, str]]]:
    """``agent``'s trials in trial order, each its rows in episode order."""
    trials: dict[int, list[dict[str, str]]] = {}
    for row in rows:
        if row["agent"] == agent:
            trials.setdefault(int(row["trial"]), []).append(row)
    return [sorted(trials[t], key=lambda r: int(r["episode"])) for t in sorted(trials)]
