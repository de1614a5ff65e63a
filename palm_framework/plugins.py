"""Finding, loading and checking plugins: domains, planners, learners, hierarchies, agents.

Plugins are found through the entry-point group ``palm_framework`` (the built-ins too, so the
core never imports one by name).  Each entry point names a module or object carrying
:data:`~palm_framework.hookspecs.hookimpl` functions; :func:`load_plugins` registers it with a
pluggy :class:`~pluggy.PluginManager` and calls its five ``register_*`` hooks.

Loading is defensive because a plugin is someone else's code: one broken plugin must not break
the command line.  Every failure (an import error, a hook that raises, a name already taken, a
class without pydantic settings, a hierarchy file that is missing) becomes a
:class:`PluginProblem` naming the plugin and its distribution, and the rest still load.  With
``strict=True`` the problems are raised together as one :class:`PluginLoadError`.

The environment variable ``PALM_PLUGINS`` (comma-separated entry-point names) restricts which
entry points load, e.g. to isolate a misbehaving third-party plugin.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import json
import os
import types
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import metadata
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any, Literal, Protocol, TypeVar

import numpy as np
import pluggy
from pydantic import BaseModel, ValidationError

from palm_framework import hookspecs
from palm_framework.plugin_api import api_problem
from palm_framework.protocols import AgentKind, Domain, LearnerContext, ModelLearner, Planner
from palm_framework.util.suggest import likeliest

__all__ = [
    "ENTRY_POINT_GROUP",
    "ENV_VAR",
    "KINDS",
    "DomainFactory",
    "Kind",
    "LearnerFactory",
    "PlannerFactory",
    "PluginInfo",
    "PluginLoadError",
    "PluginProblem",
    "PluginRegistry",
    "Registered",
    "UnknownPluginError",
    "default_registry",
    "describe",
    "load_plugins",
    "make_plugin_manager",
    "settings_model",
    "strict_validate",
    "validate_settings",
]

ENTRY_POINT_GROUP = hookspecs.PROJECT
ENV_VAR = "PALM_PLUGINS"
#: The distribution whose entry points are the built-ins; they load first, so no third-party
#: plugin can shadow a built-in name.
OWN_DISTRIBUTION = "palm-framework"

Kind = Literal["domain", "planner", "learner", "hierarchy", "agent"]
KINDS: tuple[Kind, ...] = ("domain", "planner", "learner", "hierarchy", "agent")

_Model = TypeVar("_Model", bound=BaseModel)


class PlannerFactory(Protocol):
    """What the registry gives for a planner: usually its class, ``Cls(settings, rng)``.

    ``settings`` is an instance of ``Settings`` (each planner takes its own model, so the
    parameter is typed loosely here)."""

    Settings: type[BaseModel]

    def __call__(self, settings: Any, rng: np.random.Generator) -> Planner: ...


class LearnerFactory(Protocol):
    """What the registry gives for a learner: usually its class, ``Cls(settings, context)``."""

    Settings: type[BaseModel]

    def __call__(self, settings: Any, context: LearnerContext) -> ModelLearner: ...


class DomainFactory(Protocol):
    """What the registry gives for a domain: usually its class, ``Cls()`` (its task options
    are ``Options``, given to ``sample_task``)."""

    Options: type[BaseModel]

    def __call__(self) -> Domain: ...


#: kind -> the hook that registers it
_HOOKS: dict[Kind, str] = {
    "domain": "register_domains",
    "planner": "register_planners",
    "learner": "register_learners",
    "hierarchy": "register_hierarchies",
    "agent": "register_agents",
}
#: kind -> the class attribute holding its pydantic settings model
_SETTINGS_ATTR: dict[Kind, str] = {
    "domain": "Options",
    "planner": "Settings",
    "learner": "Settings",
    "agent": "Settings",
}

BUILT_IN = "(built in)"
DIRECT = "(direct)"
NOT_INSTALLED = "(not installed)"
UNKNOWN_PACKAGE = "(unknown package)"


# --------------------------------------------------------------------------- records


@dataclass(frozen=True, slots=True)
class PluginProblem:
    """Why a plugin (or one thing it registers) was not loaded; shown, never raised alone."""

    plugin: str
    package: str
    message: str

    def __str__(self) -> str:
        return f"{self.plugin} {_parenthesized(self.package)}: {self.message}"


def _parenthesized(package: str) -> str:
    """``(pkg 1.0)``, but ``(direct)`` stays as it is rather than ``((direct))``."""
    return package if package.startswith("(") else f"({package})"


@dataclass(frozen=True, slots=True)
class Registered:
    """One registered thing and where it came from, so errors can name the plugin."""

    kind: Kind
    name: str
    obj: Any
    plugin: str
    package: str


@dataclass(frozen=True, slots=True)
class PluginInfo:
    """One plugin that was tried: its package, what it points to, and whether it loaded."""

    name: str
    package: str
    source: str
    loaded: bool


class PluginLoadError(Exception):
    """Raised by ``load_plugins(strict=True)`` when anything went wrong; lists every problem."""

    def __init__(self, problems: Sequence[PluginProblem], registry: PluginRegistry) -> None:
        self.problems = list(problems)
        self.registry = registry
        count = len(self.problems)
        lines = [f"{count} plugin problem{'s' if count != 1 else ''}:"]
        lines += [f"  - {p}" for p in self.problems]
        super().__init__("\n".join(lines))


class UnknownPluginError(LookupError):
    """A name that no plugin registered; the message lists the known names and a guess.

    A :class:`LookupError` rather than a :class:`KeyError` so that ``str()`` is the plain
    message the CLI prints.
    """

    def __init__(self, kind: str, name: str, known: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.known = sorted(known)
        message = f"unknown {kind} {name!r}; known: {', '.join(self.known) or '(none)'}"
        guess = likeliest(name, self.known)
        if guess is not None:
            message += f"; did you mean {guess!r}?"
        super().__init__(message)


# --------------------------------------------------------------------------- registry


@dataclass
class PluginRegistry:
    """Everything the plugins registered, by kind and name, and what went wrong."""

    domains: dict[str, Registered] = field(default_factory=dict)
    planners: dict[str, Registered] = field(default_factory=dict)
    learners: dict[str, Registered] = field(default_factory=dict)
    hierarchies: dict[str, Registered] = field(default_factory=dict)
    agents: dict[str, Registered] = field(default_factory=dict)
    problems: list[PluginProblem] = field(default_factory=list)
    #: every plugin tried, in load order (failed ones with ``loaded=False``)
    plugins: dict[str, PluginInfo] = field(default_factory=dict)
    manager: pluggy.PluginManager | None = field(default=None, repr=False, compare=False)

    def table(self, kind: Kind) -> dict[str, Registered]:
        """The dict holding ``kind``."""
        return {
            "domain": self.domains,
            "planner": self.planners,
            "learner": self.learners,
            "hierarchy": self.hierarchies,
            "agent": self.agents,
        }[kind]

    def get(self, kind: Kind, name: str) -> Registered:
        """The record of ``name``; :class:`UnknownPluginError` names the alternatives."""
        table = self.table(kind)
        try:
            return table[name]
        except KeyError:
            raise UnknownPluginError(kind, name, table) from None

    def domain(self, name: str) -> DomainFactory:
        """The domain class registered as ``name``; ``gym:<id>``, unless registered, is the
        Gymnasium environment ``<id>`` (:mod:`palm_framework.gym`; a LookupError without it)."""
        if name.startswith("gym:") and name not in self.domains:
            from palm_framework.gym.domain import domain_class

            return domain_class(name[len("gym:") :])
        return self.get("domain", name).obj

    def planner(self, name: str) -> PlannerFactory:
        """The planner class (factory ``Cls(settings, rng)``) registered as ``name``."""
        return self.get("planner", name).obj

    def learner(self, name: str) -> LearnerFactory:
        """The learner class (factory ``Cls(settings, context)``) registered as ``name``."""
        return self.get("learner", name).obj

    def agent(self, name: str) -> AgentKind:
        """The agent kind (:class:`~palm_framework.protocols.AgentKind`) registered as
        ``name``."""
        return self.get("agent", name).obj

    def hierarchy(self, name: str) -> Path | Traversable:
        """The path of the hierarchy file registered as ``name``."""
        return self.get("hierarchy", name).obj

    def registered_by(self, plugin: str) -> list[Registered]:
        """What ``plugin`` registered, in kind order then name order."""
        return [
            record
            for kind in KINDS
            for _, record in sorted(self.table(kind).items())
            if record.plugin == plugin
        ]


# --------------------------------------------------------------------------- settings


def settings_model(obj: Any, kind: Kind | None = None) -> type[BaseModel]:
    """The pydantic model a plugin declares: ``Settings`` (planner, learner) or ``Options``.

    ``obj`` may be a :class:`Registered`, whose kind then decides; without a kind, ``Settings``
    is tried before ``Options``.  Raises :class:`TypeError` when there is none.
    """
    if isinstance(obj, Registered):
        kind, obj = obj.kind, obj.obj
    if kind == "hierarchy":
        raise TypeError("a hierarchy has no settings model")
    attrs = [_SETTINGS_ATTR[kind]] if kind is not None else ["Settings", "Options"]
    for attr in attrs:
        model = getattr(obj, attr, None)
        if isinstance(model, type) and issubclass(model, BaseModel):
            return model
    label = getattr(obj, "__qualname__", type(obj).__qualname__)
    wanted = " or ".join(repr(a) for a in attrs)
    raise TypeError(f"{label} has no {wanted} attribute that is a pydantic BaseModel subclass")


def strict_validate(model: type[_Model], data: Any) -> _Model:
    """``data`` (parsed JSON) checked against ``model`` strictly: no type is coerced, so the
    string ``"1e-6"`` is no number and ``1.5`` no integer.  Validated as JSON, so a list
    still makes a tuple and a string an enum, as in the file; raises ValidationError."""
    try:
        text = json.dumps(data, allow_nan=True)
    except (TypeError, ValueError):  # not plain JSON (built in Python): strict as it is
        return model.model_validate(data, strict=True)
    return model.model_validate_json(text, strict=True)


def validate_settings(
    obj: Any,
    params: Mapping[str, Any] | None = None,
    *,
    kind: Kind | None = None,
    forbid_unknown: bool = True,
) -> BaseModel:
    """Validate ``params`` against ``obj``'s settings model; raises pydantic's ValidationError.

    Unless the model says otherwise (``model_config["extra"]``), an unknown key is an
    ``extra_forbidden`` error rather than silently ignored, because a typo in a hierarchy
    file's planner params would otherwise run an experiment with the default.
    """
    model = settings_model(obj, kind)
    data = dict(params or {})
    if forbid_unknown and "extra" not in model.model_config:
        allowed = _accepted_keys(model)
        unknown = [key for key in data if allowed is not None and key not in allowed]
        if unknown:
            raise ValidationError.from_exception_data(
                model.__name__,
                [{"type": "extra_forbidden", "loc": (key,), "input": data[key]} for key in unknown],
            )
    return strict_validate(model, data)


def _accepted_keys(model: type[BaseModel]) -> set[str] | None:
    """Field names and string aliases, or None if some alias is too complex to list."""
    keys: set[str] = set()
    for name, info in model.model_fields.items():
        keys.add(name)
        if info.alias:
            keys.add(info.alias)
        if info.validation_alias is not None:
            if not isinstance(info.validation_alias, str):
                return None
            keys.add(info.validation_alias)
    return keys


# --------------------------------------------------------------------------- loading


def make_plugin_manager() -> pluggy.PluginManager:
    """A plugin manager that knows the ``register_*`` hook specifications."""
    manager = pluggy.PluginManager(hookspecs.PROJECT)
    manager.add_hookspecs(hookspecs)
    return manager


def _describe_exception(exc: BaseException) -> str:
    """``Type: text`` without a traceback; survives an exception whose ``str`` raises."""
    try:
        text = str(exc)
    except Exception:
        text = "<unprintable exception>"
    name = type(exc).__name__
    return f"{name}: {text}" if text else name


def _package_of(entry_point: metadata.EntryPoint) -> str:
    """``"dist-name version"`` of the distribution that declares ``entry_point``."""
    try:
        dist = entry_point.dist
        if dist is None:
            return UNKNOWN_PACKAGE
        name = dist.metadata["Name"] or UNKNOWN_PACKAGE
        version = dist.version
        return f"{name} {version}" if version else str(name)
    except Exception:
        return UNKNOWN_PACKAGE


def _dist_name(entry_point: metadata.EntryPoint) -> str:
    try:
        dist = entry_point.dist
        name = dist.metadata["Name"] if dist is not None else None
    except Exception:
        name = None
    return (name or "").lower().replace("_", "-")


def _discover() -> tuple[list[metadata.EntryPoint], list[PluginProblem]]:
    """The group's entry points: our own first, then by distribution and name."""
    try:
        found = list(metadata.entry_points(group=ENTRY_POINT_GROUP))
    except Exception as exc:
        problem = PluginProblem("(discovery)", UNKNOWN_PACKAGE, _describe_exception(exc))
        return [], [problem]
    found.sort(key=lambda ep: (_dist_name(ep) != OWN_DISTRIBUTION, _dist_name(ep), ep.name))
    return found, []


