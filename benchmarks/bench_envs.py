"""Benchmark: what the Gymnasium bridge (palm_framework.envs) adds to a PALM task's step.

For each id, the same fixed random actions are stepped three ways in this process: the PALM
task's ``step`` alone (the baseline), ``PalmEnv.step`` (encoding the observation, the info),
and the env as ``gymnasium.make`` returns it (plus Gymnasium's PassiveEnvChecker and
OrderEnforcing wrappers).  Each figure is the best of a few repeats, printed in microseconds
a step and as a ratio to the task's own step.  Resets are timed apart (a reset draws a
task), and resets with ``starts="sample"`` (the reachable states enumerated once per distinct
task).  The last line is Gymnasium's own Taxi-v4 from ``gymnasium.make``, for scale.

    python benchmarks/bench_envs.py
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

import palm_framework.envs  # noqa: F401  (registers the ids)

IDS = ("palm/Taxi-v0", "palm/TaxiFickle-v0", "palm/TaxiLarge-v0", "palm/Cleanup-v0")
STEPS = 20_000
RESETS = 500
SAMPLED_RESETS = 20
REPEATS = 5


def _best(run, repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return min(times)


def measure(env_id: str) -> tuple[float, float, float, float, float]:
    """Seconds per step: task alone, PalmEnv, gymnasium.make's env; per reset, and per
    reset with ``starts="sample"`` (over SAMPLED_RESETS resets of a new env: the reachable
    states are enumerated once per distinct task)."""
    made = gym.make(env_id)
    raw = made.unwrapped
    actions = np.random.default_rng(0).integers(raw.action_space.n, size=STEPS).tolist()
    chosen = [raw.actions[a] for a in actions]

    def task_alone() -> None:
        raw.reset(seed=0)
        task, state, rng = raw.task, raw.state, np.random.default_rng(0)
        start = state
        for action in chosen:
            state, _, terminal = task.step(state, action, rng)
            if terminal:
                state = start

    def stepped(env) -> None:
        env.reset(seed=0)
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    def resets() -> None:
        for seed in range(RESETS):
            raw.reset(seed=seed)

    def sampled_resets() -> None:
        env = gym.make(env_id, starts="sample").unwrapped
        for seed in range(SAMPLED_RESETS):
            env.reset(seed=seed)

    return (
        _best(task_alone) / STEPS,
        _best(lambda: stepped(raw)) / STEPS,
        _best(lambda: stepped(made)) / STEPS,
        _best(resets, 3) / RESETS,
        _best(sampled_resets, 1) / SAMPLED_RESETS,
    )


def gymnasium_taxi() -> float:
    """Seconds per step of Gymnasium's own Taxi-v4 as ``gymnasium.make`` returns it: the
    yardstick of what a step of a Gymnasium env costs."""
    env = gym.make("Taxi-v4")
    actions = np.random.default_rng(0).integers(env.action_space.n, size=STEPS).tolist()

    def stepped() -> None:
        env.reset(seed=0)
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

    return _best(stepped) / STEPS


def main() -> None:
    print(f"{STEPS} random steps per figure, best of {REPEATS}; microseconds a step or reset")
    head = f"{'id':22} {'task':>7} {'PalmEnv':>8} {'ratio':>6} {'make':>7} {'ratio':>6}"
    print(f"{head} {'reset':>8} {'sampled':>9}")
    for env_id in IDS:
        task, env, made, reset, sampled = (1e6 * s for s in measure(env_id))
        print(
            f"{env_id:22} {task:7.2f} {env:8.2f} {env / task:6.2f} {made:7.2f} "
            f"{made / task:6.2f} {reset:8.1f} {sampled:9.1f}"
        )
    print(f"{'gymnasium Taxi-v4':22} {'':7} {'':8} {'':6} {1e6 * gymnasium_taxi():7.2f}")


if __name__ == "__main__":
    main()
