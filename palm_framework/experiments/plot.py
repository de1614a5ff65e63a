"""Learning curves of a run: per agent, a metric against episodes, mean over trials.

Each line is the mean over trials at each episode, in a band that is the 95% confidence
interval of that mean (Student's t over the trials, as
:mod:`~palm_framework.experiments.stats` computes it; no band with a single trial).  The
metric is reward, steps or time (milliseconds) per episode, seen *cumulatively* (the sum
up to each episode: how much experience or reward learning cost until then, the figure to
compare learners by) or *per episode*, optionally through a trailing moving median of each
trial (which shows where a trial settles without its rare long episodes).  Taxi runs default
to cumulative reward, the rest (Cleanup among them) to cumulative steps.

The figure is sized for one column of a two-column paper (3.4 inches wide, 7-point type)
and reads in greyscale: every agent has its own line style and marker as well as color.
Drawn with matplotlib's Agg canvas, so no display and no global backend change.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from palm_framework.experiments.run_folder import RunFolder, by_trial
from palm_framework.experiments.stats import mean_ci

Metric = Literal["reward", "steps", "seconds"]
METRICS: tuple[Metric, ...] = ("reward", "steps", "seconds")
View = Literal["cumulative", "episode"]
VIEWS: tuple[View, ...] = ("cumulative", "episode")

#: Okabe and Ito's colour-blind-safe colours, each with its own dash and marker for print.
STYLES = (
    ("#000000", "-", "o"),
    ("#d55e00", "--", "s"),
    ("#0072b2", ":", "^"),
    ("#009e73", "-.", "D"),
    ("#cc79a7", (0, (5, 1, 1, 1, 1, 1)), "v"),
    ("#e69f00", (0, (1, 1)), "x"),
)
COLUMN_INCHES = (3.4, 2.4)
FONT_POINTS = 7


def default_metric(domain: str) -> Metric:
    """Reward for Taxi and Gymnasium's envs (their rewards tell a good episode from a bad
    one), steps otherwise (Cleanup's and most domains' reward is a constant per step)."""
    return "reward" if domain.lower().startswith(("taxi", "gym:")) else "steps"


def axis_label(metric: Metric, view: View, window: int = 1) -> str:
    """What the y axis shows, e.g. ``steps per episode (moving median of 10)``."""
    name = {"reward": "reward", "steps": "steps", "seconds": "ms"}[metric]
    if view == "cumulative":
        return f"cumulative {name}"
    text = f"{name} per episode"
    return text + (f" (moving median of {window})" if window > 1 else "")


@dataclass(frozen=True)
class Curve:
    """One agent's line: per episode, the mean over trials and its 95% half-width."""

    agent: str
    episodes: list[int]
    mean: list[float]
    half_width: list[float]  # inf with a single trial
    trials: int


def _series(trial: list[dict[str, str]], metric: Metric, view: View, window: int) -> list[float]:
    scale = 1000.0 if metric == "seconds" else 1.0
    values = [float(row[metric]) * scale for row in trial]
    if view == "cumulative":
        total, out = 0.0, []
        for v in values:
            total += v
            out.append(total)
        return out
    if window <= 1:
        return values
    return [statistics.median(values[max(0, i - window + 1) : i + 1]) for i in range(len(values))]


def curves(
    rows: list[dict[str, str]],
    labels: list[str],
    metric: Metric,
    view: View = "cumulative",
    window: int = 1,
) -> list[Curve]:
    """The curve of each agent of ``labels`` that has rows; at episode ``e`` it averages the
    trials that reached ``e``.  ``window`` > 1 (per-episode view only) first replaces each
    trial's value at ``e`` by the median of its last ``window`` episodes up to ``e``."""
    out = []
    for agent in labels:
        trials = by_trial(rows, agent)
        if not trials:
            continue
        sums = [_series(trial, metric, view, window) for trial in trials]
        longest = max(len(s) for s in sums)
        points = [mean_ci([s[i] for s in sums if i < len(s)]) for i in range(longest)]
        out.append(
            Curve(
                agent,
                list(range(1, longest + 1)),
                [p.mean for p in points],
                [p.half_width for p in points],
                len(trials),
            )
        )
    return out


def evaluation_curves(rows: list[dict[str, str]], labels: list[str], metric: Metric) -> list[Curve]:
    """Per agent, each evaluation round's mean ``metric`` per episode (``"evaluate"`` rows),
    at the learning episode the round follows, averaged over the trials."""
    out = []
    for agent in labels:
        rounds: dict[int, dict[int, list[float]]] = {}
        for row in rows:
            if row["agent"] == agent:
                value = float(row[metric]) * (1000.0 if metric == "seconds" else 1.0)
                rounds.setdefault(int(row["episode"]), {}).setdefault(int(row["trial"]), [])
                rounds[int(row["episode"])][int(row["trial"])].append(value)
        if not rounds:
            continue
        episodes = sorted(rounds)
        points = [mean_ci([statistics.fmean(v) for v in rounds[e].values()]) for e in episodes]
        trials = max(len(r) for r in rounds.values())
        out.append(
            Curve(agent, episodes, [p.mean for p in points], [p.half_width for p in points], trials)
        )
    return out


