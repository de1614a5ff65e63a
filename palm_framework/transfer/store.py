"""Model files: one learned subtask model as versioned JSON, written after a run, read back.

Format ``palm-model/1`` (one file per lifted-subtask model, ``<label>.model.json``)::

    {"format": "palm-model/1",
     "hierarchy": "taxi-expert", "domain": "taxi",
     "subtask": "navigate", "args": ["R"], "label": "navigate(R)",
     "signature": {...},             # see palm_framework.transfer.signature
     "learner": {"name": "rmax", "settings": {"m": 5, ...}},
     "states": [{"key": [0, 3], "ending": "running", "children": [["north", []], ...]}, ...],
     "counts": {"format": "rmax-counts/1", "m": 5, "vmax": 10.0,
                "pairs": [{"state": [0, 3], "action": ["north", []], "n": 5,
                           "outcomes": [{"next": [0, 4], "k": 1, "count": 5,
                                         "reward_sum": 0.0}]}, ...]}}

States and children are written as their keys (JSON lists for tuples), never as the ids an
agent interned them to, so a file loads into any agent: the keys are interned afresh.  A
child key is ``[task, [argument values]]``; ``"$p"`` stands for a parameter the model is
shared across.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, Field, ValidationError

from palm_framework.abstract_space import Ending
from palm_framework.errors import Problem, ProblemsError, problems_from_validation, shown_text
from palm_framework.hierarchy.grounding import model_label
from palm_framework.hierarchy.loader import MAX_MAGNITUDE, Hierarchy, number_problems, read_json
from palm_framework.protocols import (
    ExportsCounts,
    HasSubtaskModels,
    RecordsChoices,
    TakesPreferences,
)
from palm_framework.transfer.keys import key_from_json, key_to_json
from palm_framework.transfer.signature import differences, subtask_signature
from palm_framework.util.strict import StrictModel

if TYPE_CHECKING:
    from palm_framework.agent.palm import SubtaskModel

FORMAT = "palm-model/1"
SUFFIX = ".model.json"
EndingName = Literal["running", "goal", "failure"]
_ENDINGS: dict[EndingName, Ending] = {
    "running": Ending.RUNNING,
    "goal": Ending.GOAL,
    "failure": Ending.FAILURE,
}
_ENDING_NAMES: dict[Ending, EndingName] = {e: name for name, e in _ENDINGS.items()}


class OutcomeEntry(StrictModel):
    next: Any
    k: int = Field(ge=1)
    count: int = Field(ge=1)
    reward_sum: float


class PairEntry(StrictModel):
    state: Any
    action: Any
    n: int = Field(ge=1)
    outcomes: list[OutcomeEntry] = Field(min_length=1)


class Counts(StrictModel):
    format: str
    m: int = Field(ge=1)
    vmax: float
    pairs: list[PairEntry]


class StateEntry(StrictModel):
    key: Any
    ending: EndingName
    children: list[Any] = Field(default_factory=list)
    #: the child the saving agent's planner last chose here (absent if none or unknown)
    choice: Any = None


class LearnerEntry(StrictModel):
    name: str
    settings: dict[str, Any] = Field(default_factory=dict)


class ModelFile(StrictModel):
    """The shape of a ``palm-model/1`` file."""

    format: Literal["palm-model/1"]
    hierarchy: str
    domain: str
    subtask: str
    args: list[Any]
    label: str
    signature: dict[str, Any]
    learner: LearnerEntry
    states: list[StateEntry]
    counts: Counts


@dataclass
class ModelRecord:
    """A model file's content and where it came from (for messages)."""

    data: ModelFile
    source: str

    @property
    def subtask(self) -> str:
        return self.data.subtask

    @property
    def key(self) -> tuple[str, tuple[Any, ...]]:
        return (self.data.subtask, tuple(key_from_json(a) for a in self.data.args))


# --------------------------------------------------------------------------- writing


