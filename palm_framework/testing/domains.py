"""``check_domain``: does a domain keep the promises its declarations and the Task protocol make?

It draws tasks, walks each with a seeded generator to collect states, and checks on them:
the declarations (classes, primitives, helpers) are well formed; ``sample_task`` is
reproducible under a seed; the task has the core members of
:class:`~palm_framework.protocols.Task`; states match the layout and the declared attribute
types; ``actions()`` names declared primitives with arguments of the declared classes;
``step`` samples what ``transitions()`` says, where the task has it (a frequency test whose
tolerance shrinks with the sample count); helpers accept their declared parameters and
return their declared type; the optional capabilities answer sensibly.
"""

from __future__ import annotations

import inspect
import itertools
import math
import numbers
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

from palm_framework.hierarchy.expressions import VALUE_TYPES
from palm_framework.protocols import (
    ClassSpec,
    DeclaresValues,
    HasFailure,
    HasStartDistribution,
    HasTransitions,
    HelperSpec,
    PrimitiveSpec,
    SamplesStarts,
)
from palm_framework.state import Action, State, StateLayout
from palm_framework.testing.report import CheckReport, Collector, raised

#: How far (in standard deviations, plus one sample) a frequency may stray from its
#: probability: 5 sigmas make a false alarm about one in 1.7 million per outcome.
SIGMAS = 5.0
#: Probabilities must sum to 1 within this.
SUM_TOLERANCE = 1e-6
#: Actions per state that are stepped at most (chosen with the seeded generator).
MAX_ACTIONS = 8
#: Argument combinations per helper and state at most.
MAX_CALLS = 6

CORE_ATTRIBUTES = ("domain", "layout", "static_objects", "step_cap")
CORE_METHODS = ("initial_state", "actions", "step", "is_terminal", "render", "helper")


def check_domain(
    domain: Any,
    options: BaseModel | Mapping[str, Any] | None = None,
    *,
    seed: int = 0,
    states: int = 12,
    samples: int = 300,
    name: str | None = None,
) -> CheckReport:
    """Check ``domain`` (a class, built with no arguments, or an instance) on tasks drawn
    with ``options`` (default: the defaults of its ``Options``).

    ``states`` states of a seeded random walk are checked, each of their actions stepped
    ``samples`` times.  Returns a :class:`CheckReport` with every problem found; plugin code
    that raises becomes a problem, never an exception of this function.
    """
    label = name or getattr(domain, "name", None) or getattr(domain, "__name__", "?")
    out = Collector("domain", str(label))
    if inspect.isclass(domain):
        try:
            domain = domain()
        except Exception as exc:
            out.fail("the domain builds with no arguments", f"{label}() raised {raised(exc)}")
            return out.report
    parsed: list[BaseModel] = []
    out.run(
        "Options is a pydantic model and the options validate",
        lambda p: _options(domain, options, parsed, p),
    )
    out.run("classes, primitives and helpers are well declared", lambda p: _declarations(domain, p))
    if not parsed:
        return out.report
    tasks: list[Any] = []
    if (
        not out.run(
            "sample_task is reproducible under a seed",
            lambda p: _reproducible(domain, parsed[0], seed, tasks, p),
        )
        and not tasks
    ):
        return out.report
    task = tasks[0]
    if not out.run("the task has the members of the Task protocol", lambda p: _core(task, p)):
        return out.report
    out.run(
        "layout and static objects match the declared classes", lambda p: _layout(domain, task, p)
    )
    walked: list[State] = []
    out.run(
        "a seeded walk runs (initial_state, actions, step, is_terminal)",
        lambda p: _walk(task, seed, states, walked, p),
    )
    if not walked:
        return out.report
    out.run(
        "states match the layout and the declared attribute types",
        lambda p: _states(domain, task, walked, p),
    )
    out.run(
        "actions() are declared primitives with arguments of their classes",
        lambda p: _actions(domain, task, walked, p),
    )
    out.run(
        "sampled steps agree with transitions()",
        lambda p: _transitions(task, walked, seed, samples, p),
    )
    out.run(
        "helpers accept their declared parameters and return their declared type",
        lambda p: _helpers(domain, task, walked, p),
    )
    out.run("render() returns text", lambda p: _render(task, walked, p))
    out.run(
        "optional capabilities (is_failure, start_distribution, sample_start)",
        lambda p: _capabilities(task, walked, seed, p),
    )
    out.run(
        "attribute_values() holds every value seen",
        lambda p: _declared_values(domain, parsed[0], task, walked, p),
    )
    return out.report


