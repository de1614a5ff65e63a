"""Action models: per lifted primitive, which variables it changes and which it checks.

This is the dynamic Bayesian network HierGen reads causal edges from.  ``changes`` holds every
lifted variable some sample of the action changed; ``parents[v]`` the variables the next value
of ``v`` depends on, found by greedy backward elimination: start from every candidate (the
object's own attributes, the arguments', the singletons'), and drop a candidate, latest state
slot first, whenever the effect stays a function of the rest (for a random effect: the same
set of possible outcomes).  ``reward_parents`` do the same for the reward.

Samples come from the demonstrations, from seeded exploration around them (every action from
every demonstrated state, and short random walks), or exactly from a task's transitions.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from palm_framework.discovery.variables import (
    GroundVar,
    Vocabulary,
    candidate_parents,
    changed,
    ground,
    ground_variables,
    lift,
)
from palm_framework.protocols import HasTransitions, Task
from palm_framework.state import Action, State

#: Rewards are compared after rounding, so float noise is not taken for a dependence.
REWARD_DIGITS = 9


class Sample(NamedTuple):
    """One observed transition."""

    state: State
    action: Action
    next_state: State
    reward: float


@dataclass
class ActionModel:
    """What one primitive schema does, in lifted variables."""

    schema: str
    changes: set[str] = field(default_factory=set)
    #: effect variable -> the variables its next value depends on
    parents: dict[str, frozenset[str]] = field(default_factory=dict)
    reward_parents: frozenset[str] = frozenset()
    #: effect variable -> the one value every change of it sets (absent: values vary)
    sets_constant: dict[str, Any] = field(default_factory=dict)
    #: effect variables whose next value is random given every candidate parent
    random_effects: set[str] = field(default_factory=set)
    samples: int = 0

    def checks(self) -> frozenset[str]:
        """Every variable the action's effects or reward depend on."""
        out: set[str] = set(self.reward_parents)
        for parents in self.parents.values():
            out |= parents
        return frozenset(out)


ActionModels = dict[str, ActionModel]


# --------------------------------------------------------------------------- samples


def demonstration_samples(
    trajectories: Iterable[tuple[Sequence[State], Sequence[Action], Sequence[float]]],
) -> list[Sample]:
    """The transitions the demonstrations themselves show."""
    out: list[Sample] = []
    for states, actions, rewards in trajectories:
        for i, action in enumerate(actions):
            out.append(Sample(states[i], action, states[i + 1], rewards[i]))
    return out


def exploration_samples(
    task: Task,
    states: Sequence[State],
    rng: np.random.Generator,
    walks: int = 3,
    walk_length: int = 20,
) -> list[Sample]:
    """Every action from each demonstrated state and from each state one step off it, then
    random walks from the first.

    Demonstrations alone show only legal, useful actions; a model of what an action checks
    needs to see it fail too (a pickup away from the passenger), and near misses (a taxi in
    the passenger's column but not its row) are one step off the demonstrated path.
    """
    out: list[Sample] = []
    frontier = list(dict.fromkeys(states))
    seen = set(frontier)
    for depth in range(2):
        reached: list[State] = []
        for state in frontier:
            if task.is_terminal(state):
                continue
            for action in task.actions(state):
                nxt, reward, _ = task.step(state, action, rng)
                out.append(Sample(state, action, nxt, reward))
                if depth == 0 and nxt not in seen:
                    seen.add(nxt)
                    reached.append(nxt)
        frontier = reached
    for _ in range(walks):
        state = states[0]
        for _ in range(walk_length):
            if task.is_terminal(state):
                break
            actions = task.actions(state)
            action = actions[int(rng.integers(len(actions)))]
            nxt, reward, _ = task.step(state, action, rng)
            out.append(Sample(state, action, nxt, reward))
            state = nxt
    return out


def exact_samples(task: Task, states: Sequence[State]) -> list[Sample]:
    """Every outcome of positive probability of every action in every given state."""
    if not isinstance(task, HasTransitions):  # callers refuse such a task by name first
        raise ValueError(f"the {task.domain} task has no exact transitions (HasTransitions)")
    out: list[Sample] = []
    for state in states:
        if task.is_terminal(state):
            continue
        for action in task.actions(state):
            for p, nxt, reward in task.transitions(state, action):
                if p > 0.0:
                    out.append(Sample(state, action, nxt, reward))
    return out


