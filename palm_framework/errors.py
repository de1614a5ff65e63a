"""User-facing errors: each problem says the file, the JSON path and the offending text."""

from __future__ import annotations

import json
import types
import typing
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel, ValidationError

from palm_framework.util.suggest import closest


class RunError(Exception):
    """A run cannot go on for a reason the user can fix (e.g. a hierarchy that offers no
    child in a state it meets); the CLI prints it without a traceback."""

    #: the command's exit status
    exit_code = 1


class PluginFault(RunError):
    """A plugin broke its contract during a run (a planner raised, or chose an action that
    was not offered): named with the plugin, subtask, state and trial; exit 2, as for a bad
    input, since the plugin is the user's to fix."""

    exit_code = 2


@dataclass(frozen=True)
class Problem:
    """One thing wrong with an input file.

    ``column`` (from 0) is the character of ``text`` the problem is about, when known; it
    is shown as a caret under the text.
    """

    file: str
    path: str
    message: str
    text: str | None = None
    column: int | None = None

    def __str__(self) -> str:
        where = f"{self.file}: {self.path}" if self.path else self.file
        shown = ""
        if self.text is not None:
            shown = f"\n    text: {self.text}"
            if (
                self.column is not None
                and 0 <= self.column <= len(self.text)
                and "\n" not in self.text
            ):
                shown += "\n          " + " " * self.column + "^"
        return f"{where}: {self.message}{shown}"


class ProblemsError(Exception):
    """Raised with every problem found, so a user can fix them all at once."""

    def __init__(self, problems: Sequence[Problem]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))

    def __reduce__(self) -> tuple[type, tuple[list[Problem]]]:
        # A worker process hands errors back pickled: keep the problems, not the text.
        return (type(self), (self.problems,))


