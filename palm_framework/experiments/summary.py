"""The summary table of a run (summary.csv for tools, summary.md for people).

Per agent: how much experience its learning cost (cumulative steps and reward at the last
episode), how it starts and how it ends (mean steps over the first 10 and the last
``summary_episodes`` episodes) and what an episode costs then (median milliseconds).  The
``± `` figures are half-widths of 95% confidence intervals, Student's t over the trials
(:mod:`~palm_framework.experiments.stats`).
"""

from __future__ import annotations

import csv
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from palm_framework.experiments.run_folder import RunFolder, by_trial
from palm_framework.experiments.stats import MeanCI, mean_ci, mean_ci_over_trials

#: The early episodes the table looks at: before models settle.
FIRST_EPISODES = 10

CSV_COLUMNS = (
    "agent",
    "trials",
    "episodes",
    "cumulative_steps",
    "cumulative_steps_ci",
    "cumulative_reward",
    "cumulative_reward_ci",
    "first_episodes",
    "first_steps",
    "first_steps_ci",
    "first_ms",
    "last_episodes",
    "last_steps",
    "last_steps_ci",
    "last_ms",
)


@dataclass(frozen=True)
class SummaryRow:
    """One agent's line of the table."""

    agent: str
    trials: int
    episodes: int  # per trial (the fewest, should its trials differ)
    cumulative_steps: MeanCI
    cumulative_reward: MeanCI
    first_episodes: int
    first_steps: MeanCI
    first_ms: float  # median wall time per episode, milliseconds
    last_episodes: int
    last_steps: MeanCI
    last_ms: float


def summary_rows(
    rows: list[dict[str, str]], labels: list[str], last: int, first: int = FIRST_EPISODES
) -> list[SummaryRow]:
    """The table over ``rows`` (episodes.csv), one row per agent in ``labels`` order."""
    out = []
    for agent in labels:
        trials = by_trial(rows, agent)
        if not trials:
            continue
        # An interrupted run may hold trials of different lengths: compare them over the
        # episodes every trial has.
        episodes = min(len(t) for t in trials)
        trials = [t[:episodes] for t in trials]
        head, tail = min(first, episodes), min(last, episodes)
        firsts = [t[:head] for t in trials]
        lasts = [t[-tail:] for t in trials]
        out.append(
            SummaryRow(
                agent,
                len(trials),
                episodes,
                mean_ci([sum(float(r["steps"]) for r in t) for t in trials]),
                mean_ci([sum(float(r["reward"]) for r in t) for t in trials]),
                head,
                mean_ci_over_trials([[float(r["steps"]) for r in t] for t in firsts]),
                _median_ms(firsts),
                tail,
                mean_ci_over_trials([[float(r["steps"]) for r in t] for t in lasts]),
                _median_ms(lasts),
            )
        )
    return out


def _median_ms(groups: list[list[dict[str, str]]]) -> float:
    return statistics.median(float(r["seconds"]) for g in groups for r in g) * 1000


def run_summary(run: RunFolder) -> list[SummaryRow]:
    """The table of a run folder, over its last ``summary_episodes`` episodes."""
    return summary_rows(run.rows, run.labels, run.summary_episodes)


def agents_never_at_goal(rows: list[dict[str, str]], labels: list[str]) -> dict[str, int]:
    """The agents none of whose episodes reached the goal, in the experiment's order, with
    their number of episodes."""
    episodes: dict[str, int] = {}
    reached: dict[str, int] = {}
    for row in rows:
        agent = row["agent"]
        episodes[agent] = episodes.get(agent, 0) + 1
        reached[agent] = reached.get(agent, 0) + (str(row.get("reached_goal")) == "1")
    order = [a for a in labels if a in episodes] + sorted(set(episodes) - set(labels))
    return {agent: episodes[agent] for agent in order if reached[agent] == 0}


def goal_warnings(rows: list[dict[str, str]], labels: list[str]) -> list[str]:
    """A warning per agent none of whose episodes reached the goal: its numbers measure
    something else than learning the task (a subtask that cannot reach its goal, a step cap
    too small, settings that never explore)."""
    return [
        f"agent {agent}: none of its {episodes} episodes reached the goal (check its "
        "hierarchy's goals and 'when' conditions, the step cap, its settings)"
        for agent, episodes in agents_never_at_goal(rows, labels).items()
    ]


def write_summary(run: RunFolder, table: list[SummaryRow]) -> tuple[Path, Path]:
    """Write ``summary.csv`` and ``summary.md`` into the run folder; return their paths."""
    csv_path, md_path = run.folder / "summary.csv", run.folder / "summary.md"
    with csv_path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_COLUMNS)
        for s in table:
            writer.writerow(
                [
                    s.agent,
                    s.trials,
                    s.episodes,
                    *_pair(s.cumulative_steps),
                    *_pair(s.cumulative_reward),
                    s.first_episodes,
                    *_pair(s.first_steps),
                    _number(s.first_ms),
                    s.last_episodes,
                    *_pair(s.last_steps),
                    _number(s.last_ms),
                ]
            )
    warnings = goal_warnings(run.rows, run.labels)
    md_path.write_text(format_markdown(run.name, table, warnings), encoding="utf-8")
    return csv_path, md_path


def _number(value: float) -> str:
    return format(value, ".10g")


def _pair(ci: MeanCI) -> tuple[str, str]:
    return _number(ci.mean), _number(ci.half_width)


def format_markdown(name: str, table: list[SummaryRow], warnings: Sequence[str] = ()) -> str:
    """The table as Markdown, with a line saying what its figures are, then ``warnings``."""
    first = table[0].first_episodes if table else FIRST_EPISODES
    last = table[0].last_episodes if table else 0
    header = [
        "agent",
        "trials",
        "episodes",
        "cumulative steps",
        "cumulative reward",
        f"steps, first {first}",
        f"steps, last {last}",
        f"ms/episode, first {first}",
        f"ms/episode, last {last}",
    ]
    lines = [
        f"# {name}: summary",
        "",
        "Per agent, over its trials: cumulative steps and reward at the last episode, mean "
        "steps per episode over the first and last episodes of each trial, median wall time "
        "per episode. ± is the half-width of a 95% confidence interval (Student's t over "
        "trials; for the means of a single trial, over its episodes).",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|",
    ]
    for s in table:
        cells = [
            s.agent,
            str(s.trials),
            str(s.episodes),
            _ci(s.cumulative_steps, 1),
            _ci(s.cumulative_reward, 2),
            _ci(s.first_steps, 3),
            _ci(s.last_steps, 3),
            f"{s.first_ms:.3f}",
            f"{s.last_ms:.3f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    if warnings:
        lines += ["", *(f"**Warning:** {w}." for w in warnings)]
    return "\n".join(lines) + "\n"


def _ci(value: MeanCI, digits: int) -> str:
    return f"{value.mean:.{digits}f} ± {value.half_width:.{digits}f}"
