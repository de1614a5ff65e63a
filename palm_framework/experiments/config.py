"""Experiment files: which task, which agents, how many trials and episodes, which seed.

An experiment file is JSON described by :class:`ExperimentSpec` (``palm schema experiment``
publishes it).  Loading it resolves every agent's hierarchy with that agent's overrides and
validates the domain options, so a run never starts on a bad file.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    Field,
    ValidationError,
    model_validator,
)

from palm_framework.baselines import KINDS, SETTINGS, USES_HIERARCHY, resolved_settings
from palm_framework.errors import Problem, ProblemsError, json_path, problems_from_validation
from palm_framework.hierarchy.loader import (
    MAX_MAGNITUDE,
    Hierarchy,
    check_hierarchy,
    number_problems,
    read_json,
    resolve_hierarchy_path,
)
from palm_framework.hierarchy.schema import PluginChoice, PseudoRewardSpec
from palm_framework.transfer.signature import differences, subtask_signature
from palm_framework.transfer.store import ModelRecord, check_records, read_model_folder
from palm_framework.util.strict import StrictModel

PRESET_FOLDER = Path(__file__).resolve().parent / "presets"


#: Agent labels and experiment names become folder and file names: a letter, digit or _
#: first, then letters, digits and ``._+-``; never a path.
SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._+-]{0,99}")


def _safe_name(value: str) -> str:
    if not SAFE_NAME.fullmatch(value):
        raise ValueError(
            "must be 1 to 100 of the characters A-Z a-z 0-9 . _ + - (not starting with . + "
            "or -): it names folders and files of the run"
        )
    return value


class SubtaskOverride(StrictModel):
    """Replaces a subtask's planner, learner, pseudo-rewards or discount for one agent."""

    planner: PluginChoice | None = None
    learner: PluginChoice | None = None
    pseudo_rewards: PseudoRewardSpec | None = None
    gamma: float | None = Field(None, gt=0.0, le=1.0)


class Overrides(StrictModel):
    """Changes an agent makes to its hierarchy file, without editing it."""

    defaults: SubtaskOverride = Field(default_factory=SubtaskOverride)
    subtasks: dict[str, SubtaskOverride] = Field(default_factory=dict)


class LoadModels(StrictModel):
    """Saved models to start from (see palm_framework.transfer.store for the format)."""

    folder: str = Field(
        description="A folder of *.model.json files; relative paths are read beside this file."
    )
    subtasks: list[str] | None = Field(
        None, description="Load only the models of these subtasks (default: every one that fits)."
    )


class Pretrain(StrictModel):
    """Learn on other tasks first, then carry some subtasks' models into each trial."""

    hierarchy: str | None = Field(
        None, description="The hierarchy trained on (default: the agent's own)."
    )
    domain: str | None = Field(
        None, description="The domain of the training tasks (default: the experiment's)."
    )
    options: dict[str, Any] = Field(
        default_factory=dict,
        description="Domain options of the training tasks: merged over the experiment's "
        "options, or on their own when 'domain' is given.",
    )
    tasks: int = Field(1, ge=1, description="How many training tasks, drawn one after another.")
    episodes: int = Field(ge=1, description="Episodes on each training task.")
    subtasks: list[str] = Field(
        min_length=1, description="The subtasks whose learned models are carried over."
    )


