"""``check_agent``: can an agent kind run from an experiment file, as the core runs it?

It checks the kind's declarations (its ``Settings`` extend the right spec for what it says
it uses, ``uses_hierarchy`` and ``keeps_models`` are booleans, ``build`` exists), then
writes a small experiment that names the kind (Taxi's small layout by default, with
``taxi-flat`` when the kind runs a hierarchy), checks it as ``palm validate`` does, and runs
a few episodes of one trial through the runner twice: the rows must be sane and the same.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel

from palm_framework.testing.report import CheckReport, Collector, raised

#: The experiment the kind runs in, unless the caller gives another.
DOMAIN, OPTIONS, HIERARCHY, EPISODES = "taxi", {"layout": "small"}, "taxi-flat", 3


def check_agent(
    kind: Any,
    name: str,
    registry: Any = None,
    *,
    settings: Mapping[str, Any] | None = None,
    domain: str = DOMAIN,
    options: Mapping[str, Any] | None = None,
    hierarchy: str = HIERARCHY,
    episodes: int = EPISODES,
    seed: int = 0,
) -> CheckReport:
    """Check the agent kind class ``kind`` registered as ``name``; ``settings`` are extra
    fields of its agent entry.  Returns a :class:`CheckReport` listing every problem."""
    out = Collector("agent kind", name)
    out.run(
        "Settings, uses_hierarchy, keeps_models and build are declared",
        lambda p: _declarations(kind, p),
    )
    if not out.report.ok:
        return out.report
    if registry is None:
        from palm_framework.plugins import default_registry

        registry = default_registry()
    entry: dict[str, Any] = {"label": "check", "kind": name, **dict(settings or {})}
    if kind.uses_hierarchy:
        entry.setdefault("hierarchy", hierarchy)
    data = {
        "name": f"check-{name}",
        "domain": domain,
        "options": dict(OPTIONS if options is None else options),
        "agents": [entry],
        "trials": 1,
        "episodes": episodes,
        "seed": seed,
    }
    runs: list[list[tuple[Any, ...]]] = []
    out.run("runs from an experiment file", lambda p: _runs(data, registry, runs, p))
    if len(runs) == 1:
        out.run("is deterministic under a seed", lambda p: _again(data, registry, runs, p))
    return out.report


def _declarations(kind: Any, problems: list[str]) -> None:
    from palm_framework.agent.spec import AgentSpec, HierarchyAgentSpec, ModelAgentSpec

    for flag in ("uses_hierarchy", "keeps_models"):
        if not isinstance(getattr(kind, flag, None), bool):
            problems.append(f"{flag} is {getattr(kind, flag, None)!r}; declare it True or False")
    if not callable(getattr(kind, "build", None)):
        problems.append("there is no build(settings, context) classmethod")
    model = getattr(kind, "Settings", None)
    if not (inspect.isclass(model) and issubclass(model, BaseModel)):
        problems.append("Settings is not a pydantic BaseModel subclass")
        return
    needed: type[BaseModel] = AgentSpec
    if getattr(kind, "keeps_models", False) is True:
        needed = ModelAgentSpec
    elif getattr(kind, "uses_hierarchy", False) is True:
        needed = HierarchyAgentSpec
    if not issubclass(model, needed):
        problems.append(
            f"Settings ({model.__name__}) does not extend {needed.__name__}, which an agent "
            "kind with its uses_hierarchy and keeps_models needs (palm_framework.agent.spec)"
        )


def _rows(data: dict[str, Any], registry: Any) -> list[tuple[Any, ...]]:
    from palm_framework.experiments.config import check_experiment
    from palm_framework.experiments.runner import run_trial

    experiment = check_experiment(data, f"(the experiment of palm check: {data['name']})", registry)
    (agent,) = experiment.agents
    return [
        (row["steps"], row["reward"], row["decisions"], row["reached_goal"])
        for row in run_trial(experiment, agent, 0, registry)
    ]


def _runs(data: dict[str, Any], registry: Any, runs: list[Any], problems: list[str]) -> None:
    from palm_framework.errors import ProblemsError

    try:
        rows = _rows(data, registry)
    except ProblemsError as err:
        problems.extend(
            f"the experiment naming it is refused: {p}; give every field of Settings a "
            "default (or pass the settings to check it with)"
            for p in err.problems
        )
        return
    except Exception as exc:
        problems.append(f"running it for {data['episodes']} episodes raised {raised(exc)}")
        return
    if len(rows) != data["episodes"]:
        problems.append(f"{len(rows)} episodes ran, not {data['episodes']}")
    for steps, _reward, decisions, goal in rows:
        if not (isinstance(steps, int) and steps >= 0) or goal not in (0, 1):
            problems.append(
                f"an episode reported steps={steps!r}, reached_goal={goal!r}, "
                f"decisions={decisions!r}; EpisodeResult needs whole steps and a bool"
            )
            break
    runs.append(rows)


def _again(data: dict[str, Any], registry: Any, runs: list[Any], problems: list[str]) -> None:
    if _rows(data, registry) != runs[0]:
        problems.append(
            "two runs of the same experiment and seed gave different episodes; draw every "
            "random choice from the generators of the AgentContext and run_episode"
        )


__all__ = ["check_agent"]
