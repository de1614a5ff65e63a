"""A run's report: one self-contained HTML page (images and script inline, no network).

What it shows, per run: the experiment, the learning curves (cumulative reward and steps,
steps and time per episode through a moving median; each also on a logarithmic axis, a
switch away), the summary table, each hierarchy drawn, an animated settled episode per
agent, the exact optimum where it can be computed, and the installed plugins.  Several runs
go side by side, one column each.

The two costly parts are cached in the run folder's ``pictures/`` so that a report is made
again in a second or two: the episodes (``episode-AGENT.gif``: trial 0 replayed, the same
seeds giving the same models, and its next episode recorded) and the optimum
(``optimum.json``).  ``palm run`` writes both when it writes the report.
"""

from __future__ import annotations

import base64
import contextlib
import html
import io
import json
import re
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from palm_framework.agent.episode import run_episode
from palm_framework.agent.spec import DEFAULT_KIND
from palm_framework.errors import Problem, ProblemsError
from palm_framework.experiments.run_folder import RunFolder, experiment_json, read_run
from palm_framework.experiments.summary import SummaryRow, run_summary

#: moving-median window of the per-episode panels
MEDIAN_WINDOW = 10
#: ground states (as the domain estimates them) above which the optimum is not attempted
OPTIMUM_STATE_LIMIT = 200_000
#: frames of an episode kept at most, and their largest width in pixels
EPISODE_FRAMES = 120
EPISODE_WIDTH = 480
if TYPE_CHECKING:
    from palm_framework.experiments.plot import Metric, View

PANELS: tuple[tuple[str, Metric, View, int, str], ...] = (
    # (key, metric, view, window, title)
    ("cumulative-reward", "reward", "cumulative", 1, "cumulative reward"),
    ("cumulative-steps", "steps", "cumulative", 1, "cumulative steps"),
    ("steps", "steps", "episode", MEDIAN_WINDOW, "steps per episode"),
    ("ms", "seconds", "episode", MEDIAN_WINDOW, "time per episode"),
)


@dataclass
class RunPage:
    """What the page shows of one run."""

    run: RunFolder
    spec: dict[str, Any]
    table: list[SummaryRow]
    panels: list[tuple[str, str, str]] = field(default_factory=list)  # title, linear, log
    hierarchies: list[tuple[str, str]] = field(default_factory=list)  # name, data URI | note
    episodes: list[tuple[str, str, str]] = field(default_factory=list)  # agent, URI, caption
    optimum: dict[str, Any] | None = None


def _uri(data: bytes, kind: str) -> str:
    return f"data:{kind};base64,{base64.b64encode(data).decode('ascii')}"


def _png(figure: Any, dpi: int = 150) -> bytes:
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def _svg(figure: Any) -> bytes:
    buffer = io.BytesIO()
    from matplotlib import rc_context

    with rc_context({"svg.hashsalt": "palm"}):  # reproducible: fixed ids, no date
        figure.savefig(buffer, format="svg", metadata={"Date": None})
    return buffer.getvalue()


# --------------------------------------------------------------------------- parts


def curve_panels(run: RunFolder) -> list[tuple[str, str, str]]:
    """Each panel as (title, linear PNG URI, logarithmic PNG URI)."""
    from palm_framework.experiments.plot import axis_label, curves, figure_of

    out = []
    for _, metric, view, window, title in PANELS:
        lines = curves(run.rows, run.labels, metric, view, window)
        trials = max((c.trials for c in lines), default=0)
        heading = f"{title}: mean of {trials} trials, 95% band"
        label = axis_label(metric, view, window)
        linear = _uri(_png(figure_of(lines, label, heading)), "image/png")
        log = _uri(_png(figure_of(lines, label, heading, log=True)), "image/png")
        out.append((title, linear, log))
    return out


def hierarchy_pictures(spec: dict[str, Any], registry: Any) -> list[tuple[str, str]]:
    """Each distinct hierarchy of the run's agents, drawn lifted, as an SVG URI (or a note
    saying why it could not be drawn)."""
    from palm_framework.hierarchy.loader import load_hierarchy
    from palm_framework.pictures.drawing import lifted_picture, render

    seen: dict[str, tuple[str, str]] = {}
    for agent in spec.get("agents", []):
        name = agent.get("hierarchy") if isinstance(agent, dict) else None
        if not isinstance(name, str) or name in seen:
            continue
        try:
            hierarchy = load_hierarchy(name, registry)
            figure = render(lifted_picture(hierarchy), None, "networkx")
            seen[name] = (hierarchy.name, _uri(_svg(figure), "image/svg+xml"))
        except ProblemsError as err:
            seen[name] = (Path(name).stem, f"not drawn: {err.problems[0]}")
    return list(seen.values())