def _requested_names(only: Collection[str] | None) -> tuple[set[str] | None, str]:
    """Which entry-point names may load, and where that restriction came from."""
    if only is not None:
        return {str(n) for n in only}, "only="
    raw = os.environ.get(ENV_VAR, "")
    names = {part.strip() for part in raw.split(",") if part.strip()}
    # An empty or blank variable means "no restriction", so ``PALM_PLUGINS=`` clears it.
    return (names or None), ENV_VAR


def _package_of_object(obj: object) -> str:
    """``(built in)`` for our own modules passed directly, ``(direct)`` for anything else."""
    module = obj.__name__ if isinstance(obj, types.ModuleType) else getattr(obj, "__module__", "")
    if not isinstance(module, str):
        module = ""
    return BUILT_IN if module.split(".")[0] == "palm_framework" else DIRECT


@dataclass
class _Candidate:
    name: str
    package: str
    source: str
    load: Callable[[], object]


class _Loader:
    """One run of :func:`load_plugins`: the manager, the registry, the problems so far."""

    def __init__(self) -> None:
        self.manager = make_plugin_manager()
        self.registry = PluginRegistry(manager=self.manager)

    def problem(self, plugin: str, package: str, message: str) -> None:
        self.registry.problems.append(PluginProblem(plugin, package, message))

    def run(self, candidate: _Candidate) -> None:
        """Import, register and call one plugin; on any failure keep none of its things."""
        name, package = candidate.name, candidate.package
        if name in self.registry.plugins:
            first = self.registry.plugins[name]
            self.problem(
                name,
                package,
                f"plugin name {name!r} is already taken by {first.source} "
                f"{_parenthesized(first.package)}; "
                f"{candidate.source} ignored",
            )
            return
        info = PluginInfo(name, package, candidate.source, loaded=False)
        self.registry.plugins[name] = info
        try:
            plugin = candidate.load()
            if inspect.isclass(plugin):
                plugin = plugin()  # a class of hook methods: use an instance
        except (Exception, SystemExit) as exc:
            self.problem(
                name, package, f"cannot load {candidate.source}: {_describe_exception(exc)}"
            )
            return
        refused = api_problem(plugin)
        if refused is not None:  # a plugin written for another plugin API: not registered
            self.problem(name, package, refused)
            return
        try:
            self.manager.register(plugin, name=name)
        except (Exception, SystemExit) as exc:
            self.problem(name, package, f"cannot register: {_describe_exception(exc)}")
            self._unregister(name)  # pluggy may have kept the hooks it checked before failing
            return
        staged: dict[Kind, dict[str, Registered]] = {kind: {} for kind in KINDS}
        try:
            self._check_unknown_hooks(plugin, name, package)
            others = [p for p in self.manager.get_plugins() if p is not plugin]
            for kind in KINDS:
                self._call_hook(kind, plugin, others, name, package, staged)
        except _HookFailed as failed:
            self.problem(name, package, str(failed))
            self._unregister(name)
            return
        for kind, records in staged.items():
            self.registry.table(kind).update(records)
        self.registry.plugins[name] = PluginInfo(name, package, candidate.source, loaded=True)

    def _unregister(self, name: str) -> None:
        with contextlib.suppress(Exception):  # bookkeeping only; already reported
            self.manager.unregister(name=name)

    def _check_unknown_hooks(self, plugin: object, name: str, package: str) -> None:
        """Report hook implementations whose name no spec has (a typo silently does nothing)."""
        for caller in self.manager.get_hookcallers(plugin) or []:
            if caller.has_spec():
                continue
            impls = [i for i in caller.get_hookimpls() if i.plugin is plugin]
            if all(i.optionalhook for i in impls):
                continue
            known = ", ".join(_HOOKS.values())
            self.problem(name, package, f"implements unknown hook {caller.name!r} (known: {known})")

    def _call_hook(
        self,
        kind: Kind,
        plugin: object,
        others: list[object],
        name: str,
        package: str,
        staged: dict[Kind, dict[str, Registered]],
    ) -> None:
        hook = _HOOKS[kind]
        open_ = True

        def register(item_name: str, obj: Any) -> None:
            if not open_:
                raise RuntimeError(f"{hook}'s register callback used after the hook returned")
            self._register_one(kind, item_name, obj, name, package, staged)

        caller = self.manager.subset_hook_caller(hook, remove_plugins=others)
        try:
            caller(register=register)
        except (Exception, SystemExit) as exc:
            raise _HookFailed(f"{hook} raised {_describe_exception(exc)}") from None
        finally:
            open_ = False

    def _register_one(
        self,
        kind: Kind,
        item_name: Any,
        obj: Any,
        plugin: str,
        package: str,
        staged: dict[Kind, dict[str, Registered]],
    ) -> None:
        """Check one ``register(name, obj)`` call; a bad one is reported and skipped."""
        if not isinstance(item_name, str) or not item_name:
            self.problem(
                plugin,
                package,
                f"{kind} name must be a non-empty string, got {type(item_name).__name__}",
            )
            return
        first = self.registry.table(kind).get(item_name) or staged[kind].get(item_name)
        if first is not None:
            if first.plugin == plugin:
                message = (
                    f"{kind} {item_name!r} registered twice by plugin {plugin!r}; the first kept"
                )
            else:
                message = (
                    f"{kind} {item_name!r} is already registered by plugin {first.plugin!r} "
                    f"{_parenthesized(first.package)}; the one from plugin {plugin!r} is ignored"
                )
            self.problem(plugin, package, message)
            return
        try:
            checked = _check(kind, item_name, obj)
        except _Rejected as rejected:
            self.problem(plugin, package, str(rejected))
            return
        except Exception as exc:  # e.g. a descriptor that raises on getattr
            self.problem(
                plugin,
                package,
                f"{kind} {item_name!r}: cannot inspect it: {_describe_exception(exc)}",
            )
            return
        staged[kind][item_name] = Registered(kind, item_name, checked, plugin, package)


