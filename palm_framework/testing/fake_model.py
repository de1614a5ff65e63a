"""A small explicit SMDP from a table: a :class:`~palm_framework.protocols.LearnedModel` that
planner authors can build in their tests (and that :func:`check_planner` plans on).

>>> model = fake_model({0: {0: [(1.0, 1, -1.0, 1)], 1: [(0.5, 0, 0.0, 2), (0.5, 2, 1.0, 1)]}},
...                    terminal=[2])
>>> model.actions(0), model.outcomes(0, 0)[0].next_state, model.is_terminal(2)
((0, 1), 1, True)
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

from palm_framework.protocols import IMAGINED, Outcome

#: An outcome as a table gives it: an :class:`Outcome` or ``(probability, next, reward, k)``.
OutcomeLike = Outcome | tuple[float, int, float, int]


class FakeModel:
    """A LearnedModel read from ``{state: {action: outcomes}}``.

    :meth:`set_outcomes` and :meth:`remove_action` change it the way a learner would, and
    move ``version``, so a planner's caching per version can be tested.  A state missing from
    the table has no actions; an outcome to :data:`~palm_framework.protocols.IMAGINED` leads
    to the absorbing imagined state.
    """

    def __init__(
        self,
        table: Mapping[int, Mapping[int, Sequence[OutcomeLike]]],
        terminal: Iterable[int] = (),
        gamma: float = 0.95,
    ) -> None:
        self.table: dict[int, dict[int, tuple[Outcome, ...]]] = {
            int(s): {int(a): _outcomes(outs) for a, outs in acts.items()}
            for s, acts in table.items()
        }
        self.terminal = frozenset(int(s) for s in terminal)
        self.gamma = gamma
        self.version = 0

    def actions(self, state: int) -> Sequence[int]:
        if state in self.terminal:
            return ()
        return tuple(self.table.get(state, {}))

    def outcomes(self, state: int, action: int) -> Sequence[Outcome]:
        return self.table[state][action]

    def is_terminal(self, state: int) -> bool:
        return state in self.terminal

    def reward_bounds(self) -> tuple[float, float]:
        rewards = [o.reward for acts in self.table.values() for os in acts.values() for o in os]
        return min([0.0, *rewards]), max([0.0, *rewards])

    def set_outcomes(self, state: int, action: int, outcomes: Sequence[OutcomeLike]) -> None:
        """Give ``(state, action)`` new outcomes (adding the pair if new); a new version."""
        self.table.setdefault(state, {})[action] = _outcomes(outcomes)
        self.version += 1

    def remove_action(self, state: int, action: int) -> None:
        """Make ``action`` inapplicable in ``state``; a new version."""
        del self.table[state][action]
        self.version += 1

    def states(self) -> list[int]:
        """Every state the table names, as a source or a next state (not IMAGINED)."""
        found = set(self.table) | set(self.terminal)
        for acts in self.table.values():
            for outs in acts.values():
                found.update(o.next_state for o in outs if o.next_state != IMAGINED)
        return sorted(found)


def fake_model(
    table: Mapping[int, Mapping[int, Sequence[OutcomeLike]]],
    terminal: Iterable[int] = (),
    gamma: float = 0.95,
) -> FakeModel:
    """A :class:`FakeModel` of ``table``; each action's probabilities must sum to 1."""
    model = FakeModel(table, terminal, gamma)
    for s, acts in model.table.items():
        for a, outs in acts.items():
            total = sum(o.probability for o in outs)
            if abs(total - 1.0) > 1e-9:
                raise ValueError(f"the outcomes of state {s}, action {a} sum to {total}, not 1")
            if any(o.k < 1 for o in outs):
                raise ValueError(f"an outcome of state {s}, action {a} lasts k < 1 steps")
    return model


def _outcomes(items: Sequence[OutcomeLike]) -> tuple[Outcome, ...]:
    return tuple(Outcome(float(p), int(n), float(r), int(k)) for p, n, r, k in items)