def _cache(run: RunFolder) -> Path:
    return run.folder / "pictures"


def _safe(label: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", label)


def episode_file(folder: Path, label: str) -> Path:
    """Where the animated settled episode of agent ``label`` is cached."""
    return folder / "pictures" / f"episode-{_safe(label)}.gif"


def record_settled_episodes(
    folder: Path, registry: Any, labels: list[str] | None = None
) -> list[Path]:
    """Replay trial 0 of each agent (the run's seeds give the run's models), record the
    episode after its last one and cache it as a GIF; the files written.  Agents whose
    task cannot draw itself are left out."""
    from palm_framework.experiments.config import load_experiment
    from palm_framework.experiments.runner import make_agent, trial_task
    from palm_framework.pictures.frames import gif_bytes, record_episode
    from palm_framework.protocols import RendersRGB

    experiment = load_experiment(str(folder / "experiment.json"), registry)
    task = trial_task(experiment, 0)
    if not isinstance(task, RendersRGB):
        return []
    written = []
    for agent in experiment.agents:
        if labels is not None and agent.spec.label not in labels:
            continue
        palm, env_rng = make_agent(experiment, agent, task, 0, registry)
        for _ in range(experiment.spec.episodes):
            run_episode(palm, env_rng)
        recording = record_episode(palm, task, env_rng, EPISODE_FRAMES)
        path = episode_file(folder, agent.spec.label)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(gif_bytes(recording.frames, EPISODE_WIDTH))
        path.with_suffix(".txt").write_text(
            f"episode {experiment.spec.episodes + 1} of trial 0: {recording.summary}\n",
            encoding="utf-8",
        )
        written.append(path)
    return written


def episodes_of(run: RunFolder, registry: Any, make: bool) -> list[tuple[str, str, str]]:
    """(agent, GIF URI, caption) per agent, made first where missing and ``make``."""
    missing = [a for a in run.labels if not episode_file(run.folder, a).is_file()]
    if missing and make:
        # an experiment that no longer loads here: show what is cached
        with contextlib.suppress(ProblemsError):
            record_settled_episodes(run.folder, registry, missing)
    out = []
    for agent in run.labels:
        path = episode_file(run.folder, agent)
        if path.is_file():
            note = path.with_suffix(".txt")
            caption = note.read_text(encoding="utf-8").strip() if note.is_file() else ""
            out.append((agent, _uri(path.read_bytes(), "image/gif"), caption))
    return out


def optimum_of(run: RunFolder, registry: Any, make: bool) -> dict[str, Any] | None:
    """The exact optimum on trial 0's task (cached in ``pictures/optimum.json``): the flat
    optimum and each hierarchy's recursive optimum, in expected steps; or why not."""
    path = _cache(run) / "optimum.json"
    if path.is_file():
        return json.loads(path.read_text(encoding="utf-8"))
    if not make:
        return None
    from palm_framework.analysis.optimal import GroundModel, flat_optimum, recursive_optimum
    from palm_framework.experiments.config import load_experiment
    from palm_framework.experiments.runner import trial_task
    from palm_framework.protocols import EstimatesStates, HasTransitions

    began = time.perf_counter()
    try:
        experiment = load_experiment(str(run.folder / "experiment.json"), registry)
        domain = experiment.domain
        estimate = (
            domain.estimated_states(experiment.options)
            if isinstance(domain, EstimatesStates)
            else 0.0
        )
        if estimate > OPTIMUM_STATE_LIMIT:  # judged before anything is enumerated
            result: dict[str, Any] = {
                "note": f"not computed: up to {estimate:,.0f} ground states, over the "
                f"report's limit of {OPTIMUM_STATE_LIMIT:,}"
            }
        elif not isinstance(task := trial_task(experiment, 0), HasTransitions):
            result = {"note": "not computed: the task has no exact transitions (HasTransitions)"}
        else:
            ground = GroundModel(task)
            result = {"task": repr(task), "flat": flat_optimum(task, ground), "agents": {}}
            for agent in experiment.agents:
                # the optimum under the hierarchy's abstractions: for kinds of PALM's sort
                if agent.hierarchy is not None and agent.kind.keeps_models:
                    steps = recursive_optimum(agent.hierarchy, task, ground)
                    result["agents"][agent.spec.label] = steps
    except ProblemsError:
        return None
    except Exception as err:  # a task without exact transitions, say: say so, go on
        result = {"note": f"not computed ({type(err).__name__}: {err})"}
    result["seconds"] = round(time.perf_counter() - began, 3)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return result


def plugin_rows(registry: Any) -> list[tuple[str, str]]:
    """(plugin, package and version) of every plugin loaded."""
    rows = [(info.name, info.package) for info in registry.plugins.values() if info.loaded]
    with contextlib.suppress(metadata.PackageNotFoundError):
        rows.insert(0, ("palm-framework", metadata.version("palm-framework")))
    return rows


# --------------------------------------------------------------------------- page


def run_page(folder: Path, registry: Any, episodes: bool = True) -> RunPage:
    """Everything the page shows of the run in ``folder``."""
    run = read_run(folder)
    page = RunPage(run, experiment_json(folder), run_summary(run))
    page.panels = curve_panels(run)
    page.hierarchies = hierarchy_pictures(page.spec, registry)
    page.episodes = episodes_of(run, registry, episodes)
    page.optimum = optimum_of(run, registry, episodes)
    return page


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _ci(value: Any, digits: int) -> str:
    return f"{value.mean:.{digits}f} ± {value.half_width:.{digits}f}"


def _experiment_html(page: RunPage) -> str:
    spec = page.spec
    options = ", ".join(f"{k} = {json.dumps(v)}" for k, v in spec.get("options", {}).items())
    rows = [
        ("domain", spec.get("domain", "")),
        ("options", options or "(defaults)"),
        ("trials x episodes", f"{spec.get('trials')} x {spec.get('episodes')}"),
        ("seed", spec.get("seed")),
        ("summary over", f"the last {page.run.summary_episodes} episodes"),
        ("folder", page.run.folder),
    ]
    agents = "".join(
        f"<tr><td>{_e(a.get('label'))}</td><td>{_e(a.get('kind', DEFAULT_KIND))}</td>"
        f"<td>{_e(Path(str(a.get('hierarchy', ''))).stem)}</td></tr>"
        for a in spec.get("agents", [])
        if isinstance(a, dict)
    )
    body = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in rows)
    return (
        f"<p>{_e(spec.get('description', ''))}</p><table class='facts'>{body}</table>"
        f"<table class='agents'><thead><tr><th>agent</th><th>kind</th><th>hierarchy</th></tr>"
        f"</thead><tbody>{agents}</tbody></table>"
    )