class _HookFailed(Exception):
    """A plugin's hook raised: the whole plugin is dropped."""


class _Rejected(Exception):
    """One registration is invalid: it is dropped, the plugin's others are kept."""


def _check(kind: Kind, name: str, obj: Any) -> Any:
    """Validate one registration; return what to store (hierarchy paths made absolute)."""
    if kind == "hierarchy":
        return _check_hierarchy(name, obj)
    if kind == "agent":
        return _check_agent(name, obj)
    attr = _SETTINGS_ATTR[kind]
    model = getattr(obj, attr, None)
    if not (isinstance(model, type) and issubclass(model, BaseModel)):
        label = getattr(obj, "__qualname__", None) or type(obj).__qualname__
        got = "missing" if model is None else f"a {type(model).__name__}"
        raise _Rejected(
            f"{kind} {name!r}: {label}.{attr} must be a pydantic BaseModel subclass ({got})"
        )
    return obj


def _check_agent(name: str, obj: Any) -> Any:
    """An agent kind must declare what the core asks of it (:class:`AgentKind`)."""
    from palm_framework.agent.spec import AgentSpec, HierarchyAgentSpec, ModelAgentSpec

    label = getattr(obj, "__qualname__", None) or type(obj).__qualname__
    settings = getattr(obj, "Settings", None)
    if not (isinstance(settings, type) and issubclass(settings, AgentSpec)):
        raise _Rejected(
            f"agent {name!r}: {label}.Settings must be a subclass of "
            "palm_framework.agent.spec.AgentSpec (the fields of its experiment entry)"
        )
    for flag in ("uses_hierarchy", "keeps_models"):
        if not isinstance(getattr(obj, flag, None), bool):
            raise _Rejected(f"agent {name!r}: {label}.{flag} must be True or False")
    if not callable(getattr(obj, "build", None)):
        raise _Rejected(
            f"agent {name!r}: {label}.build(settings, context) is missing: it makes the agent"
        )
    needs = (
        ModelAgentSpec if obj.keeps_models else HierarchyAgentSpec if obj.uses_hierarchy else None
    )
    if needs is not None and not issubclass(settings, needs):
        raise _Rejected(
            f"agent {name!r}: {label}.Settings must extend palm_framework.agent.spec."
            f"{needs.__name__}, as its kind "
            + ("keeps subtask models" if obj.keeps_models else "uses a hierarchy")
        )
    if not obj.uses_hierarchy and issubclass(settings, HierarchyAgentSpec):
        raise _Rejected(
            f"agent {name!r}: {label}.uses_hierarchy is False, but its Settings have a hierarchy"
        )
    return obj


