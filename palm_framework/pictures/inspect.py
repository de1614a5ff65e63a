"""What was learned: per subtask model, how much of it is known, and for grid subtasks the
values and the greedy policy.

``palm inspect`` takes a run folder (trial 0 of each agent is replayed: the run's seeds
give the run's models) or a folder of saved ``*.model.json`` files (``palm run
--save-models``).  For every model it prints the abstract states seen and the (state,
child) pairs known and unknown to its learner.  A model whose abstract states are cells,
pairs of integers such as ``navigate``'s ``(taxi.x, taxi.y)``, is also drawn: a heatmap of
the values value iteration gives on the learned model and an arrow per cell for the greedy
child (a letter for children that are not moves).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from palm_framework.agent.episode import run_episode
from palm_framework.errors import Problem, ProblemsError
from palm_framework.hierarchy.grounding import model_label
from palm_framework.protocols import HasSubtaskModels

_ARROWS = {"north": (0, 1), "south": (0, -1), "east": (1, 0), "west": (-1, 0)}


@dataclass(frozen=True)
class ModelView:
    """One model's counts: states seen, pairs known and unknown."""

    label: str
    states: int
    known: int
    unknown: int
    grid: bool  # its abstract states are (x, y) cells


def _is_cell(key: Any) -> bool:
    return (
        isinstance(key, tuple)
        and len(key) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) for v in key)
    )


def view_of(model: Any) -> ModelView:
    """The counts of one :class:`~palm_framework.agent.palm.SubtaskModel`."""
    space, learner = model.space, model.learner
    pairs = [(s, a) for s in range(space.num_states) for a in space.applicable[s]]
    known = sum(bool(learner.is_known(s, a)) for s, a in pairs)
    grid = space.num_states > 0 and all(_is_cell(k) for k in space.state_keys)
    return ModelView(model_label(model.key), space.num_states, known, len(pairs) - known, grid)


def grid_values(model: Any) -> tuple[dict[tuple[int, int], float], dict[tuple[int, int], str]]:
    """Per cell: the value under the learned model and the greedy child's name (terminal
    cells get the value 0 and the mark ``goal`` or ``fail``; they are left uncoloured)."""
    from palm_framework.abstract_space import Ending
    from palm_framework.planners.value_iteration import solve

    space, learned = model.space, model.learner.model
    values: dict[tuple[int, int], float] = {}
    greedy: dict[tuple[int, int], str] = {}
    for sid, key in enumerate(space.state_keys):
        if space.endings[sid] is not Ending.RUNNING:
            values[key] = 0.0
            greedy[key] = "goal" if space.endings[sid] is Ending.GOAL else "fail"
    for sid, key in enumerate(space.state_keys):
        if key in values or not space.applicable[sid]:
            continue
        states, v, q = solve(learned, sid)
        for i, s in enumerate(states):
            cell = space.state_keys[s]
            if cell in values or s not in q or not q[s]:
                continue
            values[cell] = float(v[i])
            best = max(q[s], key=q[s].__getitem__)
            greedy[cell] = str(space.action_keys[best][0])
    return values, greedy