# --------------------------------------------------------------------------- declarations


def _options(domain: Any, options: Any, parsed: list[BaseModel], problems: list[str]) -> None:
    model = getattr(domain, "Options", None)
    if not (isinstance(model, type) and issubclass(model, BaseModel)):
        problems.append(
            f"Options is {_what(model)}, not a pydantic BaseModel subclass; declare "
            "`Options: ClassVar[type[BaseModel]] = MyOptions` on the domain class"
        )
        return
    if isinstance(options, BaseModel) and not isinstance(options, model):
        problems.append(f"the options given are a {type(options).__name__}, not {model.__name__}")
        return
    try:
        value = options if isinstance(options, BaseModel) else model.model_validate(options or {})
    except ValidationError as err:
        what = "the options given" if options else "the default options ({})"
        problems.append(
            f"{what} do not validate against {model.__name__}: {err.errors()[0]['msg']}; "
            "give every field a default (or pass options to the checker)"
        )
        return
    parsed.append(value)


def _declarations(domain: Any, problems: list[str]) -> None:
    name = getattr(domain, "name", None)
    if not isinstance(name, str) or not name:
        problems.append(f'name is {_what(name)}; set a class attribute `name = "..."`')
    classes = _mapping(domain, "classes", ClassSpec, problems)
    primitives = _mapping(domain, "primitives", PrimitiveSpec, problems)
    helpers = _mapping(domain, "helpers", HelperSpec, problems)
    value_types = (*VALUE_TYPES, *classes)
    for cls_name, spec in classes.items():
        for attr, kind in spec.attributes.items():
            if kind not in value_types:
                problems.append(
                    f"classes[{cls_name!r}].attributes[{attr!r}] has the type {kind!r}; use one "
                    f"of {', '.join(VALUE_TYPES)} or a class name ({', '.join(classes)})"
                )
    for prim_name, spec in primitives.items():
        for param in spec.params:
            if param not in classes:
                problems.append(
                    f"primitives[{prim_name!r}] takes a {param!r}, which is no declared class"
                )
    for helper_name, spec in helpers.items():
        if spec.returns not in (*value_types, "tuple"):
            problems.append(
                f"helpers[{helper_name!r}].returns is {spec.returns!r}; use one of "
                f"{', '.join(VALUE_TYPES)}, 'tuple' or a class name"
            )
        types = tuple(getattr(spec, "param_types", ()) or ())
        if types and len(types) != len(spec.params):
            problems.append(
                f"helpers[{helper_name!r}] has {len(spec.params)} params but "
                f"{len(types)} param_types; give one type per parameter"
            )
        for kind in types:
            if kind not in (*value_types, "tuple"):
                problems.append(
                    f"helpers[{helper_name!r}].param_types has {kind!r}; use one of "
                    f"{', '.join(VALUE_TYPES)}, 'tuple' or a class name"
                )


def _mapping(
    domain: Any, attr: str, spec_type: type[Any], problems: list[str]
) -> Mapping[str, Any]:
    value = getattr(domain, attr, None)
    if not isinstance(value, Mapping):
        problems.append(f"{attr} is {_what(value)}; declare a mapping name -> {spec_type.__name__}")
        return {}
    good: dict[str, Any] = {}
    spec: Any
    for key, spec in value.items():
        if not isinstance(spec, spec_type):
            problems.append(f"{attr}[{key!r}] is {_what(spec)}, not a {spec_type.__name__}")
        elif spec.name != key:
            problems.append(f"{attr}[{key!r}] is named {spec.name!r}; the key and name must agree")
        else:
            good[key] = spec
    return good