def figure_of(
    lines: list[Curve],
    ylabel: str,
    title: str,
    log: bool = False,
    size: tuple[float, float] = COLUMN_INCHES,
) -> Any:
    """A matplotlib figure of ``lines`` (on its own Agg canvas)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=size, dpi=100)
    FigureCanvasAgg(figure)
    # fixed margins in inches (a constrained layout would cost more than the drawing)
    width, height = size
    figure.subplots_adjust(
        left=0.55 / width, right=1 - 0.1 / width, bottom=0.38 / height, top=1 - 0.22 / height
    )
    axes = figure.add_subplot()
    for i, curve in enumerate(lines):
        color, dash, marker = STYLES[i % len(STYLES)]
        (line,) = axes.plot(
            curve.episodes,
            curve.mean,
            color=color,
            linestyle=dash,
            linewidth=1.1,
            marker=marker,
            markersize=3.2,
            markevery=max(1, len(curve.episodes) // 7),
            markerfacecolor="white" if i % 2 else color,
            label=f"{curve.agent} ({curve.trials} trial{'s' if curve.trials != 1 else ''})",
        )
        finite = [math.isfinite(h) for h in curve.half_width]
        if any(finite):  # no band where a single trial reached the episode
            half = [h if ok else 0.0 for h, ok in zip(curve.half_width, finite, strict=True)]
            axes.fill_between(
                curve.episodes,
                [m - h for m, h in zip(curve.mean, half, strict=True)],
                [m + h for m, h in zip(curve.mean, half, strict=True)],
                where=finite,
                color=line.get_color(),
                alpha=0.15,
                linewidth=0,
            )
    if log:
        positive = all(m > 0 for c in lines for m in c.mean)
        if positive:
            axes.set_yscale("log")
        else:  # a cumulative reward below zero: logarithmic on both sides of a linear band
            axes.set_yscale("symlog", linthresh=1.0)
    axes.set_xlabel("episode", fontsize=FONT_POINTS)
    axes.set_ylabel(ylabel + (" (log scale)" if log else ""), fontsize=FONT_POINTS)
    axes.set_title(title, fontsize=FONT_POINTS, loc="left")
    axes.tick_params(labelsize=FONT_POINTS - 1, width=0.6, length=2.5)
    for spine in axes.spines.values():
        spine.set_linewidth(0.6)
    axes.grid(alpha=0.3, linewidth=0.5)
    if lines:
        axes.legend(fontsize=FONT_POINTS - 1, frameon=False, handlelength=2.6)
    return figure


def draw(
    lines: list[Curve],
    metric: Metric,
    title: str,
    path: Path,
    view: View = "cumulative",
    window: int = 1,
    log: bool = False,
) -> Path:
    """Save ``lines`` as an image at ``path`` (its suffix picks the format; PNG if none)."""
    figure = figure_of(lines, axis_label(metric, view, window), title, log)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lstrip(".").lower() or "png"
    figure.savefig(path, format=suffix, dpi=250 if suffix == "png" else 100)
    return path


def default_view(metric: Metric) -> View:
    """Time is read per episode (its total is the run's wall time); the rest cumulatively."""
    return "episode" if metric == "seconds" else "cumulative"


def plot_run(
    run: RunFolder,
    metric: Metric | None = None,
    out: Path | None = None,
    view: View | None = None,
    window: int = 1,
    log: bool = False,
) -> Path:
    """Draw the run's curves (``metric`` by default from its domain) to ``out`` (default
    ``plot.png`` in the run folder)."""
    metric = metric or default_metric(run.domain)
    view = view or ("episode" if window > 1 else default_view(metric))
    lines = curves(run.rows, run.labels, metric, view, window)
    trials = max((c.trials for c in lines), default=0)
    title = f"{run.name}: mean of {trials} trials, 95% band"
    path = draw(lines, metric, title, out or run.folder / "plot.png", view, window, log)
    if run.evaluation:  # evaluation episodes, apart: beside the plot, "-evaluation" added
        rounds = evaluation_curves(run.evaluation, run.labels, metric)
        title = f"{run.name}: evaluation (learning frozen), {trials} trials"
        beside = path.with_name(f"{path.stem}-evaluation{path.suffix or '.png'}")
        draw(rounds, metric, title, beside, "episode", 1, log)
    return path