class AgentSpec(StrictModel):
    """One agent of an experiment: a label for the results and a hierarchy to run."""

    label: Annotated[str, AfterValidator(_safe_name)] = Field(
        description="Name of the agent in episodes.csv and the summary."
    )
    kind: str = Field(
        "palm",
        description="The kind of agent: 'palm' runs PALM Phase 3; the baselines are "
        "'qlearning' (flat, no hierarchy) and 'rmaxq' (R-MAXQ on the hierarchy).",
    )
    hierarchy: str | None = Field(
        None,
        description="A hierarchy file, or a hierarchy registered by name (required for the "
        "kinds palm and rmaxq; a qlearning agent reads none).",
    )
    params: dict[str, Any] = Field(
        default_factory=dict,
        description="Settings of a baseline agent (kind qlearning or rmaxq), checked when "
        "the file is loaded; see docs/baselines.md.",
    )
    wait_for_children: bool = Field(
        True, description="Ignore a parent's transition while its child is still learning."
    )
    step_cap: int | None = Field(None, ge=1, description="Per-episode step cap (task default).")
    trials: int | None = Field(
        None,
        ge=1,
        description="Run only this agent's first N trials (a slow baseline); default, and at "
        "most: the experiment's trials.",
    )
    overrides: Overrides = Field(default_factory=Overrides)
    given_models: list[str] = Field(
        default_factory=list,
        description="Subtasks whose models are computed from the task's exact transitions "
        "instead of learned (every child must be a primitive).",
    )
    load_models: LoadModels | None = Field(None, description="Start from saved models.")
    pretrain: Pretrain | None = Field(
        None, description="Learn on other tasks first and carry models over."
    )


class ExperimentSpec(StrictModel):
    """A set of agents run on tasks of one domain, trial after trial."""

    schema_: str | None = Field(None, alias="$schema")
    name: Annotated[str, AfterValidator(_safe_name)]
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
    sweep: dict[str, Any] | None = Field(
        None,
        description="Run one experiment per combination of settings: dotted path (e.g. "
        "'agents.palm-et.learner.m', 'options.fickle_probability') -> list of values, a "
        "grid; the lists under 'zip' are paired. See docs/experiments.md.",
    )

    @model_validator(mode="after")
    def _labels_unique(self) -> ExperimentSpec:
        labels = [a.label for a in self.agents]
        dupes = sorted({x for x in labels if labels.count(x) > 1})
        if dupes:
            raise ValueError(f"agent labels must be unique; repeated: {', '.join(dupes)}")
        return self


@dataclass
class ResolvedPretrain:
    """Where an agent's pretraining happens: hierarchy, domain and its checked options."""

    spec: Pretrain
    hierarchy: Hierarchy
    hierarchy_file: Path
    domain: Any
    options: BaseModel


@dataclass
class ResolvedAgent:
    """An agent ready to run: its spec, its checked hierarchy, and the models it starts with."""

    spec: AgentSpec
    hierarchy: Hierarchy | None  # None only for a kind that reads none (qlearning)
    hierarchy_file: Path | None  # where the hierarchy was read from
    loaded: list[ModelRecord] = field(default_factory=list)
    #: what loading its models left out or warns of (printed as warnings by ``palm run``)
    load_notes: list[Problem] = field(default_factory=list)
    pretrain: ResolvedPretrain | None = None
    #: a baseline's checked settings (from its params); None for a palm agent
    settings: BaseModel | None = None


@dataclass
class Experiment:
    """A checked experiment: spec, source, validated domain options, agents."""

    spec: ExperimentSpec
    source: str
    domain: Any
    options: BaseModel
    agents: list[ResolvedAgent]
    #: a sweep's points (:class:`~palm_framework.experiments.sweeps.Point`), each checked
    points: list[Any] = field(default_factory=list)


def agent_trials(experiment: Experiment, agent: ResolvedAgent) -> int:
    """How many trials ``agent`` runs: its own ``trials`` if set, never more than the
    experiment's (so ``--trials`` caps every agent)."""
    own = agent.spec.trials
    return experiment.spec.trials if own is None else min(own, experiment.spec.trials)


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
        problems.extend(number_problems(spec.options, file, ["options"], MAX_MAGNITUDE))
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
            found = ResolvedAgent(
                agent, *_agent_hierarchy(agent, index, file, registry, spec.domain)
            )
            if agent.kind == "palm":
                _check_palm_only(agent, index, file)
                _resolve_transfers(found, index, file, registry, spec)
            else:
                found.settings = _baseline_settings(found, index, file)
            resolved.append(found)
        except ProblemsError as err:
            problems.extend(err.problems)
    if problems:
        raise ProblemsError(problems)
    experiment = Experiment(spec, file, domain, options, resolved)  # type: ignore[arg-type]
    if spec.sweep is not None:
        from palm_framework.experiments.sweeps import check_shape, expand

        check_shape(spec.sweep, file)
        experiment.points = expand(data, file, registry, experiment)
    return experiment