def _check_hierarchy(name: str, obj: Any) -> Any:
    if isinstance(obj, str | os.PathLike):
        path = Path(os.fspath(obj))
        if not path.is_file():
            raise _Rejected(f"hierarchy {name!r}: file not found: {path}")
        return path.resolve()
    is_file = getattr(obj, "is_file", None)  # an importlib.resources Traversable (e.g. a zip)
    if callable(is_file):
        if not is_file():
            raise _Rejected(f"hierarchy {name!r}: file not found: {obj}")
        return obj
    raise _Rejected(f"hierarchy {name!r}: expected a path, got {type(obj).__name__}")


def load_plugins(
    *,
    strict: bool = False,
    only: Collection[str] | None = None,
    extra: Sequence[tuple[str, object]] = (),
) -> PluginRegistry:
    """Discover, load and check every plugin; problems are collected, not raised.

    ``only`` (or else ``PALM_PLUGINS``) restricts which entry points load; a requested name
    that is not installed is a problem too.  ``extra`` adds ``(name, module_or_object)``
    plugins directly, after the entry points; it is not restricted by ``only``.  With
    ``strict``, any problem raises :class:`PluginLoadError` once everything has been tried.
    """
    loader = _Loader()
    requested, origin = _requested_names(only)
    entry_points, discovery_problems = _discover()
    loader.registry.problems.extend(discovery_problems)

    candidates: list[_Candidate] = []
    for ep in entry_points:
        if requested is not None and ep.name not in requested:
            continue
        candidates.append(_Candidate(ep.name, _package_of(ep), repr(ep.value), ep.load))
    for plugin_name, obj in extra:
        candidates.append(
            _Candidate(
                str(plugin_name),
                _package_of_object(obj),
                "a direct plugin",
                functools.partial(_identity, obj),
            )
        )

    if requested is not None:
        available = {c.name for c in candidates} | {ep.name for ep in entry_points}
        for missing in sorted(requested - available):
            message = f"named in {origin} but no installed plugin has that name"
            guess = likeliest(missing, sorted(available))
            if guess is not None:
                message += f"; did you mean {guess!r}?"
            loader.problem(missing, NOT_INSTALLED, message)

    for candidate in candidates:
        loader.run(candidate)

    if strict and loader.registry.problems:
        raise PluginLoadError(loader.registry.problems, loader.registry)
    return loader.registry


