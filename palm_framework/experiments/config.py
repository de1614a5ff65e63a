"""Experiment files: which task, which agents, how many trials and episodes, which seed.

An experiment file is JSON described by :class:`ExperimentSpec` (``palm schema experiment``
publishes it).  Loading it resolves every agent's hierarchy with that agent's overrides and
validates the domain options, so a run never starts on a bad file.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from palm_framework.errors import Problem, ProblemsError, json_path, problems_from_validation
from palm_framework.hierarchy.loader import (
    Hierarchy,
    check_hierarchy,
    read_json,
    resolve_hierarchy_path,
)
from palm_framework.hierarchy.schema import PluginChoice, PseudoRewardSpec

PRESET_FOLDER = Path(__file__).resolve().parent / "presets"


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)


class SubtaskOverride(_Strict):
    """Replaces a subtask's planner, learner, pseudo-rewards or discount for one agent."""

    planner: PluginChoice | None = None
    learner: PluginChoice | None = None
    pseudo_rewards: PseudoRewardSpec | None = None
    gamma: float | None = Field(None, gt=0.0, le=1.0)


class Overrides(_Strict):
    """Changes an agent makes to its hierarchy file, without editing it."""

    defaults: SubtaskOverride = Field(default_factory=SubtaskOverride)
    subtasks: dict[str, SubtaskOverride] = Field(default_factory=dict)


class AgentSpec(_Strict):
    """One agent of an experiment: a label for the results and a hierarchy to run."""

    label: str = Field(description="Name of the agent in episodes.csv and the summary.")
    kind: str = Field("palm", description="The kind of agent; 'palm' runs PALM Phase 3.")
    hierarchy: str = Field(description="A hierarchy file, or a hierarchy registered by name.")
    wait_for_children: bool = Field(
        True, description="Ignore a parent's transition while its child is still learning."
    )
    step_cap: int | None = Field(None, ge=1, description="Per-episode step cap (task default).")
    overrides: Overrides = Field(default_factory=Overrides)


class ExperimentSpec(_Strict):
    """A set of agents run on tasks of one domain, trial after trial."""

    schema_: str | None = Field(None, alias="$schema")
    name: str
    description: str = ""
    domain: str = Field(description="Registered domain name, as listed by `palm plugins`.")
    options: dict[str, Any] = Field(default_factory=dict, description="The domain's options.")
    agents: list[AgentSpec] = Field(min_length=1)
    trials: int = Field(20, ge=1)
    episodes: int = Field(300, ge=1)
    seed: int = Field(0, ge=0)
    summary_episodes: int = Field(
        50, ge=1, description="How many final episodes the printed summary averages."
    )

    @model_validator(mode="after")
    def _labels_unique(self) -> ExperimentSpec:
        labels = [a.label for a in self.agents]
        dupes = sorted({x for x in labels if labels.count(x) > 1})
        if dupes:
            raise ValueError(f"agent labels must be unique; repeated: {', '.join(dupes)}")
        return self


@dataclass
class ResolvedAgent:
    """An agent ready to run: its spec and its checked hierarchy."""

    spec: AgentSpec
    hierarchy: Hierarchy
    hierarchy_file: Path  # where the hierarchy was read from


@dataclass
class Experiment:
    """A checked experiment: spec, source, validated domain options, agents."""

    spec: ExperimentSpec
    source: str
    domain: Any
    options: BaseModel
    agents: list[ResolvedAgent]


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_FOLDER.glob("*.json"))


def resolve_experiment_path(name_or_path: str) -> Path:
    """A file path, or the name of a built-in preset."""
    path = Path(name_or_path)
    if path.exists() or path.suffix == ".json" or "/" in name_or_path:
        return path
    preset = PRESET_FOLDER / f"{name_or_path}.json"
    if preset.exists():
        return preset
    raise ProblemsError(
        [
            Problem(
                name_or_path,
                "",
                "no such experiment file or preset; presets: " + ", ".join(preset_names()),
            )
        ]
    )


def load_experiment(
    name_or_path: str, registry: Any, agents: list[str] | None = None
) -> Experiment:
    """Load, validate and resolve an experiment file or preset; raise ProblemsError."""
    path = resolve_experiment_path(name_or_path)
    return check_experiment(read_json(path), str(path), registry, agents)


