"""``palm validate``, ``palm schema`` and ``palm show`` run as a user runs them: subprocesses.

Every bad file must make ``palm validate`` exit 2 and name the file, the JSON path and the
offending text, with no traceback.  One ``palm validate`` process checks all the bad files
at once (each file's report is separate), and each file is also validated alone through the
same entry point in this process, for its own exit status.
"""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from palm_framework.cli import main

ROOT = Path(__file__).resolve().parent.parent
HIERARCHIES = ROOT / "hierarchies"
PALM = [sys.executable, "-m", "palm_framework.cli"]
SHIPPED = ["taxi-expert", "taxi-hiergen", "taxi-flat"]


def palm(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*PALM, *args], capture_output=True, text=True, timeout=120)


def errors(stderr: str) -> str:
    """stderr without the warnings another installed, broken plugin may add."""
    return "".join(
        line for line in stderr.splitlines(keepends=True) if not line.startswith("warning: ")
    )


def expert() -> dict[str, Any]:
    return json.loads((HIERARCHIES / "taxi-expert.json").read_text(encoding="utf-8"))


def edit(change: Callable[[dict[str, Any]], None]) -> str:
    data = copy.deepcopy(expert())
    change(data)
    return json.dumps(data, indent=2)


@dataclass(frozen=True)
class Case:
    """A bad file and what its one reported problem must show."""

    content: str | bytes
    path: str
    text: str
    message: str


def _set(path: tuple[Any, ...], value: Any) -> Callable[[dict[str, Any]], None]:
    def change(data: dict[str, Any]) -> None:
        node = data
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return change


def _delete(path: tuple[Any, ...]) -> Callable[[dict[str, Any]], None]:
    def change(data: dict[str, Any]) -> None:
        node = data
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]

    return change


def _cycle(data: dict[str, Any]) -> None:
    data["subtasks"]["navigate"]["children"].append(
        {"task": "get", "for": {"q": "passenger"}, "args": {"p": "q"}}
    )


CASES: dict[str, Case] = {
    "attribute-typo": Case(
        edit(_set(("subtasks", "get", "goal"), "p.in_taxy")),
        "subtasks.get.goal",
        "p.in_taxy",
        "class 'passenger' has no attribute 'in_taxy'; did you mean 'in_taxi'?",
    ),
    "unknown-child": Case(
        edit(_set(("subtasks", "navigate", "children", 2, "task"), "eats")),
        "subtasks.navigate.children[2].task",
        "eats",
        "'eats' is neither a subtask of this file nor a primitive of 'taxi'; did you mean 'east'?",
    ),
    "cycle": Case(
        edit(_cycle),
        "subtasks.get.children[0].task",
        "navigate",
        "the subtask graph has a cycle: get -> navigate -> get",
    ),
    "unknown-planner": Case(
        edit(_set(("defaults", "planner", "name"), "valu_iteration")),
        "defaults.planner.name",
        "valu_iteration",
        "unknown planner 'valu_iteration'",
    ),
    "planner-settings": Case(
        edit(_set(("defaults", "planner", "params"), {"max_sweeps": "many"})),
        "defaults.planner.params.max_sweeps",
        "'many'",
        "expected an integer, got the string 'many'",
    ),
    "unknown-learner": Case(
        edit(_set(("subtasks", "put", "learner"), {"name": "r-max"})),
        "subtasks.put.learner.name",
        "r-max",
        "unknown learner 'r-max'",
    ),
    "unknown-domain": Case(
        edit(_set(("domain",), "taxis")),
        "domain",
        "taxis",
        "unknown domain 'taxis'",
    ),
    "parameter-type": Case(
        edit(_set(("subtasks", "navigate", "params", "d"), "depo")),
        "subtasks.navigate.params.d",
        "depo",
        "unknown parameter type 'depo'; did you mean 'depot'?",
    ),
    "child-arguments": Case(
        edit(_set(("subtasks", "root", "children", 1, "args"), {})),
        "subtasks.root.children[1].args",
        "put",
        "no value for the parameter 'p' of 'put'",
    ),
    "malformed-json": Case(
        '{\n  "name": "x",\n  "domain": "taxi"\n  "subtasks": {}\n}\n',
        "line 4, column 3",
        '"subtasks": {}',
        "malformed JSON: Expecting ',' delimiter",
    ),
    "truncated": Case(
        (HIERARCHIES / "taxi-flat.json").read_text(encoding="utf-8")[:200],
        "line 7, column 3",
        '"su',
        "malformed JSON: Unterminated string starting at",
    ),
    "top-level-list": Case(
        "[1, 2, 3]",
        "",
        "[1, 2, 3]",
        "a hierarchy file holds a JSON object, got a list",
    ),
    "missing-field": Case(
        edit(_delete(("subtasks", "put", "state"))),
        "subtasks.put.state",
        "state",
        "missing required field 'state'",
    ),
    "not-utf8": Case(
        b'{"name": "caf\xe9"}',
        "",
        "",
        "the file is not UTF-8 text (bad byte at offset 13)",
    ),
}