def json_path(parts: Iterable[object]) -> str:
    """``("subtasks", "get", "children", 1, "when")`` -> ``subtasks.get.children[1].when``."""
    out = ""
    for part in parts:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def describe_json(value: Any) -> str:
    """What kind of JSON value ``value`` is, for messages: ``a list``, ``the number 5``..."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return f"the number {_shorten(repr(value))}"
    if isinstance(value, str):
        return f"the string {_shorten(repr(value))}"
    if isinstance(value, list | tuple):
        return "a list"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def shown_text(value: Any) -> str | None:
    """The offending value as a problem shows it: scalars as ``repr``, containers as
    (shortened) JSON; never fails, even on data nested too deeply to print."""
    if value is None:
        return None
    if isinstance(value, dict | list):
        try:
            return _shorten(json.dumps(value, ensure_ascii=False))
        except (RecursionError, TypeError, ValueError):
            return describe_json(value)
    return _shorten(repr(value))


def _shorten(text: str, limit: int = 120) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


_MISSING_DATA: Any = object()


def problems_from_validation(
    err: ValidationError,
    file: str,
    prefix: Sequence[object] = (),
    data: Any = _MISSING_DATA,
    model: type[BaseModel] | None = None,
) -> list[Problem]:
    """Turn pydantic's errors into problems with JSON paths under ``prefix``.

    Given the validated ``data`` (and its ``model``), the problems are made for people:
    pydantic's union members (``args.p.str``, ``args.p.int``...) are folded into one problem
    at the real JSON path, type errors say what was expected and what was found, and an
    unknown key names the allowed keys or the close match it probably meant.

    The problems come in the document's order, not pydantic's (which changed in 2.14:
    unknown keys moved after the fields' errors), so what a user reads, and the outputs the
    docs quote, are the same whatever the pydantic version: by the position of the JSON path
    in ``data`` (a key where it is written, an item by its index, an object before what it
    holds, so a field missing from an object before the keys written in it, in the model's
    field order), then by message. Without ``data`` the positions are unknown: by JSON path,
    then message.
    """
    items = err.errors(include_url=False)
    if data is _MISSING_DATA:
        plain = [
            (_path_order(_real_loc(item)), _plain_problem(item, file, prefix)) for item in items
        ]
        return _unique(_in_order(plain))
    located = [_locate(item, data) for item in items]
    found: list[tuple[int, Problem]] = []
    done: set[int] = set()
    # Union members: keep the member(s) that got deepest into the value, or fold them.
    groups: dict[tuple[object, ...], list[int]] = {}
    for i, (keys, tag_at, _) in enumerate(located):
        if tag_at is not None:
            groups.setdefault(tuple(keys[:tag_at]), []).append(i)
    for base, members in groups.items():
        depth = {i: len(located[i][0]) - len(base) for i in members}
        deepest = max(depth.values())
        if deepest == 0:
            value = items[members[0]].get("input")
            tags = [located[i][2] for i in members]
            phrases = list(dict.fromkeys(_tag_phrase(t) for t in tags))
            expected = ", ".join(phrases[:-1]) + " or " + phrases[-1] if phrases[1:] else phrases[0]
            problem = Problem(
                file,
                json_path([*prefix, *base]),
                f"expected {expected}, got {describe_json(value)}",
                shown_text(value),
            )
            found.append((members[0], problem))
            done.update(members)
        else:
            done.update(i for i in members if depth[i] < deepest)
    typos = _typo_pairs(items, located)
    for i, item in enumerate(items):
        if i in done or i in typos.dropped:
            continue
        keys = located[i][0]
        message = typos.messages.get(i) or _message(item, keys, model)
        kind = item["type"]
        text = str(keys[-1]) if kind in ("missing", "extra_forbidden") and keys else None
        if text is None:
            text = shown_text(item.get("input"))
        found.append((i, Problem(file, json_path([*prefix, *keys]), message, text)))
    ordered = [(_document_order(located[i][0], data, model), p) for i, p in found]
    return _unique(_in_order(ordered))


#: One step of a problem's place in its document: (written, index, name).
_Step = tuple[int, int, str]


def _in_order(placed: list[tuple[tuple[_Step, ...], Problem]]) -> list[Problem]:
    """The problems by place, then message (see problems_from_validation)."""
    return [p for _, p in sorted(placed, key=lambda pair: (pair[0], pair[1].message))]


def _document_order(
    keys: list[object], data: Any, model: type[BaseModel] | None
) -> tuple[_Step, ...]:
    """Where the JSON path ``keys`` is in ``data``: each key's index among its object's keys
    as written (``json`` keeps their order), each item's index; a key not written (a missing
    field, a problem of the object that lacks it) before the written ones, in the order the
    model declares its fields."""
    out: list[_Step] = []
    node = data
    for depth, key in enumerate(keys):
        if isinstance(node, dict) and isinstance(key, str) and key in node:
            out.append((1, list(node).index(key), ""))
            node = node[key]
        elif isinstance(node, list) and isinstance(key, int) and 0 <= key < len(node):
            out.append((1, key, ""))
            node = node[key]
        else:
            declared = _allowed_keys(model, keys[:depth])
            name = str(key)
            out.append((0, declared.index(name) if name in declared else len(declared), name))
            node = None
    return tuple(out)


def _path_order(loc: Sequence[object]) -> tuple[_Step, ...]:
    """A JSON path's order when the document is unknown: indices by number, keys by name."""
    return tuple((0, part, "") if isinstance(part, int) else (1, 0, str(part)) for part in loc)


def _plain_problem(item: Any, file: str, prefix: Sequence[object]) -> Problem:
    """The problem for a pydantic error, its message as pydantic wrote it."""
    value = item.get("input")
    text = None if isinstance(value, dict | list) or value is None else repr(value)
    return Problem(file, json_path([*prefix, *_real_loc(item)]), item["msg"], text)


def _real_loc(item: Any) -> list[object]:
    """An error's ``loc`` without pydantic's union tags (``function-after[...]``)."""
    return [p for p in item["loc"] if not (isinstance(p, str) and "[" in p and p.endswith("]"))]


def _locate(item: Any, data: Any) -> tuple[list[object], int | None, str | None]:
    """Split an error's ``loc`` into real keys of ``data`` and the first union tag.

    Returns ``(keys, position of the tag among the keys or None, tag)``.
    """
    keys: list[object] = []
    tag_at: int | None = None
    tag: str | None = None
    node = data
    loc = item["loc"]
    for i, part in enumerate(loc):
        if _has_key(node, part):
            node = node[part]
            keys.append(part)
        elif item["type"] == "missing" and i == len(loc) - 1:
            keys.append(part)
        elif tag_at is None:
            tag_at, tag = len(keys), str(part)
    return keys, tag_at, tag


def _has_key(node: Any, part: object) -> bool:
    if isinstance(node, dict):
        return isinstance(part, str) and part in node
    return isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node)


def _tag_phrase(tag: str | None) -> str:
    """``str`` -> ``a string``, ``literal['*']`` -> ``"*"``: what a union member wanted."""
    tag = tag or ""
    simple = {
        "str": "a string",
        "int": "an integer",
        "bool": "true/false",
        "float": "a number",
        "none": "null",
    }
    if tag in simple:
        return simple[tag]
    if tag.startswith("literal["):
        return tag[len("literal[") : -1].replace("'", '"')
    if tag.startswith(("list[", "tuple[")):
        return "a list"
    return "an object"


