"""Checking what plugins registered: by name, by plugin, or everything; and pytest helpers.

A plugin's own tests can check everything it registers in one line::

    from palm_framework.testing import assert_plugin_passes

    def test_my_plugin_passes_the_checkers():
        assert_plugin_passes("my_plugin")

or one test per registered thing, so a failure names it::

    import pytest
    from palm_framework.testing import assert_checks_pass, check_cases, check_registered

    @pytest.mark.parametrize("record", check_cases("my_plugin"))
    def test_checks(record):
        assert_checks_pass(check_registered(record))
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import metadata
from typing import Any

from palm_framework.plugins import (
    ENTRY_POINT_GROUP,
    KINDS,
    OWN_DISTRIBUTION,
    Kind,
    PluginRegistry,
    Registered,
    UnknownPluginError,
    default_registry,
)
from palm_framework.testing.agents import check_agent
from palm_framework.testing.domains import check_domain
from palm_framework.testing.learners import check_learner
from palm_framework.testing.planners import check_planner
from palm_framework.testing.report import CheckReport, CheckResult, assert_checks_pass

#: The kinds the checkers know, in the order they run (other kinds are listed, skipped).
CHECKED_KINDS: tuple[Kind, ...] = ("domain", "planner", "learner", "hierarchy", "agent")


def built_in_plugins() -> list[str]:
    """The entry-point names palm-framework itself declares (``taxi``, ``rmax``, ...)."""
    names = []
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        dist = getattr(ep, "dist", None)
        dist_name = (dist.metadata["Name"] if dist is not None else "") or ""
        if dist_name.lower().replace("_", "-") == OWN_DISTRIBUTION:
            names.append(ep.name)
    return sorted(set(names))


def check_registered(
    record: Registered, registry: PluginRegistry | None = None, **options: Any
) -> CheckReport:
    """Run the checker of ``record``'s kind on it; ``options`` go to that checker."""
    if record.kind == "domain":
        return check_domain(record.obj, name=record.name, **options)
    if record.kind == "planner":
        return check_planner(record.obj, name=record.name, **options)
    if record.kind == "learner":
        return check_learner(record.obj, name=record.name, **options)
    if record.kind == "hierarchy":
        return check_hierarchy_file(record, registry or default_registry())
    if record.kind == "agent":
        return check_agent(record.obj, record.name, registry or default_registry(), **options)
    report = CheckReport(record.kind, record.name)
    report.results.append(CheckResult("checks", skipped=f"no checker for {record.kind}s yet"))
    return report


def check_hierarchy_file(record: Registered, registry: PluginRegistry) -> CheckReport:
    """A registered hierarchy: it loads and passes ``palm validate``'s checks."""
    from palm_framework.errors import ProblemsError
    from palm_framework.hierarchy.loader import load_hierarchy

    report = CheckReport("hierarchy", record.name)
    try:
        hierarchy = load_hierarchy(str(record.obj), registry)
    except ProblemsError as err:
        problems = tuple(str(p) for p in err.problems)
        report.results.append(CheckResult("loads and validates", problems))
        return report
    report.results.append(CheckResult("loads and validates"))
    notes = tuple(str(n) for n in hierarchy.notes)
    if notes:
        report.results.append(CheckResult("validates without warnings", notes))
    return report


def records_of(target: str, registry: PluginRegistry) -> list[Registered]:
    """What ``target`` names: ``all``; a plugin (entry point) or its distribution; or a
    registered domain, planner, learner or hierarchy.  :class:`UnknownPluginError` if none."""
    kinds = [*CHECKED_KINDS, *(k for k in KINDS if k not in CHECKED_KINDS)]
    every = [r for kind in kinds for _, r in sorted(registry.table(kind).items())]
    if target == "all":
        return every
    if target in registry.plugins:
        return [r for r in every if r.plugin == target]
    wanted = target.lower().replace("_", "-")
    by_package = [r for r in every if r.package.split(" ")[0].lower() == wanted]
    if by_package:
        return by_package
    by_name = [r for r in every if r.name == target]
    if by_name:
        return by_name
    try:  # a name the registry resolves without listing it (e.g. a "gym:<id>" domain)
        return [Registered("domain", target, registry.domain(target), "(resolved)", "")]
    except Exception:
        pass
    known = {*registry.plugins, *(r.name for r in every), "all"}
    raise UnknownPluginError("plugin or registered name", target, known)


def check_plugin(
    target: str,
    registry: PluginRegistry | None = None,
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> list[CheckReport]:
    """Check everything ``target`` names (see :func:`records_of`); ``options`` maps a
    registered name to the keyword arguments of its checker (e.g. a domain's options)."""
    registry = registry or default_registry()
    return [
        check_registered(r, registry, **dict((options or {}).get(r.name, {})))
        for r in records_of(target, registry)
    ]


def assert_plugin_passes(target: str, registry: PluginRegistry | None = None) -> None:
    """For a plugin's tests: every check of everything ``target`` registers passes, or one
    :class:`~palm_framework.testing.CheckError` lists every problem."""
    assert_checks_pass(check_plugin(target, registry))


def check_cases(target: str, registry: PluginRegistry | None = None) -> list[Any]:
    """``pytest.param(record, id="kind:name")`` for each thing ``target`` registers, to
    parametrize a test with (see the module docstring)."""
    import pytest  # only when used from tests: pytest is no runtime dependency

    registry = registry or default_registry()
    return [pytest.param(r, id=f"{r.kind}:{r.name}") for r in records_of(target, registry)]


__all__ = [
    "assert_plugin_passes",
    "built_in_plugins",
    "check_cases",
    "check_hierarchy_file",
    "check_plugin",
    "check_registered",
    "records_of",
]