def _several(data: dict[str, Any]) -> None:
    data["subtasks"]["get"]["goal"] = "p.in_taxy"
    data["subtasks"]["navigate"]["children"][0]["task"] = "nort"
    data["defaults"]["learner"]["params"] = {"m": "five"}
    data["subtasks"]["put"]["gamma"] = 2


SEVERAL = edit(_several)


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("validate")
    paths = {}
    for name, content in {**{n: c.content for n, c in CASES.items()}, "several": SEVERAL}.items():
        path = folder / f"{name}.json"
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")
        paths[name] = path
    return paths


@pytest.fixture(scope="module")
def batch(files: dict[str, Path]) -> subprocess.CompletedProcess[str]:
    """One ``palm validate`` process over every bad file."""
    return palm("validate", *(str(p) for p in files.values()))


def reports(stderr: str) -> dict[str, list[str]]:
    """stderr split per file: the ``error:`` line of each problem and the lines under it
    (plugin warnings, which another installed plugin may cause, are left out)."""
    out: dict[str, list[str]] = {}
    lines: list[str] | None = None
    for line in stderr.splitlines():
        if line.startswith("warning: "):
            lines = None
        elif line.startswith("error: "):
            lines = out.setdefault(line.removeprefix("error: ").split(": ")[0], [])
            lines.append(line)
        elif lines is not None:
            lines.append(line)
    return out


def test_batch_run_exits_2_without_a_traceback(batch, files) -> None:
    assert batch.returncode == 2
    assert batch.stdout == ""
    assert "Traceback" not in batch.stderr
    assert set(reports(batch.stderr)) == {str(p) for p in files.values()}


@pytest.mark.parametrize("name", list(CASES))
def test_each_bad_file_is_one_clear_error(name: str, batch, files, capsys) -> None:
    path, case = files[name], CASES[name]
    lines = reports(batch.stderr)[str(path)]
    errors = [line for line in lines if line.startswith("error: ")]
    assert len(errors) == 1, lines
    where = f"{path}: {case.path}: " if case.path else f"{path}: "
    assert errors[0].startswith(f"error: {where}{case.message}")
    if case.text:
        assert f"    text: {case.text}" in lines
    # The same file alone, through the command's entry point: exit status 2, same report.
    assert main(["validate", str(path)]) == 2
    alone = capsys.readouterr()
    assert alone.out == ""
    assert reports(alone.err) == {str(path): lines}


def test_the_caret_points_at_the_offending_part(batch, files) -> None:
    lines = reports(batch.stderr)[str(files["attribute-typo"])]
    assert lines[1:] == ["    text: p.in_taxy", "            ^"]
    assert "(its attributes: x, y, in_taxi, goal, fickle_spent)" in lines[0]


def test_every_problem_of_a_file_is_reported(batch, files) -> None:
    path = files["several"]
    errors = [line for line in reports(batch.stderr)[str(path)] if line.startswith("error: ")]
    assert [e.split(": ")[2] for e in errors] == [
        "subtasks.put.gamma",
        "defaults.learner.params.m",
        "subtasks.get.goal",
        "subtasks.navigate.children[0].task",
    ]
    assert all(e.startswith(f"error: {path}: ") for e in errors)


def test_shipped_hierarchies_are_ok() -> None:
    files = [str(HIERARCHIES / f"{name}.json") for name in SHIPPED]
    done = palm("validate", *files)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == [f"ok: {f} (hierarchy)" for f in files]
    assert errors(done.stderr) == ""