_EXPECTED = {
    "string_type": "a string",
    "int_type": "an integer",
    "int_parsing": "an integer",
    "int_from_float": "a whole number",
    "float_type": "a number",
    "float_parsing": "a number",
    "bool_type": "true/false",
    "bool_parsing": "true/false",
    "dict_type": "an object",
    "model_type": "an object",
    "model_attributes_type": "an object",
    "list_type": "a list",
}


def _message(item: Any, keys: list[object], model: type[BaseModel] | None) -> str:
    kind = item["type"]
    if kind == "missing":
        return f"missing required field {keys[-1]!r}" if keys else "missing required field"
    if kind == "extra_forbidden":
        allowed = _allowed_keys(model, keys[:-1])
        name = str(keys[-1])
        if not allowed:
            return f"unknown field {name!r}"
        guess = closest(name, allowed)
        if guess is not None:
            return f"unknown field {name!r}; did you mean {guess!r}?"
        return f"unknown field {name!r}; allowed: {', '.join(allowed)}"
    if kind == "too_short" and item.get("ctx", {}).get("min_length") == 1:
        return "must not be empty"
    expected = _EXPECTED.get(kind)
    if expected is not None:
        return f"expected {expected}, got {describe_json(item.get('input'))}"
    return str(item["msg"])


@dataclass
class _Typos:
    messages: dict[int, str]
    dropped: set[int]


def _typo_pairs(items: list[Any], located: list[Any]) -> _Typos:
    """An unknown key next to a missing required one it resembles is one problem, not two:
    ``chidren`` -> "unknown field 'chidren'; did you mean 'children'? (a required field)"."""
    out = _Typos({}, set())
    missing: dict[tuple[object, ...], dict[str, int]] = {}
    for i, item in enumerate(items):
        keys = located[i][0]
        if item["type"] == "missing" and keys:
            missing.setdefault(tuple(keys[:-1]), {})[str(keys[-1])] = i
    for i, item in enumerate(items):
        keys = located[i][0]
        if item["type"] != "extra_forbidden" or not keys:
            continue
        candidates = missing.get(tuple(keys[:-1]), {})
        guess = closest(str(keys[-1]), candidates)
        if guess is not None:
            out.messages[i] = (
                f"unknown field {keys[-1]!r}; did you mean {guess!r}? (a required field)"
            )
            out.dropped.add(candidates.pop(guess))
    return out


def _allowed_keys(model: type[BaseModel] | None, keys: list[object]) -> list[str]:
    """The keys the models at JSON path ``keys`` under ``model`` accept (aliases first)."""
    if model is None:
        return []
    try:
        found: list[Any] = [model]
        for key in keys:
            found = [t for c in found for t in _step(c, key)]
        names: list[str] = []
        for tp in found:
            for member in _members(tp):
                if isinstance(member, type) and issubclass(member, BaseModel):
                    for name, field in member.model_fields.items():
                        names.append(field.alias or name)
    except Exception:  # a plugin's settings model we cannot read: no list, still a problem
        return []
    return list(dict.fromkeys(names))


def _members(tp: Any) -> list[Any]:
    """The alternatives of a union (``X | None``), or ``[tp]``."""
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        return [m for arg in typing.get_args(tp) for m in _members(arg)]
    if origin is typing.Annotated:
        return _members(typing.get_args(tp)[0])
    return [tp]


def _step(tp: Any, key: object) -> list[Any]:
    """The types found one key below a value of type ``tp``."""
    out: list[Any] = []
    for member in _members(tp):
        if isinstance(member, type) and issubclass(member, BaseModel):
            for name, field in member.model_fields.items():
                if key in (name, field.alias):
                    out.append(field.annotation)
            continue
        origin = typing.get_origin(member)
        args = typing.get_args(member)
        if origin in (dict, Mapping) and isinstance(key, str) and len(args) == 2:
            out.append(args[1])
        elif origin in (list, Sequence, tuple) and isinstance(key, int) and args:
            out.append(args[0])
    return out


def _unique(problems: list[Problem]) -> list[Problem]:
    seen: set[tuple[str, str]] = set()
    out = []
    for p in problems:
        if (p.path, p.message) not in seen:
            seen.add((p.path, p.message))
            out.append(p)
    return out
