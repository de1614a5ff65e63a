"""Sweeps: one experiment file that stands for many, one per combination of settings.

An experiment file's ``sweep`` maps dotted paths to lists of values.  The lists form a grid
(every combination); the lists under ``"zip"`` are paired, element by element, and form one
axis of that grid.  A path is one of

- ``options.K`` (deeper: ``options.K.J``): the domain option ``K``;
- ``agents.LABEL.learner.P`` / ``agents.LABEL.planner.P``: setting ``P`` of the learner
  (planner) of every subtask of agent ``LABEL`` whose learner (planner) has that setting;
- ``agents.LABEL.subtasks.S.learner.P`` / ``....planner.P`` / ``....gamma``: one subtask's;
- ``agents.LABEL.gamma``: the hierarchy's default discount;
- ``agents.LABEL.FIELD...``: any field of the agent (``step_cap``, ``wait_for_children``,
  ``params.learning_rate``, ...).

The learner and planner paths are written into the point's ``overrides`` (with the rest of
each subtask's settings as its hierarchy has them), so each point is a complete experiment
file of its own.  A point's seed is derived from the sweep's seed and the point's settings
(not its place in the list), so adding a value to a sweep changes no other point's results.
"""

from __future__ import annotations

import copy
import itertools
import json
import re
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from palm_framework.errors import Problem, ProblemsError, json_path

ZIP = "zip"


@dataclass(frozen=True)
class Point:
    """One experiment of a sweep: its settings, folder name, seed and experiment JSON."""

    index: int
    settings: tuple[tuple[str, Any], ...]  # (path, value), in the sweep's order of paths
    name: str  # the point's folder under the sweep's, and the suffix of its name
    seed: int
    data: dict[str, Any]


def sweep_paths(sweep: dict[str, Any]) -> list[str]:
    """Every swept path, in the order the file gives them (the zipped ones in place)."""
    paths: list[str] = []
    for key, value in sweep.items():
        paths += list(value) if key == ZIP else [key]
    return paths


def combinations(sweep: dict[str, Any]) -> list[tuple[tuple[str, Any], ...]]:
    """The points' settings: the grid over the axes, each zipped group being one axis."""
    axes: list[list[tuple[tuple[str, Any], ...]]] = []
    for key, value in sweep.items():
        if key == ZIP:
            names = list(value)
            axes.append(
                [tuple(zip(names, row, strict=True)) for row in zip(*value.values(), strict=True)]
            )
        else:
            axes.append([((key, v),) for v in value])
    order = {p: i for i, p in enumerate(sweep_paths(sweep))}
    return [
        tuple(sorted((pair for axis in combo for pair in axis), key=lambda p: order[p[0]]))
        for combo in itertools.product(*axes)
    ]


def check_shape(sweep: Any, file: str) -> None:
    """The sweep is an object of non-empty lists, ``zip`` an object of lists of one length."""
    problems: list[Problem] = []

    def lists(where: list[object], items: Any) -> None:
        if not isinstance(items, dict) or not items:
            problems.append(Problem(file, json_path(where), "expected an object of value lists"))
            return
        for key, values in items.items():
            if key == ZIP and len(where) == 1:
                continue
            if not isinstance(values, list) or not values:
                problems.append(
                    Problem(file, json_path([*where, key]), "expected a non-empty list of values")
                )

    lists(["sweep"], sweep)
    if isinstance(sweep, dict) and ZIP in sweep:
        zipped = sweep[ZIP]
        lists(["sweep", ZIP], zipped)
        if isinstance(zipped, dict):
            if any(k == ZIP for k in zipped):
                problems.append(Problem(file, json_path(["sweep", ZIP]), "'zip' does not nest"))
            lengths = {len(v) for v in zipped.values() if isinstance(v, list)}
            if len(lengths) > 1:
                problems.append(
                    Problem(
                        file,
                        json_path(["sweep", ZIP]),
                        "the zipped lists pair values one to one, so they need one length; "
                        f"they have {', '.join(str(n) for n in sorted(lengths))}",
                    )
                )
            both = set(zipped) & set(sweep)
            if both:
                problems.append(
                    Problem(file, json_path(["sweep"]), f"swept twice: {', '.join(sorted(both))}")
                )
    if problems:
        raise ProblemsError(problems)