def export_model(
    agent: HasSubtaskModels, model: SubtaskModel, choices: bool = True
) -> ModelFile | None:
    """The file content of one of ``agent``'s models; None if its learner cannot export
    (a given model is not learned, so it is not saved).

    With ``choices`` each state also records the child the planner last chose there, if the
    planner can say (``choices``, as value iteration can).
    """
    learner, planner = model.learner, model.planner
    if not isinstance(learner, ExportsCounts):
        return None
    name, args = model.key
    space = model.space
    counts = learner.export_counts()
    chosen: dict[int, int] = {}
    if choices and isinstance(planner, RecordsChoices):
        chosen = dict(planner.choices(learner.model))
    states = []
    for sid, key in enumerate(space.state_keys):
        choice = chosen.get(sid)
        states.append(
            StateEntry(
                key=key_to_json(key),
                ending=_ENDING_NAMES[space.endings[sid]],
                children=[key_to_json(space.action_keys[a]) for a in space.applicable[sid]],
                choice=None if choice is None else key_to_json(space.action_keys[choice]),
            )
        )
    pairs = [
        PairEntry(
            state=key_to_json(space.state_keys[p["state"]]),
            action=key_to_json(space.action_keys[p["action"]]),
            n=p["n"],
            outcomes=[
                OutcomeEntry(
                    next=key_to_json(space.state_keys[o["next"]]),
                    k=o["k"],
                    count=o["count"],
                    reward_sum=o["reward_sum"],
                )
                for o in p["outcomes"]
            ],
        )
        for p in counts["pairs"]
    ]
    hierarchy = agent.hierarchy
    settings = hierarchy.subtasks[name].learner.settings  # what the learner was built with
    return ModelFile(
        format=FORMAT,
        hierarchy=hierarchy.name,
        domain=hierarchy.domain_name,
        subtask=name,
        args=[key_to_json(a) for a in args],
        label=model_label(model.key),
        signature=subtask_signature(hierarchy, name),
        learner=LearnerEntry(
            name=hierarchy.subtasks[name].learner.name,
            settings=settings.model_dump(mode="json") if isinstance(settings, BaseModel) else {},
        ),
        states=states,
        counts=Counts(format=counts["format"], m=counts["m"], vmax=counts["vmax"], pairs=pairs),
    )


def save_models(agent: HasSubtaskModels, folder: Path) -> list[Path]:
    """Write every learned model of ``agent`` to ``folder``; return the files written."""
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for model in agent.models.values():
        content = export_model(agent, model)
        if content is None:
            continue
        path = folder / f"{content.label}{SUFFIX}"
        if path.resolve().parent != folder.resolve():  # a label is never a path
            raise ValueError(f"the model file {path} would be outside {folder}")
        path.write_text(dump_model(content), encoding="utf-8")
        written.append(path)
    return written


def dump_model(content: ModelFile) -> str:
    """The file's text: one line per state and per counted pair, so it diffs well."""
    data = content.model_dump(mode="json")
    counts = data.pop("counts")
    states = data.pop("states")
    pairs = counts.pop("pairs")
    head = json.dumps(data, indent=1)[:-2]
    parts = [
        head + ",",
        ' "states": [',
        ",\n".join("  " + json.dumps(_without_empty_choice(s)) for s in states),
        " ],",
        ' "counts": ' + json.dumps(counts)[:-1] + ', "pairs": [',
        ",\n".join("  " + json.dumps(p) for p in pairs),
        " ]}",
        "}",
    ]
    return "\n".join(parts) + "\n"


def _without_empty_choice(state: dict[str, Any]) -> dict[str, Any]:
    """A state's line: ``choice`` only where there is one (so such lines read as before)."""
    return {k: v for k, v in state.items() if k != "choice" or v is not None}


# --------------------------------------------------------------------------- reading


def read_model_file(path: Path) -> ModelRecord:
    """One model file, its shape checked; bad files raise ProblemsError with JSON paths."""
    data = read_json(path)
    if isinstance(data, dict) and data.get("format") not in (FORMAT, None):
        raise ProblemsError(
            [
                Problem(
                    str(path),
                    "format",
                    f"unsupported model format {data.get('format')!r}; this version reads "
                    f"{FORMAT!r}",
                )
            ]
        )
    try:
        content = ModelFile.model_validate(data)
    except ValidationError as err:
        raise ProblemsError(
            problems_from_validation(err, str(path), data=data, model=ModelFile)
        ) from None
    problems = _content_problems(content, path, data)
    if problems:
        raise ProblemsError(problems)
    return ModelRecord(content, str(path))


