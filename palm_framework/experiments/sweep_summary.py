"""A sweep's results: one row per point and agent, and a measure drawn against each setting.

Per point and agent, over its trials: the cumulative steps and reward at the last episode
(what learning cost) and the mean steps and reward per episode over the last
``summary_episodes`` episodes (where it settled), each with the half-width of its 95%
confidence interval, computed as :mod:`~palm_framework.experiments.summary` computes a run's.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from palm_framework.errors import Problem, ProblemsError
from palm_framework.experiments.run_folder import by_trial, read_run
from palm_framework.experiments.stats import MeanCI, mean_ci_over_trials
from palm_framework.experiments.summary import summary_rows
from palm_framework.experiments.sweeps import short_names, value_text

#: What a sweep's plot can draw, and how its axis says it.
MEASURES = {
    "cumulative_steps": "cumulative steps",
    "cumulative_reward": "cumulative reward",
    "last_steps": "settled steps per episode",
    "last_reward": "settled reward per episode",
}
DEFAULT_MEASURES = ("cumulative_steps", "last_steps")


@dataclass(frozen=True)
class SweepRow:
    """One agent at one point of the sweep."""

    point: str
    settings: dict[str, Any]
    agent: str
    trials: int
    episodes: int
    cumulative_steps: MeanCI
    cumulative_reward: MeanCI
    last_episodes: int
    last_steps: MeanCI
    last_reward: MeanCI


def sweep_table(folder: Path, record: dict[str, Any]) -> list[SweepRow]:
    """The rows of every point of the sweep in ``folder`` that has episodes, in point order."""
    out = []
    for point in record["points"]:
        run_dir = folder / point["name"]
        if not (run_dir / "episodes.csv").is_file():
            continue
        try:
            run = read_run(run_dir)
        except ProblemsError:
            continue  # a point that has not written an episode yet
        for row in summary_rows(run.rows, run.labels, run.summary_episodes):
            trials = [t[: row.episodes] for t in by_trial(run.rows, row.agent)]
            rewards = [[float(r["reward"]) for r in t[-row.last_episodes :]] for t in trials]
            out.append(
                SweepRow(
                    point["name"],
                    point["settings"],
                    row.agent,
                    row.trials,
                    row.episodes,
                    row.cumulative_steps,
                    row.cumulative_reward,
                    row.last_episodes,
                    row.last_steps,
                    mean_ci_over_trials(rewards),
                )
            )
    return out


def _number(value: float) -> str:
    return format(value, ".10g")


def write_sweep_summary(
    folder: Path, record: dict[str, Any], table: list[SweepRow]
) -> tuple[Path, Path]:
    """Write ``sweep-summary.csv`` and ``sweep-summary.md`` into the sweep's folder."""
    paths = record.get("paths", [])
    csv_path, md_path = folder / "sweep-summary.csv", folder / "sweep-summary.md"
    measures = ("cumulative_steps", "cumulative_reward", "last_steps", "last_reward")
    with csv_path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        header = ["point", *paths, "agent", "trials", "episodes", "last_episodes"]
        writer.writerow(header + [c for m in measures for c in (m, f"{m}_ci")])
        for r in table:
            cells: list[object] = [
                r.point,
                *(value_text(r.settings.get(p)) for p in paths),
                r.agent,
            ]
            cells += [r.trials, r.episodes, r.last_episodes]
            for m in measures:
                ci: MeanCI = getattr(r, m)
                cells += [_number(ci.mean), _number(ci.half_width)]
            writer.writerow(cells)
    md_path.write_text(format_sweep_markdown(record, table), encoding="utf-8")
    return csv_path, md_path