def point_seed(seed: int, settings: tuple[tuple[str, Any], ...]) -> int:
    """The seed of the point with ``settings`` in a sweep of seed ``seed``."""
    key = zlib.crc32(json.dumps(sorted(settings), sort_keys=True).encode("utf-8"))
    return int(np.random.SeedSequence([seed, key]).generate_state(1)[0])


def short_names(paths: list[str]) -> dict[str, str]:
    """Each path's shortest trailing part (of dotted components) that no other path ends in."""
    out = {}
    for path in paths:
        parts = path.split(".")
        for n in range(1, len(parts) + 1):
            tail = ".".join(parts[-n:])
            if not any(o != path and (o == tail or o.endswith("." + tail)) for o in paths):
                break
        out[path] = tail
    return out


def value_text(value: Any) -> str:
    """A value as the sweep's tables and folder names show it."""
    return value if isinstance(value, str) else json.dumps(value)


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]", "-", text)


def point_names(points: list[tuple[tuple[str, Any], ...]], paths: list[str]) -> list[str]:
    """Folder names such as ``m-5`` or ``m-5_fickle_probability-0.05``, unique."""
    short = short_names(paths)
    names = [
        "_".join(_safe(f"{short[p]}-{value_text(v)}") for p, v in settings) for settings in points
    ]
    seen: dict[str, int] = {}
    for name in names:
        seen[name] = seen.get(name, 0) + 1
    return [n if seen[n] == 1 else f"{n}_{i}" for i, n in enumerate(names)]


# --------------------------------------------------------------------------- applying a setting


def _set(target: dict[str, Any], keys: list[str], value: Any) -> None:
    for key in keys[:-1]:
        if not isinstance(target.get(key), dict):
            target[key] = {}
        target = target[key]
    target[keys[-1]] = value


def _agent_label(path: str, labels: list[str]) -> tuple[str, list[str]] | None:
    """(label, the rest of the path) for ``agents.LABEL.REST``; the longest label wins."""
    for label in sorted(labels, key=len, reverse=True):
        head = f"agents.{label}."
        if path.startswith(head) and len(path) > len(head):
            return label, path[len(head) :].split(".")
    return None


def _plugin_override(
    agent: dict[str, Any], resolved: Any, subtasks: list[str], kind: str, key: str, value: Any
) -> int:
    """Set ``key`` of the ``kind`` (learner or planner) of each of ``subtasks`` that has it,
    through the agent's overrides; how many it set."""
    changed = 0
    hierarchy = resolved.hierarchy
    overrides = agent.setdefault("overrides", {})
    for name in subtasks:
        use = getattr(hierarchy.subtasks[name], kind)
        if key not in type(use.settings).model_fields:
            continue
        own = overrides.setdefault("subtasks", {}).setdefault(name, {})
        written = own.get(kind) if isinstance(own.get(kind), dict) else None
        params = dict(written.get("params", {})) if written else None
        if params is None:
            params = use.settings.model_dump(mode="json", exclude_unset=True)
        params[key] = value
        own[kind] = {"name": use.name, "params": params}
        changed += 1
    return changed