def check_experiment(
    data: Any, file: str, registry: Any, agents: list[str] | None = None
) -> Experiment:
    try:
        spec = ExperimentSpec.model_validate(data)
    except ValidationError as err:
        raise ProblemsError(
            problems_from_validation(err, file, data=data, model=ExperimentSpec)
        ) from None
    problems: list[Problem] = []
    try:
        domain = registry.domain(spec.domain)()
    except LookupError as err:
        raise ProblemsError([Problem(file, "domain", str(err).strip("'\""), spec.domain)]) from None
    except Exception as err:  # a plugin's constructor is outside our control
        raise ProblemsError(
            [Problem(file, "domain", f"domain {spec.domain!r} failed to start: {err}", spec.domain)]
        ) from None
    options = None
    try:
        options = domain.Options.model_validate(spec.options)
    except ValidationError as err:
        problems.extend(
            problems_from_validation(
                err, file, ["options"], data=spec.options, model=domain.Options
            )
        )
    chosen = list(enumerate(spec.agents))
    if agents:
        known = {a.label for a in spec.agents}
        unknown = [a for a in agents if a not in known]
        if unknown:
            problems.append(
                Problem(
                    file,
                    "agents",
                    f"no agent labelled {', '.join(unknown)}; labels: {', '.join(sorted(known))}",
                )
            )
        chosen = [(i, a) for i, a in chosen if a.label in agents]
    resolved = []
    for index, agent in chosen:
        try:
            resolved.append(
                ResolvedAgent(agent, *_agent_hierarchy(agent, index, file, registry, spec.domain))
            )
        except ProblemsError as err:
            problems.extend(err.problems)
    if problems:
        raise ProblemsError(problems)
    return Experiment(spec, file, domain, options, resolved)  # type: ignore[arg-type]


def _agent_hierarchy(
    agent: AgentSpec, index: int, file: str, registry: Any, domain: str
) -> tuple[Hierarchy, Path]:
    """The agent's checked hierarchy (its overrides applied) and the file it came from."""
    where = ["agents", index]
    if agent.kind != "palm":
        raise ProblemsError(
            [
                Problem(
                    file,
                    json_path([*where, "kind"]),
                    f"unknown agent kind {agent.kind!r}; known: palm",
                    agent.kind,
                )
            ]
        )
    try:
        path = resolve_hierarchy_path(agent.hierarchy, registry)
    except LookupError as err:
        raise ProblemsError(
            [
                Problem(
                    file, json_path([*where, "hierarchy"]), str(err).strip("'\""), agent.hierarchy
                )
            ]
        ) from None
    if not path.is_absolute() and not path.exists():
        beside = Path(file).parent / path
        path = beside if beside.exists() else path
    data = read_json(path)
    problems = []
    if isinstance(data, dict):
        data = apply_overrides(data, agent.overrides, problems, file, where)
        if data.get("domain") != domain:
            problems.append(
                Problem(
                    file,
                    json_path([*where, "hierarchy"]),
                    f"the hierarchy is for domain {data.get('domain')!r}, "
                    f"the experiment for {domain!r}",
                    agent.hierarchy,
                )
            )
    if problems:
        raise ProblemsError(problems)
    named = agent.hierarchy if str(path) != agent.hierarchy and "/" not in agent.hierarchy else None
    label = f"hierarchy {named!r}" if named else str(path)
    if _has_overrides(agent):
        label += f" (with the overrides of agent {agent.label!r} in {file})"
    return check_hierarchy(data, label, registry), path.resolve()


def _has_overrides(agent: AgentSpec) -> bool:
    return agent.overrides.model_dump(exclude_unset=True, exclude_none=True) not in (
        {},
        {"defaults": {}},
    )


def apply_overrides(
    data: dict[str, Any],
    overrides: Overrides,
    problems: list[Problem],
    file: str,
    where: list[object],
) -> dict[str, Any]:
    """A copy of hierarchy JSON ``data`` with an agent's overrides merged in."""
    data = copy.deepcopy(data)
    changes = overrides.defaults.model_dump(exclude_unset=True, exclude_none=True)
    if changes:
        data.setdefault("defaults", {})
        if isinstance(data["defaults"], dict):
            data["defaults"].update(changes)
    subtasks = data.get("subtasks") if isinstance(data.get("subtasks"), dict) else {}
    for name, change in overrides.subtasks.items():
        if name not in subtasks or not isinstance(subtasks[name], dict):
            problems.append(
                Problem(
                    file,
                    json_path([*where, "overrides", "subtasks", name]),
                    f"the hierarchy has no subtask {name!r}; it has {', '.join(subtasks)}",
                    name,
                )
            )
            continue
        subtasks[name].update(change.model_dump(exclude_unset=True, exclude_none=True))
    return data


def runnable_spec(experiment: Experiment) -> dict[str, Any]:
    """The experiment as JSON that runs again from anywhere: what was set, with every
    hierarchy given by a file path made absolute."""
    data = experiment.spec.model_dump(mode="json", by_alias=True, exclude_none=True)
    files = {a.spec.label: a.hierarchy_file for a in experiment.agents}
    data["agents"] = [a for a in data["agents"] if a["label"] in files]
    for agent in data["agents"]:
        written = agent["hierarchy"]
        if written.endswith(".json") or "/" in written:
            agent["hierarchy"] = str(files[agent["label"]])
    return data