def _summary_html(page: RunPage) -> str:
    table = page.table
    first = table[0].first_episodes if table else 10
    last = table[0].last_episodes if table else 0
    head = (
        "<tr><th>agent</th><th>trials</th><th>episodes</th><th>cumulative steps</th>"
        f"<th>cumulative reward</th><th>steps, first {first}</th><th>steps, last {last}</th>"
        f"<th>ms/episode, first {first}</th><th>ms/episode, last {last}</th></tr>"
    )
    rows = "".join(
        f"<tr><td>{_e(s.agent)}</td><td>{s.trials}</td><td>{s.episodes}</td>"
        f"<td>{_ci(s.cumulative_steps, 1)}</td><td>{_ci(s.cumulative_reward, 2)}</td>"
        f"<td>{_ci(s.first_steps, 3)}</td><td>{_ci(s.last_steps, 3)}</td>"
        f"<td>{s.first_ms:.3f}</td><td>{s.last_ms:.3f}</td></tr>"
        for s in table
    )
    return (
        f"<table class='summary'><thead>{head}</thead><tbody>{rows}</tbody></table>"
        "<p class='note'>± is the half-width of a 95% confidence interval (Student's t over "
        "trials; for a single trial, over its episodes).</p>"
    )


def _optimum_html(page: RunPage) -> str:
    found = page.optimum
    if found is None:
        return "<p class='note'>not computed</p>"
    if "note" in found:
        return f"<p class='note'>{_e(found['note'])}</p>"
    last = {s.agent: s.last_steps.mean for s in page.table}
    rows = f"<tr><td>flat optimum</td><td>{found['flat']:.4f}</td><td></td></tr>"
    for agent, steps in found.get("agents", {}).items():
        seen = f"{last[agent]:.3f}" if agent in last else ""
        rows += f"<tr><td>{_e(agent)} (recursive)</td><td>{steps:.4f}</td><td>{seen}</td></tr>"
    return (
        f"<p>{_e(found.get('task', ''))}, trial 0: expected primitive steps from the start, "
        "exact on the true model.</p><table class='optimum'><thead><tr><th></th>"
        f"<th>optimum</th><th>learned, last {page.run.summary_episodes}</th></tr></thead>"
        f"<tbody>{rows}</tbody></table>"
    )


def _panels_html(page: RunPage) -> str:
    return "".join(
        f"<figure><img class='lin' alt='{_e(t)}' src='{lin}'>"
        f"<img class='log' alt='{_e(t)}, logarithmic' src='{log}'></figure>"
        for t, lin, log in page.panels
    )


