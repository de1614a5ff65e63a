"""Experiment files: which task, which agents, how many trials and episodes, which seed.

An experiment file is JSON described by :class:`ExperimentSpec` (``palm schema experiment``
publishes it, with every registered agent kind: :func:`experiment_model`).  Its ``agents``
are a union discriminated by ``kind``: each entry is checked against the ``Settings`` of
the agent kind it names (:class:`~palm_framework.protocols.AgentKind`, registered by a
plugin), so a bad field is reported at its own JSON path.  Loading resolves the hierarchy
of every kind that uses one, with that agent's overrides, and validates the domain
options, so a run never starts on a bad file.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    create_model,
    model_validator,
)

from palm_framework.agent.spec import (
    DEFAULT_KIND,
    SAFE_NAME,
    AgentEntry,
    AgentSpec,
    HierarchyAgentSpec,
    LoadModels,
    ModelAgentSpec,
    Overrides,
    Pretrain,
    SubtaskOverride,
)
from palm_framework.agent.spec import safe_name as _safe_name
from palm_framework.errors import Problem, ProblemsError, json_path, problems_from_validation
from palm_framework.experiments.evaluation import Evaluate
from palm_framework.hierarchy.loader import (
    MAX_MAGNITUDE,
    Hierarchy,
    check_hierarchy,
    number_problems,
    read_json,
    resolve_hierarchy_path,
)
from palm_framework.plugins import strict_validate
from palm_framework.protocols import ChecksSettings, ChecksStepCap, ExportsCounts, HasTransitions
from palm_framework.transfer.signature import differences, subtask_signature
from palm_framework.transfer.store import ModelRecord, check_records, read_model_folder
from palm_framework.util.strict import StrictModel
from palm_framework.util.suggest import likeliest

__all__ = [
    "SAFE_NAME",
    "AgentSpec",
    "Experiment",
    "ExperimentSpec",
    "LoadModels",
    "Overrides",
    "Pretrain",
    "ResolvedAgent",
    "SubtaskOverride",
    "check_experiment",
    "experiment_model",
    "load_experiment",
    "step_cap_problems",
]

PRESET_FOLDER = Path(__file__).resolve().parent / "presets"


class ExperimentSpec(StrictModel):
    """A set of agents run on tasks of one domain, trial after trial."""

    model_config = ConfigDict(strict=True)

    schema_: str | None = Field(None, alias="$schema")
    name: Annotated[str, AfterValidator(_safe_name)]
    description: str = ""
    domain: str = Field(description="Registered domain name, as listed by `palm plugins`.")
    options: dict[str, Any] = Field(default_factory=dict, description="The domain's options.")
    agents: list[AgentEntry] = Field(
        min_length=1,
        description="The agents; each entry's fields are those of its kind ('kind', default "
        "'palm'), as `palm plugins` lists them.",
    )
    trials: int = Field(20, ge=1)
    episodes: int = Field(300, ge=1)
    seed: int = Field(0, ge=0)
    summary_episodes: int = Field(
        50, ge=1, description="How many final episodes the printed summary averages."
    )
    starts: Literal["task", "sample"] = Field(
        "task",
        description="task: every episode of a trial starts from the task's start; sample: "
        "a fresh start each episode (the same sequence for every agent of a trial).",
    )
    evaluate: Evaluate | None = Field(
        None,
        description="Evaluation episodes, learning frozen and greedy, every N learning "
        "episodes; reported apart (column 'evaluation').",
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


def kind_models(registry: Any) -> dict[str, type[BaseModel]]:
    """Each registered agent kind's entry model, its ``kind`` narrowed to the kind's name."""
    out: dict[str, type[BaseModel]] = {}
    for name in sorted(registry.agents):
        settings = registry.agent(name).Settings
        default: Any = name if name == DEFAULT_KIND else ...
        kind: Any = Literal[name]  # a Literal of a name known only at run time
        out[name] = create_model(
            settings.__name__,
            __base__=settings,
            __doc__=settings.__doc__,
            kind=(kind, Field(default, description="The kind of agent.")),
        )
    return out


def experiment_model(registry: Any) -> type[BaseModel]:
    """:class:`ExperimentSpec` with ``agents`` the union, discriminated by ``kind``, of
    every agent kind in ``registry``: the model whose JSON Schema ``palm schema
    experiment`` prints (loading checks each entry against its kind in the same way)."""
    models = tuple(kind_models(registry).values())
    entry: Any = (
        Annotated[Union[models], Field(discriminator="kind")]  # noqa: UP007
        if len(models) > 1
        else (models[0] if models else AgentEntry)
    )
    return create_model(
        "ExperimentSpec",
        __base__=ExperimentSpec,
        __doc__=ExperimentSpec.__doc__,
        agents=(list[entry], Field(min_length=1)),
    )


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
    """An agent ready to run: its checked entry, its kind, its checked hierarchy, and the
    models it starts with."""

    #: the entry, checked against its kind's ``Settings`` (and ``check_settings``)
    spec: AgentSpec
    #: the registered agent kind (:class:`~palm_framework.protocols.AgentKind`)
    kind: Any
    hierarchy: Hierarchy | None  # None only for a kind that reads none
    hierarchy_file: Path | None  # where the hierarchy was read from
    loaded: list[ModelRecord] = field(default_factory=list)
    #: what loading its models left out or warns of (printed as warnings by ``palm run``)
    load_notes: list[Problem] = field(default_factory=list)
    pretrain: ResolvedPretrain | None = None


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
        spec = strict_validate(ExperimentSpec, data)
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
        options = strict_validate(domain.Options, spec.options)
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
    for index, _ in chosen:
        try:
            found = _resolve_agent(data["agents"][index], index, file, registry, spec.domain)
            if found.kind.keeps_models:
                _resolve_transfers(found, index, file, registry, spec)
            resolved.append(found)
        except ProblemsError as err:
            problems.extend(err.problems)
    if options is not None:
        problems.extend(step_cap_problems(resolved, file, domain, options, spec))
    if options is not None and not problems:
        problems.extend(_capability_problems(resolved, data, file, domain, options, spec))
    if problems:
        raise ProblemsError(problems)
    assert options is not None  # options that failed to validate are among the problems
    experiment = Experiment(spec, file, domain, options, resolved)
    if spec.sweep is not None:
        from palm_framework.experiments.sweeps import check_shape, expand

        check_shape(spec.sweep, file)
        experiment.points = expand(data, file, registry, experiment)
    return experiment


#: Fields that older versions wrote out for every agent, at these values, whatever its
#: kind: a run folder's experiment.json of then still loads (where its kind lacks them,
#: they are dropped; at any other value they are refused as unknown).
_WRITTEN_BY_DEFAULT: dict[str, Any] = {
    "wait_for_children": True,
    "given_models": [],
    "params": {},
    "overrides": {"defaults": {}, "subtasks": {}},
}


def _entry(raw: Any, model: type[BaseModel]) -> Any:
    """The entry to validate: a field written as null is one left out, and what older
    versions wrote by default is dropped where the kind has no such field."""
    if not isinstance(raw, dict):
        return raw
    fields = {f.alias or n for n, f in model.model_fields.items()}
    return {
        key: value
        for key, value in raw.items()
        if value is not None
        and not (key not in fields and _WRITTEN_BY_DEFAULT.get(key, object()) == value)
    }


def _resolve_agent(raw: Any, index: int, file: str, registry: Any, domain: str) -> ResolvedAgent:
    """One entry of ``agents`` checked against its kind (the discriminated union), with
    its hierarchy resolved if the kind uses one."""
    where: list[object] = ["agents", index]
    name = raw.get("kind", DEFAULT_KIND) if isinstance(raw, dict) else DEFAULT_KIND
    if name not in registry.agents:
        known = sorted(registry.agents)
        guess = likeliest(str(name), known)
        raise ProblemsError(
            [
                Problem(
                    file,
                    json_path([*where, "kind"]),
                    f"unknown agent kind {name!r}; known: {', '.join(known) or '(none)'}"
                    + (f"; did you mean {guess!r}?" if guess else ""),
                    str(name),
                )
            ]
        )
    kind = registry.agent(name)
    model = kind.Settings
    entry = _entry(raw, model)
    try:
        spec: Any = strict_validate(model, entry)
    except ValidationError as err:
        problems = problems_from_validation(err, file, where, data=entry, model=model)
        raise ProblemsError([_foreign_field(p, name, entry, registry) for p in problems]) from None
    problems = number_problems(entry, file, where, MAX_MAGNITUDE)
    if problems:
        raise ProblemsError(problems)
    hierarchy, hierarchy_file = None, None
    if kind.uses_hierarchy:
        hierarchy, hierarchy_file = _agent_hierarchy(spec, index, file, registry, domain)
        if isinstance(kind, ChecksSettings):
            try:
                spec = kind.check_settings(spec, hierarchy)
            except ValueError as err:
                path, _, message = str(err).partition(": ")
                raise ProblemsError(
                    [Problem(file, json_path([*where, *path.split(".")]), message)]
                ) from None
    return ResolvedAgent(spec, kind, hierarchy, hierarchy_file)


def _foreign_field(problem: Problem, kind: str, entry: Any, registry: Any) -> Problem:
    """An unknown field that other kinds have says so: "'hierarchy' is a field of the kinds
    palm, rmaxq, not of kind qlearning"."""
    if not problem.message.startswith("unknown field") or not isinstance(entry, dict):
        return problem
    key = problem.path.rpartition(".")[2]
    if key not in entry:
        return problem
    owners = [
        other
        for other in sorted(registry.agents)
        if other != kind and key in registry.agent(other).Settings.model_fields
    ]
    if not owners:
        return problem
    which = f"kind {owners[0]}" if len(owners) == 1 else f"the kinds {', '.join(owners)}"
    own = ", ".join(registry.agent(kind).Settings.model_fields)
    message = f"{key!r} is a field of {which}, not of kind {kind} (its fields: {own})"
    return Problem(problem.file, problem.path, message, problem.text)