def test_good_and_bad_files_together(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(CASES["unknown-domain"].content, encoding="utf-8")
    missing = tmp_path / "missing.json"
    good = HIERARCHIES / "taxi-flat.json"
    done = palm("validate", str(good), str(bad), str(missing))
    assert done.returncode == 2
    assert done.stdout == f"ok: {good} (hierarchy)\n"
    lines = errors(done.stderr).splitlines()
    assert lines[0].startswith(f"error: {bad}: domain: unknown domain 'taxis'")
    assert f"error: {missing}: cannot read the file: No such file or directory" in lines
    assert "Traceback" not in done.stderr


def test_an_experiment_preset_validates_as_an_experiment() -> None:
    preset = ROOT / "palm_framework" / "experiments" / "presets" / "taxi-classic.json"
    done = palm("validate", str(preset))
    assert done.returncode == 0, done.stderr
    assert done.stdout == f"ok: {preset} (experiment)\n"


# ----------------------------------------------------------------------------- schema


@pytest.fixture(scope="module")
def hierarchy_schema() -> dict[str, Any]:
    done = palm("schema", "hierarchy")
    assert done.returncode == 0
    return json.loads(done.stdout)


def test_schema_of_hierarchy_files(hierarchy_schema: dict[str, Any], capsys) -> None:
    schema = hierarchy_schema
    assert main(["schema"]) == 0  # the default kind, in this process
    assert json.loads(capsys.readouterr().out) == schema
    assert schema["title"] == "HierarchySpec"
    assert set(schema["required"]) == {"name", "domain", "subtasks"}
    defs = schema["$defs"]
    assert {"SubtaskSpec", "ChildSpec", "PluginChoice", "Defaults", "PseudoRewardSpec"} <= set(defs)
    subtask = defs["SubtaskSpec"]
    assert set(subtask["required"]) == {"state", "children"}
    assert {
        "params",
        "goal",
        "failure",
        "state",
        "children",
        "share_model_across",
        "planner",
        "learner",
    } <= set(subtask["properties"])
    assert subtask["additionalProperties"] is False
    assert schema["properties"]["subtasks"]["additionalProperties"] == {
        "$ref": "#/$defs/SubtaskSpec"
    }
    child = defs["ChildSpec"]["properties"]
    assert {"task", "args", "for", "when"} == set(child)  # the JSON key is "for", not "for_"
    assert "$schema" in schema["properties"]


def test_schema_of_experiment_files() -> None:
    done = palm("schema", "experiment")
    assert done.returncode == 0
    schema = json.loads(done.stdout)
    assert schema["title"] == "ExperimentSpec"
    assert {"name", "domain", "agents"} <= set(schema["required"])
    # the agents: a union discriminated by kind, one entry shape per registered kind
    items = schema["properties"]["agents"]["items"]
    assert items["discriminator"]["propertyName"] == "kind"
    mapping = items["discriminator"]["mapping"]
    assert {"palm": "#/$defs/PalmSpec", "qlearning": "#/$defs/QLearningSpec"}.items() <= (
        mapping.items()
    )
    assert "hierarchy" in schema["$defs"]["PalmSpec"]["required"]
    assert "hierarchy" not in schema["$defs"]["QLearningSpec"]["properties"]


def test_schema_kind_must_be_known() -> None:
    done = palm("schema", "agents")
    assert done.returncode == 2
    assert "invalid choice: 'agents'" in done.stderr


def test_shipped_hierarchies_conform_to_the_published_schema(
    hierarchy_schema: dict[str, Any],
) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    schema = hierarchy_schema
    for name in SHIPPED:
        jsonschema.validate(
            json.loads((HIERARCHIES / f"{name}.json").read_text(encoding="utf-8")), schema
        )
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({"name": "x", "domain": "taxi", "subtasks": {"r": {}}}, schema)


# ----------------------------------------------------------------------------- show


def test_show_of_an_unknown_hierarchy() -> None:
    done = palm("show", "taxi-exprt")
    assert done.returncode == 2
    assert errors(done.stderr).startswith(
        "error: taxi-exprt: no such file, and unknown hierarchy 'taxi-exprt'"
    )
    assert "did you mean 'taxi-expert'?" in done.stderr
    assert "Traceback" not in done.stderr


def test_show_of_a_bad_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(CASES["attribute-typo"].content, encoding="utf-8")
    done = palm("show", str(bad))
    assert done.returncode == 2
    assert errors(done.stderr).startswith(f"error: {bad}: subtasks.get.goal: class 'passenger'")
    assert "Traceback" not in done.stderr


def test_show_of_a_hierarchy_that_does_not_fit_the_task(tmp_path: Path) -> None:
    path = tmp_path / "single.json"
    path.write_text(
        edit(_set(("subtasks", "navigate", "state", "p"), "passenger.in_taxi")), encoding="utf-8"
    )
    assert palm("show", str(path)).returncode == 0  # one passenger: fine
    done = palm("show", str(path), "--option", "passengers=2")
    assert done.returncode == 2
    assert errors(done.stderr).startswith(
        f"error: {path}: subtasks.navigate.state.p: cannot ground navigate(R) on this task: "
        "'passenger' names a class with 2 objects"
    )
    assert "Traceback" not in done.stderr
