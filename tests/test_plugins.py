"""Plugin loading with real plugins: modules and classes with hook implementations, and a fake
distribution installed on ``sys.path`` so that importlib.metadata really discovers it.

The built-in plugins are excluded (``only=`` or ``PALM_PLUGINS``) wherever their presence
would matter, so these tests pass whether or not they import yet.
"""

from __future__ import annotations

import sys
import textwrap
import types
from collections.abc import Callable, Iterator
from importlib import metadata
from pathlib import Path
from typing import Any

import pytest
from pydantic import BaseModel, Field, ValidationError

from palm_framework.hookspecs import hookimpl
from palm_framework.plugins import (
    ENV_VAR,
    PluginLoadError,
    PluginProblem,
    PluginRegistry,
    Registered,
    UnknownPluginError,
    default_registry,
    describe,
    load_plugins,
    make_plugin_manager,
    settings_model,
    validate_settings,
)

# --------------------------------------------------------------------------- real plugins


class GreedyPlanner:
    """A planner class as a plugin ships it: pydantic ``Settings`` as a class attribute."""

    class Settings(BaseModel):
        horizon: int = Field(10, description="How many steps to look ahead.")
        epsilon: float = Field(0.05, ge=0, le=1, description="Exploration rate.")
        tags: list[str] = Field(default_factory=list)
        label: str = Field(description="Required, so it has no default.")

    def __init__(self, settings: BaseModel, rng: Any) -> None:
        self.settings = settings

    def plan(self, model: Any, state: int) -> int:
        return 0


class CountLearner:
    class Settings(BaseModel):
        threshold: int = Field(5, description="Visits before a pair is known.")


class GridDomain:
    name = "grid"

    class Options(BaseModel):
        size: int = Field(5, description="Side of the grid.")


class NotPydanticPlanner:
    Settings = dict  # not a pydantic model


class NoSettingsLearner:
    pass


class NoOptionsDomain:
    Settings = GridDomain.Options  # a domain needs ``Options``, not ``Settings``


def make_module(name: str, **hooks: Callable[..., None]) -> types.ModuleType:
    """A real plugin module whose functions are the given hook implementations."""
    module = types.ModuleType(name)
    for hook_name, function in hooks.items():
        function.__name__ = hook_name
        setattr(module, hook_name, hookimpl(function))
    return module


@pytest.fixture()
def hierarchy_file(tmp_path: Path) -> Path:
    path = tmp_path / "grid_flat.json"
    path.write_text('{"domain": "grid"}')
    return path


@pytest.fixture()
def good_module(hierarchy_file: Path) -> types.ModuleType:
    def register_domains(register: Callable[[str, Any], None]) -> None:
        register("grid", GridDomain)

    def register_planners(register: Callable[[str, Any], None]) -> None:
        register("greedy", GreedyPlanner)
        register("value_iteration", GreedyPlanner)

    def register_learners(register: Callable[[str, Any], None]) -> None:
        register("count", CountLearner)

    def register_hierarchies(register: Callable[[str, Any], None]) -> None:
        register("grid_flat", hierarchy_file)

    return make_module(
        "good_plugin",
        register_domains=register_domains,
        register_planners=register_planners,
        register_learners=register_learners,
        register_hierarchies=register_hierarchies,
    )


class ClassPlugin:
    """A plugin given as a class of hook methods (instantiated by the loader)."""

    @hookimpl
    def register_planners(self, register: Callable[[str, Any], None]) -> None:
        register("class_planner", GreedyPlanner)