# --------------------------------------------------------------------------- learning


def learn_action_models(samples: Iterable[Sample], vocab: Vocabulary) -> ActionModels:
    """One model per primitive schema seen in ``samples``."""
    by_schema: dict[str, list[Sample]] = {}
    for sample in samples:
        by_schema.setdefault(sample.action.name, []).append(sample)
    return {name: _learn_one(name, group, vocab) for name, group in sorted(by_schema.items())}


Row = tuple[dict[str, Hashable], Hashable]


def _learn_one(schema: str, samples: list[Sample], vocab: Vocabulary) -> ActionModel:
    model = ActionModel(schema, samples=len(samples))
    effect_rows: dict[str, list[Row]] = {}
    order: dict[str, int] = {}
    reward_rows: list[Row] = []
    constants: dict[str, set[Hashable]] = {}
    for s, action, s2, _ in samples:  # what the action changes, and to what
        layout = s.layout
        for slot, var in enumerate(ground_variables(layout)):
            if s.values[slot] != s2.values[slot]:
                name = lift(var, action, layout, vocab)
                model.changes.add(name)
                constants.setdefault(name, set()).add(s2.values[slot])
    for s, action, s2, reward in samples:  # the rows of those effects, and of the reward
        layout = s.layout
        by_owner: dict[str, dict[str, Hashable]] = {}
        for slot, var in enumerate(ground_variables(layout)):
            name = lift(var, action, layout, vocab)
            if name in model.changes:
                features = by_owner.get(var[0])
                if features is None:
                    features = by_owner[var[0]] = _features(s, var[0], action, vocab, order)
                effect_rows.setdefault(name, []).append((features, s2.values[slot]))
        everything = _features(s, None, action, vocab, order)
        reward_rows.append((everything, round(reward, REWARD_DIGITS)))
    for name in sorted(model.changes):
        parents, random = minimal_parents(effect_rows[name], order, name)
        model.parents[name] = parents
        if random:
            model.random_effects.add(name)
        values = constants[name]
        if len(values) == 1 and not random:
            model.sets_constant[name] = next(iter(values))
    model.reward_parents, _ = minimal_parents(reward_rows, order)
    return model


def _features(
    s: State, owner: str | None, action: Action, vocab: Vocabulary, order: dict[str, int]
) -> dict[str, Hashable]:
    """Candidate parents of an effect on ``owner`` (None: of the reward, where every
    argument and singleton counts), by lifted name."""
    layout = s.layout
    if owner is None:
        objects = {str(a) for a in action.args}
        objects |= {layout.objects[c][0] for c in vocab.singletons if c in layout.objects}
        candidates = [v for v in ground_variables(layout) if v[0] in objects]
    else:
        candidates = candidate_parents(owner, action, layout, vocab)
    out: dict[str, Hashable] = {}
    for var in candidates:
        name = lift(var, action, layout, vocab)
        order.setdefault(name, layout.index(*var))
        out[name] = s.values[layout.index(*var)]
    return out


def minimal_parents(
    rows: list[Row], order: dict[str, int], effect: str | None = None
) -> tuple[frozenset[str], bool]:
    """Backward elimination; also whether the effect is random.

    Candidates are tried for removal in a fixed order: the other attributes of the effect's
    own object first, then the rest, latest state slot first, and the effect variable
    itself last.  Where two parent sets explain an effect equally (a riding passenger's
    position equals the taxi's), this keeps the one a person would name: the actor's.
    """
    names = sorted({n for features, _ in rows for n in features}, key=lambda n: order[n])
    support: dict[tuple[Hashable, ...], set[Hashable]] = {}
    keys = []
    for features, target in rows:
        key = tuple(features.get(n) for n in names)
        keys.append(key)
        support.setdefault(key, set()).add(target)
    random = any(len(v) > 1 for v in support.values())
    frozen = {k: frozenset(v) for k, v in support.items()}
    kept = list(range(len(names)))
    for drop in _removal_order(names, effect):
        trial = [i for i in kept if i != drop]
        if _suffices(frozen, trial):
            kept = trial
    return frozenset(names[i] for i in kept), random


