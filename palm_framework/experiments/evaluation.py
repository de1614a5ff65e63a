"""Evaluation episodes (``"evaluate": {"every": N, "episodes": K}``) and the extra columns.

After every ``N`` learning episodes of a trial a copy of the agent plays ``K`` evaluation
episodes with learning frozen (the copy's ``learning`` attribute set to False: PALM updates
no model, Q-learning neither updates nor explores) and greedy.  The copy is then dropped,
so what it met (states interned, a planner's generator drawn) leaves the agent as it was:
a run's learning episodes are the same with or without evaluation.  Their rows in episodes.csv
have ``evaluation`` 1 and the number of the learning episode they follow; learning rows
have 0.  Their environment and starts come from streams of their own (``SeedSequence([seed,
trial, 6, agent])`` and ``[seed, trial, 8]``), so every agent is evaluated on the same
starts.  Summaries, plots and ``--resume`` read learning rows as before and evaluation rows
apart.

The column ``evaluation`` exists only in runs that evaluate, and ``optimum`` (each
episode's start's optimal expected return, for the regret) only in runs with ``"starts":
"sample"``: a run asking for neither writes the columns it always wrote.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

#: Seed-sequence key of the evaluation episodes' environment stream.
EVALUATION_ENV_STREAM = 6


class Evaluate(BaseModel):
    """How often to evaluate, and with how many episodes."""

    model_config = ConfigDict(extra="forbid", strict=True)

    every: int = Field(ge=1, description="Evaluate after every this many learning episodes.")
    episodes: int = Field(ge=1, description="Evaluation episodes each time.")


def frozen_copy(agent: Any, shared: Iterable[object]) -> Any:
    """A copy of ``agent`` that learns nothing (``learning`` False), sharing ``shared`` (its
    task, the registry, its hierarchy: what it does not own) rather than copying them."""
    memo = {id(obj): obj for obj in shared if obj is not None}
    frozen = copy.deepcopy(agent, memo)
    frozen.learning = False
    return frozen


def is_evaluation(row: dict[str, Any]) -> bool:
    """Whether an episodes.csv row is an evaluation episode's."""
    return str(row.get("evaluation", "0")) == "1"


def learning_rows(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    return [row for row in rows if not is_evaluation(row)]


def evaluation_rows(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    return [row for row in rows if is_evaluation(row)]


def extra_columns(spec: Any) -> tuple[str, ...]:
    """The columns an experiment adds to episodes.csv: ``evaluation`` when it evaluates,
    ``optimum`` when it samples starts."""
    extra: tuple[str, ...] = ()
    if getattr(spec, "evaluate", None) is not None:
        extra += ("evaluation",)
    if getattr(spec, "starts", "task") == "sample":
        extra += ("optimum",)
    return extra
