"""Bounds on the work one input may ask for, checked on estimates before anything is built.

A hostile or mistyped input (Taxi with 20 passengers, Cleanup on 100000 x 100000 cells,
``--trials 1000000000``) must not grow until the machine's memory runs out: each command
estimates the size of what it would build (ground states, episodes) and refuses past a limit,
with a message that gives the estimate and the option that raises the limit.  The limits are
one process-wide setting, because a domain's option checks (run wherever options are
validated, workers included) need them as much as the commands do.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from dataclasses import dataclass, replace

#: Ground states of one task that a command may enumerate or a domain may lay out.
MAX_STATES = 10_000_000
#: Episodes one ``palm run`` may play: rows of episodes.csv plus pretraining episodes.
MAX_EPISODES = 10_000_000


@dataclass(frozen=True)
class Limits:
    """The bounds in force (``--max-states``, ``--max-episodes``)."""

    states: int = MAX_STATES
    episodes: int = MAX_EPISODES


#: Worker processes inherit the bounds the command line set through these variables.
ENVIRONMENT = {"states": "PALM_MAX_STATES", "episodes": "PALM_MAX_EPISODES"}


def _from_environment() -> Limits:
    values = {}
    for field, name in ENVIRONMENT.items():
        text = os.environ.get(name, "")
        if text.isdigit():
            values[field] = int(text)
    return Limits(**values)


_current = _from_environment()


def current() -> Limits:
    return _current


def set_limits(states: int | None = None, episodes: int | None = None) -> Limits:
    """Replace the bounds given (the others stay); returns the previous ones."""
    global _current
    previous = _current
    changes = {k: v for k, v in (("states", states), ("episodes", episodes)) if v is not None}
    _current = replace(_current, **changes)
    for field, value in changes.items():
        os.environ[ENVIRONMENT[field]] = str(value)
    return previous


@contextlib.contextmanager
def limits(states: int | None = None, episodes: int | None = None) -> Iterator[Limits]:
    previous = set_limits(states, episodes)
    try:
        yield _current
    finally:
        set_limits(previous.states, previous.episodes)


def too_many_states(estimate: float, what: str) -> str | None:
    """The message refusing ``estimate`` ground states, or None if within the limit."""
    limit = _current.states
    if estimate <= limit:
        return None
    return (
        f"{what} about {_number(estimate)} ground states, more than the limit of "
        f"{limit:,} (--max-states N raises it)"
    )


def too_many_episodes(estimate: int, detail: str) -> str | None:
    """The message refusing a run of ``estimate`` episodes, or None if within the limit."""
    limit = _current.episodes
    if estimate <= limit:
        return None
    return (
        f"this run would play {estimate} episodes ({detail}), more than the limit of "
        f"{limit:,} (--max-episodes N raises it)"
    )


def _number(value: float) -> str:
    return f"{int(value)}" if value < 1e15 else f"{value:.2g}"