def _hierarchies_html(page: RunPage) -> str:
    parts = []
    for name, uri in page.hierarchies:
        if uri.startswith("data:"):
            parts.append(f"<figure><img class='hierarchy' alt='{_e(name)}' src='{uri}'></figure>")
        else:
            parts.append(f"<p class='note'>{_e(name)}: {_e(uri)}</p>")
    return "".join(parts)


def _episodes_html(page: RunPage) -> str:
    if not page.episodes:
        return "<p class='note'>no episode pictures (the task cannot draw itself)</p>"
    return "".join(
        f"<figure><img alt='{_e(a)} episode' src='{uri}'>"
        f"<figcaption><b>{_e(a)}</b>: {_e(caption)}</figcaption></figure>"
        for a, uri, caption in page.episodes
    )


STYLE = """
body { font: 14px/1.45 Georgia, 'DejaVu Serif', serif; margin: 1.5em; color: #111; }
h1 { font-size: 1.5em; margin: 0 0 .2em; } h2 { font-size: 1.15em; margin: 1.4em 0 .4em;
  border-bottom: 1px solid #999; } h3 { font-size: 1em; margin: .3em 0; }
.runs { display: grid; gap: 1.5em; align-items: start; }
table { border-collapse: collapse; margin: .4em 0; font-size: 12.5px; }
th, td { border: 1px solid #bbb; padding: 2px 6px; text-align: right; }
th:first-child, td:first-child, .facts td { text-align: left; }
.facts th { text-align: left; background: #f3f3f3; }
thead th { background: #eee; }
figure { display: inline-block; margin: .3em .6em .6em 0; vertical-align: top; }
figure img { max-width: 100%; } .panels img { width: 510px; max-width: 100%; }
img.hierarchy { max-width: 100%; max-height: 520px; }
figcaption, .note { font-size: 12px; color: #444; }
body.linear img.log, body.logarithmic img.lin { display: none; }
label { font-size: 13px; }
"""

SCRIPT = """
document.getElementById('log').addEventListener('change', function (e) {
  document.body.className = e.target.checked ? 'logarithmic' : 'linear';
});
"""


def page_html(pages: list[RunPage], registry: Any) -> str:
    """The whole page for ``pages`` side by side."""
    columns = f"grid-template-columns: repeat({len(pages)}, minmax(0, 1fr));"
    title = " vs ".join(p.run.name for p in pages)

    def section(heading: str, part: Any, cls: str = "") -> str:
        cells = "".join(
            f"<div class='run {cls}'><h3>{_e(p.run.name)}</h3>{part(p)}</div>" for p in pages
        )
        return f"<h2>{heading}</h2><div class='runs' style='{columns}'>{cells}</div>"

    plugins = "".join(
        f"<tr><td>{_e(n)}</td><td>{_e(v)}</td></tr>" for n, v in plugin_rows(registry)
    )
    return "\n".join(
        [
            "<!DOCTYPE html>",
            "<html lang='en'><head><meta charset='utf-8'>",
            f"<title>{_e(title)}: palm report</title><style>{STYLE}</style></head>",
            "<body class='linear'>",
            f"<h1>{_e(title)}</h1>",
            "<p class='note'>Made by <code>palm report</code>; everything is inline, so the "
            "file can be mailed or archived as it is.</p>",
            section("Experiment", _experiment_html),
            "<h2>Learning curves</h2><p><label><input type='checkbox' id='log'> logarithmic "
            "y axes</label> <span class='note'>(per-episode panels: trailing median of "
            f"{MEDIAN_WINDOW} episodes of each trial, then the mean over trials)</span></p>",
            f"<div class='runs' style='{columns}'>"
            + "".join(
                f"<div class='run panels'><h3>{_e(p.run.name)}</h3>{_panels_html(p)}</div>"
                for p in pages
            )
            + "</div>",
            section("Summary", _summary_html),
            section("Exact optimum", _optimum_html),
            section("Hierarchies", _hierarchies_html),
            section(
                "A settled episode per agent (trial 0, after its last episode)", _episodes_html
            ),
            "<h2>Plugins</h2><p class='note'>installed when this report was made</p>",
            f"<table class='plugins'><thead><tr><th>plugin</th><th>package</th></tr></thead>"
            f"<tbody>{plugins}</tbody></table>",
            f"<script>{SCRIPT}</script>",
            "</body></html>",
        ]
    )


def write_report(folders: list[Path], out: Path, registry: Any, episodes: bool = True) -> Path:
    """Write the report of the runs in ``folders`` (side by side) to ``out``."""
    if out.suffix.lower() not in (".html", ".htm"):
        raise ProblemsError(
            [Problem("command line", "--out", "expected an .html file name", str(out))]
        )
    pages = [run_page(folder, registry, episodes) for folder in folders]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page_html(pages, registry), encoding="utf-8")
    return out
