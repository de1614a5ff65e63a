"""Broken third-party plugins beside the real built-ins: each is reported by name and
skipped while the rest load, and ``strict`` (``palm --strict``) turns them into an error.

``test_plugins.py`` covers the loader's rules with the built-ins excluded; this file adds
what only shows with them present or from outside the process: names that collide with a
built-in, import failures of other kinds (a syntax error, a missing dependency), settings
classes that look like pydantic but are not, the command line's report and exit status,
and a broken package really installed by pip into a virtual environment.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import subprocess
import sys
import textwrap
from collections.abc import Callable, Iterator
from importlib import metadata
from pathlib import Path
from typing import Any, TypedDict

import pydantic.v1
import pytest
from pydantic import BaseModel

from palm_framework.domains.taxi import TaxiDomain
from palm_framework.hookspecs import hookimpl
from palm_framework.learners.rmax import RMax
from palm_framework.plugins import ENV_VAR, PluginLoadError, describe, load_plugins

#: the entry points of palm-framework's own plugins this file needs
BUILT_INS = ("taxi", "value_iteration", "rmax", "hierarchies", "palm")
FRAMEWORK = f"palm-framework {metadata.version('palm-framework')}"
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _no_plugin_env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ENV_VAR, raising=False)


# --------------------------------------------------------------------------- plugin sources

TIDY = """
from pydantic import BaseModel, Field

from palm_framework.hookspecs import hookimpl


class TidyPlanner:
    class Settings(BaseModel):
        depth: int = Field(3, description="How deep to look.")

    def __init__(self, settings, rng):
        self.settings = settings

    def plan(self, model, state):
        return model.actions(state)[0]


@hookimpl
def register_planners(register):
    register("tidy_planner", TidyPlanner)
"""

SHADOW = """
from pydantic import BaseModel

from palm_framework.hookspecs import hookimpl


class Impostor:
    class Settings(BaseModel):
        pass

    class Options(BaseModel):
        pass


@hookimpl
def register_learners(register):
    register("rmax", Impostor)


@hookimpl
def register_domains(register):
    register("taxi", Impostor)


@hookimpl
def register_planners(register):
    register("shadow_planner", Impostor)
"""

NOT_PYDANTIC = """
import dataclasses

from palm_framework.hookspecs import hookimpl


@dataclasses.dataclass
class SloppySettings:
    depth: int = 3


class SloppyPlanner:
    Settings = SloppySettings


@hookimpl
def register_planners(register):
    register("sloppy_planner", SloppyPlanner)
"""

RAISES = 'raise RuntimeError("this plugin needs a licence server")\n'


def write_distribution(
    site: Path, dist: str, version: str, modules: dict[str, str], entry_points: dict[str, str]
) -> None:
    """Install a distribution into ``site`` as pip would lay it out: modules and dist-info."""
    for name, source in modules.items():
        (site / f"{name}.py").write_text(textwrap.dedent(source))
    info = site / f"{dist.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
    lines = "".join(f"{name} = {target}\n" for name, target in entry_points.items())
    (info / "entry_points.txt").write_text(f"[palm_framework]\n{lines}")
    importlib.invalidate_caches()


@pytest.fixture()
def site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A site directory on ``sys.path``; modules written to it are forgotten afterwards."""
    folder = tmp_path / "site"
    folder.mkdir()
    monkeypatch.syspath_prepend(str(folder))
    before = set(sys.modules)
    yield folder
    for name in set(sys.modules) - before:
        if getattr(sys.modules[name], "__file__", None) and str(folder) in str(
            sys.modules[name].__file__
        ):
            del sys.modules[name]


def problems_of(registry: Any, plugin: str) -> list[str]:
    return [p.message for p in registry.problems if p.plugin == plugin]


# --------------------------------------------------------------------------- duplicates