@pytest.fixture(autouse=True)
def _no_plugin_env(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(ENV_VAR, raising=False)


def messages(registry: PluginRegistry, plugin: str | None = None) -> list[str]:
    return [p.message for p in registry.problems if plugin is None or p.plugin == plugin]


# --------------------------------------------------------------------------- a fake distribution


@pytest.fixture()
def installed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """Install ``mypkg 1.0`` for real: a dist-info with entry points, and its modules.

    ``mypkg_broken`` raises on import, ``mypkg_good`` registers a planner, ``mypkg_typo``
    points at a module that does not exist.
    """
    site = tmp_path / "site"
    site.mkdir()
    dist_info = site / "mypkg-1.0.dist-info"
    dist_info.mkdir()
    (dist_info / "METADATA").write_text("Metadata-Version: 2.1\nName: mypkg\nVersion: 1.0\n")
    (dist_info / "entry_points.txt").write_text(
        "[palm_framework]\n"
        "mybroken = mypkg_broken\n"
        "mygood = mypkg_good\n"
        "mymissing = mypkg_not_there\n"
    )
    (site / "mypkg_broken.py").write_text('raise RuntimeError("the plugin is broken on purpose")\n')
    (site / "mypkg_good.py").write_text(
        textwrap.dedent(
            """
            from pydantic import BaseModel

            from palm_framework.hookspecs import hookimpl


            class Planner:
                class Settings(BaseModel):
                    depth: int = 3


            @hookimpl
            def register_planners(register):
                register("mypkg_planner", Planner)
            """
        )
    )
    monkeypatch.syspath_prepend(str(site))
    yield site
    for module in ("mypkg_broken", "mypkg_good", "mypkg_not_there"):
        sys.modules.pop(module, None)


MYPKG = ["mybroken", "mygood", "mymissing"]


def test_fake_distribution_is_discovered_and_broken_plugin_reported(installed: Path) -> None:
    names = {ep.name for ep in metadata.entry_points(group="palm_framework")}
    assert set(MYPKG) <= names

    extra_ok = make_module(
        "extra_ok", register_domains=lambda register: register("grid", GridDomain)
    )
    registry = load_plugins(only=MYPKG, extra=[("extra_ok", extra_ok)])

    broken = [p for p in registry.problems if p.plugin == "mybroken"]
    assert len(broken) == 1
    assert broken[0].package == "mypkg 1.0"
    assert "RuntimeError: the plugin is broken on purpose" in broken[0].message
    assert "Traceback" not in broken[0].message
    missing = [p for p in registry.problems if p.plugin == "mymissing"]
    assert len(missing) == 1
    assert "ModuleNotFoundError" in missing[0].message
    assert len(registry.problems) == 2

    # the others still load, with their distribution named
    record = registry.planners["mypkg_planner"]
    assert (record.plugin, record.package) == ("mygood", "mypkg 1.0")
    assert registry.domain("grid") is GridDomain
    assert registry.domains["grid"].package == "(direct)"
    assert registry.plugins["mygood"].loaded
    assert not registry.plugins["mybroken"].loaded


def test_palm_plugins_restricts_loading(installed: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(ENV_VAR, " mygood , nosuch_plugin,,")
    registry = load_plugins()
    assert list(registry.plugins) == ["mygood"]  # no built-ins, no broken mypkg plugins
    assert list(registry.planners) == ["mypkg_planner"]
    assert len(registry.problems) == 1
    problem = registry.problems[0]
    assert problem.plugin == "nosuch_plugin"
    assert ENV_VAR in problem.message

    # ``only`` wins over the variable
    registry = load_plugins(only=["mybroken"])
    assert list(registry.plugins) == ["mybroken"]
    assert [p.plugin for p in registry.problems] == ["mybroken"]


def test_palm_plugins_suggests_an_installed_name(
    installed: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(ENV_VAR, "mygod")
    registry = load_plugins()
    assert registry.plugins == {}
    assert messages(registry, "mygod") == [
        "named in PALM_PLUGINS but no installed plugin has that name; did you mean 'mygood'?"
    ]


def test_strict_with_installed_distribution(installed: Path) -> None:
    with pytest.raises(PluginLoadError) as caught:
        load_plugins(strict=True, only=MYPKG)
    text = str(caught.value)
    assert "2 plugin problems" in text
    assert "mybroken (mypkg 1.0)" in text
    assert "mymissing (mypkg 1.0)" in text
    assert "mypkg_planner" in caught.value.registry.planners


# --------------------------------------------------------------------------- direct plugins


def test_good_plugin_registers_everything(good_module: types.ModuleType, hierarchy_file: Path):
    registry = load_plugins(only=(), extra=[("good", good_module), ("cls", ClassPlugin)])
    assert registry.problems == []
    assert registry.domain("grid") is GridDomain
    assert registry.planner("greedy") is GreedyPlanner
    assert registry.planner("class_planner") is GreedyPlanner
    assert registry.learner("count") is CountLearner
    assert registry.hierarchy("grid_flat") == hierarchy_file.resolve()
    assert registry.planners["greedy"] == Registered(
        "planner", "greedy", GreedyPlanner, "good", "(direct)"
    )
    assert registry.planners["class_planner"].plugin == "cls"
    assert registry.manager is not None
    assert registry.manager.get_plugin("good") is good_module


def test_only_empty_loads_no_entry_points() -> None:
    registry = load_plugins(only=())
    assert registry.plugins == {}
    assert registry.problems == []


def test_hook_that_raises_discards_the_plugins_partial_registrations(
    good_module: types.ModuleType,
) -> None:
    def register_planners(register: Callable[[str, Any], None]) -> None:
        register("half_planner", GreedyPlanner)

    def register_learners(register: Callable[[str, Any], None]) -> None:
        register("half_learner", CountLearner)
        raise ValueError("learner table corrupt")

    half = make_module(
        "half", register_planners=register_planners, register_learners=register_learners
    )
    registry = load_plugins(only=(), extra=[("half", half), ("good", good_module)])

    assert [str(p) for p in registry.problems] == [
        "half (direct): register_learners raised ValueError: learner table corrupt"
    ]
    assert "half_planner" not in registry.planners
    assert "half_learner" not in registry.learners
    assert "greedy" in registry.planners  # the rest still load
    assert not registry.plugins["half"].loaded
    assert registry.manager is not None and registry.manager.get_plugin("half") is None


def test_even_system_exit_in_a_hook_is_reported() -> None:
    def register_domains(register: Callable[[str, Any], None]) -> None:
        sys.exit(3)

    registry = load_plugins(
        only=(), extra=[("quitter", make_module("q", register_domains=register_domains))]
    )
    assert messages(registry) == ["register_domains raised SystemExit: 3"]


def test_duplicate_name_keeps_the_first_and_names_both(good_module: types.ModuleType) -> None:
    def register_planners(register: Callable[[str, Any], None]) -> None:
        register("greedy", CountLearner)
        register("own", GreedyPlanner)
        register("own", CountLearner)

    rival = make_module("rival", register_planners=register_planners)
    registry = load_plugins(only=(), extra=[("good", good_module), ("rival", rival)])

    assert registry.planners["greedy"].obj is GreedyPlanner
    assert registry.planners["greedy"].plugin == "good"
    assert registry.planners["own"].obj is GreedyPlanner
    problems = [p for p in registry.problems if p.plugin == "rival"]
    assert len(problems) == 2
    assert "'good'" in problems[0].message and "'rival'" in problems[0].message
    assert "planner 'greedy'" in problems[0].message
    assert "registered twice" in problems[1].message


def test_duplicate_plugin_name_is_reported(good_module: types.ModuleType) -> None:
    registry = load_plugins(only=(), extra=[("good", good_module), ("good", ClassPlugin)])
    assert "class_planner" not in registry.planners
    assert len(registry.problems) == 1
    assert "plugin name 'good' is already taken" in registry.problems[0].message


def test_settings_must_be_pydantic_models(good_module: types.ModuleType, tmp_path: Path) -> None:
    def register_domains(register: Callable[[str, Any], None]) -> None:
        register("no_options", NoOptionsDomain)
        register("fine_domain", GridDomain)

    def register_planners(register: Callable[[str, Any], None]) -> None:
        register("dict_settings", NotPydanticPlanner)
        register("settings_instance", types.SimpleNamespace(Settings=GridDomain.Options()))

    def register_learners(register: Callable[[str, Any], None]) -> None:
        register("no_settings", NoSettingsLearner)

    def register_hierarchies(register: Callable[[str, Any], None]) -> None:
        register("gone", tmp_path / "missing.json")
        register("not_a_path", 42)

    sloppy = make_module(
        "sloppy",
        register_domains=register_domains,
        register_planners=register_planners,
        register_learners=register_learners,
        register_hierarchies=register_hierarchies,
    )
    registry = load_plugins(only=(), extra=[("sloppy", sloppy), ("good", good_module)])

    found = messages(registry, "sloppy")
    assert len(found) == len(registry.problems) == 6
    assert "domain 'no_options': NoOptionsDomain.Options must be a pydantic BaseModel" in found[0]
    assert "planner 'dict_settings': NotPydanticPlanner.Settings must be" in found[1]
    assert "(a type)" in found[1]
    assert "planner 'settings_instance'" in found[2] and "(a Options)" in found[2]
    assert "learner 'no_settings'" in found[3] and "(missing)" in found[3]
    assert found[4] == f"hierarchy 'gone': file not found: {tmp_path / 'missing.json'}"
    assert found[5] == "hierarchy 'not_a_path': expected a path, got int"
    # the bad registrations are dropped, the plugin's good one and other plugins are kept
    assert set(registry.domains) == {"fine_domain", "grid"}
    assert set(registry.planners) == {"greedy", "value_iteration"}
    assert set(registry.learners) == {"count"}


def test_unknown_hook_name_is_reported() -> None:
    typo = make_module("typo", register_planer=lambda register: None)
    registry = load_plugins(only=(), extra=[("typo", typo)])
    assert len(registry.problems) == 1
    assert "implements unknown hook 'register_planer'" in registry.problems[0].message


def test_hook_with_wrong_argument_name_is_reported() -> None:
    wrong = make_module("wrong", register_planners=lambda reg: None)
    registry = load_plugins(only=(), extra=[("wrong", wrong)])
    assert len(registry.problems) == 1
    assert registry.problems[0].message.startswith("cannot register: PluginValidationError")


def test_strict_raises_listing_every_problem(good_module: types.ModuleType) -> None:
    def register_planners(register: Callable[[str, Any], None]) -> None:
        register("greedy", GreedyPlanner)
        register("no_settings", NoSettingsLearner)

    def boom(register: Callable[[str, Any], None]) -> None:
        raise KeyError("boom")

    extra = [
        ("good", good_module),
        ("dup", make_module("dup", register_planners=register_planners)),
        ("boom", make_module("boom", register_domains=boom)),
    ]
    with pytest.raises(PluginLoadError) as caught:
        load_plugins(strict=True, only=["not_installed"], extra=extra)
    error = caught.value
    assert len(error.problems) == 4
    text = str(error)
    assert text.startswith("4 plugin problems:")
    for problem in error.problems:
        assert str(problem) in text
    assert "not_installed (not installed)" in text
    assert "planner 'greedy' is already registered by plugin 'good'" in text
    assert "planner 'no_settings': NoSettingsLearner.Settings must be" in text
    assert "boom (direct): register_domains raised KeyError: 'boom'" in text

    # not strict: same problems, no exception
    assert load_plugins(only=["not_installed"], extra=extra).problems == error.problems


def test_builtin_package_label_for_direct_palm_modules() -> None:
    from palm_framework import hookspecs

    registry = load_plugins(only=(), extra=[("specs", hookspecs)])
    assert registry.plugins["specs"].package == "(built in)"


# --------------------------------------------------------------------------- lookups


def test_unknown_name_lists_known_names_and_suggests(good_module: types.ModuleType) -> None:
    registry = load_plugins(only=(), extra=[("good", good_module)])
    with pytest.raises(UnknownPluginError) as caught:
        registry.planner("vi")
    assert str(caught.value) == (
        "unknown planner 'vi'; known: greedy, value_iteration; did you mean 'value_iteration'?"
    )
    assert caught.value.known == ["greedy", "value_iteration"]
    with pytest.raises(LookupError, match=r"did you mean 'greedy'\?"):
        registry.planner("gredy")
    with pytest.raises(UnknownPluginError, match=r"^unknown learner 'zzz'; known: count$"):
        registry.learner("zzz")
    with pytest.raises(UnknownPluginError, match="known: grid_flat; did you mean 'grid_flat'"):
        registry.hierarchy("grid")
    with pytest.raises(UnknownPluginError, match=r"known: \(none\)$"):
        PluginRegistry().domain("taxi")


# --------------------------------------------------------------------------- describe


def test_describe_lists_plugins_things_and_settings(good_module: types.ModuleType) -> None:
    broken = make_module("broken", register_learners=lambda register: 1 / 0)
    registry = load_plugins(
        only=(), extra=[("good", good_module), ("broken", broken), ("empty", make_module("e"))]
    )
    text = describe(registry)
    assert "good  (direct)" in text
    assert "  domain grid  (Options: Options)" in text
    assert "    size: int = 5  -- Side of the grid." in text
    assert "  planner greedy  (Settings: Settings)" in text
    assert "    horizon: int = 10  -- How many steps to look ahead." in text
    assert "    epsilon: float = 0.05  -- Exploration rate." in text
    assert "    tags: list[str] = list()" in text
    assert "    label: str = (required)  -- Required, so it has no default." in text
    assert "  learner count  (Settings: Settings)" in text
    assert "    threshold: int = 5" in text
    assert "  hierarchy grid_flat: " in text
    assert "broken  (direct)  [failed; see problems]" in text
    assert "empty  (direct)\n  (registers nothing)" in text
    problems = text.split("Problems:\n", 1)[1]
    assert "broken (direct): register_learners raised ZeroDivisionError: division by zero" in (
        problems
    )


def test_describe_without_problems_has_no_problem_section(good_module: types.ModuleType):
    text = describe(load_plugins(only=(), extra=[("good", good_module)]))
    assert "Problems" not in text
    assert describe(PluginRegistry()) == "No plugins loaded.\n"


# --------------------------------------------------------------------------- settings


def test_settings_model_and_validation(good_module: types.ModuleType) -> None:
    registry = load_plugins(only=(), extra=[("good", good_module)])
    assert settings_model(GreedyPlanner) is GreedyPlanner.Settings
    assert settings_model(GridDomain) is GridDomain.Options
    assert settings_model(registry.domains["grid"]) is GridDomain.Options
    with pytest.raises(TypeError, match="Options"):
        settings_model(NoOptionsDomain, "domain")
    with pytest.raises(TypeError):
        settings_model(NoSettingsLearner)

    settings = validate_settings(GreedyPlanner, {"label": "x", "horizon": 3})
    assert isinstance(settings, GreedyPlanner.Settings)
    assert (settings.horizon, settings.epsilon) == (3, 0.05)
    assert validate_settings(GridDomain, None) == GridDomain.Options()

    with pytest.raises(ValidationError) as caught:
        validate_settings(GreedyPlanner, {"label": "x", "epsilon": 2})
    assert caught.value.errors()[0]["loc"] == ("epsilon",)

    with pytest.raises(ValidationError) as caught:
        validate_settings(GreedyPlanner, {"label": "x", "horizn": 3})
    error = caught.value.errors()[0]
    assert (error["type"], error["loc"]) == ("extra_forbidden", ("horizn",))
    assert validate_settings(GreedyPlanner, {"label": "x", "horizn": 3}, forbid_unknown=False)


def test_validate_settings_respects_an_explicit_extra_policy() -> None:
    class Lenient:
        class Settings(BaseModel, extra="ignore"):
            a: int = 1

    assert validate_settings(Lenient, {"a": 2, "b": 3}).a == 2


# --------------------------------------------------------------------------- manager and cache


def test_plugin_manager_knows_the_hook_specs() -> None:
    manager = make_plugin_manager()
    for hook in (
        "register_domains",
        "register_planners",
        "register_learners",
        "register_hierarchies",
    ):
        assert getattr(manager.hook, hook).has_spec()


def test_default_registry_is_cached_and_never_raises(
    installed: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(ENV_VAR, "mygood,mybroken")
    default_registry.cache_clear()
    try:
        first = default_registry()
        assert default_registry() is first
        assert "mypkg_planner" in first.planners
        assert [p.plugin for p in first.problems] == ["mybroken"]
    finally:
        default_registry.cache_clear()


def test_problem_str() -> None:
    assert str(PluginProblem("p", "pkg 1.0", "bad")) == "p (pkg 1.0): bad"