def _identity(obj: object) -> object:
    return obj


@functools.cache
def default_registry() -> PluginRegistry:
    """The process-wide registry the CLI uses: loaded once, problems reported, not raised."""
    return load_plugins(strict=False)


# --------------------------------------------------------------------------- describe


def describe(registry: PluginRegistry) -> str:
    """What ``palm plugins`` prints: each plugin, its package, its things and their settings."""
    lines: list[str] = []
    if not registry.plugins:
        lines.append("No plugins loaded.")
    for info in registry.plugins.values():
        status = "" if info.loaded else "  [failed; see problems]"
        lines.append(f"{info.name}  {_parenthesized(info.package)}{status}")
        records = registry.registered_by(info.name)
        if info.loaded and not records:
            lines.append("  (registers nothing)")
        for record in records:
            lines.extend(_describe_record(record))
    if registry.problems:
        lines.append("")
        lines.append("Problems:")
        lines.extend(f"  {problem}" for problem in registry.problems)
    return "\n".join(lines) + "\n"


def _describe_record(record: Registered) -> list[str]:
    if record.kind == "hierarchy":
        return [f"  hierarchy {record.name}: {record.obj}"]
    header = f"  {record.kind} {record.name}"
    try:
        model = settings_model(record)
        fields = model.model_fields
    except Exception as exc:
        return [header, f"    (settings unavailable: {_describe_exception(exc)})"]
    attr = _SETTINGS_ATTR[record.kind]
    if record.kind == "agent":
        return _describe_agent(header, record.obj, model)
    if not fields:
        return [f"{header}  ({attr}: no fields)"]
    lines = [f"{header}  ({attr}: {model.__name__})"]
    lines += _field_lines(fields)
    return lines