def step_cap_problems(
    agents: list[ResolvedAgent], file: str, domain: Any, options: BaseModel, spec: ExperimentSpec
) -> list[Problem]:
    """Each agent's ``step_cap`` that its domain refuses (:class:`ChecksStepCap`), on the
    experiment's tasks and on its pretraining tasks."""
    labels = [a.label for a in spec.agents]
    problems = []
    for agent in agents:
        cap = agent.spec.step_cap
        if cap is None:  # the task's own cap
            continue
        where = json_path(["agents", labels.index(agent.spec.label), "step_cap"])
        places = [("", domain, options)]
        if agent.pretrain is not None:
            pre = agent.pretrain
            places.append((" on its pretraining tasks", pre.domain, pre.options))
        for on, place, opts in places:
            why = place.step_cap_problem(opts, cap) if isinstance(place, ChecksStepCap) else None
            if why:
                message = f"agent {agent.spec.label!r}{on}: {why}"
                problems.append(Problem(file, where, message, str(cap)))
    return problems


def _capability_problems(
    agents: list[ResolvedAgent],
    data: Any,
    file: str,
    domain: Any,
    options: BaseModel,
    spec: ExperimentSpec,
) -> list[Problem]:
    """Given models need exact transitions: refused, by name, on a simulator-only task
    (:class:`~palm_framework.protocols.HasTransitions`), judged on trial 0's task."""
    wanting = [a.spec for a in agents if isinstance(a.spec, ModelAgentSpec) and a.spec.given_models]
    if not wanting:
        return []
    import numpy as np

    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, 0]))
    try:
        task = domain.sample_task(options, rng)
    except Exception:  # the run will say what is wrong with the task
        return []
    if isinstance(task, HasTransitions):
        return []
    labels = [a.label for a in spec.agents]
    return [
        Problem(
            file,
            json_path(["agents", labels.index(wants.label), "given_models"]),
            f"a given model is computed from the task's exact transitions, and the "
            f"{spec.domain} task has none (it lacks the HasTransitions capability: "
            "transitions(state, action)); learn these subtasks' models instead",
            ", ".join(wants.given_models),
        )
        for wants in wanting
    ]