# --------------------------------------------------------------------------- the task


def _reproducible(
    domain: Any, options: BaseModel, seed: int, tasks: list[Any], problems: list[str]
) -> None:
    first = domain.sample_task(options, np.random.default_rng(seed))
    tasks.append(first)
    second = domain.sample_task(options, np.random.default_rng(seed))
    a, b = _fingerprint(first), _fingerprint(second)
    for part in a:
        if a[part] != b[part]:
            problems.append(
                f"two tasks drawn with seed {seed} differ in {part} ({a[part]!r} and "
                f"{b[part]!r}); draw every random choice from the rng sample_task is given"
            )


def _fingerprint(task: Any) -> dict[str, Any]:
    layout = getattr(task, "layout", None)
    start = task.initial_state()
    return {
        "the layout": (getattr(layout, "objects", None), getattr(layout, "attributes", None)),
        "the static objects": _plain(getattr(task, "static_objects", None)),
        "step_cap": getattr(task, "step_cap", None),
        "initial_state()": getattr(start, "values", start),
    }


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _core(task: Any, problems: list[str]) -> None:
    for attr in CORE_ATTRIBUTES:
        if not hasattr(task, attr):
            problems.append(f"the task has no attribute {attr!r} (the Task protocol needs it)")
    for method in CORE_METHODS:
        if not callable(getattr(task, method, None)):
            problems.append(f"the task has no method {method}() (the Task protocol needs it)")
    if hasattr(task, "layout") and not isinstance(task.layout, StateLayout):
        problems.append(f"task.layout is {_what(task.layout)}, not a StateLayout")
    cap = getattr(task, "step_cap", None)
    if hasattr(task, "step_cap") and (
        not isinstance(cap, numbers.Integral) or isinstance(cap, bool) or cap < 1
    ):
        problems.append(f"task.step_cap is {cap!r}; it must be an integer of at least 1")
    if hasattr(task, "static_objects") and not isinstance(task.static_objects, Mapping):
        problems.append(f"task.static_objects is {_what(task.static_objects)}, not a mapping")


def _layout(domain: Any, task: Any, problems: list[str]) -> None:
    classes: Mapping[str, ClassSpec] = getattr(domain, "classes", {}) or {}
    layout: StateLayout = task.layout
    for cls in layout.objects:
        spec = classes.get(cls)
        if spec is None:
            problems.append(f"the layout has objects of class {cls!r}, which is not declared")
            continue
        if spec.static:
            problems.append(
                f"the layout holds class {cls!r}, declared static; static objects belong in "
                "task.static_objects (or declare the class with static=False)"
            )
        have, declared = set(layout.attributes.get(cls, ())), set(spec.attributes)
        if have != declared:
            problems.append(
                f"class {cls!r}: the layout's attributes {sorted(have)} are not the declared "
                f"{sorted(declared)}"
            )
    for cls, objects in task.static_objects.items():
        spec = classes.get(cls)
        if spec is None:
            problems.append(f"static_objects has class {cls!r}, which is not declared")
            continue
        if not spec.static:
            problems.append(
                f"static_objects has class {cls!r}, which is declared without static=True"
            )
        for obj, attrs in objects.items():
            if set(attrs) != set(spec.attributes):
                problems.append(
                    f"static object {obj!r}: attributes {sorted(attrs)} are not the declared "
                    f"{sorted(spec.attributes)} of class {cls!r}"
                )
                continue
            for attr, value in attrs.items():
                bad = _type_problem(value, spec.attributes[attr], _names(task))
                if bad:
                    problems.append(f"static object {obj!r}: {attr} = {value!r} {bad}")


