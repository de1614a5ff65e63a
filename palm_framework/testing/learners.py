"""``check_learner``: does a model learner keep the KWIK contract planners rely on?

A scripted, seeded stream of transitions over a small abstract space (five running states,
a goal, and a state that appears half-way) is fed to the learner.  Around every update it
checks: ``update`` returns whether the pair was known before (as ``is_known`` said); the
model's ``version`` changes exactly when what the model shows (actions, endings, outcomes,
reward bounds) changes, because planners cache plans per version; every outcome is a
probability distribution over real states or the imagined one; ``reward_bounds`` is a sane
interval holding every reward; a declared value bound (``BoundsValues``) caps every pair
and never falls; and two learners seeded alike learn the same model.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from pydantic import BaseModel

from palm_framework.abstract_space import AbstractSpace, Ending
from palm_framework.protocols import (
    IMAGINED,
    BoundsValues,
    LearnerContext,
    Outcome,
    PseudoRewards,
    pair_value_bound,
)
from palm_framework.testing.report import CheckReport, Collector, check_settings, raised

#: Transitions fed to the learner: enough that each pair is tried dozens of times.
UPDATES = 300


def check_learner(
    learner: Any,
    settings: BaseModel | dict[str, Any] | None = None,
    *,
    seed: int = 0,
    updates: int = UPDATES,
    name: str | None = None,
) -> CheckReport:
    """Check a learner class (built as ``Cls(settings, context)``) with ``settings``
    (default: its ``Settings()``).  Returns a :class:`CheckReport` listing every problem."""
    label = name or getattr(learner, "__name__", type(learner).__name__)
    out = Collector("learner", str(label))
    parsed: list[BaseModel] = []
    out.run(
        "Settings is a pydantic model and the settings validate",
        lambda p: check_settings(learner, settings, parsed, p, "learner"),
    )
    if not parsed:
        return out.report
    built: list[Any] = []
    if not out.run(
        "builds as Cls(settings, context) and has its model",
        lambda p: _builds(learner, parsed[0], seed, built, p),
    ):
        return out.report
    found: dict[str, list[str]] = {}
    snapshots: list[Any] = []
    try:
        _feed(built[0], seed, updates, found, snapshots)
    except Exception as exc:
        found.setdefault("feed", []).append(f"raised {raised(exc)}")
    checks = [
        ("feed", "learns from a stream of transitions without raising"),
        ("known", "update() returns what is_known() said before it"),
        ("version", "model.version changes exactly when the model does"),
        ("outcomes", "outcomes are distributions over real states or the imagined one"),
        ("bounds", "reward_bounds() is a sane interval holding every reward"),
        ("value bound", "a declared value_bound() caps every pair and never falls"),
    ]
    for key, check in checks:
        out.run(check, functools.partial(_found, found.get(key, [])))
    out.run(
        "is deterministic under a seed",
        lambda p: _deterministic(learner, parsed[0], seed, updates, snapshots, p),
    )
    return out.report


def _found(found: list[str], problems: list[str]) -> None:
    problems.extend(_first(found))


def _first(problems: list[str], limit: int = 5) -> list[str]:
    if len(problems) <= limit:
        return problems
    return [*problems[:limit], f"... and {len(problems) - limit} more like these"]


def _space() -> AbstractSpace:
    space = AbstractSpace()
    acts = [space.action_id(f"a{i}") for i in range(3)]
    for s in range(5):
        space.observe(f"s{s}", Ending.RUNNING, acts if s % 2 == 0 else acts[:2])
    space.observe("goal", Ending.GOAL, ())
    return space


def _context(seed: int) -> LearnerContext:
    return LearnerContext(
        space=_space(),
        gamma=0.95,
        rewards=PseudoRewards(),
        rng=np.random.default_rng([seed, 5]),
        label="check",
    )


def _builds(learner: Any, settings: BaseModel, seed: int, built: list[Any], problems: list[str]):
    try:
        made = learner(settings, _context(seed))
    except Exception as exc:
        problems.append(f"Cls(settings, context) raised {raised(exc)}")
        return
    for method in ("update", "is_known"):
        if not callable(getattr(made, method, None)):
            problems.append(f"the learner has no {method}() method")
    model = getattr(made, "model", None)
    if model is None:
        problems.append("the learner has no model property")
        return
    for member in ("version", "gamma"):
        if not hasattr(model, member):
            problems.append(f"its model has no {member!r} (the LearnedModel protocol needs it)")
    for method in ("actions", "outcomes", "is_terminal", "reward_bounds"):
        if not callable(getattr(model, method, None)):
            problems.append(f"its model has no {method}() (the LearnedModel protocol needs it)")
    if not problems:
        built.append(made)


def _snapshot(model: Any, space: AbstractSpace) -> Any:
    rows = []
    for s in range(space.num_states):
        acts = tuple(model.actions(s))
        rows.append(
            (
                acts,
                bool(model.is_terminal(s)),
                tuple(tuple(tuple(o) for o in model.outcomes(s, a)) for a in acts),
            )
        )
    return tuple(rows), tuple(model.reward_bounds())


def _feed(learner: Any, seed: int, updates: int, found: dict[str, list[str]], snaps: list[Any]):
    """Feed a seeded stream; record problems by kind in ``found``."""
    context = getattr(learner, "context", None)
    space = context.space if isinstance(context, LearnerContext) else _space_of(learner)
    model = learner.model
    rng = np.random.default_rng([seed, 6])
    goal = space.state_id("goal")
    assert goal is not None
    # each pair's fixed distribution of (next, reward, k): what the learner should find
    dynamics = {}
    for s in range(5):
        for a in space.applicable[s]:
            nexts = rng.choice(6, size=2, replace=False)
            dynamics[(s, a)] = [
                (int(n), float(rng.integers(-2, 2)), int(rng.integers(1, 3))) for n in nexts
            ]
    pairs = sorted(dynamics)
    snap, version = _snapshot(model, space), model.version
    bounds: list[float] = []  # every value_bound() seen, for a model with one
    for i in range(updates):
        if i == updates // 2:  # the space grows and an applicability changes, as in a run
            space.observe("late", Ending.RUNNING, space.applicable[0])
            space.observe("s1", Ending.RUNNING, space.applicable[0])
            after = _snapshot(model, space)
            if model.version == version and after != snap:
                found.setdefault("version", []).append(
                    "a new state and a changed applicability in the abstract space changed "
                    "the model's actions, but not model.version; include the space's "
                    "version in the model's"
                )
            snap, version = after, model.version
        s, a = pairs[int(rng.integers(len(pairs)))]
        nxt, reward, k = dynamics[(s, a)][int(rng.integers(2))]
        if nxt == 5:
            nxt = goal
        known = learner.is_known(s, a)
        if not isinstance(known, bool | np.bool_):
            found.setdefault("known", []).append(
                f"is_known({s}, {a}) returned {known!r}, not a bool"
            )
        returned = learner.update(s, a, nxt, reward, k)
        if not isinstance(returned, bool | np.bool_) or bool(returned) != bool(known):
            found.setdefault("known", []).append(
                f"update({s}, {a}, ...) returned {returned!r} but is_known({s}, {a}) was "
                f"{bool(known)} before it; update must return whether the pair was already "
                "known"
            )
        after = _snapshot(model, space)
        new_version = model.version
        if after != snap and new_version == version:
            found.setdefault("version", []).append(
                f"the model changed at update {i} (pair ({s}, {a}), now known: "
                f"{bool(learner.is_known(s, a))}) but model.version stayed {version}; a "
                "planner caching its plan per version would plan on the old model: change "
                "version whenever an outcome, action or ending changes"
            )
        elif after == snap and new_version != version:
            found.setdefault("version", []).append(
                f"model.version moved ({version} -> {new_version}) at update {i} (pair "
                f"({s}, {a})) though nothing the model shows changed; every planner replans "
                "for nothing: change version only when the model does"
            )
        if after != snap:
            _check_model(model, space, found, bounds)
        snap, version = after, new_version
    _check_model(model, space, found, bounds)
    snaps.append(snap)


def _space_of(learner: Any) -> AbstractSpace:
    for value in vars(learner).values():
        if isinstance(value, AbstractSpace):
            return value
        space = getattr(value, "space", None)
        if isinstance(space, AbstractSpace):
            return space
    raise AttributeError("cannot find the learner's abstract space (keep the context given)")


def _check_model(
    model: Any, space: AbstractSpace, found: dict[str, list[str]], bounds: list[float]
) -> None:
    if isinstance(model, BoundsValues):
        _check_value_bound(model, space, found, bounds)
    try:
        low, high = (float(b) for b in model.reward_bounds())
    except Exception as exc:
        found.setdefault("bounds", []).append(f"reward_bounds() raised {raised(exc)}")
        return
    if not (math.isfinite(low) and math.isfinite(high)) or low > high:
        found.setdefault("bounds", []).append(
            f"reward_bounds() is ({low}, {high}); it must be two finite numbers, low <= high"
        )
    for s in range(space.num_states):
        for a in model.actions(s):
            outs = list(model.outcomes(s, a))
            total = sum(float(o[0]) for o in outs)
            where = f"outcomes({s}, {a})"
            if not outs or abs(total - 1.0) > 1e-6:
                found.setdefault("outcomes", []).append(
                    f"{where} has probabilities summing to {total:.9g}, not 1"
                )
            for o in outs:
                _p, nxt, reward, k = o
                if not (nxt == IMAGINED or 0 <= nxt < space.num_states):
                    found.setdefault("outcomes", []).append(
                        f"{where} leads to state {nxt}, which is neither a state of the "
                        f"space (0..{space.num_states - 1}) nor IMAGINED"
                    )
                if not (isinstance(k, int | np.integer) and k >= 1):
                    found.setdefault("outcomes", []).append(f"{where} lasts k = {k!r} steps")
                if not low - 1e-9 <= float(reward) <= high + 1e-9:
                    found.setdefault("bounds", []).append(
                        f"{where} carries the reward {reward}, outside reward_bounds() = "
                        f"({low}, {high}); the bounds must hold every reward of the model"
                    )


def _check_value_bound(
    model: Any, space: AbstractSpace, found: dict[str, list[str]], bounds: list[float]
) -> None:
    """A declared bound caps every pair (``pair_value_bound``) and never falls: planners
    trust it to skip solves (docs/performance.md)."""
    problems = found.setdefault("value bound", [])
    try:
        bound = float(model.value_bound())
    except Exception as exc:
        problems.append(f"value_bound() raised {raised(exc)}")
        return
    if bounds and bound < bounds[-1]:
        problems.append(
            f"value_bound() fell from {bounds[-1]} to {bound}; it must never fall, since "
            "values planned before still warm-start the planner"
        )
    bounds.append(bound)
    for s in range(space.num_states):
        for a in model.actions(s):
            outs = [Outcome(*o) for o in model.outcomes(s, a)]
            needed = pair_value_bound(outs, float(model.gamma))
            if needed > bound + 1e-9 * max(1.0, abs(bound)):
                problems.append(
                    f"outcomes({s}, {a}) need a value bound of at least {needed:.9g}, above "
                    f"value_bound() = {bound:.9g}; a planner would skip solves it must make"
                )


def _deterministic(
    learner: Any, settings: BaseModel, seed: int, updates: int, snaps: list[Any], problems
) -> str | None:
    if not snaps:
        return "the first stream did not finish"
    again = learner(settings, _context(seed))
    _feed(again, seed, updates, {}, snaps)
    if snaps[0] != snaps[1]:
        problems.append(
            "two learners built alike and fed the same transitions learned different "
            "models; draw every random choice from context.rng"
        )
    return None


__all__ = ["check_learner"]
