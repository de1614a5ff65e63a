"""Property: whatever is done to a shipped hierarchy file, validating it either accepts it or
reports problems; it never fails any other way.

Mutations: deleting keys and items, replacing values with random JSON of other types,
editing expression strings character by character, renaming children and subtasks, cutting
the text short and inserting garbage bytes.  The entry point is the one ``palm validate``
uses: :func:`read_json` then :func:`check_hierarchy`.  An accepted hierarchy is also grounded
on a classic Taxi task and asked for its children, abstraction and ending, where again only
problems may come out.

``PALM_FUZZ_EXAMPLES`` sets the examples per file and kind of mutation (default 300).
"""

from __future__ import annotations

import copy
import json
import os
import random
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from palm_framework.domains.taxi import LAYOUTS, TaxiDomain, TaxiOptions, TaxiTask
from palm_framework.errors import Problem, ProblemsError
from palm_framework.hierarchy.grounding import Grounder
from palm_framework.hierarchy.loader import Hierarchy, check_hierarchy, read_json
from palm_framework.plugins import default_registry

HIERARCHIES = Path(__file__).resolve().parent.parent / "hierarchies"
SHIPPED = ["taxi-expert", "taxi-hiergen", "taxi-flat"]
REGISTRY = default_registry()
EXAMPLES = int(os.environ.get("PALM_FUZZ_EXAMPLES", "300"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
TASKS = [
    TaxiDomain().sample_task(TaxiOptions(layout="classic"), np.random.default_rng(0)),
    TaxiTask(LAYOUTS["classic"], [("B", "R"), ("Y", "G")]),
]

TEXTS = {name: (HIERARCHIES / f"{name}.json").read_text(encoding="utf-8") for name in SHIPPED}
DATA = {name: json.loads(text) for name, text in TEXTS.items()}

#: Characters an edit of an expression inserts: its syntax, names' letters, and troublemakers.
EXPRESSION_CHARS = (
    "abcdefghijklmnopqrstuvwxyz_0123456789 .,:;()[]{}'\"=<>!+-*/%&|^~@#\\\n\t"
    "\x00\x7f\u00e9\u2028\ufeff\ud800"
)
NAMES = [
    "root",
    "get",
    "put",
    "navigate",
    "navigate_to",
    "north",
    "south",
    "east",
    "west",
    "pickup",
    "putdown",
    "taxi",
    "passenger",
    "depot",
    "p",
    "d",
    "x",
    "y",
    "int",
    "",
    "__class__",
]

json_scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**30), max_value=10**30)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12)
    | st.sampled_from(NAMES)
)
json_values = st.recursive(
    json_scalars,
    lambda inner: (
        st.lists(inner, max_size=3)
        | st.dictionaries(st.text(max_size=6) | st.sampled_from(NAMES), inner, max_size=3)
    ),
    max_leaves=6,
)


# ----------------------------------------------------------------------------- the property


def validate(path: Path) -> Hierarchy | None:
    """What ``palm validate`` does with one file; None when it reports problems."""
    try:
        return check_hierarchy(read_json(path), str(path), REGISTRY)
    except ProblemsError as err:
        assert_problems(err.problems, str(path))
        return None


def validate_data(data: Any) -> Hierarchy | None:
    try:
        return check_hierarchy(data, "fuzz.json", REGISTRY)
    except ProblemsError as err:
        assert_problems(err.problems, "fuzz.json")
        return None


def assert_problems(problems: list[Problem], file: str) -> None:
    assert problems, "a ProblemsError without problems"
    for problem in problems:
        assert problem.file == file
        assert isinstance(problem.path, str) and isinstance(problem.message, str)
        assert problem.message
        assert problem.text is None or isinstance(problem.text, str)
        assert str(problem).startswith(file)


