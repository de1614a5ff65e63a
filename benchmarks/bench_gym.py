"""Benchmark: PALM-ET on Gymnasium's Taxi-v4 (``gym:Taxi-v4``) against the built-in taxi.

One process runs both, trial after trial, alternating: the hierarchy is ET in both
(hierarchies/gym-taxi-et.json is hierarchies/taxi-expert.json for the adapter's
vocabulary), the built-in taxi on the classic layout with Dietterich's rewards (the same
grid, walls, depots and rewards as Taxi-v4).  Each trial learns ``--episodes`` episodes; the
figures are over its final ``--last`` episodes, settled on the optimum of its start: the
median wall time per episode and per primitive step, from the runner's own ``seconds``
column.  It also times the bare ``env.step`` of Taxi-v4 and the task's ``step`` (the
adapter's translation and the checks on top).

    python benchmarks/bench_gym.py [--trials N] [--episodes N] [--last N]

Prints the ratios gym / built-in.  The machine is shared and noisy: read the ratios.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium
import numpy as np

from palm_framework.experiments.config import check_experiment
from palm_framework.experiments.runner import run_trial
from palm_framework.plugins import default_registry
from palm_framework.state import Action


def experiment(domain: str, hierarchy: str, options: dict, trials: int, episodes: int):
    data = {
        "name": f"bench-{hierarchy}",
        "domain": domain,
        "options": options,
        "agents": [{"label": "et", "hierarchy": hierarchy}],
        "trials": trials,
        "episodes": episodes,
    }
    return check_experiment(data, "bench_gym.py", default_registry())


def settled(exp, trial: int, last: int) -> tuple[list[float], list[float]]:
    """Seconds per episode and per step over the trial's final ``last`` episodes."""
    agent = exp.agents[0]
    rows = list(run_trial(exp, agent, trial, default_registry()))[-last:]
    per_episode = [float(r["seconds"]) for r in rows]
    per_step = [float(r["seconds"]) / max(1, int(r["steps"])) for r in rows]
    return per_episode, per_step


def step_costs(blocks: int = 200, length: int = 100) -> tuple[float, float]:
    """Microseconds of Taxi-v4's bare env.step and of the PALM task's step (episodes of
    ``length`` moves, the resets outside the time)."""
    env = gymnasium.make("Taxi-v4")
    bare = 0.0
    for block in range(blocks):
        env.reset(seed=block)
        began = time.perf_counter()
        for i in range(length):
            env.step(i % 4)
        bare += time.perf_counter() - began
    domain_cls = default_registry().domain("gym:Taxi-v4")
    task = domain_cls().sample_task(domain_cls.Options(), np.random.default_rng(0))
    rng = np.random.default_rng(1)
    moves = [Action(m) for m in ("north", "south", "east", "west")]
    wrapped = 0.0
    for _ in range(blocks):
        state = task.initial_state()
        began = time.perf_counter()
        for i in range(length):
            state, _, _ = task.step(state, moves[i % 4], rng)
        wrapped += time.perf_counter() - began
    steps = blocks * length
    return bare / steps * 1e6, wrapped / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--last", type=int, default=100)
    args = parser.parse_args()
    gym = experiment("gym:Taxi-v4", "gym-taxi-et", {}, args.trials, args.episodes)
    builtin = experiment(
        "taxi", "taxi-expert", {"layout": "classic", "rewards": "dietterich"}, args.trials,
        args.episodes,
    )  # fmt: skip
    costs: dict[str, tuple[list[float], list[float]]] = {"gym": ([], []), "built-in": ([], [])}
    for trial in range(args.trials):
        for name, exp in (("built-in", builtin), ("gym", gym)):
            episode, step = settled(exp, trial, args.last)
            costs[name][0].extend(episode)
            costs[name][1].extend(step)
    medians = {
        name: (statistics.median(e) * 1e3, statistics.median(s) * 1e6)
        for name, (e, s) in costs.items()
    }
    for name, (ms, us) in medians.items():
        print(f"PALM-ET on {name:>8} taxi: {ms:.3f} ms per settled episode, {us:.1f} us per step")
    print(
        f"ratio gym / built-in: {medians['gym'][0] / medians['built-in'][0]:.2f} per episode, "
        f"{medians['gym'][1] / medians['built-in'][1]:.2f} per step"
    )
    bare, wrapped = step_costs()
    print(
        f"Taxi-v4 env.step: {bare:.1f} us; the PALM task's step on it: {wrapped:.1f} us "
        f"(ratio {wrapped / bare:.2f})"
    )


if __name__ == "__main__":
    main()