def _walk(task: Any, seed: int, wanted: int, walked: list[State], problems: list[str]) -> None:
    """A random walk from the start, restarting at terminal states and at the step cap (at
    most 200 steps); keeps ``wanted`` distinct states spread along it (terminal ones too)."""
    rng = np.random.default_rng([seed, 1])
    env = np.random.default_rng([seed, 2])
    seen: dict[Any, State] = {}
    state, length = task.initial_state(), 0
    episode = min(200, int(task.step_cap))  # an episode never runs past the task's cap
    for _ in range(wanted * 40):
        key = getattr(state, "values", state)
        seen.setdefault(key, state)
        if bool(task.is_terminal(state)) or length >= episode:
            state, length = task.initial_state(), 0  # a new episode, as the runner starts one
            continue
        actions = list(task.actions(state))
        if not actions:
            problems.append(
                f"actions() returned no action in the non-terminal state {_show(state)}; "
                "the agent would be stuck (make it terminal, or offer an action)"
            )
            return
        action = actions[int(rng.integers(len(actions)))]
        try:
            state, _, _ = task.step(state, action, env)
        except Exception as exc:
            problems.append(f"step({_show(state)}, {action}) raised {raised(exc)}")
            break
        length += 1
    found = list(seen.values())
    step = max(1, len(found) / wanted)
    walked.extend(found[int(i * step)] for i in range(min(wanted, len(found))))


def _states(domain: Any, task: Any, walked: Sequence[State], problems: list[str]) -> None:
    classes: Mapping[str, ClassSpec] = getattr(domain, "classes", {}) or {}
    layout: StateLayout = task.layout
    names = _names(task)
    for state in walked:
        if not isinstance(state, State):
            problems.append(f"a state is {_what(state)}, not a palm_framework.state.State")
            continue
        if state.layout is not layout and (
            state.layout.objects != layout.objects or state.layout.attributes != layout.attributes
        ):
            problems.append(f"the state {_show(state)} has another layout than task.layout")
            continue
        if len(state.values) != layout.size:
            problems.append(
                f"the state {_show(state)} has {len(state.values)} values; its layout has "
                f"{layout.size} slots"
            )
            continue
        for cls, objects in layout.objects.items():
            spec = classes.get(cls)
            if spec is None:
                continue
            for obj in objects:
                for attr in layout.attributes[cls]:
                    value = state.get(obj, attr)
                    bad = _type_problem(value, spec.attributes.get(attr, "any"), names)
                    if bad:
                        problems.append(f"in {_show(state)}: {obj}.{attr} = {value!r} {bad}")
        if len(problems) > 20:
            return


def _actions(domain: Any, task: Any, walked: Sequence[State], problems: list[str]) -> None:
    primitives: Mapping[str, PrimitiveSpec] = getattr(domain, "primitives", {}) or {}
    names = _names(task)
    reported: set[Any] = set()
    for state in walked:
        if task.is_terminal(state):
            continue
        for action in task.actions(state):
            if action in reported:
                continue
            bad = _action_problem(action, primitives, names)
            if bad:
                reported.add(action)
                problems.append(f"actions({_show(state)}) offers {action!r}: {bad}")


def _action_problem(
    action: Any, primitives: Mapping[str, PrimitiveSpec], names: Mapping[str, set[str]]
) -> str | None:
    if not isinstance(action, Action):
        return "not a palm_framework.state.Action"
    spec = primitives.get(action.name)
    if spec is None:
        return f"{action.name!r} is not among the declared primitives ({', '.join(primitives)})"
    if len(action.args) != len(spec.params):
        return f"it has {len(action.args)} argument(s); {spec.name} declares {len(spec.params)}"
    for arg, cls in zip(action.args, spec.params, strict=True):
        if arg not in names.get(cls, ()):
            return f"its argument {arg!r} is no object of class {cls!r}"
    return None


def _transitions(
    task: Any, walked: Sequence[State], seed: int, samples: int, problems: list[str]
) -> str | None:
    if not _has(task, HasTransitions):
        return "the task has no transitions() (HasTransitions): a simulator only"
    rng = np.random.default_rng([seed, 3])
    for state in walked:
        if task.is_terminal(state):
            continue
        actions = list(task.actions(state))
        if len(actions) > MAX_ACTIONS:
            picked = rng.choice(len(actions), size=MAX_ACTIONS, replace=False)
            actions = [actions[int(i)] for i in sorted(picked)]
        for action in actions:
            before = len(problems)
            try:
                _one_pair(task, state, action, rng, samples, problems)
            except Exception as exc:
                problems.append(f"at ({_show(state)}, {action}): {raised(exc)}")
            if len(problems) > before and len(problems) >= 10:
                return None
    return None