def format_sweep_markdown(record: dict[str, Any], table: list[SweepRow]) -> str:
    """The sweep's table as Markdown, with a line saying what its figures are."""
    paths = record.get("paths", [])
    short = short_names(paths)
    last = table[0].last_episodes if table else 0
    header = [short[p] for p in paths] + [
        "agent",
        "trials",
        "cumulative steps",
        "cumulative reward",
        f"steps, last {last}",
        f"reward, last {last}",
    ]
    lines = [
        f"# {record.get('name')}: sweep summary",
        "",
        "Per point and agent, over its trials: cumulative steps and reward at the last episode, "
        "mean steps and reward per episode over the last episodes of each trial. ± is the "
        "half-width of a 95% confidence interval (Student's t over trials). Swept: "
        + ", ".join(f"{short[p]} = {p}" for p in paths)
        + ".",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "|".join(["---"] * (len(paths) + 1) + ["---:"] * 5) + "|",
    ]
    for r in table:
        cells = [value_text(r.settings.get(p)) for p in paths] + [
            r.agent,
            str(r.trials),
            _ci(r.cumulative_steps, 1),
            _ci(r.cumulative_reward, 2),
            _ci(r.last_steps, 3),
            _ci(r.last_reward, 3),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _ci(value: MeanCI, digits: int) -> str:
    return f"{value.mean:.{digits}f} ± {value.half_width:.{digits}f}"


def _numeric(values: list[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def plot_sweep(
    folder: Path,
    record: dict[str, Any],
    table: list[SweepRow],
    measures: list[str] | None = None,
    out: Path | None = None,
) -> Path:
    """Draw each of ``measures`` (a row each) against each swept setting (a column each):
    a line per agent and combination of the other settings, with 95% error bars."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from palm_framework.experiments.plot import FONT_POINTS, STYLES

    chosen = list(measures or DEFAULT_MEASURES)
    unknown = [m for m in chosen if m not in MEASURES]
    if unknown:
        raise ProblemsError(
            [
                Problem(
                    "command line",
                    "--measure",
                    f"unknown measure {', '.join(unknown)}; known: {', '.join(MEASURES)}",
                    unknown[0],
                )
            ]
        )
    paths = record.get("paths", [])
    short = short_names(paths)
    figure = Figure(figsize=(3.4 * len(paths), 2.4 * len(chosen)), dpi=100)
    FigureCanvasAgg(figure)
    grid = figure.subplots(len(chosen), len(paths), squeeze=False)
    for col, path in enumerate(paths):
        swept = {value_text(p["settings"][path]): p["settings"][path] for p in record["points"]}
        values = list(swept)
        numeric = _numeric(list(swept.values()))
        position = {v: (float(swept[v]) if numeric else i) for i, v in enumerate(values)}
        for row, measure in enumerate(chosen):
            axes = grid[row][col]
            lines: dict[str, list[SweepRow]] = {}
            for r in table:
                others = ", ".join(
                    f"{short[p]}={value_text(r.settings.get(p))}" for p in paths if p != path
                )
                lines.setdefault(r.agent + (f" ({others})" if others else ""), []).append(r)
            for i, (label, rows) in enumerate(lines.items()):
                color, dash, marker = STYLES[i % len(STYLES)]
                rows = sorted(rows, key=lambda r: position[value_text(r.settings.get(path))])
                xs = [position[value_text(r.settings.get(path))] for r in rows]
                ys = [getattr(r, measure).mean for r in rows]
                errors = [_finite(getattr(r, measure).half_width) for r in rows]
                axes.errorbar(xs, ys, yerr=errors, color=color, linestyle=dash, marker=marker,
                              markersize=3.2, linewidth=1.1, capsize=2, label=label)  # fmt: skip
            low, high = min(position.values()), max(position.values())
            if numeric and len(values) > 2 and low > 0 and high / low >= 10:
                axes.set_xscale("log")  # e.g. m in 1, 2, 5, 10, 20
            axes.set_xticks([position[v] for v in values], values)
            axes.set_xlabel(short[path], fontsize=FONT_POINTS)
            axes.set_ylabel(MEASURES[measure], fontsize=FONT_POINTS)
            axes.tick_params(labelsize=FONT_POINTS - 1, width=0.6, length=2.5)
            axes.minorticks_off()
            axes.grid(alpha=0.3, linewidth=0.5)
            if row == 0 and col == 0:
                trials = max((r.trials for r in table), default=0)
                axes.set_title(
                    f"{record.get('name')}: mean of {trials} trials, 95% intervals",
                    fontsize=FONT_POINTS,
                    loc="left",
                )
                axes.legend(fontsize=FONT_POINTS - 1, frameon=False)
    figure.tight_layout()
    target = out or folder / "sweep-plot.png"
    target.parent.mkdir(parents=True, exist_ok=True)
    suffix = target.suffix.lstrip(".").lower() or "png"
    figure.savefig(target, format=suffix, dpi=250 if suffix == "png" else 100)
    return target


def _finite(value: float) -> float:
    return value if math.isfinite(value) else 0.0