def exercise(hierarchy: Hierarchy | None) -> None:
    """Ground an accepted hierarchy and use it on a few states; only problems may fail."""
    if hierarchy is None:
        return
    for task in TASKS:
        try:
            grounder = Grounder(hierarchy, task)
            s = task.initial_state()
            states = [s, s.replace([("p0", "in_taxi", True), ("taxi", "x", 3), ("taxi", "y", 0)])]
            for node in list(grounder.grounded):
                for state in states:
                    node.abstract(state)
                    node.ending(state)
                    for ref in node.children(state):
                        assert ref.key is not None
        except ProblemsError as err:
            assert_problems(err.problems, hierarchy.source)


# ----------------------------------------------------------------------------- mutations


def locations(node: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path to a value inside ``node`` (not the top level itself)."""
    out = []
    if isinstance(node, dict):
        for key, value in node.items():
            out.append((*path, key))
            out.extend(locations(value, (*path, key)))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            out.append((*path, i))
            out.extend(locations(value, (*path, i)))
    return out


def parent_of(data: Any, path: tuple[Any, ...]) -> Any:
    node = data
    for key in path[:-1]:
        node = node[key]
    return node


def edit_text(draw: Any, text: str) -> str:
    """Insert, delete or replace one to three characters of ``text``."""
    for _ in range(draw(st.integers(1, 3))):
        at = draw(st.integers(0, len(text)))
        kind = draw(st.sampled_from(["insert", "delete", "replace"]))
        char = draw(st.sampled_from(EXPRESSION_CHARS))
        if kind == "insert" or not text:
            text = text[:at] + char + text[at:]
        elif kind == "delete":
            text = text[:at] + text[at + 1 :]
        else:
            text = text[:at] + char + text[at + 1 :]
    return text


def other_type(draw: Any, value: Any) -> Any:
    """Random JSON whose type differs from ``value``'s."""
    return draw(json_values.filter(lambda v: type(v) is not type(value)))


@st.composite
def mutated(draw: Any, name: str) -> Any:
    data = copy.deepcopy(DATA[name])
    for _ in range(draw(st.integers(1, 3))):
        places = locations(data)
        if not places or not isinstance(data, dict):
            break
        path = draw(st.sampled_from(places))
        parent, key = parent_of(data, path), path[-1]
        value = parent[key]
        op = draw(st.sampled_from(["delete", "replace", "edit", "rename", "retarget", "duplicate"]))
        if op == "delete":
            del parent[key]
        elif op == "replace":
            parent[key] = other_type(draw, value)
        elif op == "edit" and isinstance(value, str):
            parent[key] = edit_text(draw, value)
        elif op == "rename" and isinstance(parent, dict):
            new = draw(st.sampled_from(NAMES) | st.text(max_size=8))
            parent[new] = parent.pop(key)
        elif op == "retarget":
            # Point some child at another subtask or primitive (cycles, unknown names...).
            children = [p for p in places if len(p) >= 2 and p[-1] == "task"]
            if children:
                target = draw(st.sampled_from(children))
                parent_of(data, target)["task"] = draw(st.sampled_from(NAMES))
        elif op == "duplicate" and isinstance(parent, dict):
            parent[draw(st.sampled_from(NAMES))] = copy.deepcopy(value)
        else:
            parent[key] = draw(json_values)
    return data


def is_expression(inside: tuple[Any, ...]) -> bool:
    """Whether a path inside a subtask leads to an expression string."""
    if inside in (("goal",), ("failure",)):
        return True
    if len(inside) == 2:
        return inside[0] == "state"
    if len(inside) in (3, 4) and inside[0] == "children":
        return inside[2] == ("when" if len(inside) == 3 else "args")
    return False


def expression_places(data: Any) -> list[tuple[Any, ...]]:
    """Paths of the expression strings: goals, failures, features, conditions, arguments."""
    return [
        path
        for path in locations(data)
        if len(path) >= 3
        and path[0] == "subtasks"
        and is_expression(path[2:])
        and isinstance(parent_of(data, path)[path[-1]], str)
    ]


@st.composite
def mutated_expressions(draw: Any, name: str) -> Any:
    data = copy.deepcopy(DATA[name])
    places = expression_places(data)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(places))
        parent = parent_of(data, path)
        parent[path[-1]] = edit_text(draw, parent[path[-1]])
    return data