def _agent_hierarchy(
    agent: AgentSpec, index: int, file: str, registry: Any, domain: str
) -> tuple[Hierarchy | None, Path | None]:
    """The agent's checked hierarchy (its overrides applied) and the file it came from;
    ``(None, None)`` for a kind that reads no hierarchy."""
    where = ["agents", index]
    if agent.kind not in KINDS:
        raise ProblemsError(
            [
                Problem(
                    file,
                    json_path([*where, "kind"]),
                    f"unknown agent kind {agent.kind!r}; known: {', '.join(KINDS)}",
                    agent.kind,
                )
            ]
        )
    if not USES_HIERARCHY[agent.kind]:
        if agent.hierarchy is None:
            return None, None
        raise ProblemsError(
            [
                Problem(
                    file,
                    json_path([*where, "hierarchy"]),
                    f"an agent of kind {agent.kind} is flat and reads no hierarchy; "
                    "remove 'hierarchy'",
                    agent.hierarchy,
                )
            ]
        )
    if agent.hierarchy is None:
        raise ProblemsError(
            [
                Problem(
                    file,
                    json_path(where),
                    f"missing required field 'hierarchy': an agent of kind {agent.kind} runs "
                    "a hierarchy (a file or a registered name)",
                    agent.label,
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


#: Agent fields that only PALM agents use, with their unused values.  Values, not whether a
#: field was written: a run folder's experiment.json writes every field out.
_PALM_ONLY: dict[str, tuple[Any, ...]] = {
    "wait_for_children": (True,),
    "given_models": ([],),
    "load_models": (None,),
    "pretrain": (None,),
}


def _check_palm_only(agent: AgentSpec, index: int, file: str) -> None:
    """A palm agent's settings are in its hierarchy: ``params`` is for baselines."""
    if agent.params:
        raise ProblemsError(
            [
                Problem(
                    file,
                    json_path(["agents", index, "params"]),
                    "'params' holds the settings of a baseline agent (kind qlearning or "
                    "rmaxq); a palm agent's settings are in its hierarchy and 'overrides'",
                    ", ".join(sorted(agent.params)),
                )
            ]
        )


def _baseline_settings(agent: ResolvedAgent, index: int, file: str) -> BaseModel:
    """A baseline agent's settings from its ``params``; the PALM-only fields refused."""
    spec = agent.spec
    where: list[object] = ["agents", index]
    problems = [
        Problem(
            file,
            json_path([*where, name]),
            f"'{name}' applies to palm agents only, not to kind {spec.kind}",
            name,
        )
        for name, unused in _PALM_ONLY.items()
        if getattr(spec, name) not in unused
    ]
    if not USES_HIERARCHY[spec.kind] and spec.overrides != Overrides():
        problems.append(
            Problem(
                file,
                json_path([*where, "overrides"]),
                f"an agent of kind {spec.kind} reads no hierarchy, so it has nothing to override",
                "overrides",
            )
        )
    model = SETTINGS[spec.kind]
    settings: BaseModel | None = None
    try:
        settings = model.model_validate(spec.params)
    except ValidationError as err:
        problems.extend(
            problems_from_validation(err, file, [*where, "params"], data=spec.params, model=model)
        )
    if settings is not None and spec.kind == "rmaxq" and agent.hierarchy is not None:
        try:
            settings = resolved_settings(settings, agent.hierarchy)  # type: ignore[arg-type]
        except ValueError as err:
            name, _, message = str(err).partition(": ")
            problems.append(Problem(file, json_path([*where, "params", name]), message))
    if problems:
        raise ProblemsError(problems)
    return settings  # type: ignore[return-value]


def _resolve_transfers(
    agent: ResolvedAgent, index: int, file: str, registry: Any, spec: ExperimentSpec
) -> None:
    """Check the agent's given, loaded and pretrained models against its hierarchy."""
    where: list[object] = ["agents", index]
    hierarchy = agent.hierarchy
    problems: list[Problem] = []
    for j, name in enumerate(agent.spec.given_models):
        path = json_path([*where, "given_models", j])
        if name not in hierarchy.subtasks:
            problems.append(Problem(file, path, f"the hierarchy has no subtask {name!r}", name))
        elif not all(c.is_primitive for c in hierarchy.subtasks[name].children):
            problems.append(
                Problem(
                    file,
                    path,
                    f"subtask {name!r} has subtask children; a given model needs every child "
                    "to be a primitive",
                    name,
                )
            )
    load = agent.spec.load_models
    if load is not None:
        try:
            agent.loaded, agent.load_notes = load_model_records(
                load, hierarchy, file, json_path([*where, "load_models"]), Path(file).parent
            )
        except ProblemsError as err:
            problems.extend(err.problems)
    if agent.spec.pretrain is not None:
        try:
            agent.pretrain = _resolve_pretrain(agent, where, file, registry, spec)
        except ProblemsError as err:
            problems.extend(err.problems)
    if problems:
        raise ProblemsError(problems)


def load_model_records(
    load: LoadModels, hierarchy: Hierarchy, file: str, where: str, base: Path
) -> tuple[list[ModelRecord], list[Problem]]:
    """The saved models ``load`` names that fit ``hierarchy``, and notes on the rest.

    Models named in ``load.subtasks`` must all fit (ProblemsError else).  From a whole
    folder, the ones that do not fit are dropped, each with a note saying why, unless none
    fits.  A note also warns of counts made with another ``m`` than the loading learner's.
    """
    folder = Path(load.folder)
    if not folder.is_absolute() and not folder.exists():
        folder = base / folder
    records = read_model_folder(folder, load.subtasks, file, where)
    fit, problems = check_records(records, hierarchy, named=load.subtasks is not None)
    if problems and (load.subtasks is not None or not fit):
        raise ProblemsError(problems)
    notes = [
        Problem(p.file, p.path, f"dropped: {p.message}", p.text) for p in problems
    ] + m_differences(fit, hierarchy)
    return fit, notes


def m_differences(records: list[ModelRecord], hierarchy: Hierarchy) -> list[Problem]:
    """A note per record whose counts were made with another ``m`` than its learner's."""
    notes = []
    for record in records:
        saved = record.data.counts.m
        mine = getattr(hierarchy.subtasks[record.subtask].learner.settings, "m", None)
        if isinstance(mine, int) and mine != saved:
            effect = (
                f"pairs with {saved} to {mine - 1} samples start unknown"
                if mine > saved
                else f"pairs with {mine} to {saved - 1} samples start known"
            )
            notes.append(
                Problem(
                    record.source,
                    "counts.m",
                    f"the counts were made with m = {saved}, but this subtask's learner has "
                    f"m = {mine}: {effect}",
                )
            )
    return notes


def load_notes(experiment: Experiment) -> list[Problem]:
    """What loading every agent's models dropped or warns of, and what its hierarchy warns
    of, each note once."""
    return _unique(
        [
            note
            for agent in experiment.agents
            for note in [*(agent.hierarchy.notes if agent.hierarchy else []), *agent.load_notes]
        ]
    )


def attach_models(experiment: Experiment, load: LoadModels, file: str, where: str) -> None:
    """Make every agent of ``experiment`` start from the saved models ``load`` names."""
    problems: list[Problem] = []
    for agent in experiment.agents:
        if agent.spec.kind != "palm" or agent.hierarchy is None:
            continue  # baselines keep no PALM models to start from
        try:
            agent.loaded, agent.load_notes = load_model_records(
                load, agent.hierarchy, file, where, Path.cwd()
            )
        except ProblemsError as err:
            problems.extend(err.problems)
            continue
        absolute = load.model_copy(update={"folder": str(Path(load.folder).resolve())})
        agent.spec = agent.spec.model_copy(update={"load_models": absolute})
    if problems:
        raise ProblemsError(_unique(problems))


def _unique(problems: list[Problem]) -> list[Problem]:
    return list(dict.fromkeys(problems))


def _resolve_pretrain(
    agent: ResolvedAgent, where: list[object], file: str, registry: Any, spec: ExperimentSpec
) -> ResolvedPretrain:
    pre = agent.spec.pretrain
    assert pre is not None
    here = [*where, "pretrain"]
    domain_name = pre.domain or spec.domain
    if pre.hierarchy is None:
        hierarchy, hierarchy_file = agent.hierarchy, agent.hierarchy_file
    else:
        plain = AgentSpec(label=agent.spec.label, hierarchy=pre.hierarchy)
        try:
            hierarchy, hierarchy_file = _agent_hierarchy(plain, 0, file, registry, domain_name)
        except ProblemsError as err:
            raise ProblemsError(
                [
                    Problem(
                        p.file,
                        p.path.replace("agents[0].hierarchy", json_path([*here, "hierarchy"])),
                        p.message,
                        p.text,
                    )
                    for p in err.problems
                ]
            ) from None
    try:
        domain = registry.domain(domain_name)()
    except LookupError as err:
        raise ProblemsError(
            [Problem(file, json_path([*here, "domain"]), str(err).strip("'\""), domain_name)]
        ) from None
    raw = dict(pre.options) if pre.domain else {**spec.options, **pre.options}
    try:
        options = domain.Options.model_validate(raw)
    except ValidationError as err:
        raise ProblemsError(
            problems_from_validation(err, file, [*here, "options"], data=raw, model=domain.Options)
        ) from None
    problems = []
    for j, name in enumerate(pre.subtasks):
        path = json_path([*here, "subtasks", j])
        missing = [h.source for h in (hierarchy, agent.hierarchy) if name not in h.subtasks]
        if missing:
            problems.append(Problem(file, path, f"{' and '.join(missing)} has no subtask {name!r}"))
            continue
        diffs = differences(
            subtask_signature(hierarchy, name), subtask_signature(agent.hierarchy, name)
        )
        if diffs:
            problems.append(
                Problem(
                    file,
                    path,
                    f"the model of {name!r} learned with {hierarchy.source} does not fit "
                    f"{agent.hierarchy.source}: " + "; ".join(diffs),
                    name,
                )
            )
    if problems:
        raise ProblemsError(problems)
    return ResolvedPretrain(pre, hierarchy, hierarchy_file, domain, options)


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
    # The resolved agents' specs: the command line may have added models to load.
    data["agents"] = [
        a.spec.model_dump(mode="json", by_alias=True, exclude_none=True) for a in experiment.agents
    ]
    resolved = {a.spec.label: a for a in experiment.agents}
    for agent in data["agents"]:
        written = agent.get("hierarchy")
        if written is not None and (written.endswith(".json") or "/" in written):
            agent["hierarchy"] = str(files[agent["label"]])
        pre = resolved[agent["label"]].pretrain
        if pre is not None and "hierarchy" in agent["pretrain"]:
            written = agent["pretrain"]["hierarchy"]
            if written.endswith(".json") or "/" in written:
                agent["pretrain"]["hierarchy"] = str(pre.hierarchy_file)
        if "load_models" in agent:
            folder = Path(agent["load_models"]["folder"])
            if not folder.is_absolute():
                beside = Path(experiment.source).parent / folder
                folder = beside if not folder.exists() else folder
            agent["load_models"]["folder"] = str(folder.resolve())
    return data
