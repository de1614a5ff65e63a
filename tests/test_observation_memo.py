"""Memoised observation (issue 14): a grounded subtask's abstraction, ending and children are
computed once per ground state, within a bound; the memo changes nothing an agent does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from palm_framework.abstract_space import Ending
from palm_framework.agent.palm import PalmAgent, PalmSettings
from palm_framework.analysis.optimal import reachable_states
from palm_framework.domains.cleanup import CleanupDomain, CleanupOptions
from palm_framework.domains.taxi import TaxiDomain, TaxiOptions
from palm_framework.hierarchy.grounding import Grounder
from palm_framework.hierarchy.loader import load_hierarchy
from palm_framework.plugins import default_registry

HIERARCHIES = Path(__file__).resolve().parents[1] / "hierarchies"
REGISTRY = default_registry()


def taxi(**options):
    return TaxiDomain().sample_task(
        TaxiOptions(layout="classic", **options), np.random.default_rng(0)
    )


def hierarchy(name: str):
    return load_hierarchy(HIERARCHIES / f"{name}.json", REGISTRY)


def direct(node, state):
    """What ``observe`` must give, computed without the memo (and the caller's empty list)."""
    ending = node.ending(state)
    children = tuple(node.children(state)) if ending is Ending.RUNNING else ()
    return node.abstract(state), ending, children, []


@pytest.mark.parametrize("name", ["taxi-expert", "taxi-hiergen"])
@pytest.mark.parametrize("bound", [0, 7, 1_000_000])
def test_observe_equals_the_direct_evaluation_at_every_reachable_state(name, bound) -> None:
    task = taxi(passengers=2)
    states = reachable_states(task)
    grounder = Grounder(hierarchy(name), task, observation_cache=bound)
    # ground every subtask the hierarchy can offer on this task first
    for state in states:
        for node in grounder.grounded:
            node.children(state)
    nodes = grounder.grounded
    assert len(nodes) > 5
    for _ in range(2):  # the second pass reads the memo (or what is left of it)
        for state in states[::7]:
            for node in nodes:
                assert node.observe(state) == direct(node, state)
                assert grounder.memoised <= bound
    assert grounder.memoised == min(bound, len(states[::7]) * len(nodes))


def test_equal_children_are_one_tuple_and_the_memo_answers_the_same_object() -> None:
    task = taxi()
    grounder = Grounder(hierarchy("taxi-expert"), task)
    root = grounder.root
    states = reachable_states(task)
    seen = [root.observe(s) for s in states]
    running = [obs for obs in seen if obs[1] is Ending.RUNNING]
    distinct = {tuple(r.key for r in obs[2]) for obs in running}
    assert len({id(obs[2]) for obs in running}) == len(distinct) >= 2
    assert all(root.observe(s) is obs for s, obs in zip(states, seen, strict=True))
    ended = [obs for obs in seen if obs[1] is not Ending.RUNNING]
    assert ended and all(obs[2] == () for obs in ended)


def test_a_negative_bound_is_refused() -> None:
    with pytest.raises(ValueError, match="observation_cache must be >= 0"):
        Grounder(hierarchy("taxi-expert"), taxi(), observation_cache=-1)


def episodes(name: str, task, bound: int, count: int) -> list[tuple]:
    agent = PalmAgent(hierarchy(name), task, REGISTRY, 3, PalmSettings(observation_cache=bound))
    env = np.random.default_rng(5)
    out = []
    for _ in range(count):
        r = agent.run_episode(env)
        out.append((r.steps, r.reward, r.decisions, r.reached_goal))
    return out


@pytest.mark.parametrize(
    ("name", "task", "count"),
    [
        ("taxi-expert", taxi(fickle_probability=0.05), 60),
        ("taxi-hiergen", taxi(fickle_probability=0.05), 40),
        (
            "cleanup-expert",
            CleanupDomain().sample_task(CleanupOptions(), np.random.default_rng(1)),
            15,
        ),
    ],
    ids=["fickle-et", "fickle-ht", "cleanup-ec"],
)
def test_the_same_episodes_with_the_memo_off_tiny_and_on(name, task, count) -> None:
    off = episodes(name, task, 0, count)
    assert episodes(name, task, 3, count) == off  # evicting all the time
    assert episodes(name, task, 1_000_000, count) == off
    assert len({steps for steps, *_ in off}) > 1  # it did learn on the way


def test_memoised_states_counts_every_ground_state_the_agent_met() -> None:
    task = taxi(fickle_probability=0.05)
    agent = PalmAgent(hierarchy("taxi-expert"), task, REGISTRY, 3)
    met = {task.initial_state().values}
    agent.on_step = lambda stack, action, state, reward: met.add(state.values)
    env = np.random.default_rng(5)
    for _ in range(20):
        agent.run_episode(env)
    assert agent.grounder.memoised_states() == len(met) > 50