def _content_problems(content: ModelFile, path: Path, data: Any) -> list[Problem]:
    """A model file's content against its own name and counts (issue 13): a model saved
    under another model's name would replace that model silently when loaded."""
    file = str(path)
    problems = number_problems(data.get("counts"), file, ["counts"], MAX_MAGNITUDE)
    keys: list[tuple[str, Any]] = [(f"args[{i}]", a) for i, a in enumerate(content.args)]
    for i, state in enumerate(content.states):
        keys += [(f"states[{i}].key", state.key), (f"states[{i}].choice", state.choice)]
        keys += [(f"states[{i}].children[{j}]", c) for j, c in enumerate(state.children)]
    for i, pair in enumerate(content.counts.pairs):
        keys += [
            (f"counts.pairs[{i}].state", pair.state),
            (f"counts.pairs[{i}].action", pair.action),
        ]
        keys += [
            (f"counts.pairs[{i}].outcomes[{j}].next", o.next) for j, o in enumerate(pair.outcomes)
        ]
    children = [
        (f"states[{i}].children[{j}]", c)
        for i, st in enumerate(content.states)
        for j, c in enumerate(st.children)
    ]
    children += [
        (f"states[{i}].choice", st.choice)
        for i, st in enumerate(content.states)
        if st.choice is not None
    ]
    children += [
        (f"counts.pairs[{i}].action", p.action) for i, p in enumerate(content.counts.pairs)
    ]
    for where, value in children:
        if not (
            isinstance(value, list)
            and len(value) == 2
            and isinstance(value[0], str)
            and isinstance(value[1], list)
        ):
            problems.append(
                Problem(file, where, "a child is [task name, [argument values]]", shown_text(value))
            )
            return problems
    for where, value in keys:
        if not _is_key(value):
            problems.append(
                Problem(
                    file,
                    where,
                    "a key holds only numbers, strings, true, false, null and lists of them",
                    shown_text(value),
                )
            )
            break  # one is enough: the file was not written by palm
    if problems:
        return problems
    label = model_label((content.subtask, tuple(key_from_json(a) for a in content.args)))
    if content.label != label:
        problems.append(
            Problem(
                file,
                "label",
                f"the label {content.label!r} is not that of its subtask and args, {label!r}",
            )
        )
    if path.name != f"{content.label}{SUFFIX}":
        problems.append(
            Problem(
                file,
                "label",
                f"the file name says {path.name[: -len(SUFFIX)]!r} but it holds the model of "
                f"{content.label!r}; rename it {content.label}{SUFFIX}",
            )
        )
    for i, pair in enumerate(content.counts.pairs):
        total = sum(o.count for o in pair.outcomes)
        if pair.n != total:
            problems.append(
                Problem(
                    file, f"counts.pairs[{i}].n", f"n = {pair.n}, but its outcomes count {total}"
                )
            )
    return problems


def _is_key(value: Any) -> bool:
    """Whether ``value`` is JSON a key can be read from (no objects anywhere in it)."""
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, list):
            stack.extend(item)
        elif not (item is None or isinstance(item, bool | int | float | str)):
            return False
    return True


def read_model_folder(
    folder: Path, subtasks: list[str] | None, file: str, where: str
) -> list[ModelRecord]:
    """Every model file in ``folder`` (only those of ``subtasks`` when given).

    ``file`` and ``where`` say who named the folder, for the messages.
    """
    if not folder.is_dir():
        raise ProblemsError([Problem(file, where, "no such folder of model files", str(folder))])
    paths = sorted(folder.glob(f"*{SUFFIX}"))
    if not paths:
        inner = sorted({p.parent for p in folder.glob(f"**/*{SUFFIX}")})
        hint = "; model files are in: " + ", ".join(str(p) for p in inner[:6]) if inner else ""
        raise ProblemsError(
            [Problem(file, where, f"no *{SUFFIX} files in this folder{hint}", str(folder))]
        )
    problems: list[Problem] = []
    records = []
    for path in paths:
        try:
            records.append(read_model_file(path))
        except ProblemsError as err:
            problems.extend(err.problems)
    seen: dict[Any, str] = {}
    for record in records:
        other = seen.setdefault(record.key, record.source)
        if other != record.source:
            problems.append(
                Problem(
                    record.source,
                    "label",
                    f"a second file of the model {record.data.label}"
                    f" (the first is {other}); only one can load",
                )
            )
    if problems:
        raise ProblemsError(problems)
    if subtasks is not None:
        found = {r.subtask for r in records}
        missing = [s for s in subtasks if s not in found]
        if missing:
            raise ProblemsError(
                [
                    Problem(
                        file,
                        where,
                        f"no model of {', '.join(missing)} in {folder}; it holds models of "
                        f"{', '.join(sorted(found))}",
                    )
                ]
            )
        records = [r for r in records if r.subtask in subtasks]
    return records


def check_records(
    records: list[ModelRecord], hierarchy: Hierarchy, named: bool
) -> tuple[list[ModelRecord], list[Problem]]:
    """The records that fit ``hierarchy``, and a problem for each that does not.

    A model of a subtask the hierarchy no longer has is a problem only when it was asked for
    by name (``named``); otherwise it is left out, like a removed child's transitions.
    """
    fit, problems = [], []
    for record in records:
        name = record.subtask
        if name not in hierarchy.subtasks and record.data.domain != hierarchy.domain_name:
            # not a removed subtask's model but another domain's: say so (issue 13)
            problems.append(
                Problem(
                    record.source,
                    "domain",
                    f"a model of domain {record.data.domain!r} (subtask {name!r}); "
                    f"{hierarchy.source} is for {hierarchy.domain_name!r} and has no such subtask",
                )
            )
            continue
        if name not in hierarchy.subtasks:
            if named:
                problems.append(
                    Problem(
                        record.source,
                        "subtask",
                        f"{hierarchy.source} has no subtask {name!r}",
                        name,
                    )
                )
            continue
        diffs = differences(record.data.signature, subtask_signature(hierarchy, name))
        spec = hierarchy.subtasks[name]
        own = [p for p, _ in spec.params if p not in spec.share_model_across]
        if len(record.data.args) != len(own):
            diffs.append(f"{len(record.data.args)} model argument(s) saved, {len(own)} expected")
        if diffs:
            problems.append(
                Problem(
                    record.source,
                    "signature",
                    f"the saved model of {record.data.label} does not fit subtask {name!r} of "
                    f"{hierarchy.source}: " + "; ".join(diffs),
                )
            )
        else:
            fit.append(record)
    return fit, problems