def _agent_hierarchy(
    agent: HierarchyAgentSpec, index: int, file: str, registry: Any, domain: str
) -> tuple[Hierarchy, Path]:
    """The agent's checked hierarchy (its overrides applied) and the file it came from."""
    where = ["agents", index]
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
    problems: list[Problem] = []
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


def _resolve_transfers(
    agent: ResolvedAgent, index: int, file: str, registry: Any, spec: ExperimentSpec
) -> None:
    """Check the agent's given, loaded and pretrained models against its hierarchy."""
    where: list[object] = ["agents", index]
    hierarchy, own = agent.hierarchy, agent.spec
    assert hierarchy is not None and isinstance(own, ModelAgentSpec)  # keeps_models: checked
    problems: list[Problem] = []
    for j, name in enumerate(own.given_models):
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
    load = own.load_models
    if load is not None:
        try:
            agent.loaded, agent.load_notes = load_model_records(
                load, hierarchy, file, json_path([*where, "load_models"]), Path(file).parent
            )
            loadable(agent.loaded, hierarchy, registry, file, json_path([*where, "load_models"]))
        except ProblemsError as err:
            problems.extend(err.problems)
    if own.pretrain is not None:
        try:
            agent.pretrain = _resolve_pretrain(agent, where, file, registry, spec)
        except ProblemsError as err:
            problems.extend(err.problems)
    if problems:
        raise ProblemsError(problems)


