"""Reading a run folder back (experiment.json and episodes.csv) for plots and summaries.

Only the JSON is read, not checked against the plugins: a folder stays readable after the
hierarchies or plugins that made it have changed or gone.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from palm_framework.errors import Problem, ProblemsError


@dataclass(frozen=True)
class RunFolder:
    """What plots and summaries need of a run: its name, domain, agents and episodes."""

    folder: Path
    name: str
    domain: str
    labels: list[str]  # the agents in the experiment's order
    episodes: int
    summary_episodes: int
    rows: list[dict[str, str]]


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
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ProblemsError([Problem(str(path), "", f"cannot read it: {err}")]) from None
    if not isinstance(data, dict):
        raise ProblemsError([Problem(str(path), "", "expected a JSON object")])
    return data


def read_run(folder: Path) -> RunFolder:
    """The run in ``folder``; ProblemsError if it has no experiment.json or no episodes."""
    data = experiment_json(folder)
    path = folder / "episodes.csv"
    if not path.is_file():
        raise ProblemsError([Problem(str(folder), "", "no episodes.csv: the run wrote no rows")])
    with path.open(newline="", encoding="utf-8") as handle:
        rows = [r for r in csv.DictReader(handle) if None not in r.values()]
    if not rows:
        raise ProblemsError([Problem(str(path), "", "no episodes in it")])
    agents = data.get("agents") if isinstance(data.get("agents"), list) else []
    labels = [str(a.get("label")) for a in agents if isinstance(a, dict)]
    labels += sorted({r["agent"] for r in rows} - set(labels))
    present = {r["agent"] for r in rows}
    return RunFolder(
        folder,
        str(data.get("name", folder.name)),
        str(data.get("domain", "")),
        [label for label in labels if label in present],
        int(data.get("episodes", 0) or 0),
        int(data.get("summary_episodes", 50) or 50),
        rows,
    )


def by_trial(rows: list[dict[str, str]], agent: str) -> list[list[dict[str, str]]]:
    """``agent``'s trials in trial order, each its rows in episode order."""
    trials: dict[int, list[dict[str, str]]] = {}
    for row in rows:
        if row["agent"] == agent:
            trials.setdefault(int(row["trial"]), []).append(row)
    return [sorted(trials[t], key=lambda r: int(r["episode"])) for t in sorted(trials)]