def _one_pair(
    task: Any, state: State, action: Action, rng: np.random.Generator, n: int, problems: list[str]
) -> None:
    where = f"({_show(state)}, {action})"
    listed = list(task.transitions(state, action))
    support: dict[tuple[Any, float], float] = {}
    total = 0.0
    for item in listed:
        try:
            p, nxt, reward = item
        except (TypeError, ValueError):
            problems.append(f"transitions{where} holds {item!r}, not (probability, state, reward)")
            return
        if not isinstance(nxt, State) or not math.isfinite(float(p)) or p < 0:
            problems.append(
                f"transitions{where} holds ({p!r}, {_what(nxt)}, {reward!r}); each entry is "
                "(probability >= 0, a State, a reward)"
            )
            return
        key = (nxt.values, float(reward))
        support[key] = support.get(key, 0.0) + float(p)
        total += float(p)
    if abs(total - 1.0) > SUM_TOLERANCE:
        problems.append(f"the probabilities of transitions{where} sum to {total:.9g}, not 1")
        return
    seed = int(rng.integers(2**32))
    counts: Counter[tuple[Any, float]] = Counter()
    env = np.random.default_rng(seed)
    first = None
    for i in range(n):
        nxt, reward, done = task.step(state, action, env)
        key = (nxt.values, float(reward))
        if i == 0:
            first = key
        if key not in support:
            shown = ", ".join(
                f"p={p:.3g} -> {vals} reward {r:+g}" for (vals, r), p in support.items()
            )
            problems.append(
                f"step{where} gave {nxt.values} with reward {float(reward):+g}, which "
                f"transitions() does not list (it lists {shown}); make step() and "
                "transitions() describe the same dynamics"
            )
            return
        if bool(done) != bool(task.is_terminal(nxt)):
            problems.append(
                f"step{where} says terminal={bool(done)} for {nxt.values}, but is_terminal() "
                f"says {bool(task.is_terminal(nxt))}; the two must agree"
            )
            return
        counts[key] += 1
    again = task.step(state, action, np.random.default_rng(seed))
    if (again[0].values, float(again[1])) != first:
        problems.append(
            f"step{where} is not reproducible: two generators seeded alike gave different "
            "outcomes; draw every random choice from the rng step() is given"
        )
    for key, p in support.items():
        freq = counts[key] / n
        tolerance = SIGMAS * math.sqrt(p * (1 - p) / n) + 1 / n
        if abs(freq - p) > tolerance:
            problems.append(
                f"step{where} gave {key[0]} (reward {key[1]:+g}) in {counts[key]} of {n} "
                f"samples ({freq:.3f}), but transitions() gives it p = {p:.3f} (allowed "
                f"difference at {n} samples: {tolerance:.3f}); make step() sample the "
                "distribution transitions() returns"
            )


# --------------------------------------------------------------------------- helpers