def apply_setting(
    data: dict[str, Any], path: str, value: Any, agents: dict[str, Any], file: str
) -> None:
    """Set ``path`` to ``value`` in experiment JSON ``data``; ``agents`` maps each label to
    the base experiment's resolved agent.  ProblemsError names the path if it means nothing."""
    where = json_path(["sweep", path])
    parts = path.split(".")
    if parts[0] == "options" and len(parts) > 1:
        _set(data.setdefault("options", {}), parts[1:], value)
        return
    found = _agent_label(path, list(agents)) if parts[0] == "agents" else None
    if found is None:
        known = ", ".join(f"agents.{label}." for label in agents)
        raise ProblemsError(
            [
                Problem(
                    file,
                    where,
                    f"a swept path starts with 'options.' or one of {known} (an agent by label)",
                    path,
                )
            ]
        )
    label, rest = found
    agent = next(a for a in data["agents"] if a.get("label") == label)
    resolved = agents[label]
    kinds = ("learner", "planner")
    if rest[0] in kinds or (rest[0] == "subtasks" and len(rest) == 4 and rest[2] in kinds):
        if resolved.hierarchy is None or not resolved.kind.keeps_models:
            raise ProblemsError(
                [
                    Problem(
                        file,
                        where,
                        f"agent {label!r} is of kind {resolved.spec.kind}, which has no "
                        "planners and learners of subtasks to set",
                    )
                ]
            )
        subtasks = list(resolved.hierarchy.subtasks)
        if rest[0] == "subtasks":
            if rest[1] not in subtasks:
                raise ProblemsError(
                    [
                        Problem(
                            file,
                            where,
                            f"agent {label!r}'s hierarchy has no subtask {rest[1]!r}; it has "
                            + ", ".join(subtasks),
                            rest[1],
                        )
                    ]
                )
            subtasks, rest = [rest[1]], rest[2:]
        if len(rest) != 2:
            raise ProblemsError(
                [Problem(file, where, f"expected {rest[0]}.SETTING, e.g. learner.m", path)]
            )
        if not _plugin_override(agent, resolved, subtasks, rest[0], rest[1], value):
            raise ProblemsError(
                [
                    Problem(
                        file,
                        where,
                        f"no {rest[0]} of {', '.join(subtasks)} (agent {label!r}) has a setting "
                        f"{rest[1]!r}",
                        rest[1],
                    )
                ]
            )
        return
    if rest == ["gamma"]:
        _set(agent, ["overrides", "defaults", "gamma"], value)
        return
    if rest[0] == "subtasks" and len(rest) == 3 and rest[2] == "gamma":
        _set(agent, ["overrides", "subtasks", rest[1], "gamma"], value)
        return
    if rest[0] == "label":
        raise ProblemsError([Problem(file, where, "an agent's label cannot be swept", path)])
    _set(agent, rest, value)  # any other field of the agent: checked with the point


def expand(data: dict[str, Any], file: str, registry: Any, base: Any) -> list[Point]:
    """Every point of the sweep in ``data`` (whose ``sweep`` is well formed), each checked as
    an experiment; ``base`` is the experiment without its sweep, checked.  ProblemsError
    lists every point's problems."""
    from palm_framework.experiments.config import check_experiment

    sweep = data["sweep"]
    paths = sweep_paths(sweep)
    settings = combinations(sweep)
    names = point_names(settings, paths)
    agents = {a.spec.label: a for a in base.agents}
    labels = set(agents)
    plain = {k: v for k, v in data.items() if k != "sweep"}
    plain["agents"] = [a for a in plain["agents"] if a.get("label") in labels]
    points: list[Point] = []
    problems: list[Problem] = []
    for index, (point, name) in enumerate(zip(settings, names, strict=True)):
        point_data = copy.deepcopy(plain)
        seed = point_seed(base.spec.seed, point)
        point_data["seed"] = seed
        named = f"{base.spec.name}-{name}"
        point_data["name"] = named if len(named) <= 100 else f"{base.spec.name[:80]}-{index}"
        try:
            for path, value in point:
                apply_setting(point_data, path, value, agents, file)
        except ProblemsError as err:  # about the path, so the same at every point
            problems.extend(err.problems)
            continue
        try:
            check_experiment(point_data, file, registry)
        except ProblemsError as err:
            described = ", ".join(f"{p} = {value_text(v)}" for p, v in point)
            problems.extend(
                Problem(p.file, p.path, f"{p.message} (in the sweep's point {described})", p.text)
                for p in err.problems
            )
            continue
        points.append(Point(index, point, name, seed, point_data))
    if problems:
        raise ProblemsError(list(dict.fromkeys(problems)))
    return points
