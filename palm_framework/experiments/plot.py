"""Learning curves of a run: cumulative reward or steps against episodes, one line per agent.

Each line is the mean over trials of the cumulative sum at each episode, in a band that is
the 95% confidence interval of that mean (Student's t over the trials, as
:mod:`~palm_framework.experiments.stats` computes it; no band with a single trial).  The
cumulative figure is the one to compare learners by: how much experience (steps) or reward
learning cost until then.  Taxi runs default to reward, the rest (Cleanup among them) to
steps.  Drawn with matplotlib's Agg canvas, so no display and no global backend change.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from palm_framework.experiments.run_folder import RunFolder, by_trial
from palm_framework.experiments.stats import mean_ci

Metric = Literal["reward", "steps"]
METRICS: tuple[Metric, ...] = ("reward", "steps")


def default_metric(domain: str) -> Metric:
    """Reward for Taxi (its rewards tell a good episode from a bad one), steps otherwise
    (Cleanup's and most domains' reward is a constant per step)."""
    return "reward" if domain.lower().startswith("taxi") else "steps"


@dataclass(frozen=True)
class Curve:
    """One agent's line: per episode, the mean cumulative metric and its 95% half-width."""

    agent: str
    episodes: list[int]
    mean: list[float]
    half_width: list[float]  # inf with a single trial
    trials: int


def curves(rows: list[dict[str, str]], labels: list[str], metric: Metric) -> list[Curve]:
    """The curve of each agent of ``labels`` that has rows; at episode ``e`` it averages the
    trials that reached ``e``."""
    out = []
    for agent in labels:
        trials = by_trial(rows, agent)
        if not trials:
            continue
        sums: list[list[float]] = []
        for trial in trials:
            total, running = 0.0, []
            for row in trial:
                total += float(row[metric])
                running.append(total)
            sums.append(running)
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


def draw(lines: list[Curve], metric: Metric, title: str, path: Path) -> Path:
    """Save ``lines`` as an image at ``path`` (its suffix picks the format; PNG if none)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8, 5), dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    for curve in lines:
        (line,) = axes.plot(
            curve.episodes,
            curve.mean,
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
                alpha=0.2,
                linewidth=0,
            )
    axes.set_xlabel("episode")
    axes.set_ylabel(f"cumulative {metric}")
    axes.set_title(title)
    axes.grid(alpha=0.3)
    if lines:
        axes.legend()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, format=path.suffix.lstrip(".").lower() or "png")
    return path


def plot_run(run: RunFolder, metric: Metric | None = None, out: Path | None = None) -> Path:
    """Draw the run's curves (``metric`` by default from its domain) to ``out`` (default
    ``plot.png`` in the run folder)."""
    metric = metric or default_metric(run.domain)
    lines = curves(run.rows, run.labels, metric)
    title = f"{run.name}: cumulative {metric}, mean over trials with 95% confidence band"
    return draw(lines, metric, title, out or run.folder / "plot.png")
