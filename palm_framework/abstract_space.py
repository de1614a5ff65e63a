"""Interning of one subtask model's abstract states and actions to small integers.

Every abstract state a model can speak of was once observed as the abstraction of a ground
state, so its applicable actions and whether it ends the subtask are recorded when it is
observed; planners then read them by id.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from enum import IntEnum


class Ending(IntEnum):
    """How an abstract state stands with respect to its subtask."""

    RUNNING = 0
    GOAL = 1
    FAILURE = 2


class AbstractSpace:
    """The states and actions of one subtask model, each interned to an id.

    ``version`` changes whenever a state is added or a state's applicable actions change;
    ``changed`` lists the state of every such change, in order, so a planner can tell which
    states a new version touched.
    """

    __slots__ = (
        "_action_ids",
        "_state_ids",
        "action_keys",
        "applicable",
        "changed",
        "endings",
        "state_keys",
        "version",
    )

    def __init__(self) -> None:
        self._state_ids: dict[Hashable, int] = {}
        self._action_ids: dict[Hashable, int] = {}
        self.state_keys: list[Hashable] = []
        self.action_keys: list[Hashable] = []
        self.applicable: list[tuple[int, ...]] = []
        self.endings: list[Ending] = []
        self.changed: list[int] = []
        self.version = 0

    @property
    def num_states(self) -> int:
        return len(self.state_keys)

    def action_id(self, key: Hashable) -> int:
        found = self._action_ids.get(key)
        if found is None:
            found = self._action_ids[key] = len(self.action_keys)
            self.action_keys.append(key)
        return found

    def observe(self, key: Hashable, ending: Ending, actions: Sequence[int]) -> int:
        """Intern ``key`` and record its ending and applicable action ids; return its id."""
        actions = tuple(actions) if ending is Ending.RUNNING else ()
        found = self._state_ids.get(key)
        if found is None:
            found = self._state_ids[key] = len(self.state_keys)
            self.state_keys.append(key)
            self.applicable.append(actions)
            self.endings.append(ending)
            self.changed.append(found)
            self.version += 1
        elif self.applicable[found] != actions or self.endings[found] is not ending:
            self.applicable[found] = actions
            self.endings[found] = ending
            self.changed.append(found)
            self.version += 1
        return found

    def state_id(self, key: Hashable) -> int | None:
        return self._state_ids.get(key)

    def is_terminal(self, state: int) -> bool:
        return self.endings[state] is not Ending.RUNNING
