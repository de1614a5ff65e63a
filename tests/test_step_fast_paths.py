"""The per-step fast paths (issue 14): Cleanup's and Taxi's kernels give what their rules
give at every reachable state, and the agent asks the task's terminal test once per
memoised observation instead of at every step."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from palm_framework.agent.palm import PalmAgent
from palm_framework.analysis.optimal import reachable_states
from palm_framework.domains.cleanup import (
    ACTIONS,
    DELTA,
    OPPOSITE,
    CleanupDomain,
    CleanupOptions,
    CleanupTask,
)
from palm_framework.domains.taxi import TaxiDomain, TaxiOptions
from palm_framework.hierarchy.loader import load_hierarchy
from palm_framework.plugins import default_registry
from palm_framework.state import State

HIERARCHIES = Path(__file__).resolve().parents[1] / "hierarchies"
REGISTRY = default_registry()


def ruled_step(task: CleanupTask, v: tuple[Any, ...], name: str) -> tuple[tuple[Any, ...], bool]:
    """Cleanup's step as DOMAINS.md words it (the kernel before its tables): the values after
    ``name`` and whether every target then stands in a room of its color."""
    floor, bases = task.floor, [3 + 4 * i for i in range(len(task.block_names))]

    def block_at(x: int, y: int) -> int | None:
        return next((b for b in bases if (v[b], v[b + 1]) == (x, y)), None)

    out = list(v)
    if name == "pull":
        dx, dy = DELTA[v[2]]
        b = block_at(v[0] + dx, v[1] + dy)
        if b is not None:
            out[b], out[b + 1] = v[0], v[1]
            out[0], out[1], out[2] = v[0] + dx, v[1] + dy, OPPOSITE[v[2]]
    else:
        dx, dy = DELTA[name]
        x, y = v[0] + dx, v[1] + dy
        b = block_at(x, y)
        blocked = floor.is_wall(x, y) or (
            b is not None
            and (floor.is_wall(x + dx, y + dy) or block_at(x + dx, y + dy) is not None)
        )
        out[2] = name
        if not blocked:
            out[0], out[1] = x, y
            if b is not None:
                out[b], out[b + 1] = x + dx, y + dy
    done = True
    for b in bases:
        room = floor.room_at.get((out[b], out[b + 1]))
        if out[b + 2] in ("bag", "backpack") and (room is None or room.color != out[b + 3]):
            done = False
    return tuple(out), done


@pytest.mark.parametrize(
    "options",
    [
        CleanupOptions(blocks=2, targets=2),  # pushes against blocks, two targets to test
        CleanupOptions(layout="two_rooms", width=5, height=5, blocks=2, targets=1),
    ],
    ids=["7x5-2targets", "5x5-distractor"],
)
def test_cleanup_steps_as_its_rules_at_every_reachable_state(options) -> None:
    task = CleanupDomain().sample_task(options, np.random.default_rng(2))
    states = reachable_states(task)
    assert len(states) > 500
    moved = 0
    for state in states:
        for action in ACTIONS:
            values, done = ruled_step(task, state.values, action.name)
            nxt, reward, terminal = task.step(state, action, None)
            assert (nxt.values, terminal, reward) == (
                values,
                done,
                1.0 if done and nxt is not state else 0.0,
            )
            # an unchanged state is the same object, a changed one a new state
            assert (nxt is state) == (values == state.values)
            moved += values[3:] != state.values[3:]
    assert moved > 100  # blocks were pushed and pulled


def first_rider(task: Any, vals: Sequence[Any]) -> list[int]:
    """The per-step fickle rule's candidates as the rule says: the first riding passenger."""
    return [b for b in task._bases if vals[b + 2]][:1]


def test_taxi_fickle_candidates_are_the_first_rider_at_every_reachable_state() -> None:
    options = TaxiOptions(layout="classic", passengers=3, fickle_probability=0.2)
    task = TaxiDomain().sample_task(options, np.random.default_rng(0))
    states = reachable_states(task)
    riders = Counter(len([b for b in task._bases if s.values[b + 2]]) for s in states)
    assert riders[0] and riders[1] and riders[2]  # none, one and several riding
    for state in states:
        assert task._fickle_candidates(state.values) == first_rider(task, state.values)


def test_the_agent_asks_the_task_terminal_test_once_per_memoised_observation() -> None:
    task = CleanupDomain().sample_task(CleanupOptions(), np.random.default_rng(1))
    agent = PalmAgent(
        load_hierarchy(HIERARCHIES / "cleanup-expert.json", REGISTRY), task, REGISTRY, 3
    )
    asked: Counter[tuple[Any, ...]] = Counter()
    is_terminal = task.is_terminal

    def counting(state: State) -> bool:
        asked[state.values] += 1
        return is_terminal(state)

    task.is_terminal = counting  # type: ignore[method-assign]
    env = np.random.default_rng(5)
    episodes = 5
    steps = sum(agent.run_episode(env).steps for _ in range(episodes))
    # once per observation the memo made (it evicted none), and twice an episode by the
    # episode loop itself (at the start, and for reached_goal at the end): not per step
    assert agent.grounder.memoised < agent.settings.observation_cache
    assert sum(asked.values()) <= agent.grounder.memoised + 2 * episodes < steps / 3
