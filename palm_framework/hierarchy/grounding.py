"""Grounding: a lifted subtask plus a task and argument values -> a runnable AMDP node.

Grounding binds every expression of the subtask to the task once, so at run time the
abstraction, the goal and failure tests and the applicable children are plain closure
calls.  Grounded subtasks are created lazily, when a parent first offers them, and cached.

An agent meets the same ground states again and again, so :meth:`GroundedSubtask.observe`
memoises what one ground state shows a subtask (abstraction, ending, applicable children):
each is a pure function of the state.  The memo of a grounder holds at most
``observation_cache`` entries over all its subtasks, the oldest evicted first; 0 turns it off.
Memoised or not, the observations are the same, so the episodes are too.
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Callable, Hashable, Iterator
from dataclasses import dataclass
from typing import Any

from palm_framework.abstract_space import Ending
from palm_framework.errors import Problem, ProblemsError, json_path
from palm_framework.hierarchy.expressions import Compiled, Expr, ExpressionError, Variable
from palm_framework.hierarchy.loader import CheckedChild, CheckedSubtask, Hierarchy, Loop
from palm_framework.protocols import Task
from palm_framework.state import Action, State

# Enum members as module globals: on Python 3.11 ``Ending.RUNNING`` costs some 0.17 us
# (EnumType's ``__getattr__`` slows every attribute read of the class), a global much less.
_RUNNING, _GOAL, _FAILURE = Ending.RUNNING, Ending.GOAL, Ending.FAILURE

#: Default bound on the observations a grounder memoises, over all its grounded subtasks
#: (about 0.5 KB each with their state: 200,000 take some 100 MB at most).
OBSERVATION_CACHE_SIZE = 200_000


@dataclass(frozen=True)
class ChildRef:
    """A child offered at a state: its key in the parent's model and what it runs."""

    key: Hashable
    action: Action | None = None
    subtask: GroundedSubtask | None = None

    @property
    def label(self) -> str:
        if self.action is not None:
            return str(self.action)
        assert self.subtask is not None  # a child is a primitive action or a subtask
        return self.subtask.label


#: What :meth:`GroundedSubtask.observe` gives: (abstract state, ending, applicable children,
#: a list the caller may keep its own work on this state in; it starts empty).
Observation = tuple[Hashable, Ending, tuple[ChildRef, ...], list[Any]]

#: Which model a grounded subtask uses: its name and the arguments not shared across.
ModelKey = tuple[str, tuple[Any, ...]]


def model_label(key: ModelKey) -> str:
    """A model's name in files and messages: ``navigate(R)``, or ``root``."""
    name, args = key
    return f"{name}({', '.join(map(str, args))})" if args else str(name)


@dataclass
class ChildOption:
    """One expansion of a child spec (one combination of its loop variables)."""

    spec: CheckedChild
    env: dict[str, Any]
    when: Compiled | None
    args: tuple[Compiled, ...]
    fixed: ChildRef | None  # when every argument is a constant
    shared_positions: tuple[tuple[int, str], ...]


class GroundedSubtask:
    """A subtask with its parameters bound on one task."""

    def __init__(self, grounder: Grounder, spec: CheckedSubtask, args: tuple[Any, ...]) -> None:
        self.spec = spec
        self.name = spec.name
        self.args = args
        self.label = f"{spec.name}({', '.join(map(str, args))})" if args else spec.name
        task = grounder.task
        env = {param: value for (param, _), value in zip(spec.params, args, strict=True)}
        self.env = env
        self.model_key: ModelKey = (
            spec.name,
            tuple(
                v
                for (p, _), v in zip(spec.params, args, strict=True)
                if p not in spec.share_model_across
            ),
        )
        self._grounder = grounder
        self._goal = (
            self._bind(spec.goal, env, ["goal"]) if spec.goal is not None else task.is_terminal
        )
        self._failure = (
            self._bind(spec.failure, env, ["failure"]) if spec.failure is not None else None
        )
        if spec.features is None:
            self.abstract: Callable[[State], Hashable] = _whole_state
        else:
            self.abstract = _tuple_of(
                tuple(self._bind(e, env, ["state", name]) for name, e in spec.features)
            )
        self.options = list(self._expand(grounder, env))
        #: ground state values -> observation (see :meth:`observe`), bounded by the grounder;
        #: a caller may read it (``memo.get(state.values)`` is ``observe(state)`` where it
        #: holds the state: the agent's fast path), never write it
        self.memo: dict[tuple[Any, ...], Observation] = {}
        #: each distinct tuple of applicable children, kept once (see :meth:`observe`)
        self._child_sets: dict[tuple[ChildRef, ...], tuple[ChildRef, ...]] = {}

    def _bind(self, expr: Expr, env: dict[str, Any], where: list[object]) -> Compiled:
        """Bind ``expr`` to the task; what only the task can reveal (``passenger`` naming a
        class of several objects here) becomes a problem naming the file and JSON path."""
        task = self._grounder.task
        try:
            return expr.bind(task, env)
        except ExpressionError as err:
            raise ProblemsError(
                [
                    Problem(
                        self._grounder.hierarchy.source,
                        json_path(["subtasks", self.name, *where]),
                        f"cannot ground {self.label} on this task: {err.message}",
                        expr.text,
                    )
                ]
            ) from None

    def _expand(self, grounder: Grounder, env: dict[str, Any]) -> Iterator[ChildOption]:
        task = grounder.task
        shared = self.spec.share_model_across
        for index, child in enumerate(self.spec.children):
            where: list[object] = ["children", index]
            for bound in _loop_environments(task, child.loops, env):
                args = tuple(self._bind(e, bound, [*where, "args", p]) for p, e in child.args)
                consts = [e.constant(task, bound) for _, e in child.args]
                positions = tuple(
                    (i, e.name)
                    for i, (_, e) in enumerate(child.args)
                    if isinstance(e, Variable) and e.name in shared
                )
                option = ChildOption(
                    child,
                    bound,
                    self._bind(child.when, bound, [*where, "when"]) if child.when else None,
                    args,
                    None,
                    positions,
                )
                if all(c for c, _ in consts):
                    option.fixed = self._make_ref(option, tuple(v for _, v in consts))
                yield option

    def _make_ref(self, option: ChildOption, values: tuple[Any, ...]) -> ChildRef:
        key_values = list(values)
        for position, param in option.shared_positions:
            key_values[position] = f"${param}"
        key = (option.spec.task, tuple(key_values))
        if option.spec.is_primitive:
            return ChildRef(key, action=Action(option.spec.task, values))
        return ChildRef(key, subtask=self._grounder.ground(option.spec.task, values))

    def ending(self, state: State) -> Ending:
        if self._goal(state):
            return _GOAL
        if self._failure is not None and self._failure(state):
            return _FAILURE
        return _RUNNING

    def children(self, state: State) -> list[ChildRef]:
        """The children applicable in ``state``; a subtask already ended there is left out."""
        out = []
        for option in self.options:
            if option.when is not None and not option.when(state):
                continue
            ref = option.fixed
            if ref is None:
                ref = self._make_ref(option, tuple(a(state) for a in option.args))
            if ref.subtask is not None and ref.subtask.ending(state) is not _RUNNING:
                continue
            out.append(ref)
        return out

    def observe(self, state: State) -> Observation:
        """``(abstract(state), ending(state), children, scratch)``, memoised per ground
        state.

        ``children`` is empty unless the subtask is running; equal tuples of children are
        one object, so a caller may key its own per-tuple work by ``id`` (while it keeps
        the tuple).  ``scratch`` is an empty list, the caller's to keep what it derives
        from the observation (it goes with the observation when that is evicted).
        """
        found = self.memo.get(state.values)
        if found is None:
            ending = self.ending(state)
            children: tuple[ChildRef, ...] = ()
            if ending is _RUNNING:
                listed = tuple(self.children(state))
                sets = self._child_sets
                interned = sets.get(listed)
                if interned is None:
                    if len(sets) >= _MAX_CHILD_SETS:
                        sets.clear()
                    interned = sets[listed] = listed
                children = interned
            found = (self.abstract(state), ending, children, [])
            self._grounder.remember(self.memo, state.values, found)
        return found

    def __repr__(self) -> str:
        return f"GroundedSubtask({self.label})"


