"""Demonstrations: episodes in object-attribute form, one a line of a versioned JSON Lines file.

Phase 1 learns a hierarchy from episodes that may come from the exact optimum, from a
trained agent or from someone else's recorder, so they live in a file with a format of
their own (docs/demonstrations.md), independent of the code that made them.  Line 1 is a
header (format, version, domain, the domain options, where the episodes came from); every
further line is one episode: its state layout, the task's static objects, the states, the
actions between them, their rewards and whether it reached the goal.

State values are JSON scalars (strings, integers, floats, booleans, null) and tuples of
them; a tuple is written as a list, and since a list is never a state value (states are
hashed) every list read back is a tuple again, so states round-trip exactly.  Reading checks
everything Phase 1 relies on and reports each problem with the file and the line
(``line 4: actions[3]``), never by echoing a whole line.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from palm_framework.errors import (
    Problem,
    ProblemsError,
    describe_json,
    json_path,
    problems_from_validation,
    shown_text,
)
from palm_framework.hierarchy.loader import _excerpt
from palm_framework.protocols import Domain
from palm_framework.state import Action, State, StateLayout

FORMAT = "palm-demonstrations"
VERSION = 1
#: Reading stops reporting after this many problems (the first ones are what to fix).
MAX_PROBLEMS = 10
#: How much of a malformed line a problem shows, at most.
EXCERPT = 40

_EPISODE_FIELDS = ("task_seed", "layout", "static_objects", "states", "actions", "rewards")
_REQUIRED = ("layout", "static_objects", "states", "actions", "rewards", "success")
_ALLOWED = (*_EPISODE_FIELDS, "success")


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One episode: states[0..n], actions[0..n-1], rewards[0..n-1].

    ``rewards[i]`` and ``states[i + 1]`` are what ``actions[i]`` led to.  ``task_seed``
    says how its task was sampled (``domain.sample_task(options,
    np.random.default_rng(task_seed))``), None when unknown.
    """

    domain: str
    layout: StateLayout
    static_objects: dict[str, dict[str, dict[str, Any]]]
    states: tuple[State, ...]
    actions: tuple[Action, ...]
    rewards: tuple[float, ...]
    success: bool
    task_seed: int | None = None

    def __post_init__(self) -> None:
        if len(self.states) != len(self.actions) + 1 or len(self.rewards) != len(self.actions):
            raise ValueError(
                f"a demonstration has one state more than actions and one reward per action; "
                f"got {len(self.states)} states, {len(self.actions)} actions, "
                f"{len(self.rewards)} rewards"
            )

    @property
    def steps(self) -> int:
        """The number of primitive actions."""
        return len(self.actions)

    def transitions(self) -> Iterator[tuple[State, Action, float, State]]:
        """Every step as ``(state, action, reward, next state)``."""
        for i, action in enumerate(self.actions):
            yield self.states[i], action, self.rewards[i], self.states[i + 1]

    def _key(self) -> tuple[Any, ...]:
        return (
            self.domain,
            self.layout.objects,
            self.layout.attributes,
            self.static_objects,
            tuple(s.values for s in self.states),
            self.actions,
            self.rewards,
            self.success,
            self.task_seed,
        )

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Demonstration) and self._key() == other._key()

    # Unhashable, as equal demonstrations need not be the same object (mypy wants a method).
    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class DemonstrationSet:
    """The episodes of one file and its header."""

    file: str
    domain: str
    #: format, version, domain, options (the domain options used), source, episodes, ...
    header: dict[str, Any]
    demonstrations: tuple[Demonstration, ...]

    def successful(self) -> tuple[Demonstration, ...]:
        """The episodes that reached the goal (the ones Phase 1 learns from)."""
        return tuple(d for d in self.demonstrations if d.success)


# --------------------------------------------------------------------------- writing