def test_a_plugin_cannot_take_a_built_in_name_even_if_it_sorts_first(site: Path) -> None:
    # "aaa-..." sorts before "palm-framework": the built-ins still load first
    write_distribution(site, "aaa-shadow", "2.0", {"aaa_shadow": SHADOW}, {"shadow": "aaa_shadow"})
    registry = load_plugins(only=(*BUILT_INS, "shadow"))

    assert list(registry.plugins) == [*sorted(BUILT_INS), "shadow"]
    assert registry.learner("rmax") is RMax
    assert registry.domain("taxi") is TaxiDomain
    assert (registry.learners["rmax"].plugin, registry.learners["rmax"].package) == (
        "rmax",
        FRAMEWORK,
    )
    assert problems_of(registry, "shadow") == [
        f"domain 'taxi' is already registered by plugin 'taxi' ({FRAMEWORK}); "
        "the one from plugin 'shadow' is ignored",
        f"learner 'rmax' is already registered by plugin 'rmax' ({FRAMEWORK}); "
        "the one from plugin 'shadow' is ignored",
    ]
    assert len(registry.problems) == 2
    # the plugin's other registration is kept
    assert registry.planners["shadow_planner"].package == "aaa-shadow 2.0"

    with pytest.raises(PluginLoadError) as caught:
        load_plugins(strict=True, only=(*BUILT_INS, "shadow"))
    text = str(caught.value)
    assert text.startswith("2 plugin problems:")
    assert text.count("shadow (aaa-shadow 2.0): ") == 2
    assert caught.value.registry.learner("rmax") is RMax


# --------------------------------------------------------------------------- import failures


def test_import_failures_of_every_kind_are_reported_and_the_rest_load(site: Path) -> None:
    write_distribution(
        site,
        "palm-broken",
        "1.0",
        {
            "broken_syntax": "def register_planners(register)\n    pass\n",
            "broken_dependency": "import palm_no_such_dependency\n",
            "broken_raises": RAISES,
            "tidy": TIDY,
        },
        {
            "syntax": "broken_syntax",
            "dependency": "broken_dependency",
            "raises": "broken_raises",
            "attribute": "tidy:no_such_object",
            "tidy": "tidy",
        },
    )
    names = ("syntax", "dependency", "raises", "attribute", "tidy")
    registry = load_plugins(only=(*BUILT_INS, *names))

    found = {p.plugin: p for p in registry.problems}
    assert sorted(found) == ["attribute", "dependency", "raises", "syntax"]
    assert {p.package for p in found.values()} == {"palm-broken 1.0"}
    assert found["syntax"].message.startswith("cannot load 'broken_syntax': SyntaxError: ")
    assert "line 1" in found["syntax"].message
    assert found["dependency"].message == (
        "cannot load 'broken_dependency': "
        "ModuleNotFoundError: No module named 'palm_no_such_dependency'"
    )
    assert found["raises"].message == (
        "cannot load 'broken_raises': RuntimeError: this plugin needs a licence server"
    )
    assert found["attribute"].message.startswith("cannot load 'tidy:no_such_object': Attribute")
    assert all("Traceback" not in p.message for p in found.values())
    for name in found:
        assert not registry.plugins[name].loaded
        assert registry.manager is not None and registry.manager.get_plugin(name) is None
    assert registry.plugins["tidy"].loaded and "tidy_planner" in registry.planners
    assert {"taxi", "value_iteration", "rmax"} <= {
        *registry.domains,
        *registry.planners,
        *registry.learners,
    }

    text = describe(registry)
    assert "syntax  (palm-broken 1.0)  [failed; see problems]" in text
    assert "  planner tidy_planner  (Settings: Settings)" in text
    assert f"taxi  ({FRAMEWORK})\n  domain taxi  (Options: TaxiOptions)" in text

    with pytest.raises(PluginLoadError) as caught:
        load_plugins(strict=True, only=(*BUILT_INS, *names))
    assert [p.plugin for p in caught.value.problems] == [p.plugin for p in registry.problems]
    for name in found:
        assert f"  - {name} (palm-broken 1.0): cannot load" in str(caught.value)


# --------------------------------------------------------------------------- settings


@dataclasses.dataclass
class DataclassSettings:
    depth: int = 3


class TypedDictSettings(TypedDict):
    depth: int


class V1Settings(pydantic.v1.BaseModel):
    depth: int = 3


class GoodSettings(BaseModel):
    depth: int = 3


def planner_with(settings: Any) -> type:
    return type("Planner", (), {"Settings": settings})


def hooks_module(name: str, **hooks: Callable[..., None]) -> Any:
    """A real plugin: a module whose functions are marked hook implementations."""
    import types

    module = types.ModuleType(name)
    for hook, function in hooks.items():
        function.__name__ = hook
        setattr(module, hook, hookimpl(function))
    return module