def draw_grids(models: list[Any], title: str, path: Path) -> Path:
    """One heatmap per grid model, side by side, with greedy arrows."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    count = len(models)
    cols = min(count, 4)
    rows = -(-count // cols)
    figure = Figure(figsize=(2.1 * cols, 2.0 * rows + 0.35), dpi=100)
    FigureCanvasAgg(figure)
    figure.suptitle(title, fontsize=8, x=0.02, ha="left")
    for index, model in enumerate(models):
        values, greedy = grid_values(model)
        xs = [c[0] for c in values] or [0]
        ys = [c[1] for c in values] or [0]
        width, height = max(xs) + 1, max(ys) + 1
        grid = np.full((height, width), np.nan)
        for (x, y), value in values.items():
            if greedy.get((x, y)) not in ("goal", "fail"):  # the colours span the others
                grid[y, x] = value
        axes = figure.add_subplot(rows, cols, index + 1)
        image = axes.imshow(grid, origin="lower", cmap="viridis", interpolation="nearest")
        low, high = np.nanmin(grid), np.nanmax(grid)
        for (x, y), name in greedy.items():
            cell = grid[y, x]
            dark = bool(high > low and not np.isnan(cell) and (cell - low) / (high - low) < 0.5)
            ink = "white" if dark else "black"
            if name in _ARROWS:
                dx, dy = _ARROWS[name]
                axes.annotate(
                    "",
                    (x + 0.32 * dx, y + 0.32 * dy),
                    (x - 0.32 * dx, y - 0.32 * dy),
                    arrowprops={"arrowstyle": "-|>", "color": ink, "lw": 1.0},
                )
            else:
                mark = "G" if name == "goal" else "F" if name == "fail" else name[:2]
                axes.text(
                    x, y, mark, ha="center", va="center", fontsize=7, color=ink, weight="bold"
                )
        axes.set_title(model_label(model.key), fontsize=7)
        axes.set_xticks(range(width))
        axes.set_yticks(range(height))
        axes.tick_params(labelsize=6, length=0)
        colorbar = figure.colorbar(image, ax=axes, fraction=0.046, pad=0.03)
        colorbar.ax.tick_params(labelsize=6)
    top = 1 - 0.45 / (2.0 * rows + 0.35)
    figure.subplots_adjust(left=0.06, right=0.95, bottom=0.06, top=top, wspace=0.45, hspace=0.4)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=160)
    return path


def report_agent(label: str, models: list[Any], out: Path) -> list[str]:
    """The lines ``palm inspect`` prints for one agent, drawing its grid models to ``out``."""
    views = [view_of(m) for m in models]
    width = max((len(v.label) for v in views), default=5)
    lines = [f"{label}: {len(views)} model(s)"]
    lines.append(f"  {'model':<{width}}  {'states':>7}  {'known':>7}  {'unknown':>7}")
    for v in views:
        lines.append(f"  {v.label:<{width}}  {v.states:>7}  {v.known:>7}  {v.unknown:>7}")
    grids = [m for m, v in zip(models, views, strict=True) if v.grid]
    if grids:
        path = draw_grids(grids, f"{label}: value (colour) and greedy child (arrow)", out)
        lines.append(f"  values and greedy policy: {path}")
    return lines


def _run_models(
    folder: Path, registry: Any, agent: str | None, trial: int
) -> list[tuple[str, list[Any]]]:
    """Replay ``trial`` of the run's agents and return their models."""
    from palm_framework.experiments.config import load_experiment
    from palm_framework.experiments.runner import make_agent, trial_task

    experiment = load_experiment(str(folder / "experiment.json"), registry)
    labels = [a.spec.label for a in experiment.agents]
    if agent is not None and agent not in labels:
        raise ProblemsError(
            [Problem("command line", "--agent", f"the run has {', '.join(labels)}", agent)]
        )
    if not 0 <= trial < experiment.spec.trials:
        raise ProblemsError(
            [
                Problem(
                    "command line",
                    "--trial",
                    f"the run has {experiment.spec.trials} trial(s)",
                    str(trial),
                )
            ]
        )
    task = trial_task(experiment, trial)
    out: list[tuple[str, list[Any]]] = []
    for resolved in experiment.agents:
        if agent is not None and resolved.spec.label != agent:
            continue
        palm, env_rng = make_agent(experiment, resolved, task, trial, registry)
        if not isinstance(palm, HasSubtaskModels):
            out.append((f"{resolved.spec.label} (no subtask models: a baseline)", []))
            continue
        for _ in range(experiment.spec.episodes):
            run_episode(palm, env_rng)
        out.append((f"{resolved.spec.label}, trial {trial}", list(palm.models.values())))
    return out


def _file_models(folder: Path, registry: Any) -> list[tuple[str, list[Any]]]:
    """The models of every ``*.model.json`` under ``folder``, grouped by subfolder."""
    from palm_framework.agent.palm import PalmAgent
    from palm_framework.hierarchy.loader import load_hierarchy
    from palm_framework.transfer.store import SUFFIX, install, read_model_file

    paths = sorted(folder.rglob(f"*{SUFFIX}"))
    if not paths:
        raise ProblemsError(
            [
                Problem(
                    str(folder),
                    "",
                    f"neither a run folder (experiment.json) nor a folder of *{SUFFIX} files",
                )
            ]
        )
    groups: dict[Path, list[Any]] = {}
    for path in paths:
        groups.setdefault(path.parent, []).append(read_model_file(path))
    out = []
    for parent, records in groups.items():
        name = records[0].data.hierarchy
        hierarchy = load_hierarchy(name, registry)
        domain = hierarchy.domain
        task = domain.sample_task(domain.Options(), np.random.default_rng(0))
        holder = PalmAgent(hierarchy, task, registry, 0)
        for record in records:
            install(holder, record)
        label = str(parent.relative_to(folder)) if parent != folder else folder.name
        out.append((label, list(holder.models.values())))
    return out


def inspect_folder(
    folder: Path, registry: Any, agent: str | None, trial: int, out: Path | None
) -> list[str]:
    """``palm inspect``: the lines to print; pictures go to ``out`` (default
    ``folder/inspect``)."""
    if not folder.is_dir():
        raise ProblemsError([Problem("command line", "DIR", "no such folder", str(folder))])
    if (folder / "experiment.json").is_file():
        groups = _run_models(folder, registry, agent, trial)
    else:
        groups = _file_models(folder, registry)
    target = out or folder / "inspect"
    lines: list[str] = []
    for label, models in groups:
        name = label.split(",")[0].split(" ")[0].replace("/", "-")
        lines += report_agent(label, models, target / f"{name}.png")
    return lines