def task_problems(records: list[ModelRecord], hierarchy: Hierarchy, task: Any) -> list[Problem]:
    """A problem per record whose arguments name objects ``task`` does not have (a model of
    ``navigate(Q)`` where no depot is ``Q``)."""
    problems = []
    for record in records:
        spec = hierarchy.subtasks.get(record.subtask)
        if spec is None:
            continue
        own = [(p, t) for p, t in spec.params if p not in spec.share_model_across]
        for (_, kind), value in zip(own, record.key[1], strict=False):
            static = task.static_objects.get(kind)
            objects = tuple(static) if static is not None else task.layout.objects.get(kind)
            if objects is not None and value not in objects:
                problems.append(
                    Problem(
                        record.source,
                        "args",
                        f"{record.data.label}: {value!r} is not a {kind} of this task (its "
                        f"{kind} objects: {', '.join(map(str, objects)) or 'none'})",
                    )
                )
    return problems


# --------------------------------------------------------------------------- installing


@dataclass(frozen=True)
class Installed:
    """What loading one model kept and what it discarded."""

    label: str
    pairs: int
    dropped_pairs: int
    dropped_children: tuple[str, ...]


def install(agent: HasSubtaskModels, record: ModelRecord) -> Installed:
    """Put ``record``'s model into ``agent`` (replacing any model of the same key).

    Transitions through a child the subtask no longer has are discarded, and that child is
    removed from every state's applicable children; everything else loads as saved.
    """
    data = record.data
    spec = agent.hierarchy.subtasks[data.subtask]
    children = {c.task for c in spec.children}
    model = agent.make_model(spec, record.key, data.label)
    learned = model.learner.model
    if not isinstance(model.learner, ExportsCounts):
        raise ProblemsError(
            [
                Problem(
                    record.source,
                    "learner",
                    f"learner {data.learner.name!r} cannot load models: it lacks the "
                    "ExportsCounts capability (export_counts and load_counts)",
                )
            ]
        )
    load = model.learner.load_counts
    space = model.space
    dropped: set[str] = set()

    def kept(child: Any) -> bool:
        task = child[0] if isinstance(child, list) and child else None
        if task in children:
            return True
        dropped.add(str(task))
        return False

    ids: dict[Any, int] = {}
    hints: dict[int, int] = {}
    for entry in data.states:
        key = key_from_json(entry.key)
        actions = [space.action_id(key_from_json(c)) for c in entry.children if kept(c)]
        ids[key] = space.observe(key, _ENDINGS[entry.ending], actions)
        if entry.choice is not None and entry.choice in entry.children and kept(entry.choice):
            hints[ids[key]] = space.action_id(key_from_json(entry.choice))
    pairs = []
    for pair in data.counts.pairs:
        if not kept(pair.action):
            continue
        try:
            pairs.append(
                {
                    "state": ids[key_from_json(pair.state)],
                    "action": space.action_id(key_from_json(pair.action)),
                    "n": pair.n,
                    "outcomes": [
                        {
                            "next": ids[key_from_json(o.next)],
                            "k": o.k,
                            "count": o.count,
                            "reward_sum": o.reward_sum,
                        }
                        for o in pair.outcomes
                    ],
                }
            )
        except KeyError as err:
            raise ProblemsError(
                [
                    Problem(
                        record.source,
                        "counts.pairs",
                        f"a pair names the state {err.args[0]!r}, which is not in 'states'",
                    )
                ]
            ) from None
    counts = data.counts
    try:
        load({"format": counts.format, "m": counts.m, "vmax": counts.vmax, "pairs": pairs})
    except ValueError as err:
        raise ProblemsError([Problem(record.source, "counts", str(err))]) from None
    if isinstance(model.planner, TakesPreferences) and hints:
        model.planner.prefer(learned, hints)
    agent.models[record.key] = model
    return Installed(
        data.label, len(pairs), len(data.counts.pairs) - len(pairs), tuple(sorted(dropped))
    )