#: Distinct tuples of children kept per subtask before they are started afresh (in practice
#: a hierarchy's ``when`` conditions make a handful).
_MAX_CHILD_SETS = 10_000


def _whole_state(state: State) -> Hashable:
    return state.values


def _tuple_of(parts: tuple[Compiled, ...]) -> Callable[[State], Hashable]:
    if len(parts) == 1:
        (a,) = parts
        return lambda s: (a(s),)
    if len(parts) == 2:
        a, b = parts
        return lambda s: (a(s), b(s))
    return lambda s: tuple([p(s) for p in parts])


def _loop_environments(
    task: Task, loops: tuple[Loop, ...], env: dict[str, Any]
) -> Iterator[dict[str, Any]]:
    if not loops:
        yield env
        return
    pools = []
    for loop in loops:
        if loop.values is not None:
            pools.append(loop.values)
            continue
        static = task.static_objects.get(loop.type)
        pools.append(
            tuple(static) if static is not None else task.layout.objects.get(loop.type, ())
        )
    for combo in itertools.product(*pools):
        yield {**env, **{loop.var: value for loop, value in zip(loops, combo, strict=True)}}


class Grounder:
    """Grounds a hierarchy on one task, creating each grounded subtask once."""

    def __init__(
        self,
        hierarchy: Hierarchy,
        task: Task,
        observation_cache: int = OBSERVATION_CACHE_SIZE,
    ) -> None:
        if observation_cache < 0:
            raise ValueError(f"observation_cache must be >= 0, got {observation_cache}")
        self.hierarchy = hierarchy
        self.task = task
        self._cache: dict[tuple[str, tuple[Any, ...]], GroundedSubtask] = {}
        self.observation_cache = observation_cache
        #: (memo, key) of every memoised observation, oldest first
        self._remembered: deque[tuple[dict[Any, Any], Any]] = deque()
        self.root = self.ground(hierarchy.root, ())

    def remember(self, memo: dict[Any, Any], key: Any, value: Any) -> None:
        """Store ``memo[key] = value``, evicting the oldest entries over the bound."""
        limit = self.observation_cache
        if not limit:
            return
        remembered = self._remembered
        if len(remembered) >= limit:
            old_memo, old_key = remembered.popleft()
            del old_memo[old_key]
        memo[key] = value
        remembered.append((memo, key))

    @property
    def memoised(self) -> int:
        """How many observations are memoised now."""
        return len(self._remembered)

    def memoised_states(self) -> int:
        """How many distinct ground states the memo holds (every state an agent met, while
        fewer than ``observation_cache`` observations were made)."""
        seen: set[Any] = set()
        for node in self._cache.values():
            seen.update(node.memo)
        return len(seen)

    def ground(self, name: str, args: tuple[Any, ...]) -> GroundedSubtask:
        key = (name, args)
        found = self._cache.get(key)
        if found is None:
            found = GroundedSubtask(self, self.hierarchy.subtasks[name], args)
            self._cache[key] = found
        return found

    @property
    def grounded(self) -> list[GroundedSubtask]:
        """Every subtask grounded so far, in order of creation."""
        return list(self._cache.values())