def _helpers(domain: Any, task: Any, walked: Sequence[State], problems: list[str]) -> str | None:
    helpers: Mapping[str, HelperSpec] = getattr(domain, "helpers", {}) or {}
    if not helpers:
        return "the domain declares no helpers"
    names = _names(task)
    values = _values_by_attribute(domain, task, walked)
    untyped = []
    for name, spec in helpers.items():
        if not isinstance(spec, HelperSpec):
            continue
        try:
            fn = task.helper(name)
        except Exception as exc:
            problems.append(f"{name}: declared, but task.helper({name!r}) raised {raised(exc)}")
            continue
        if not callable(fn):
            problems.append(f"{name}: task.helper({name!r}) returned {_what(fn)}, not a function")
            continue
        try:
            inspect.signature(fn).bind(walked[0], *spec.params)
        except TypeError:
            problems.append(
                f"{name}: cannot be called as {name}(state, {', '.join(spec.params)}) as "
                f"declared (its signature: {inspect.signature(fn)})"
            )
            continue
        except ValueError:  # no signature to read (a builtin): called below
            pass
        types = tuple(getattr(spec, "param_types", ()) or ())
        if spec.params and not types:
            untyped.append(name)
            continue
        choices = [
            _candidates(param, kind, values, names)
            for param, kind in zip(spec.params, types, strict=True)
        ]
        for state in walked[:: max(1, len(walked) // 6)]:
            for args in itertools.islice(itertools.product(*choices), MAX_CALLS):
                call = f"{name}({', '.join(repr(a) for a in args)})"
                try:
                    result = fn(state, *args)
                except Exception as exc:
                    problems.append(f"{call} in {_show(state)} raised {raised(exc)}")
                    break
                bad = _type_problem(result, spec.returns, names, none_ok=spec.returns in names)
                if bad:
                    problems.append(
                        f"{call} returned {result!r}, which {bad} (declared "
                        f"returns={spec.returns!r}); return that type or fix the declaration"
                    )
                    break
            else:
                continue
            break
    if untyped:
        return f"not called: {', '.join(untyped)} declare no param_types"
    return None


def _values_by_attribute(
    domain: Any, task: Any, walked: Sequence[State]
) -> dict[tuple[str, str], list[Any]]:
    """Values seen, by (attribute name, type): what helpers are called with."""
    classes: Mapping[str, ClassSpec] = getattr(domain, "classes", {}) or {}
    found: dict[tuple[str, str], list[Any]] = {}

    def add(attr: str, kind: str, value: Any) -> None:
        seen = found.setdefault((attr, kind), [])
        if value not in seen:
            seen.append(value)

    for state in walked:
        for cls, objects in task.layout.objects.items():
            for obj in objects:
                for attr in task.layout.attributes[cls]:
                    kind = classes[cls].attributes.get(attr, "any") if cls in classes else "any"
                    add(attr, kind, state.get(obj, attr))
    for cls, objects in task.static_objects.items():
        for attrs in objects.values():
            for attr, value in attrs.items():
                kind = classes[cls].attributes.get(attr, "any") if cls in classes else "any"
                add(attr, kind, value)
    return found


def _candidates(
    param: str,
    kind: str,
    values: Mapping[tuple[str, str], list[Any]],
    names: Mapping[str, set[str]],
) -> list[Any]:
    """Arguments to try for a parameter: an attribute of the same name first (``x`` gets
    x values), else every value of the parameter's type; a few, spread over their range."""
    pool: list[Any]
    if kind in names:
        pool = sorted(names[kind])
    elif kind == "bool":
        pool = [False, True]
    else:
        same = [v for (attr, k), vs in values.items() if attr == param for v in vs]
        typed = [v for (_, k), vs in values.items() if k == kind for v in vs]
        pool = same or typed or ([0] if kind in ("int", "float", "any") else [""])
        pool = sorted(set(pool), key=repr)
    if len(pool) <= 4:
        return pool
    return [pool[round(i * (len(pool) - 1) / 3)] for i in range(4)]


# --------------------------------------------------------------------------- the rest


def _render(task: Any, walked: Sequence[State], problems: list[str]) -> None:
    for state in walked[:3]:
        text = task.render(state)
        if not isinstance(text, str):
            problems.append(f"render({_show(state)}) returned {_what(text)}, not a str")
            return


def _capabilities(task: Any, walked: Sequence[State], seed: int, problems: list[str]) -> str | None:
    present = []
    if _has(task, HasFailure):
        present.append("is_failure")
        for state in walked:
            value = task.is_failure(state)
            if not isinstance(value, bool | np.bool_):
                problems.append(f"is_failure({_show(state)}) returned {_what(value)}, not a bool")
                break
            if value and not task.is_terminal(state):
                problems.append(
                    f"is_failure({_show(state)}) is true but is_terminal() is not; a failure "
                    "ends the episode, so make is_terminal() true there too"
                )
                break
    support: set[Any] | None = None
    if _has(task, HasStartDistribution):
        present.append("start_distribution")
        entries = list(task.start_distribution())
        total = sum(float(p) for p, _ in entries)
        if abs(total - 1.0) > SUM_TOLERANCE:
            problems.append(f"the probabilities of start_distribution() sum to {total:.9g}, not 1")
        support = {s.values for _, s in entries if isinstance(s, State)}
        if len(support) < len(entries):
            problems.append("start_distribution() holds entries that are not States")
    if _has(task, SamplesStarts):
        present.append("sample_start")
        a = task.sample_start(np.random.default_rng([seed, 4]))
        b = task.sample_start(np.random.default_rng([seed, 4]))
        if getattr(a, "values", a) != getattr(b, "values", b):
            problems.append(
                "sample_start() gave different states for generators seeded alike; draw "
                "from the rng it is given"
            )
        if support is not None and getattr(a, "values", None) not in support:
            problems.append(
                f"sample_start() gave {_show(a)}, which start_distribution() does not list"
            )
    if not present:
        return "the task has none of them"
    return None


def _declared_values(
    domain: Any, options: BaseModel, task: Any, walked: Sequence[State], problems: list[str]
) -> str | None:
    """The optional ``DeclaresValues`` capability (what a Gymnasium observation space is
    built from): every attribute value of the states seen and of the static objects is
    among the declared ones."""
    if not _has(domain, DeclaresValues):
        return "the domain does not declare attribute_values() (DeclaresValues)"
    declared = domain.attribute_values(options)
    seen: list[tuple[str, str, str, Any]] = []
    for state in walked:
        for cls, objects in task.layout.objects.items():
            for obj in objects:
                seen += [(cls, obj, a, state.get(obj, a)) for a in task.layout.attributes[cls]]
    for cls, objects in task.static_objects.items():
        for obj, attrs in objects.items():
            seen += [(cls, obj, a, v) for a, v in attrs.items()]
    reported: set[tuple[str, str]] = set()
    for cls, obj, attr, value in seen:
        values = declared.get(cls, {}).get(attr)
        if (cls, attr) in reported:
            continue
        if values is None:
            reported.add((cls, attr))
            problems.append(f"attribute_values() declares no values for {cls}.{attr}")
        elif value not in values:
            reported.add((cls, attr))
            problems.append(
                f"{obj}.{attr} = {value!r} is not among the values attribute_values() "
                f"declares for {cls}.{attr}"
            )
    return None


def _has(obj: Any, capability: type) -> bool:
    """Whether ``obj`` has an optional capability of palm_framework.protocols (without
    narrowing ``obj`` to it for the type checker: it keeps its other members)."""
    return isinstance(obj, capability)


def _names(task: Any) -> dict[str, set[str]]:
    """Object names by class, of the state and the static objects."""
    names = {cls: set(objects) for cls, objects in task.layout.objects.items()}
    for cls, objects in task.static_objects.items():
        names.setdefault(cls, set()).update(objects)
    return names


def _type_problem(
    value: Any, kind: str, names: Mapping[str, set[str]], none_ok: bool = False
) -> str | None:
    """Why ``value`` is not of the declared type ``kind`` (None if it is)."""
    if kind == "any" or (none_ok and value is None):
        return None
    if kind == "bool":
        ok = isinstance(value, bool | np.bool_)
    elif kind == "int":
        ok = isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)
    elif kind == "float":
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)
    elif kind == "str":
        ok = isinstance(value, str)
    elif kind == "tuple":
        ok = isinstance(value, tuple)
    elif kind in names:
        if isinstance(value, str) and value in names[kind]:
            return None
        return f"is no object of class {kind!r}"
    else:
        return None
    return None if ok else f"is not {'an' if kind[0] in 'aeiou' else 'a'} {kind}"


def _what(value: Any) -> str:
    if value is None:
        return "missing (None)"
    if inspect.isclass(value):
        return f"the class {value.__name__}"
    return f"a {type(value).__name__}"


def _show(state: Any) -> str:
    values = getattr(state, "values", state)
    text = repr(values)
    return text if len(text) <= 120 else text[:117] + "..."


__all__ = ["check_domain"]
