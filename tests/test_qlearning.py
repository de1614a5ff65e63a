"""The Q-learning baseline: it reaches the exact optimal Q-values of a small MDP, takes the
authors' defaults, is wired into experiments (kind ``qlearning``, no hierarchy, ``params``
checked at load time) and repeats itself under one seed."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pytest

from palm_framework.baselines import QLearningAgent, QLearningSettings
from palm_framework.errors import ProblemsError
from palm_framework.experiments.config import check_experiment
from palm_framework.experiments.runner import read_rows, run_experiment
from palm_framework.plugins import default_registry
from palm_framework.protocols import Task
from palm_framework.state import Action, State, StateLayout

TIMING = ("seconds", "plan_seconds")


class ChainTask:
    """A corridor of ``n`` cells: start in cell 0, the episode ends in cell n-1.

    ``left`` and ``right`` move one cell (walls at both ends) for -1; ``leap`` moves two cells
    for -2.5, worth it (under gamma 0.9) where two cells remain after it, not at the end.
    Arriving at the end pays ``goal`` on top of the step's cost.  Deterministic, so
    Q-learning with a constant learning rate converges to the exact optimum.
    """

    domain = "chain"

    def __init__(self, n: int = 5, goal: float = 10.0) -> None:
        self.n, self.goal = n, goal
        self.layout = StateLayout({"agent": ["a"]}, {"agent": ["x"]})
        self.static_objects: dict[str, Any] = {}
        self.step_cap = 1000
        self._actions = (Action("left"), Action("right"), Action("leap"))
        self.states = [State(self.layout, (x,)) for x in range(n)]

    def initial_state(self) -> State:
        return self.states[0]

    def actions(self, state: State) -> Sequence[Action]:
        return self._actions

    def _next(self, state: State, action: Action) -> tuple[State, float]:
        x = state.values[0]
        move, cost = {"left": (-1, -1.0), "right": (1, -1.0), "leap": (2, -2.5)}[action.name]
        y = min(max(x + move, 0), self.n - 1)
        return self.states[y], cost + (self.goal if y == self.n - 1 else 0.0)

    def step(
        self, state: State, action: Action, rng: np.random.Generator
    ) -> tuple[State, float, bool]:
        nxt, reward = self._next(state, action)
        return nxt, reward, self.is_terminal(nxt)

    def transitions(self, state: State, action: Action) -> list[tuple[float, State, float]]:
        nxt, reward = self._next(state, action)
        return [(1.0, nxt, reward)]

    def is_terminal(self, state: State) -> bool:
        return state.values[0] == self.n - 1

    def render(self, state: State) -> str:
        return "".join("A" if x == state.values[0] else "." for x in range(self.n))

    def helper(self, name: str) -> Callable[..., Any]:
        raise KeyError(name)


def optimal_q(task: ChainTask, gamma: float) -> dict[State, np.ndarray]:
    """Q* by value iteration on the exact transitions, to machine precision."""
    live = [s for s in task.states if not task.is_terminal(s)]
    q = {s: np.zeros(len(task.actions(s))) for s in live}
    for _ in range(10_000):
        delta = 0.0
        for s in live:
            for i, a in enumerate(task.actions(s)):
                new = sum(
                    p * (r + (0.0 if task.is_terminal(s2) else gamma * q[s2].max()))
                    for p, s2, r in task.transitions(s, a)
                )
                delta = max(delta, abs(new - q[s][i]))
                q[s][i] = new
        if delta < 1e-13:
            return q
    raise AssertionError("value iteration did not converge")


def test_the_chain_task_is_a_task() -> None:
    assert isinstance(ChainTask(), Task)


def test_reaches_the_optimal_q_values_of_a_small_mdp() -> None:
    task = ChainTask()
    gamma = 0.9
    settings = QLearningSettings(learning_rate=0.5, epsilon=0.5, gamma=gamma)
    agent = QLearningAgent(None, task, None, np.random.SeedSequence(7), settings)
    env = np.random.default_rng(0)
    for _ in range(400):
        agent.run_episode(env)
    exact = optimal_q(task, gamma)
    # The optimum is not trivial: it leaps from cells 0 and 2 and walks from 1 and 3.
    greedy = [task.actions(s)[int(np.argmax(q))].name for s, q in exact.items()]
    assert greedy == ["leap", "right", "leap", "right"]
    for state, q in exact.items():
        np.testing.assert_allclose(agent.q_values(state), q, atol=1e-4, err_msg=str(state))


def test_a_wrong_discount_misses_the_optimum() -> None:
    """The check above can fail: learned with gamma 0.5, Q is far from Q* for gamma 0.9."""
    task = ChainTask()
    settings = QLearningSettings(learning_rate=0.5, epsilon=0.5, gamma=0.5)
    agent = QLearningAgent(None, task, None, np.random.SeedSequence(7), settings)
    env = np.random.default_rng(0)
    for _ in range(400):
        agent.run_episode(env)
    exact = optimal_q(task, 0.9)
    assert max(np.abs(agent.q_values(s) - q).max() for s, q in exact.items()) > 1.0


def test_defaults_are_the_authors() -> None:
    s = QLearningSettings()
    assert (s.learning_rate, s.epsilon, s.q_init, s.gamma) == (0.01, 0.1, 0.0, 0.99)


def test_ties_are_broken_by_the_seed() -> None:
    """With Q all 0 every first choice is a tie: the seed decides, and decides alike."""

    def first_episode(seed: int) -> int:
        agent = QLearningAgent(None, ChainTask(n=8), None, np.random.SeedSequence(seed))
        return agent.run_episode(np.random.default_rng(0)).steps

    assert first_episode(1) == first_episode(1)
    assert len({first_episode(s) for s in range(6)}) > 1


def experiment(**agent: Any) -> dict[str, Any]:
    return {
        "name": "q",
        "domain": "taxi",
        "options": {"layout": "small"},
        "agents": [{"label": "qlearning", "kind": "qlearning", **agent}],
        "trials": 2,
        "episodes": 30,
        "seed": 5,
    }


def test_runs_in_an_experiment_without_a_hierarchy_and_repeats_under_one_seed(
    tmp_path,
) -> None:
    registry = default_registry()
    data = experiment(params={"learning_rate": 0.1}, step_cap=400)
    exp = check_experiment(data, "test", registry)
    assert exp.agents[0].hierarchy is None
    assert exp.agents[0].spec.params == QLearningSettings(learning_rate=0.1)
    first = read_rows(run_experiment(exp, registry, tmp_path / "a"))
    again = read_rows(
        run_experiment(check_experiment(data, "test", registry), registry, tmp_path / "b")
    )
    strip = [
        [{k: v for k, v in r.items() if k not in TIMING} for r in rows] for rows in (first, again)
    ]
    assert strip[0] == strip[1]
    assert all(int(r["steps"]) <= 400 for r in first)
    other = check_experiment({**data, "seed": 6}, "test", registry)
    third = read_rows(run_experiment(other, registry, tmp_path / "c"))
    assert [r["steps"] for r in third] != [r["steps"] for r in first]


@pytest.mark.parametrize(
    ("agent", "path", "message"),
    [
        ({"params": {"learning_rat": 0.1}}, "agents[0].params.learning_rat", "learning_rate"),
        ({"params": {"epsilon": 1.5}}, "agents[0].params.epsilon", "less than or equal to 1"),
        ({"params": {"gamma": "high"}}, "agents[0].params.gamma", "expected a number"),
        ({"params": {"gamma": "0.9"}}, "agents[0].params.gamma", "expected a number"),
        ({"params": {"epsilon": "1e-6"}}, "agents[0].params.epsilon", "expected a number"),
        ({"step_cap": 10.0}, "agents[0].step_cap", "expected an integer"),
        (
            {"hierarchy": "taxi-expert"},
            "agents[0].hierarchy",
            "a field of the kinds palm, rmaxq, not of kind qlearning",
        ),
        (
            {"wait_for_children": False},
            "agents[0].wait_for_children",
            "a field of kind palm, not of kind qlearning",
        ),
        (
            {"overrides": {"defaults": {"gamma": 0.9}}},
            "agents[0].overrides",
            "a field of the kinds palm, rmaxq, not of kind qlearning",
        ),
    ],
)
def test_bad_settings_are_reported_with_their_place(agent, path, message) -> None:
    with pytest.raises(ProblemsError) as caught:
        check_experiment(experiment(**agent), "exp.json", default_registry())
    (problem,) = caught.value.problems
    assert (problem.file, problem.path) == ("exp.json", path)
    assert message in problem.message


def test_a_palm_agent_refuses_params_and_an_unknown_kind_names_the_known() -> None:
    registry = default_registry()
    data = experiment()
    data["agents"] = [
        {"label": "p", "hierarchy": "taxi-expert", "params": {"m": 3}},
        {"label": "s", "kind": "dqn", "hierarchy": "taxi-expert"},
        {"label": "e", "hierarchy": None},
    ]
    with pytest.raises(ProblemsError) as caught:
        check_experiment(data, "exp.json", registry)
    found = {p.path: p.message for p in caught.value.problems}
    # (an installed plugin's kind, e.g. palm-example's sarsa, may be named too)
    assert "a field of the kinds qlearning, rmaxq" in found["agents[0].params"]
    assert "not of kind palm" in found["agents[0].params"]
    assert found["agents[1].kind"].startswith("unknown agent kind 'dqn'; known: palm, ")
    known = found["agents[1].kind"].partition("known: ")[2].split(", ")
    assert {"palm", "qlearning", "rmaxq"} <= set(known)
    assert "missing required field 'hierarchy'" in found["agents[2].hierarchy"]
