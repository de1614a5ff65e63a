"""What a run was made of, by content: so ``--resume`` cannot continue on edited inputs.

``experiment.json`` records paths, not contents; a hierarchy edited between an interruption
and ``--resume`` would silently change the trials run after it.  So a run writes
``inputs.json`` when it starts: a SHA-256 of its experiment.json, of every hierarchy file
and saved model its agents read, and the package and version of every plugin loaded.
``--resume`` computes them again and refuses when any differs, naming which.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from palm_framework.errors import Problem, ProblemsError
from palm_framework.experiments.config import Experiment

FILE = "inputs.json"
FORMAT = "palm-inputs/1"


def _sha(path: Path) -> str:
    digest = hashlib.sha256()
    try:
        with path.open("rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
    except OSError as err:
        return f"unreadable: {err.strerror or err}"
    return digest.hexdigest()


def inputs_of(experiment: Experiment, registry: Any, folder: Path) -> dict[str, Any]:
    """The record of ``experiment`` as run from ``folder`` (its experiment.json written)."""
    hierarchies: dict[str, str] = {}
    models: dict[str, str] = {}
    for agent in experiment.agents:
        files = [agent.hierarchy_file]
        if agent.pretrain is not None:
            files.append(agent.pretrain.hierarchy_file)
        for file in files:
            if file is not None:
                hierarchies[str(file)] = _sha(Path(file))
        for record in agent.loaded:
            models[str(Path(record.source).resolve())] = _sha(Path(record.source))
    plugins = getattr(registry, "plugins", {}) or {}
    return {
        "format": FORMAT,
        "experiment": _sha(folder / "experiment.json"),
        "hierarchies": dict(sorted(hierarchies.items())),
        "models": dict(sorted(models.items())),
        "plugins": {name: info.package for name, info in sorted(plugins.items()) if info.loaded},
    }


def write_inputs(folder: Path, record: dict[str, Any]) -> None:
    (folder / FILE).write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")


def check_inputs(folder: Path, now: dict[str, Any]) -> str | None:
    """Refuse (ProblemsError) if ``now`` differs from what ``folder`` recorded; a warning
    if the folder records nothing (a run of an older palm), else None."""
    path = folder / FILE
    if not path.exists():
        return (
            f"{folder} records no hashes of its inputs (an older palm wrote it): resuming "
            "without checking that they are unchanged"
        )
    try:
        if not path.is_file() or path.stat().st_size > 1 << 24:
            raise ValueError
        then = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(then, dict) or then.get("format") != FORMAT:
            raise ValueError
    except (OSError, ValueError):
        raise ProblemsError(
            [Problem(str(path), "", f"not an {FILE} that palm run wrote; cannot resume")]
        ) from None
    changed = []
    if then.get("experiment") != now["experiment"]:
        changed.append(f"{folder / 'experiment.json'} changed since the run started")
    for kind, noun in (("hierarchies", "hierarchy"), ("models", "saved model")):
        recorded = then.get(kind)
        before = recorded if isinstance(recorded, dict) else {}
        for file in sorted(set(before) | set(now[kind])):
            if before.get(file) != now[kind].get(file):
                changed.append(f"the {noun} {file} changed since the run started")
    recorded = then.get("plugins")
    before = recorded if isinstance(recorded, dict) else {}
    for name, package in sorted(before.items()):
        found = now["plugins"].get(name)
        if found != package:
            changed.append(f"plugin {name}: {package} then, {found or 'not loaded'} now")
    if changed:
        raise ProblemsError(
            [
                Problem(
                    "command line",
                    "--resume",
                    f"{reason}; resuming would mix results of different inputs",
                    str(folder),
                )
                for reason in changed
            ]
        )
    return None
