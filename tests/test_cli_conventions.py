"""What a command-line user expects: ``palm --version`` (one source of the version),
``--option KEY=VALUE`` on ``palm run`` and ``palm optimum`` as on ``palm show``, and a
plugin-API version that a plugin can require."""

from __future__ import annotations

import csv
import json
import tomllib
import types
from importlib import metadata
from pathlib import Path

import pytest

import palm_framework
from palm_framework.cli import main
from palm_framework.hookspecs import hookimpl
from palm_framework.plugin_api import api_problem, parse_api
from palm_framework.plugins import load_plugins

ROOT = Path(__file__).resolve().parent.parent


def test_the_version_has_one_source(capsys) -> None:
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "version" not in pyproject["project"] and "version" in pyproject["project"]["dynamic"]
    assert pyproject["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "palm_framework.__version__"
    }
    assert metadata.version("palm-framework") == palm_framework.__version__
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    major, minor = palm_framework.PLUGIN_API
    assert capsys.readouterr().out == (
        f"palm {palm_framework.__version__} (plugin API {major}.{minor})\n"
    )


def optimum_lines(capsys, *args: str) -> list[str]:
    assert main(["optimum", "taxi-small", *args]) == 0
    return [line for line in capsys.readouterr().out.splitlines() if "taxi-flat" in line]


def test_optimum_takes_options_over_the_experiments(capsys) -> None:
    (small,) = optimum_lines(capsys)
    (classic,) = optimum_lines(capsys, "--option", "layout=classic")
    assert small.split()[2] == "6.0000" and classic.split()[2] == "15.0000"


def test_a_bad_option_is_refused_by_name(capsys) -> None:
    assert main(["optimum", "taxi-small", "--option", "layot=classic"]) == 2
    err = capsys.readouterr().err
    assert "error: command line: --option.layot: unknown field 'layot'" in err
    assert "did you mean 'layout'?" in err
    assert main(["run", "taxi-small", "--option", "passengers"]) == 2
    assert "--option: expected KEY=VALUE" in capsys.readouterr().err


def test_run_takes_options_and_records_them(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    args = [
        "run",
        "taxi-small",
        "--agents",
        "rmax-flat",
        "--trials",
        "1",
        "--episodes",
        "2",
        "--jobs",
        "1",
        "--quiet",
        "--no-plot",
        "--out",
        str(out),
    ]
    assert main([*args, "--option", "layout=classic", "--option", "step_cap=40"]) == 0
    capsys.readouterr()
    spec = json.loads((out / "experiment.json").read_text())
    assert spec["options"] == {"layout": "classic", "step_cap": 40}
    with (out / "episodes.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2 and int(rows[0]["steps"]) == 40  # the classic grid, capped at 40
    assert main(["run", "--resume", str(out), "--option", "layout=small", "--quiet"]) == 2
    assert "--option: conflicts with --resume" in capsys.readouterr().err


# --------------------------------------------------------------------------- plugin API


def plugin_requiring(api: object) -> types.ModuleType:
    module = types.ModuleType("needs_api")
    module.PALM_PLUGIN_API = api  # type: ignore[attr-defined]

    @hookimpl
    def register_hierarchies(register) -> None:
        register("needs-api", ROOT / "hierarchies" / "taxi-flat.json")

    module.register_hierarchies = register_hierarchies  # type: ignore[attr-defined]
    return module


@pytest.mark.parametrize("api", [palm_framework.PLUGIN_API, "1.0", [1], (1, 0)])
def test_a_plugin_requiring_this_api_loads(api) -> None:
    registry = load_plugins(only=[], extra=[("needs", plugin_requiring(api))])
    assert registry.problems == [] and "needs-api" in registry.hierarchies


def test_a_plugin_requiring_a_newer_api_is_refused_with_the_fix() -> None:
    major, minor = palm_framework.PLUGIN_API
    for newer in [(major, minor + 1), (major + 1, 0)]:
        registry = load_plugins(only=[], extra=[("needs", plugin_requiring(newer))])
        (problem,) = registry.problems
        assert "needs-api" not in registry.hierarchies
        assert problem.message == (
            f"requires plugin API {newer[0]}.{newer[1]}, but palm-framework "
            f"{palm_framework.__version__} provides plugin API {major}.{minor}; upgrade "
            "palm-framework (pip install -U palm-framework) or install an older release of "
            "this plugin"
        )
    with pytest.raises(Exception, match="requires plugin API"):
        load_plugins(strict=True, only=[], extra=[("needs", plugin_requiring((major + 1, 0)))])


def test_an_older_major_or_a_malformed_requirement_is_refused() -> None:
    assert "was written for plugin API 0.3" in api_problem(
        plugin_requiring((0, 3)), provided=(1, 0)
    )
    assert "is not a version" in api_problem(plugin_requiring("one"))
    assert api_problem(types.ModuleType("undeclared")) is None
    assert parse_api("2.5") == (2, 5) and parse_api((3,)) == (3, 0)
    for bad in ["1.2.3", (True, 0), (-1, 0), 1.0]:
        with pytest.raises(ValueError):
            parse_api(bad)


def test_the_example_plugin_declares_the_api_it_needs() -> None:
    import palm_example.plugin

    assert parse_api(palm_example.plugin.PALM_PLUGIN_API) <= palm_framework.PLUGIN_API