def write_demonstrations(
    path: str | Path, demos: Sequence[Demonstration], header: Mapping[str, Any]
) -> None:
    """Write ``demos`` under ``header`` to ``path``, atomically.

    The whole text is encoded first (a value without a JSON form raises ValueError before
    anything touches the disk), then written to a temporary file beside ``path`` and
    renamed over it, so a failure leaves nothing new at ``path``.  The header gets
    ``format``, ``version``, ``domain`` (from the demonstrations when not given) and
    ``episodes`` (the count, which lets a reader notice lost lines).
    """
    path = Path(path)
    domain = header.get("domain", demos[0].domain if demos else None)
    others = sorted({d.domain for d in demos} - {domain})
    if not isinstance(domain, str) or others:
        raise ValueError(f"demonstrations of domain {domain!r} and of {', '.join(others)}")
    head = {"format": FORMAT, "version": VERSION, "domain": domain}
    head.update((k, v) for k, v in header.items() if k not in head)
    head["episodes"] = len(demos)
    lines = [_dumps(head, "the header")]
    lines += [_dumps(episode_json(d), f"demonstration {i}") for i, d in enumerate(demos)]
    write_atomically(path, "".join(line + "\n" for line in lines))


def write_atomically(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` through a temporary file beside it; ProblemsError on
    an OS failure, with nothing left behind."""
    temp: str | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, temp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".partial")
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
        os.replace(temp, path)
        temp = None
    except OSError as err:
        reason = err.strerror or str(err)
        raise ProblemsError([Problem(str(path), "", f"cannot write the file: {reason}")]) from None
    finally:
        if temp is not None:
            Path(temp).unlink(missing_ok=True)


def episode_json(demo: Demonstration) -> dict[str, Any]:
    """One episode line's object."""
    layout = demo.layout
    return {
        "task_seed": demo.task_seed,
        "layout": {
            "objects": {c: list(o) for c, o in layout.objects.items()},
            "attributes": {c: list(a) for c, a in layout.attributes.items()},
        },
        "static_objects": {
            c: {o: {a: encode_value(v) for a, v in attrs.items()} for o, attrs in objs.items()}
            for c, objs in demo.static_objects.items()
        },
        "states": [[encode_value(v) for v in s.values] for s in demo.states],
        "actions": [[a.name, [encode_value(x) for x in a.args]] for a in demo.actions],
        "rewards": [float(r) for r in demo.rewards],
        "success": bool(demo.success),
    }


def encode_value(value: Any) -> Any:
    """A state or static value as JSON: scalars as they are, tuples as lists."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"the value {value!r} has no JSON form")
        return value
    if isinstance(value, np.generic):
        return encode_value(value.item())
    if isinstance(value, tuple):
        return [encode_value(v) for v in value]
    raise ValueError(f"a value of type {type(value).__name__} ({value!r:.40}) has no JSON form")


def _dumps(obj: Any, what: str) -> str:
    try:
        return json.dumps(obj, ensure_ascii=False, allow_nan=False, separators=(",", ":"))
    except (TypeError, ValueError) as err:
        raise ValueError(f"{what} cannot be written as JSON: {err}") from None


# --------------------------------------------------------------------------- reading


class _Bad(Exception):
    """One problem with one line: where in it (JSON path parts), what, and the value."""

    def __init__(self, where: Sequence[object], message: str, value: Any = None) -> None:
        super().__init__(message)
        self.where, self.message, self.value = list(where), message, value


def read_demonstrations(
    path: str | Path, domain: Domain | None = None, *, registry: Any = None
) -> DemonstrationSet:
    """Read and check a demonstrations file; ProblemsError naming the file and line else.

    With ``domain``, the episodes must be of that domain and use only the classes,
    attributes, primitives and parameters it declares.  Without it but with a plugin
    ``registry``, the domain the header names is looked up and checked against the same way.
    """
    file = str(path)
    lines = _lines(Path(path), file)
    problems: list[Problem] = []

    def bad(number: int, err: _Bad) -> None:
        where = f"line {number}"
        if err.where:
            where += f": {json_path(err.where)}"
        problems.append(Problem(file, where, err.message, shown_text(err.value)))

    number, first, complete = lines[0]
    header = _parse(first, number, complete, file)
    try:
        header = _header(header, domain)
        if domain is None and registry is not None:
            domain = _registered(registry, header["domain"])
    except _Bad as err:
        bad(number, err)
        raise ProblemsError(problems) from None
    name = header["domain"]
    if domain is not None:
        problems += _options_problems(header["options"], domain, file)
    layouts: dict[str, StateLayout] = {}
    demos: list[Demonstration] = []
    for number, text, complete in lines[1:]:
        if len(problems) >= MAX_PROBLEMS:
            problems.append(Problem(file, "", f"more problems not shown (first {MAX_PROBLEMS})"))
            break
        try:
            demos.append(_episode(_parse(text, number, complete, file), name, domain, layouts))
        except _Bad as err:
            bad(number, err)
        except ProblemsError as err:
            problems.extend(err.problems)
    if problems:
        raise ProblemsError(problems)
    told = header.get("episodes")
    if told is not None and told != len(demos):
        problems.append(
            Problem(
                file,
                "line 1: episodes",
                f"the header says {told} episode(s), the file holds {len(demos)}: lines are "
                "missing or were added",
            )
        )
    elif not demos:
        problems.append(Problem(file, "", "no episodes: the file holds only its header line"))
    elif not any(d.success for d in demos):
        problems.append(
            Problem(
                file,
                "",
                f"only failed episodes ({len(demos)}): a demonstration to learn from must "
                "reach the goal",
            )
        )
    if problems:
        raise ProblemsError(problems)
    return DemonstrationSet(file, name, header, tuple(demos))


def _lines(path: Path, file: str) -> list[tuple[int, str, bool]]:
    """The file's non-blank lines: (line number, text, whether a newline ended it)."""
    try:
        raw = path.read_bytes()
    except OSError as err:
        reason = err.strerror or str(err)
        raise ProblemsError([Problem(file, "", f"cannot read the file: {reason}")]) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw[: err.start].count(b"\n") + 1
        column = err.start - (raw.rfind(b"\n", 0, err.start) + 1) + 1
        raise ProblemsError(
            [
                Problem(
                    file,
                    f"line {line}",
                    f"not UTF-8 text: byte 0x{raw[err.start]:02x} at column {column} "
                    "(a demonstrations file is UTF-8 JSON Lines)",
                )
            ]
        ) from None
    text = text.removeprefix("\ufeff")
    parts = text.split("\n")
    out = [(i + 1, line, i < len(parts) - 1) for i, line in enumerate(parts) if line.strip()]
    if not out:
        raise ProblemsError(
            [Problem(file, "", f"the file is empty; line 1 should be a {FORMAT} header")]
        )
    return out


def _parse(text: str, number: int, complete: bool, file: str) -> Any:
    """One line's JSON value; a repeated key in an object is an error (data would be lost)."""
    repeated: list[str] = []

    def pairs_hook(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        obj = dict(pairs)
        if len(obj) < len(pairs):
            keys = [k for k, _ in pairs]
            repeated.extend(k for k in obj if keys.count(k) > 1)
        return obj

    try:
        value = json.loads(text, object_pairs_hook=pairs_hook, parse_constant=_no_constant)
    except json.JSONDecodeError as err:
        if not complete:
            message = (
                "truncated: the file ends inside this line (no newline and incomplete JSON, "
                f"{err.msg.lower()} at column {err.colno})"
            )
            raise ProblemsError([Problem(file, f"line {number}", message)]) from None
        shown, column = _excerpt(text, err.colno - 1, EXCERPT)
        raise ProblemsError(
            [
                Problem(
                    file,
                    f"line {number}, column {err.colno}",
                    f"malformed JSON: {err.msg}",
                    shown,
                    column,
                )
            ]
        ) from None
    except (RecursionError, ValueError) as err:
        reason = "nested too deeply" if isinstance(err, RecursionError) else str(err)
        raise ProblemsError(
            [Problem(file, f"line {number}", f"malformed JSON: {reason}")]
        ) from None
    if repeated:
        raise ProblemsError(
            [
                Problem(
                    file,
                    f"line {number}",
                    f"the key {key!r} appears more than once in an object; JSON would keep "
                    "only the last",
                )
                for key in dict.fromkeys(repeated)
            ]
        )
    return value


def _options_problems(options: dict[str, Any], domain: Domain, file: str) -> list[Problem]:
    """The header's domain options must be the domain's (its tasks can be drawn again)."""
    try:
        domain.Options.model_validate(options)
    except ValidationError as err:
        return problems_from_validation(
            err, file, ["line 1: options"], data=options, model=domain.Options
        )
    return []


def _registered(registry: Any, name: str) -> Domain:
    try:
        return registry.domain(name)()
    except LookupError as err:
        raise _Bad(["domain"], str(err).strip("'\""), name) from None


def is_demonstrations_file(path: str | Path) -> bool:
    """Whether ``path`` looks like a demonstrations file: named ``*.jsonl``, or its first
    line a header of this format (so ``palm validate`` knows how to read it)."""
    path = Path(path)
    if path.suffix == ".jsonl":
        return True
    try:
        with path.open("rb") as handle:
            first = handle.readline(1 << 16)
        head = json.loads(first.decode("utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(head, dict) and head.get("format") == FORMAT


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def _header(value: Any, domain: Domain | None) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _Bad([], f"not a {FORMAT} file: line 1 is {describe_json(value)}, not a header")
    if "format" not in value:
        raise _Bad([], f"not a {FORMAT} file: the header (line 1) has no 'format'")
    if value["format"] != FORMAT:
        shown = shown_text(value["format"])
        raise _Bad(["format"], f"not a {FORMAT} file: its format is {shown}")
    version = value.get("version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise _Bad(["version"], "expected the format's version, an integer", version)
    if version != VERSION:
        raise _Bad(
            ["version"], f"version {version} is not supported; this palm reads version {VERSION}"
        )
    name = value.get("domain")
    if not isinstance(name, str):
        raise _Bad(["domain"], f"expected the domain's name, got {describe_json(name)}", name)
    if domain is not None and name != domain.name:
        raise _Bad(
            ["domain"],
            f"demonstrations of domain {name!r}, but domain {domain.name!r} was asked for",
        )
    for key, kind in (("options", dict), ("source", dict)):
        if key in value and not isinstance(value[key], kind):
            raise _Bad([key], f"expected an object, got {describe_json(value[key])}", value[key])
    told = value.get("episodes")
    if told is not None and (isinstance(told, bool) or not isinstance(told, int) or told < 0):
        raise _Bad(["episodes"], "expected the number of episodes", told)
    return {**value, "options": value.get("options", {})}


def _episode(
    value: Any, name: str, domain: Domain | None, layouts: dict[str, StateLayout]
) -> Demonstration:
    """Check one episode line's object and build its demonstration."""
    if not isinstance(value, dict):
        raise _Bad([], f"expected an episode (a JSON object), got {describe_json(value)}")
    if value.get("format") == FORMAT:
        raise _Bad([], "a second header line: were two files joined? One file, one header")
    for key in value:
        if key not in _ALLOWED:
            raise _Bad([key], f"unknown field; allowed: {', '.join(_ALLOWED)}", key)
    for key in _REQUIRED:
        if key not in value:
            raise _Bad([], f"missing required field {key!r}")
    layout = _layout(value["layout"], domain, layouts)
    static = _static(value["static_objects"], domain)
    object_class = dict(layout.object_class)
    for cls, objs in static.items():
        object_class.update((o, cls) for o in objs)
    if domain is not None:
        _check_static_types(static, domain, object_class)
    states = _states(value["states"], layout)
    if domain is not None:
        _check_state_types(states, domain, object_class)
    actions = _actions(value["actions"], len(states), object_class, domain)
    rewards = _rewards(value["rewards"], len(actions))
    success = value["success"]
    if not isinstance(success, bool):
        raise _Bad(["success"], f"expected true/false, got {describe_json(success)}", success)
    seed = value.get("task_seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise _Bad(["task_seed"], "expected a non-negative integer or null", seed)
    return Demonstration(name, layout, static, states, actions, rewards, success, seed)


def _names(value: Any, where: list[object], what: str) -> tuple[str, ...]:
    if not isinstance(value, list):
        raise _Bad(where, f"expected a list of {what}, got {describe_json(value)}", value)
    for i, item in enumerate(value):
        if not isinstance(item, str):
            raise _Bad([*where, i], f"expected a name, got {describe_json(item)}", item)
    if len(set(value)) < len(value):
        raise _Bad(where, f"a name is listed twice among the {what}", value)
    return tuple(value)


def _object(value: Any, where: list[object]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _Bad(where, f"expected an object, got {describe_json(value)}", value)
    return value


def _layout(value: Any, domain: Domain | None, cache: dict[str, StateLayout]) -> StateLayout:
    """The episode's layout; identical layouts of a file are one object."""
    where: list[object] = ["layout"]
    key = json.dumps(value, sort_keys=False)
    found = cache.get(key)
    if found is not None:
        return found
    value = _object(value, where)
    for part in ("objects", "attributes"):
        if part not in value:
            raise _Bad(where, f"missing required field {part!r}")
    extra = sorted(set(value) - {"objects", "attributes"})
    if extra:
        raise _Bad([*where, extra[0]], "unknown field; allowed: objects, attributes", extra[0])
    objects = _object(value["objects"], [*where, "objects"])
    attributes = _object(value["attributes"], [*where, "attributes"])
    objs = {c: _names(o, [*where, "objects", c], "objects") for c, o in objects.items()}
    attrs = {c: _names(a, [*where, "attributes", c], "attributes") for c, a in attributes.items()}
    for cls in objs:
        if cls not in attrs:
            raise _Bad([*where, "attributes"], f"class {cls!r} has objects but no attributes")
    for cls in attrs:
        if cls not in objs:
            raise _Bad([*where, "objects"], f"class {cls!r} has attributes but no objects")
    if domain is not None:
        for cls, names in attrs.items():
            _declared(domain, cls, names, [*where, "attributes", cls], static=False)
    try:
        layout = StateLayout(objs, attrs)
    except ValueError as err:
        raise _Bad([*where, "objects"], str(err)) from None
    cache[key] = layout
    return layout


def _declared(
    domain: Domain, cls: str, attrs: Sequence[str], where: list[object], static: bool
) -> None:
    """``cls`` is a (static or state) class of ``domain`` with every attribute in ``attrs``."""
    kind = "static" if static else "state"
    spec = domain.classes.get(cls)
    if spec is None or spec.static != static:
        known = sorted(c for c, s in domain.classes.items() if s.static == static)
        raise _Bad(
            where,
            f"domain {domain.name!r} declares no {kind} class {cls!r}; its {kind} classes: "
            + (", ".join(known) or "none"),
            cls,
        )
    for attr in attrs:
        if attr not in spec.attributes:
            raise _Bad(
                where,
                f"class {cls!r} of domain {domain.name!r} has no attribute {attr!r}; it has "
                + ", ".join(spec.attributes),
                attr,
            )


def _static(value: Any, domain: Domain | None) -> dict[str, dict[str, dict[str, Any]]]:
    where: list[object] = ["static_objects"]
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for cls, objects in _object(value, where).items():
        out[cls] = {}
        for obj, attrs in _object(objects, [*where, cls]).items():
            here = [*where, cls, obj]
            attrs = _object(attrs, here)
            if domain is not None:
                _declared(domain, cls, list(attrs), [*where, cls], static=True)
            out[cls][obj] = {a: _value(v, [*here, a]) for a, v in attrs.items()}
    return out


def _value(value: Any, where: list[object]) -> Any:
    """A JSON value as a state value: lists become tuples; objects are refused."""
    if isinstance(value, list):
        return tuple(_value(v, [*where, i]) for i, v in enumerate(value))
    if isinstance(value, dict):
        raise _Bad(where, "a state value is a scalar or a list, not an object", value)
    return value


def _states(value: Any, layout: StateLayout) -> tuple[State, ...]:
    if not isinstance(value, list) or not value:
        raise _Bad(["states"], "expected a non-empty list of states", value)
    out = []
    for i, row in enumerate(value):
        if not isinstance(row, list):
            raise _Bad(["states", i], f"expected a list of values, got {describe_json(row)}", row)
        if len(row) != layout.size:
            raise _Bad(
                ["states", i],
                f"has {len(row)} value(s); the layout has {layout.size} slot(s) ({_slots(layout)})",
            )
        out.append(State(layout, tuple(_value(v, ["states", i, j]) for j, v in enumerate(row))))
    return tuple(out)


def _fits(kind: str, value: Any, domain: Domain, object_class: Mapping[str, str]) -> bool:
    """Whether ``value`` is of the declared attribute type ``kind`` (unknown kinds fit)."""
    if kind in ("int", "float") and isinstance(value, bool):
        return False
    if kind == "int":
        return isinstance(value, int)
    if kind == "float":
        return isinstance(value, int | float)
    if kind == "bool":
        return isinstance(value, bool)
    if kind == "str":
        return isinstance(value, str)
    if kind in domain.classes:  # names an object of that class, or none
        return value is None or (isinstance(value, str) and object_class.get(value) == kind)
    return True


def _type_problem(label: str, kind: str, value: Any, domain: Domain) -> str:
    what = f"a {kind} object's name or null" if kind in domain.classes else kind
    return f"{label} is declared {what}; got {describe_json(value)}"


def _check_state_types(
    states: Sequence[State], domain: Domain, object_class: Mapping[str, str]
) -> None:
    layout = states[0].layout
    slots = [
        (f"{o}.{a}", domain.classes[c].attributes[a])
        for c, objs in layout.objects.items()
        for o in objs
        for a in layout.attributes[c]
    ]
    for i, state in enumerate(states):
        for j, ((label, kind), value) in enumerate(zip(slots, state.values, strict=True)):
            if not _fits(kind, value, domain, object_class):
                raise _Bad(["states", i, j], _type_problem(label, kind, value, domain))


def _check_static_types(
    static: Mapping[str, Mapping[str, Mapping[str, Any]]],
    domain: Domain,
    object_class: Mapping[str, str],
) -> None:
    for cls, objs in static.items():
        for obj, attrs in objs.items():
            for attr, value in attrs.items():
                kind = domain.classes[cls].attributes[attr]
                if not _fits(kind, value, domain, object_class):
                    raise _Bad(
                        ["static_objects", cls, obj, attr],
                        _type_problem(f"{obj}.{attr}", kind, value, domain),
                    )


def _slots(layout: StateLayout, shown: int = 6) -> str:
    names = [
        f"{o}.{a}" for c, objs in layout.objects.items() for o in objs for a in layout.attributes[c]
    ]
    return ", ".join(names[:shown]) + (", ..." if len(names) > shown else "")


def _actions(
    value: Any, n_states: int, object_class: Mapping[str, str], domain: Domain | None
) -> tuple[Action, ...]:
    if not isinstance(value, list):
        raise _Bad(["actions"], f"expected a list of actions, got {describe_json(value)}", value)
    if len(value) != n_states - 1:
        raise _Bad(
            ["actions"],
            f"{len(value)} action(s) for {n_states} state(s): an episode has one action fewer "
            "than states",
        )
    out = []
    for i, item in enumerate(value):
        where: list[object] = ["actions", i]
        if (
            not isinstance(item, list)
            or len(item) != 2
            or not isinstance(item[0], str)
            or not isinstance(item[1], list)
        ):
            raise _Bad(where, 'expected [name, [arguments...]], e.g. ["pickup", ["p0"]]', item)
        name, args = item[0], tuple(_value(a, [*where, 1, j]) for j, a in enumerate(item[1]))
        for j, arg in enumerate(args):
            if isinstance(arg, str) and arg not in object_class:
                raise _Bad([*where, 1, j], f"{name} names an unknown object {arg!r}", arg)
        if domain is not None:
            _check_primitive(domain, name, args, object_class, where)
        out.append(Action(name, args))
    return tuple(out)


def _check_primitive(
    domain: Domain, name: str, args: tuple[Any, ...], object_class: Mapping[str, str], where: list
) -> None:
    spec = domain.primitives.get(name)
    if spec is None:
        raise _Bad(
            where,
            f"unknown action {name!r}; domain {domain.name!r} has " + ", ".join(domain.primitives),
            name,
        )
    if len(args) != len(spec.params):
        raise _Bad(
            where,
            f"{name} takes {len(spec.params)} argument(s) ({', '.join(spec.params) or 'none'}), "
            f"got {len(args)}",
        )
    for j, (arg, cls) in enumerate(zip(args, spec.params, strict=True)):
        found = object_class.get(arg) if isinstance(arg, str) else None
        if found != cls:
            what = f"a {found}" if found else describe_json(arg)
            raise _Bad([*where, 1, j], f"argument {j + 1} of {name} must be a {cls}; got {what}")


def _rewards(value: Any, n_actions: int) -> tuple[float, ...]:
    if not isinstance(value, list):
        raise _Bad(["rewards"], f"expected a list of numbers, got {describe_json(value)}", value)
    if len(value) != n_actions:
        raise _Bad(["rewards"], f"{len(value)} reward(s) for {n_actions} action(s)")
    for i, r in enumerate(value):
        if isinstance(r, bool) or not isinstance(r, int | float) or not math.isfinite(r):
            raise _Bad(["rewards", i], f"expected a number, got {describe_json(r)}", r)
    return tuple(float(r) for r in value)
