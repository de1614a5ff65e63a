"""The documentation under docs/ stays true to the code.

- every docs/examples/*.json is accepted by the real loader (hierarchy or experiment);
- docs/hierarchy.schema.json and docs/experiment.schema.json are what `palm schema` prints;
- every hierarchy or example file the docs name exists;
- every command output the docs mark as checked is what the command prints now.

A fenced block right after ``<!-- checked-output -->`` starts with a ``$ palm ...`` line and
holds exactly what that command prints (stdout, then stderr); after ``<!-- checked-excerpt -->``
its lines must appear in that order in the output.  The commands run from the repository root
with only the built-in plugins loaded, so other installed plugins cannot change them; the
docs show the repository's path as ``.``.  A ```python block after ``<!-- checked-python -->``
must print the ```text block that follows it.  ``python docs/refresh_outputs.py`` re-pastes
them.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from palm_framework.cli import main
from palm_framework.experiments.config import check_experiment, experiment_model
from palm_framework.hierarchy.loader import check_hierarchy, read_json
from palm_framework.hierarchy.schema import HierarchySpec
from palm_framework.plugins import load_plugins
from palm_framework.testing import built_in_plugins

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
EXAMPLES = sorted((DOCS / "examples").glob("*.json"))
PAGES = sorted(DOCS.glob("*.md"))
#: palm-framework's own plugins, and no other installed one (docs/refresh_outputs.py too).
BUILT_INS = ",".join(built_in_plugins())
#: The repository's path as the quoted outputs show it.
DOCS_ROOT = "."


@pytest.fixture(scope="module")
def registry():
    return load_plugins(only=BUILT_INS.split(","))


def test_there_are_examples() -> None:
    assert len(EXAMPLES) >= 2, "docs/examples/ should hold the worked examples"


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_is_valid(path: Path, registry) -> None:
    data = read_json(path)
    if isinstance(data, dict) and "agents" in data:
        experiment = check_experiment(data, str(path), registry)
        assert experiment.agents
    elif isinstance(data, dict) and data.get("format") == "palm-task-graph":
        from palm_framework.discovery.phase2 import to_hierarchy
        from palm_framework.discovery.task_graph import check_structure, read_task_graph

        graph, _ = read_task_graph(path)
        domain = registry.domain(graph.domain)()
        check_structure(graph, domain.primitives, str(path))
        hierarchy = check_hierarchy(to_hierarchy(graph, domain), str(path), registry)
        assert hierarchy.root == graph.root
    else:
        hierarchy = check_hierarchy(data, str(path), registry)
        assert hierarchy.root in hierarchy.subtasks


@pytest.mark.parametrize("file", ["hierarchy.schema.json", "experiment.schema.json"])
def test_published_schema_is_current(file: str, registry) -> None:
    published = json.loads((DOCS / file).read_text(encoding="utf-8"))
    kind = file.split(".")[0]
    # an experiment's agents: the built-in agent kinds' entries
    model = HierarchySpec if kind == "hierarchy" else experiment_model(registry)
    assert published == model.model_json_schema(by_alias=True), (
        f"docs/{file} is stale: run `PALM_PLUGINS={BUILT_INS} palm schema {kind} > docs/{file}`"
    )


def test_shipped_hierarchies_point_at_the_published_schema() -> None:
    for path in sorted((ROOT / "hierarchies").glob("*.json")):
        target = json.loads(path.read_text(encoding="utf-8")).get("$schema")
        if target is not None:
            assert (path.parent / target).resolve().is_file(), f"{path.name}: $schema {target}"


# Paths of hierarchy and example files as the docs write them.
_FILE = re.compile(
    r"(?<![\w/.-])((?:\.\./)?(?:docs/)?(?:hierarchies|examples)/[\w./-]+\.jsonl?)(?!\w)"
)


def _referenced_files() -> list[tuple[str, str]]:
    found = []
    for page in PAGES:
        for name in sorted(set(_FILE.findall(page.read_text(encoding="utf-8")))):
            found.append((page.name, name))
    return found


def test_docs_name_hierarchy_files() -> None:
    assert any(name.startswith("hierarchies/") for _, name in _referenced_files())


@pytest.mark.parametrize(("page", "name"), _referenced_files(), ids=lambda v: str(v))
def test_referenced_file_exists(page: str, name: str) -> None:
    candidates = [ROOT / name, DOCS / name]
    assert any(c.resolve().is_file() for c in candidates), f"docs/{page} names {name}"


def test_examples_are_all_described() -> None:
    text = "\n".join(p.read_text(encoding="utf-8") for p in PAGES)
    for path in EXAMPLES:
        assert f"examples/{path.name}" in text, f"no page of docs/ mentions {path.name}"


def test_taxi_vocabulary_is_complete() -> None:
    from palm_framework.domains.taxi import TaxiDomain

    text = (DOCS / "hierarchy-language.md").read_text(encoding="utf-8")
    section = text.split("### The Taxi vocabulary", 1)[1].split("\n### ", 1)[0]
    for cls in TaxiDomain.classes.values():
        assert f"`{cls.name}`" in section
        for attr, kind in cls.attributes.items():
            assert f"`{attr}: {kind}`" in section, f"{cls.name}.{attr}"
    for name in [*TaxiDomain.primitives, *TaxiDomain.helpers]:
        assert f"`{name}" in section, name


# Checked command outputs ----------------------------------------------------------------

_BLOCK = re.compile(r"<!-- checked-(output|excerpt) -->\s*\n```[^\n]*\n(.*?)\n```", re.S)


def _checked_blocks() -> list[tuple[str, str, str, str]]:
    blocks = []
    for page in PAGES:
        for mode, body in _BLOCK.findall(page.read_text(encoding="utf-8")):
            first, _, rest = body.partition("\n")
            assert first.startswith("$ palm "), f"docs/{page.name}: checked block without $ palm"
            blocks.append((page.name, mode, first[2:], rest))
    return blocks


def test_docs_have_checked_outputs() -> None:
    assert len(_checked_blocks()) >= 3


def _run(command: str) -> str:
    env = {**os.environ, "PALM_PLUGINS": BUILT_INS}
    args = shlex.split(command)
    done = subprocess.run(
        [sys.executable, "-m", "palm_framework.cli", *args[1:]],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=300,
    )
    return (done.stdout + done.stderr).replace(str(ROOT), DOCS_ROOT)


@pytest.mark.parametrize(
    ("page", "mode", "command", "expected"), _checked_blocks(), ids=lambda v: str(v)[:60]
)
def test_checked_output_is_current(page: str, mode: str, command: str, expected: str) -> None:
    actual = _run(command).rstrip("\n")
    hint = (
        f"docs/{page} quotes stale output of `{command}`; "
        "run `python docs/refresh_outputs.py` (or paste the output by hand)"
    )
    if mode == "output":
        assert actual == expected.rstrip("\n"), hint
    else:
        lines = iter(actual.splitlines())
        for line in expected.splitlines():
            assert any(line == have for have in lines), f"{hint} (missing: {line!r})"


def _python_blocks() -> list[tuple[str, str, str]]:
    refresh = _refresh_outputs()
    return [
        (page.name, m[2], m[4])
        for page in PAGES
        for m in refresh.PYTHON_BLOCK.finditer(page.read_text(encoding="utf-8"))
    ]


def _refresh_outputs():
    """docs/refresh_outputs.py, whose runner the checks share."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("refresh_outputs", DOCS / "refresh_outputs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(("page", "code", "expected"), _python_blocks(), ids=lambda v: str(v)[:40])
def test_python_example_prints_what_the_docs_say(page: str, code: str, expected: str) -> None:
    """A ```python block after ``<!-- checked-python -->`` prints the ```text block after it."""
    if "gymnasium" in code:
        pytest.importorskip("gymnasium")
    actual = _refresh_outputs().run_python(code)
    assert actual == expected.rstrip("\n"), (
        f"docs/{page}: an example's printed output is stale; run `python docs/refresh_outputs.py`"
    )


def test_broken_example_fails_with_exit_status_2(capsys) -> None:
    broken = DOCS / "examples" / "broken" / "taxi-broken.json"
    assert main(["validate", str(broken)]) == 2
    assert "error:" in capsys.readouterr().err