def loadable(
    records: list[ModelRecord], hierarchy: Hierarchy, registry: Any, file: str, where: str
) -> None:
    """ProblemsError naming each learner that would load one of ``records`` without the
    :class:`~palm_framework.protocols.ExportsCounts` capability."""
    problems = []
    for name in sorted({r.subtask for r in records}):
        learner = hierarchy.subtasks[name].learner.name
        if not issubclass(registry.learner(learner), ExportsCounts):
            problems.append(
                Problem(
                    file,
                    where,
                    f"subtask {name!r}'s learner {learner!r} cannot load saved models: it lacks "
                    "the ExportsCounts capability (export_counts and load_counts)",
                    name,
                )
            )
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


def attach_models(
    experiment: Experiment, load: LoadModels, file: str, where: str, registry: Any = None
) -> None:
    """Make every agent of ``experiment`` start from the saved models ``load`` names (with
    ``registry``, refusing learners that cannot load counts)."""
    problems: list[Problem] = []
    for agent in experiment.agents:
        if not agent.kind.keeps_models or agent.hierarchy is None:
            continue  # a kind without subtask models has none to start from
        try:
            agent.loaded, agent.load_notes = load_model_records(
                load, agent.hierarchy, file, where, Path.cwd()
            )
            if registry is not None:
                loadable(agent.loaded, agent.hierarchy, registry, file, where)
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
    own = agent.spec
    assert isinstance(own, ModelAgentSpec) and own.pretrain is not None
    assert agent.hierarchy is not None and agent.hierarchy_file is not None
    pre = own.pretrain
    here = [*where, "pretrain"]
    domain_name = pre.domain or spec.domain
    if pre.hierarchy is None:
        hierarchy, hierarchy_file = agent.hierarchy, agent.hierarchy_file
    else:
        plain = HierarchyAgentSpec(label=agent.spec.label, hierarchy=pre.hierarchy)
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
        options = strict_validate(domain.Options, raw)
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


def _has_overrides(agent: HierarchyAgentSpec) -> bool:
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
    found = data.get("subtasks")
    subtasks: dict[str, Any] = found if isinstance(found, dict) else {}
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
