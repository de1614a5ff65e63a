"""What a planner keeps per learned model, for as long as that model lives.

A planner serves many models (one per grounded subtask) and caches work per model: plans,
bounds, search trees.  Keying by ``id(model)`` alone would hand a dead model's cache to a new
model that reuses its address, and holding the model would keep every finished agent's
models alive; so an entry lives beside a weak reference and goes when its model does.
Models that cannot be weakly referenced are held strongly, the most recent few only.
"""

from __future__ import annotations

import copy
import weakref
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, Generic, TypeVar

#: Models that cannot be weakly referenced are kept in a cache of at most this many.
STRONG_CACHE_SIZE = 32

Entry = TypeVar("Entry")


class ModelCache(Generic[Entry]):
    """A mapping from live model objects to planner entries made by ``make()``."""

    def __init__(self, make: Callable[[], Entry], strong_size: int = STRONG_CACHE_SIZE) -> None:
        self._make = make
        self._strong_size = strong_size
        self._slots: dict[int, tuple[Callable[[], Any], Entry]] = {}
        self._strong: OrderedDict[int, None] = OrderedDict()

    def __len__(self) -> int:
        return len(self._slots)

    def get(self, model: object) -> Entry | None:
        """The entry of ``model`` if there is one (never makes one)."""
        slot = self._slots.get(id(model))
        if slot is None or slot[0]() is not model:
            return None
        return slot[1]

    def entry(self, model: object) -> Entry:
        """The entry of ``model``, made on first sight."""
        key = id(model)
        slot = self._slots.get(key)
        if slot is not None and slot[0]() is model:
            if key in self._strong:
                self._strong.move_to_end(key)
            return slot[1]
        slots = self._slots

        def forget(ref: weakref.ref[Any], key: int = key) -> None:
            found = slots.get(key)
            if found is not None and found[0] is ref:
                del slots[key]

        try:
            ref: Callable[[], Any] = weakref.ref(model, forget)
        except TypeError:
            ref = _StrongRef(model)
            self._strong[key] = None
            self._strong.move_to_end(key)
            while len(self._strong) > self._strong_size:
                old, _ = self._strong.popitem(last=False)
                slots.pop(old, None)
        made = self._make()
        slots[key] = (ref, made)
        return made

    def __deepcopy__(self, memo: dict[int, Any]) -> ModelCache[Entry]:
        """A copy whose entries belong to the copies of their models (a copied agent, e.g.
        the frozen one of evaluation episodes, plans as the original did); the models are
        copied through ``memo``, so the agent's own copy of each is the same object."""
        clone: ModelCache[Entry] = ModelCache(self._make, self._strong_size)
        memo[id(self)] = clone
        for ref, entry in list(self._slots.values()):
            model = ref()
            if model is not None:
                twin = copy.deepcopy(model, memo)
                clone._slots[id(twin)] = (clone._ref(twin), copy.deepcopy(entry, memo))
        return clone

    def _ref(self, model: Any) -> Callable[[], Any]:
        """A weak reference to ``model`` that drops its entry when it goes (strong if it
        cannot be weakly referenced)."""
        slots, key = self._slots, id(model)

        def forget(ref: weakref.ref[Any], key: int = key) -> None:
            found = slots.get(key)
            if found is not None and found[0] is ref:
                del slots[key]

        try:
            return weakref.ref(model, forget)
        except TypeError:
            self._strong[key] = None
            return _StrongRef(model)


class _StrongRef:
    """Stands in for a weak reference to a model that cannot be weakly referenced."""

    __slots__ = ("obj",)

    def __init__(self, obj: Any) -> None:
        self.obj = obj

    def __call__(self) -> Any:
        return self.obj
