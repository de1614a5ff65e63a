"""The exact optimum of Gymnasium's Taxi-v4 (dry and rainy) and FrozenLake-v1, from the
envs' own ``P`` tables, by value iteration (:mod:`palm_framework.gym.optimum`).

For Taxi it prints the optimal expected return averaged over Gymnasium's start
distribution (300 starts, uniform), unbounded and within the 200-step ``TimeLimit``, and
checks it against the same figure computed by the framework's own solver on the PALM task
(:func:`palm_framework.experiments.starts.optimal_returns`, which reads the adapter's
``transitions``).  For FrozenLake it prints the optimal probability of reaching the goal,
unbounded and within the 100-step ``TimeLimit``.

    python benchmarks/gym_taxi_optimum.py

Expected (issue 12): dry 7.93, rainy 3.95.
"""

from __future__ import annotations

import gymnasium
import numpy as np

from palm_framework.experiments.starts import optimal_returns, start_roots
from palm_framework.gym.optimum import optimal_values, start_mean
from palm_framework.plugins import default_registry


def taxi(rainy: bool) -> tuple[float, float, float]:
    """(unbounded, within 200 steps, the framework's solver) for Taxi-v4."""
    env = gymnasium.make("Taxi-v4", is_rainy=rainy)
    table = env.unwrapped.P
    unbounded = start_mean(env, optimal_values(table))
    capped = start_mean(env, optimal_values(table, horizon=env.spec.max_episode_steps))
    domain_cls = default_registry().domain("gym:Taxi-v4")
    options = domain_cls.Options.model_validate({"is_rainy": rainy})
    task = domain_cls().sample_task(options, np.random.default_rng(0))
    values = optimal_returns(task, start_roots(task))
    framework = sum(p * values[s] for p, s in task.start_distribution())
    return unbounded, capped, framework


def frozen_lake() -> tuple[float, float]:
    """The optimal success probability of FrozenLake-v1 (4x4, slippery)."""
    env = gymnasium.make("FrozenLake-v1", is_slippery=True)
    table = env.unwrapped.P

    def success(_s: int, _next: int, reward: float, _terminated: bool) -> float:
        return 1.0 if reward > 0 else 0.0

    unbounded = start_mean(env, optimal_values(table, reward=success))
    capped = start_mean(
        env, optimal_values(table, reward=success, horizon=env.spec.max_episode_steps)
    )
    return unbounded, capped


def main() -> None:
    for rainy in (False, True):
        unbounded, capped, framework = taxi(rainy)
        name = "rainy" if rainy else "dry"
        print(
            f"Taxi-v4 {name:>5}: optimal mean return over the 300 starts {unbounded:.4f} "
            f"(within 200 steps {capped:.4f}; the framework's solver on the PALM task "
            f"{framework:.4f})"
        )
        assert abs(framework - capped) < 1e-6, (framework, capped)
    unbounded, capped = frozen_lake()
    print(
        f"FrozenLake-v1 slippery: optimal success probability {unbounded:.4f} "
        f"(within 100 steps {capped:.4f})"
    )


if __name__ == "__main__":
    main()