def _removal_order(names: list[str], effect: str | None) -> list[int]:
    latest_first = list(reversed(range(len(names))))
    if effect is None:
        return latest_first
    role = effect.split(".", 1)[0] + "."
    own = [i for i in latest_first if names[i].startswith(role) and names[i] != effect]
    rest = [i for i in latest_first if not names[i].startswith(role)]
    return own + rest + [i for i in latest_first if names[i] == effect]


def _suffices(support: dict[tuple[Hashable, ...], frozenset[Hashable]], kept: list[int]) -> bool:
    """Whether the kept features determine the outcome sets of the full ones."""
    seen: dict[tuple[Hashable, ...], frozenset[Hashable]] = {}
    for key, outcomes in support.items():
        sub = tuple(key[i] for i in kept)
        known = seen.setdefault(sub, outcomes)
        if known != outcomes:
            return False
    return True


# --------------------------------------------------------------------------- grounding


def ground_parents(
    models: ActionModels, action: Action, effect: GroundVar, state: State
) -> list[GroundVar]:
    """The ground variables the effect of ``action`` on ``effect`` depends on."""
    model = models.get(action.name)
    if model is None:
        return []
    layout = state.layout
    name = _lifted_effect(effect, action, state)
    out: list[GroundVar] = []
    for parent in model.parents.get(name, ()):
        out += ground(parent, action, layout, owner=effect[0])
    return out


def ground_changes(models: ActionModels, action: Action, state: State) -> list[GroundVar]:
    """The ground variables ``action`` may change, by its model."""
    model = models.get(action.name)
    if model is None:
        return []
    out: list[GroundVar] = []
    for name in model.changes:
        out += ground(name, action, state.layout)
    return out


def ground_checks(models: ActionModels, action: Action, state: State) -> set[GroundVar]:
    """Every ground variable ``action``'s effects or reward depend on."""
    model = models.get(action.name)
    if model is None:
        return set()
    out: set[GroundVar] = set()
    for effect in ground_changes(models, action, state):
        out |= set(ground_parents(models, action, effect, state))
    for parent in model.reward_parents:
        out |= set(ground(parent, action, state.layout))
    return out


def _lifted_effect(effect: GroundVar, action: Action, state: State) -> str:
    obj, attr = effect
    if obj in action.args:
        return f"${action.args.index(obj)}.{attr}"
    return f"{state.layout.object_class[obj]}.{attr}"


def sets_constant(models: ActionModels, action: Action, var: GroundVar, state: State) -> bool:
    """Whether ``action`` always sets ``var`` to one value when it changes it (a pickup's
    ``in_taxi``), as opposed to updating it (a move's ``x``)."""
    model = models.get(action.name)
    return model is not None and _lifted_effect(var, action, state) in model.sets_constant


def is_random(models: ActionModels, action: Action, var: GroundVar, state: State) -> bool:
    model = models.get(action.name)
    return model is not None and _lifted_effect(var, action, state) in model.random_effects


def describe(models: ActionModels) -> str:
    """A table of the models, one schema a block."""
    lines = []
    for model in models.values():
        lines.append(f"{model.schema} ({model.samples} samples)")
        for name in sorted(model.changes):
            parents = ", ".join(sorted(model.parents.get(name, ()))) or "-"
            tags = []
            if name in model.sets_constant:
                tags.append(f"sets {model.sets_constant[name]!r}")
            if name in model.random_effects:
                tags.append("random")
            tag = f"  [{'; '.join(tags)}]" if tags else ""
            lines.append(f"  changes {name} <- {parents}{tag}")
        lines.append(f"  reward <- {', '.join(sorted(model.reward_parents)) or '-'}")
    return "\n".join(lines)


def follower_pairs(samples: Iterable[Sample]) -> set[tuple[GroundVar, GroundVar]]:
    """``(v, w)`` where ``v`` never changed without ``w`` but ``w`` changed without ``v``:
    a riding passenger's x follows the taxi's x, which also moves alone."""
    with_: dict[GroundVar, set[GroundVar]] = {}
    alone: dict[GroundVar, set[GroundVar]] = {}
    for s, _, s2, _ in samples:
        diff = changed(s, s2)
        for v in diff:
            known = with_.get(v)
            with_[v] = set(diff) - {v} if known is None else known & diff
    for s, _, s2, _ in samples:
        diff = changed(s, s2)
        for w in diff:
            alone.setdefault(w, set()).update(v for v in with_ if v not in diff)
    return {(v, w) for v, ws in with_.items() for w in ws if v in alone.get(w, ())}
