"""The figures of docs/gymnasium.md from a run of experiments/gym-taxi-v4*.json.

Reads a run folder's episodes.csv (``palm run experiments/gym-taxi-v4.json --episodes
1000``) and prints, per agent, at episode 300 and at the end: the mean return of the final
50 learning episodes (episodes 251-300 of a 1000-episode run are those of a 300-episode run:
a trial's episodes do not depend on how many follow), the starts' optimal return and the
regret, the evaluation episodes' return (the rounds in that window), the illegal pickups
and putdowns per episode in that window, and the cumulative steps so far.

Taxi-v4's rewards are -1 a step, -10 for an illegal pickup or drop-off and +20 for the
delivery, so an episode's illegal actions are ``(21 * delivered - steps - return) / 9``.

    python benchmarks/gym_taxi_report.py RUN_FOLDER [--at 300 1000] [--last 50]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from palm_framework.experiments.stats import mean_ci


def illegal(row: dict[str, str]) -> int:
    count = (21 * int(row["reached_goal"]) - int(row["steps"]) - float(row["reward"])) / 9
    assert abs(count - round(count)) < 1e-9 and count >= 0, row
    return round(count)


def report(rows: list[dict[str, str]], at: int, last: int) -> list[str]:
    lines = [
        f"episodes {at - last + 1}-{at}: mean over trials (95% CI)",
        f"{'agent':<16} {'return':>16} {'optimum':>16} {'regret':>16} {'eval return':>16} "
        f"{'eval regret':>16} {'illegal/ep':>10} {'cumul. illegal':>16} {'cumul. steps':>18}",
    ]
    agents = list(dict.fromkeys(r["agent"] for r in rows))
    for agent in agents:
        mine = [r for r in rows if r["agent"] == agent]
        trials = sorted({int(r["trial"]) for r in mine})
        window = {
            t: [
                r
                for r in mine
                if int(r["trial"]) == t
                and at - last < int(r["episode"]) <= at
                and r.get("evaluation", "0") == "0"
            ]
            for t in trials
        }
        evals = {
            t: [
                r
                for r in mine
                if int(r["trial"]) == t
                and at - last < int(r["episode"]) <= at
                and r.get("evaluation", "0") == "1"
            ]
            for t in trials
        }
        if not all(window.values()):
            continue

        def per_trial(groups, value) -> str:
            if not all(groups.values()):
                return "-"
            return str(mean_ci([float(np.mean([value(r) for r in g])) for g in groups.values()]))

        learned = {
            t: [
                r
                for r in mine
                if int(r["trial"]) == t
                and int(r["episode"]) <= at
                and r.get("evaluation", "0") == "0"
            ]
            for t in trials
        }
        cumulative = mean_ci([float(sum(int(r["steps"]) for r in g)) for g in learned.values()])
        mistakes = mean_ci([float(sum(illegal(r) for r in g)) for g in learned.values()])
        lines.append(
            f"{agent:<16} {per_trial(window, lambda r: float(r['reward'])):>16} "
            f"{per_trial(window, lambda r: float(r['optimum'])):>16} "
            f"{per_trial(window, lambda r: float(r['optimum']) - float(r['reward'])):>16} "
            f"{per_trial(evals, lambda r: float(r['reward'])):>16} "
            f"{per_trial(evals, lambda r: float(r['optimum']) - float(r['reward'])):>16} "
            f"{np.mean([illegal(r) for g in window.values() for r in g]):>10.3f} "
            f"{mistakes!s:>16} {cumulative!s:>18}"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--at", type=int, nargs="+", default=[300, 1000])
    parser.add_argument("--last", type=int, default=50)
    args = parser.parse_args()
    with (args.run / "episodes.csv").open(newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    for at in args.at:
        print("\n".join(report(rows, at, args.last)))
        print()


if __name__ == "__main__":
    main()
