"""The evaluation episodes of a run (``"evaluate"``), round by round.

Per agent and round (the learning episode a round follows): the evaluation episodes' mean
``reached_goal`` (the success rate) and return, each a mean over trials of the trial's mean
with its 95% confidence interval.

    python benchmarks/gym_evaluation_report.py RUN_FOLDER [--rounds 250 500 1000]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from palm_framework.experiments.stats import mean_ci


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--rounds", type=int, nargs="*", help="only these rounds")
    args = parser.parse_args()
    with (args.run / "episodes.csv").open(newline="", encoding="utf-8") as handle:
        rows = [r for r in csv.DictReader(handle) if r.get("evaluation") == "1"]
    print(f"{'agent':<16} {'round':>6} {'episodes':>9} {'success rate':>18} {'return':>18}")
    for agent in dict.fromkeys(r["agent"] for r in rows):
        mine = [r for r in rows if r["agent"] == agent]
        for round_ in sorted({int(r["episode"]) for r in mine}):
            if args.rounds and round_ not in args.rounds:
                continue
            trials: dict[str, list[dict[str, str]]] = {}
            for r in mine:
                if int(r["episode"]) == round_:
                    trials.setdefault(r["trial"], []).append(r)
            success = mean_ci([float(np.mean([int(r["reached_goal"]) for r in t]))
                               for t in trials.values()])  # fmt: skip
            reward = mean_ci([float(np.mean([float(r["reward"]) for r in t]))
                              for t in trials.values()])  # fmt: skip
            count = sum(len(t) for t in trials.values())
            print(f"{agent:<16} {round_:>6} {count:>9} {success!s:>18} {reward!s:>18}")


if __name__ == "__main__":
    main()