def test_settings_that_are_not_pydantic_v2_models_are_rejected_by_name() -> None:
    def register_planners(register: Callable[[str, Any], None]) -> None:
        register("v1_planner", planner_with(V1Settings))
        register("dataclass_planner", planner_with(DataclassSettings))
        register("typeddict_planner", planner_with(TypedDictSettings))
        register("good_planner", planner_with(GoodSettings))

    def register_domains(register: Callable[[str, Any], None]) -> None:
        register("v1_domain", type("Domain", (), {"Options": V1Settings}))

    sloppy = hooks_module(
        "sloppy", register_planners=register_planners, register_domains=register_domains
    )
    registry = load_plugins(only=BUILT_INS, extra=[("sloppy", sloppy)])

    assert problems_of(registry, "sloppy") == [
        "domain 'v1_domain': Domain.Options must be a pydantic BaseModel subclass "
        "(a ModelMetaclass)",
        "planner 'v1_planner': Planner.Settings must be a pydantic BaseModel subclass "
        "(a ModelMetaclass)",
        "planner 'dataclass_planner': Planner.Settings must be a pydantic BaseModel subclass "
        "(a type)",
        "planner 'typeddict_planner': Planner.Settings must be a pydantic BaseModel subclass "
        "(a _TypedDictMeta)",
    ]
    assert len(registry.problems) == 4
    assert registry.plugins["sloppy"].loaded  # only the bad registrations are dropped
    assert set(registry.planners) == {"value_iteration", "good_planner"}
    assert "v1_domain" not in registry.domains and "taxi" in registry.domains

    with pytest.raises(PluginLoadError) as caught:
        load_plugins(strict=True, only=BUILT_INS, extra=[("sloppy", sloppy)])
    assert str(caught.value).count("  - sloppy (direct): ") == 4


# --------------------------------------------------------------------------- the command line


def palm(
    *args: str, env: dict[str, str], python: str = sys.executable
) -> subprocess.CompletedProcess[str]:
    """``palm ARGS`` run by ``python`` (the module the ``palm`` script runs)."""
    return subprocess.run(
        [python, "-m", "palm_framework.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        cwd=ROOT,
    )


BROKEN_MODULES = {
    "palm_broken_raises": RAISES,
    "palm_broken_dup": SHADOW,
    "palm_broken_bad": NOT_PYDANTIC,
    "palm_tidy": TIDY,
}
BROKEN_ENTRY_POINTS = {
    "raises_on_import": "palm_broken_raises",
    "duplicate": "palm_broken_dup",
    "not_pydantic": "palm_broken_bad",
    "tidy": "palm_tidy",
}


def check_report(normal: subprocess.CompletedProcess[str], package: str) -> None:
    """What ``palm plugins`` says with the broken plugins: every problem, and the rest."""
    assert normal.returncode == 0, normal.stderr
    out = normal.stdout
    for built_in in ("  domain taxi", "  planner value_iteration", "  learner rmax"):
        assert built_in in out
    assert f"rmax  ({FRAMEWORK})" in out
    assert f"tidy  ({package})\n  planner tidy_planner  (Settings: Settings)" in out
    assert "    depth: int = 3  -- How deep to look." in out
    assert f"raises_on_import  ({package})  [failed; see problems]" in out
    assert "  planner shadow_planner" in out
    # third-party plugins load by distribution, then entry-point name
    problems = out.split("\nProblems:\n", 1)[1].strip("\n").splitlines()
    assert problems == [
        f"  duplicate ({package}): domain 'taxi' is already registered by plugin 'taxi' "
        f"({FRAMEWORK}); the one from plugin 'duplicate' is ignored",
        f"  duplicate ({package}): learner 'rmax' is already registered by plugin 'rmax' "
        f"({FRAMEWORK}); the one from plugin 'duplicate' is ignored",
        f"  not_pydantic ({package}): planner 'sloppy_planner': SloppyPlanner.Settings must "
        "be a pydantic BaseModel subclass (a type)",
        f"  raises_on_import ({package}): cannot load 'palm_broken_raises': "
        "RuntimeError: this plugin needs a licence server",
    ]
    warnings = normal.stderr.splitlines()
    assert len(warnings) == 4 and all(w.startswith("warning: plugin ") for w in warnings)


def check_strict(strict: subprocess.CompletedProcess[str], package: str) -> None:
    """``palm --strict plugins`` fails with one error line per problem and no listing."""
    assert strict.returncode == 2
    assert strict.stdout == ""
    errors = strict.stderr.splitlines()
    assert [e.split(":", 2)[1] for e in errors] == [
        f" plugin duplicate ({package})",
        f" plugin duplicate ({package})",
        f" plugin not_pydantic ({package})",
        f" plugin raises_on_import ({package})",
    ]
    assert errors[-1].endswith("RuntimeError: this plugin needs a licence server")
    assert all(e.startswith("error: plugin ") for e in errors)
    assert "Traceback" not in strict.stderr


def test_palm_plugins_reports_broken_plugins_and_strict_fails(site: Path) -> None:
    write_distribution(site, "palm-broken", "1.0", BROKEN_MODULES, BROKEN_ENTRY_POINTS)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]),
        ENV_VAR: ",".join((*BUILT_INS, *BROKEN_ENTRY_POINTS)),
    }
    check_report(palm("plugins", env=env), "palm-broken 1.0")
    check_strict(palm("--strict", "plugins", env=env), "palm-broken 1.0")