@st.composite
def mutated_bytes(draw: Any, name: str) -> bytes:
    raw = TEXTS[name].encode("utf-8")
    kind = draw(st.sampled_from(["truncate", "garbage", "bytes", "text"]))
    if kind == "truncate":
        return raw[: draw(st.integers(0, len(raw)))]
    if kind == "garbage":
        at = draw(st.integers(0, len(raw)))
        return raw[:at] + draw(st.binary(min_size=1, max_size=8)) + raw[at:]
    if kind == "bytes":
        out = bytearray(raw)
        for _ in range(draw(st.integers(1, 4))):
            at = draw(st.integers(0, len(out) - 1))
            out[at] = draw(st.integers(0, 255))
        return bytes(out)
    return edit_text(draw, TEXTS[name]).encode("utf-8", errors="surrogatepass")


# ----------------------------------------------------------------------------- tests


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_files_pass_unchanged(name: str) -> None:
    hierarchy = validate(HIERARCHIES / f"{name}.json")
    assert hierarchy is not None and hierarchy.name == name


@pytest.mark.parametrize("name", SHIPPED)
def test_mutated_structure_gives_problems_or_a_hierarchy(name: str) -> None:
    @FUZZ
    @given(mutated(name))
    def check(data: Any) -> None:
        exercise(validate_data(data))

    check()


@pytest.mark.parametrize("name", SHIPPED)
def test_mutated_expressions_give_problems_or_a_hierarchy(name: str) -> None:
    @FUZZ
    @given(mutated_expressions(name))
    def check(data: Any) -> None:
        exercise(validate_data(data))

    check()


@pytest.mark.parametrize("name", SHIPPED)
def test_mutated_file_text_gives_problems_or_a_hierarchy(name: str, tmp_path: Path) -> None:
    path = tmp_path / f"{name}.json"

    @FUZZ
    @given(mutated_bytes(name))
    def check(raw: bytes) -> None:
        path.write_bytes(raw)
        exercise(validate(path))

    check()


def test_mutations_are_not_all_rejected_or_all_accepted() -> None:
    """The fuzzing reaches the checker's depths: some mutants pass, most are caught."""
    rng = random.Random(7)
    verdicts = []
    for name in SHIPPED:
        for _ in range(60):
            data = copy.deepcopy(DATA[name])
            path = rng.choice([p for p in locations(data) if isinstance(p[-1], str)])
            parent = parent_of(data, path)
            if isinstance(parent[path[-1]], str):
                parent[path[-1]] = parent[path[-1]][:-1]  # drop the last character
            verdicts.append(validate_data(data) is not None)
    assert 0 < sum(verdicts) < len(verdicts)


def test_palm_validate_on_mutated_files_prints_no_traceback(tmp_path: Path) -> None:
    rng = random.Random(2024)
    files = []
    for i, name in enumerate(SHIPPED * 2):
        raw = bytearray(TEXTS[name].encode("utf-8"))
        for _ in range(3):
            raw[rng.randrange(len(raw))] = rng.randrange(32, 127)
        if i >= len(SHIPPED):
            raw = raw[: rng.randrange(len(raw))]
        path = tmp_path / f"mutant-{i}.json"
        path.write_bytes(bytes(raw))
        files.append(str(path))
    done = subprocess.run(
        [sys.executable, "-m", "palm_framework.cli", "validate", *files],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode in (0, 2)
    assert "Traceback" not in done.stderr and "internal error" not in done.stderr
    reported = {
        line.split(": ")[1] for line in done.stderr.splitlines() if line.startswith("error:")
    }
    accepted = {line.split(": ")[1].split(" ")[0] for line in done.stdout.splitlines()}
    assert reported | accepted == set(files)