def _field_lines(fields: Mapping[str, Any], prefix: str = "") -> list[str]:
    lines = []
    for field_name, info in fields.items():
        line = f"    {prefix}{field_name}: {_type_name(info.annotation)} = {_default_text(info)}"
        if info.description:
            line += f"  -- {info.description}"
        lines.append(line)
    return lines


def _describe_agent(header: str, kind: Any, model: type[BaseModel]) -> list[str]:
    """An agent kind: what it declares, and the fields of its entry beyond every kind's
    (label, kind, step_cap, trials); a nested settings model (``params``) field by field."""
    from palm_framework.agent.spec import AgentSpec

    runs = (
        "keeps subtask models"
        if kind.keeps_models
        else "hierarchy"
        if kind.uses_hierarchy
        else "flat"
    )
    lines = [f"{header}  (Settings: {model.__name__}; {runs})"]
    for name, info in model.model_fields.items():
        if name in AgentSpec.model_fields:
            continue
        inner = info.annotation
        if isinstance(inner, type) and issubclass(inner, BaseModel) and name == "params":
            lines += _field_lines(inner.model_fields, f"{name}.")
        else:
            lines += _field_lines({name: info})
    return lines


def _type_name(annotation: Any) -> str:
    if annotation is None or annotation is type(None):
        return "None"
    if isinstance(annotation, type) and not isinstance(annotation, types.GenericAlias):
        return annotation.__name__
    return str(annotation).replace("typing.", "")


def _default_text(info: Any) -> str:
    if info.is_required():
        return "(required)"
    if info.default_factory is not None:
        factory = getattr(info.default_factory, "__name__", "factory")
        return f"{factory}()"
    try:
        text = repr(info.default)
    except Exception:
        text = "<unprintable>"
    return text if len(text) <= 60 else text[:57] + "..."
