"""Falls off the cliff in a run of experiments/gym-cliffwalking-slippery.json.

CliffWalking's rewards are -1 a step and -100 for a step into the cliff (which sends the
agent back to the start), so an episode's falls are ``(-steps - return) / 99``.  Prints,
per agent, over the final ``--last`` episodes of each trial: the return, the starts'
optimal return and the regret, the falls per episode, and the cumulative steps and falls
of the whole run (means over trials, 95% confidence intervals).

    python benchmarks/gym_cliff_report.py RUN_FOLDER [--last 50]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from palm_framework.experiments.stats import mean_ci


def falls(row: dict[str, str]) -> int:
    count = (-int(row["steps"]) - float(row["reward"])) / 99
    assert abs(count - round(count)) < 1e-9 and count >= 0, row
    return round(count)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--last", type=int, default=50)
    args = parser.parse_args()
    with (args.run / "episodes.csv").open(newline="", encoding="utf-8") as handle:
        rows = [r for r in csv.DictReader(handle) if r.get("evaluation", "0") == "0"]
    print(f"final {args.last} episodes of each trial: mean over trials (95% CI)")
    print(
        f"{'agent':<16} {'return':>18} {'optimum':>16} {'regret':>18} {'falls/ep':>14} "
        f"{'cumul. steps':>20} {'cumul. falls':>16}"
    )
    for agent in dict.fromkeys(r["agent"] for r in rows):
        trials: dict[int, list[dict[str, str]]] = {}
        for r in rows:
            if r["agent"] == agent:
                trials.setdefault(int(r["trial"]), []).append(r)
        ordered = [sorted(t, key=lambda r: int(r["episode"])) for t in trials.values()]
        finals = [t[-args.last :] for t in ordered]

        def over(groups, value) -> str:
            return str(mean_ci([float(np.mean([value(r) for r in g])) for g in groups]))

        print(
            f"{agent:<16} {over(finals, lambda r: float(r['reward'])):>18} "
            f"{over(finals, lambda r: float(r['optimum'])):>16} "
            f"{over(finals, lambda r: float(r['optimum']) - float(r['reward'])):>18} "
            f"{over(finals, falls):>14} "
            f"{mean_ci([float(sum(int(r['steps']) for r in t)) for t in ordered])!s:>20} "
            f"{mean_ci([float(sum(falls(r) for r in t)) for t in ordered])!s:>16}"
        )


if __name__ == "__main__":
    main()