# --------------------------------------------------------------------------- a real install

#: A PEP 517 backend that needs nothing installed: it zips the sources into a wheel.
TINY_BACKEND = r'''
"""Builds a pure-Python wheel of the modules beside this file, with the entry points."""

import base64
import hashlib
import pathlib
import zipfile

NAME, VERSION = "palm_broken_plugins", "1.0"
INFO = f"{NAME}-{VERSION}.dist-info"


def _line(path, data):
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{path},sha256={digest},{len(data)}"


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    root = pathlib.Path(__file__).parent
    files = {p.name: p.read_bytes() for p in root.glob("palm_*.py")}
    files[f"{INFO}/METADATA"] = b"Metadata-Version: 2.1\nName: palm-broken-plugins\nVersion: 1.0\n"
    files[f"{INFO}/WHEEL"] = (
        b"Wheel-Version: 1.0\nGenerator: tiny\nRoot-Is-Purelib: true\nTag: py3-none-any\n"
    )
    files[f"{INFO}/entry_points.txt"] = (root / "entry_points.txt").read_bytes()
    record = [_line(path, data) for path, data in files.items()] + [f"{INFO}/RECORD,,"]
    files[f"{INFO}/RECORD"] = ("\n".join(record) + "\n").encode()
    name = f"{NAME}-{VERSION}-py3-none-any.whl"
    with zipfile.ZipFile(pathlib.Path(wheel_directory) / name, "w") as wheel:
        for path, data in files.items():
            wheel.writestr(path, data)
    return name
'''

TINY_PYPROJECT = """
[build-system]
requires = []
build-backend = "tiny_backend"
backend-path = ["."]

[project]
name = "palm-broken-plugins"
version = "1.0"
"""


def make_venv(where: Path) -> Path:
    """A virtual environment that sees this interpreter's packages; returns its python.

    ``--system-site-packages`` shows the base interpreter's; when the tests themselves run
    in a virtual environment, a ``.pth`` file adds that one's site-packages too.
    """
    subprocess.run(
        [sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(where)],
        check=True,
        timeout=60,
    )
    python = where / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
    purelib = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    if sys.prefix != sys.base_prefix:
        import site as site_module

        lines = [f"import site; site.addsitedir({p!r})" for p in site_module.getsitepackages()]
        Path(purelib, "outer_environment.pth").write_text("\n".join(lines) + "\n")
    return python


@pytest.mark.slow
def test_a_broken_package_installed_by_pip_into_a_virtual_environment(tmp_path: Path) -> None:
    source = tmp_path / "palm-broken-plugins"
    source.mkdir()
    (source / "pyproject.toml").write_text(TINY_PYPROJECT)
    (source / "tiny_backend.py").write_text(TINY_BACKEND)
    for name, text in BROKEN_MODULES.items():
        (source / f"{name}.py").write_text(textwrap.dedent(text))
    lines = "".join(f"{name} = {target}\n" for name, target in BROKEN_ENTRY_POINTS.items())
    (source / "entry_points.txt").write_text(f"[palm_framework]\n{lines}")

    python = make_venv(tmp_path / "venv")
    install = subprocess.run(
        [str(python), "-m", "pip", "install", "--no-deps", "--no-build-isolation", str(source)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1", "PIP_NO_INDEX": "1"},
    )
    assert install.returncode == 0, install.stdout + install.stderr
    with pytest.raises(metadata.PackageNotFoundError):  # installed there, not here
        metadata.distribution("palm-broken-plugins")

    env = {**os.environ, ENV_VAR: ",".join((*BUILT_INS, *BROKEN_ENTRY_POINTS))}
    env.pop("PYTHONPATH", None)
    check_report(palm("plugins", env=env, python=str(python)), "palm-broken-plugins 1.0")
    check_strict(
        palm("--strict", "plugins", env=env, python=str(python)), "palm-broken-plugins 1.0"
    )
