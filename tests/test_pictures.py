"""Pictures: domain frames, episode recordings, hierarchy drawings, plot views, inspection
and the run report, each checked against what it must show."""

from __future__ import annotations

import base64
import csv
import io
import itertools
import json
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from palm_framework.cli import main
from palm_framework.domains.cleanup import CleanupDomain
from palm_framework.domains.rgb import CLEANUP_CELL, INK, TAXI, TAXI_CELL, WALL
from palm_framework.domains.taxi import TaxiDomain
from palm_framework.experiments.plot import curves
from palm_framework.experiments.run_folder import read_run
from palm_framework.experiments.runner import make_agent, trial_task
from palm_framework.hierarchy.loader import load_hierarchy
from palm_framework.pictures import drawing
from palm_framework.pictures.frames import gif_bytes, record_episode, sheet_png
from palm_framework.plugins import load_plugins
from palm_framework.protocols import RendersRGB
from palm_framework.state import Action

BUILT_INS = "brtdp,e3,hierarchies,rmax,taxi,cleanup,uct,value_iteration,palm,qlearning,rmaxq"
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def registry():
    return load_plugins(only=BUILT_INS.split(","))


def _taxi(**options):
    domain = TaxiDomain()
    return domain.sample_task(domain.Options(**options), np.random.default_rng(0))


def _taxi_pixel(image: np.ndarray, task, x: int, y: int, dx: int, dy: int) -> tuple[int, ...]:
    """The pixel ``(dx, dy)`` from the top-left corner of cell (x, y)."""
    left, top = 8 + x * TAXI_CELL, 8 + (task.height - 1 - y) * TAXI_CELL
    return tuple(int(c) for c in image[top + dy, left + dx])


# --------------------------------------------------------------------------- frames


def test_taxi_frames_show_the_taxi_walls_and_the_passenger() -> None:
    task = _taxi()
    assert isinstance(task, RendersRGB)
    start = task.initial_state()
    image = task.render_rgb(start)
    assert image.dtype == np.uint8 and image.shape[2] == 3
    # the taxi starts at (0, 3): its box fills the lower right of that cell
    assert _taxi_pixel(image, task, 0, 3, 44, 50) == TAXI
    assert _taxi_pixel(image, task, 1, 3, 44, 50) != TAXI
    # the vertical wall west of x = 1 on rows 0 and 1 is a black line; none on row 3
    assert _taxi_pixel(image, task, 1, 0, 0, 30) == INK
    assert _taxi_pixel(image, task, 1, 3, 0, 30) != INK
    # passenger 0 waits at B (3, 0): a disc outlined in ink at the lower left of the cell
    disc = [_taxi_pixel(image, task, 3, 0, 13 + d, 64 - 12) for d in range(-8, 9)]
    assert INK in disc
    # every state of the task gives a frame of the same size, so frames animate
    rng = np.random.default_rng(0)
    moved, _, _ = task.step(start, Action("south"), rng)
    assert task.render_rgb(moved).shape == image.shape
    assert _taxi_pixel(task.render_rgb(moved), task, 0, 2, 44, 50) == TAXI


def test_cleanup_frames_show_walls_and_the_agent_facing_its_way() -> None:
    domain = CleanupDomain()
    task = domain.sample_task(domain.Options(), np.random.default_rng(4))
    state = task.initial_state()
    image = task.render_rgb(state)
    assert isinstance(task, RendersRGB)
    assert image.shape == (task.height * CLEANUP_CELL + 16, task.width * CLEANUP_CELL + 16, 3)

    def centre(x: int, y: int, dx: int = 0, dy: int = 0) -> tuple[int, ...]:
        left, top = 8 + x * CLEANUP_CELL, 8 + (task.height - 1 - y) * CLEANUP_CELL
        half = CLEANUP_CELL // 2
        return tuple(int(c) for c in image[top + half + dy, left + half + dx])

    wall = next(iter(task.walls))
    assert centre(*wall, dx=-15, dy=-15) == WALL
    ax, ay, facing = state.values[:3]
    # the arrow-head's tip lies a third of a cell from the centre, the way the agent faces
    step = {"north": (0, -13), "south": (0, 13), "east": (13, 0), "west": (-13, 0)}[facing]
    assert centre(ax, ay, *step) == INK
    back = (-step[0], -step[1])
    assert centre(ax, ay, *back) != INK


def _trained_agent(registry, name: str, agent: str, episodes: int):
    from palm_framework.experiments.config import load_experiment

    experiment = load_experiment(name, registry, [agent])
    task = trial_task(experiment, 0)
    palm, env_rng = make_agent(experiment, experiment.agents[0], task, 0, registry)
    for _ in range(episodes):
        palm.run_episode(env_rng)
    return palm, task, env_rng


def test_a_recording_has_a_frame_per_step_captioned_with_the_subtask_path(registry) -> None:
    palm, task, env_rng = _trained_agent(registry, "taxi-classic", "palm-et", 60)
    recording = record_episode(palm, task, env_rng, max_frames=200)
    assert recording.steps == 15 and recording.reached_goal  # settled: the optimum
    assert len(recording.frames) == 16
    assert recording.frames[0].caption == "start"
    assert recording.frames[1].caption.startswith("1: root > get(p0) > navigate(")
    assert recording.frames[-1].caption == "15: root > put(p0) > putdown(p0)  (+0.95)"
    assert palm.on_step is None  # the observer is taken off again
    gif = Image.open(io.BytesIO(gif_bytes(recording.frames)))
    assert gif.format == "GIF" and gif.n_frames == 16
    sheet = Image.open(io.BytesIO(sheet_png(recording.frames, columns=6)))
    width = recording.frames[0].image.shape[1]
    assert sheet.size[0] == 6 * width + 5 * 6  # six frames and five gaps to a row


def test_recording_stops_drawing_at_max_frames(registry) -> None:
    palm, task, env_rng = _trained_agent(registry, "taxi-classic", "palm-et", 0)
    recording = record_episode(palm, task, env_rng, max_frames=5)
    assert recording.steps > 5 and len(recording.frames) == 6
    assert "(first 5 shown)" in recording.summary


def test_play_out_writes_a_gif(tmp_path, capsys) -> None:
    out = tmp_path / "episode.gif"
    code = main(["play", "taxi-classic", "--agent", "palm-et", "--train", "60", "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert printed.startswith("palm-et: 15 steps, reward +0.250, goal reached ->")
    assert Image.open(out).n_frames == 16


def test_play_out_refuses_a_task_that_cannot_draw_itself(tmp_path, capsys) -> None:
    experiment = ROOT / "plugins" / "palm-example" / "experiments" / "four-rooms.json"
    plugins = load_plugins()
    if "four_rooms" not in plugins.domains:
        pytest.skip("the example plugin (plugins/palm-example) is not installed")
    out = tmp_path / "episode.gif"
    assert main(["play", str(experiment), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "lacks the optional capability render_rgb" in err and not out.exists()


def test_play_out_needs_a_gif_or_png_name(tmp_path, capsys) -> None:
    assert main(["play", "taxi-classic", "--out", str(tmp_path / "e.mp4")]) == 2
    assert "expected a .gif or .png file name" in capsys.readouterr().err


# --------------------------------------------------------------------------- drawings


def test_the_lifted_expert_taxi_hierarchy_as_the_paper_draws_it(registry) -> None:
    picture = drawing.lifted_picture(load_hierarchy("taxi-expert", registry))
    subtasks = {n for n, node in picture.nodes.items() if not node.primitive}
    primitives = {n for n, node in picture.nodes.items() if node.primitive}
    assert subtasks == {"root", "get", "put", "navigate"}
    assert primitives == {"north", "south", "east", "west", "pickup", "putdown"}
    assert picture.nodes["get"].title == "get(p: passenger)"
    assert picture.nodes["pickup"].title == "pickup(passenger)"
    assert "fail: not p.in_taxi and not passenger_at_goal(p)" in picture.nodes["put"].details
    edges = {(e.parent, e.child): e.label for e in picture.edges}
    assert len(edges) == 10
    assert edges[("root", "put")] == "for p in passenger; when p.in_taxi"
    assert edges[("navigate", "north")] == ""
    # a bare variable as an argument is not repeated on the arrow; a computed one is
    assert edges[("get", "pickup")] == "when taxi.x == p.x and taxi.y == p.y"
    ht = drawing.lifted_picture(load_hierarchy("taxi-hiergen", registry))
    labels = {(e.parent, e.child): e.label for e in ht.edges}
    assert labels[("get", "navigate_to")] == "navigate_to(x=p.x, y=p.y)"


def _inside(point: tuple[float, float], box: tuple[float, float, float, float]) -> bool:
    x, y = point
    left, bottom, right, top = box
    return left + 1e-6 < x < right - 1e-6 and bottom + 1e-6 < y < top - 1e-6


@pytest.mark.parametrize(
    "name", ["taxi-expert", "taxi-hiergen", "cleanup-expert", "cleanup-amended", "cleanup-flat"]
)
def test_layered_layout_no_arrow_crosses_a_box(registry, name: str) -> None:
    picture = drawing.lifted_picture(load_hierarchy(name, registry))
    drawing.measure(picture)
    xy, routes, kind = drawing.layout(picture, "networkx")
    assert kind == "networkx"
    boxes = {
        n: (x - node.width / 2, y - node.height / 2, x + node.width / 2, y + node.height / 2)
        for n, node in picture.nodes.items()
        for x, y in [xy[n]]
    }
    layer = drawing._layers(picture)
    bottom = max(layer.values())
    assert all(layer[n] == bottom for n, node in picture.nodes.items() if node.primitive)
    for edge, route in zip(picture.edges, routes, strict=True):
        # starts on the parent's bottom edge, ends on the child's top edge
        assert route[0][1] == pytest.approx(boxes[edge.parent][1])
        assert route[-1][1] == pytest.approx(boxes[edge.child][3])
        for (x0, y0), (x1, y1) in itertools.pairwise(route):
            for t in np.linspace(0, 1, 41):
                point = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t)
                assert not any(_inside(point, box) for box in boxes.values()), (edge, point)
    for a in boxes:  # and no two boxes overlap
        for b in boxes:
            if a < b:
                l1, b1, r1, t1 = boxes[a]
                l2, b2, r2, t2 = boxes[b]
                assert r1 <= l2 or r2 <= l1 or t1 <= b2 or t2 <= b1, (a, b)


def test_long_and_crowded_labels_become_numbered_notes(registry) -> None:
    picture = drawing.lifted_picture(load_hierarchy("taxi-expert", registry))
    marks, notes = drawing._notes(picture)
    index = {(e.parent, e.child): i for i, e in enumerate(picture.edges)}
    # get and put both reach navigate with the same condition: one note, one number
    assert marks[index[("get", "navigate")]] == marks[index[("put", "navigate")]]
    assert index[("navigate", "north")] not in marks
    assert notes[0] == "(1) for p in passenger; when not p.in_taxi and not passenger_at_goal(p)"
    assert len(notes) == 5


def test_grounded_drawing_shows_each_grounding(registry) -> None:
    hierarchy = load_hierarchy("taxi-expert", registry)
    task = _taxi()
    picture = drawing.grounded_picture(hierarchy, task)
    assert {"navigate(R)", "navigate(G)", "navigate(B)", "navigate(Y)", "pickup(p0)"} <= set(
        picture.nodes
    )
    assert "model get, shared across p" in picture.nodes["get(p0)"].details
    ht = drawing.grounded_picture(load_hierarchy("taxi-hiergen", registry), task)
    dashed = [n for n, node in ht.nodes.items() if node.dashed]
    assert "navigate_to(x=p.goal.x, y=p.goal.y)" in dashed


def test_arrows_round_the_rows_stay_inside_the_picture(registry) -> None:
    picture = drawing.grounded_picture(load_hierarchy("taxi-expert", registry), _taxi())
    figure = drawing.render(picture, None, "networkx")
    _, routes, _ = drawing.layout(picture, "networkx")
    low, high = figure.axes[0].get_xlim()
    xs = [x for route in routes for x, _ in route]
    assert low < min(xs) and max(xs) < high


def test_palm_draw_writes_svg_and_png(tmp_path, capsys) -> None:
    svg = tmp_path / "et.svg"
    assert main(["draw", "taxi-expert", "--layout", "networkx", "--out", str(svg)]) == 0
    root = ET.parse(svg).getroot()
    assert root.tag.endswith("svg")
    png = tmp_path / "ac.png"
    code = main(["draw", "cleanup-amended", "--grounded", "--task", "cleanup-3rooms-7x5",
                 "--layout", "networkx", "--out", str(png)])  # fmt: skip
    assert code == 0
    image = Image.open(png)
    assert image.format == "PNG" and image.size[0] > 800
    assert capsys.readouterr().out.splitlines()[-1] == f"drawing: {png}"


def test_palm_draw_dot_layout_when_graphviz_is_installed(registry, tmp_path) -> None:
    if shutil.which("dot") is None:
        pytest.skip("graphviz (dot) is not installed")
    picture = drawing.lifted_picture(load_hierarchy("taxi-expert", registry))
    drawing.measure(picture)
    xy, routes, kind = drawing.layout(picture, "dot")
    assert kind == "dot" and set(xy) == set(picture.nodes)
    assert xy["root"][1] > xy["get"][1] > xy["navigate"][1] > xy["north"][1]
    assert len(routes) == len(picture.edges)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["draw", "taxi-expert", "--out", "x.gif"], "expected a .svg, .png or .pdf file name"),
        (["draw", "taxi-expert", "--task", "taxi-small", "--out", "x.svg"], "give --grounded"),
        (
            ["draw", "taxi-expert", "--grounded", "--task", "cleanup-3rooms-7x5", "--out", "x.svg"],
            "is on 'cleanup', the hierarchy on 'taxi'",
        ),
        (["draw", "taxi-exprt", "--out", "x.svg"], "did you mean 'taxi-expert'?"),
    ],
)
def test_palm_draw_bad_input_is_exit_2(argv, message, capsys) -> None:
    assert main(argv) == 2
    assert message in capsys.readouterr().err


# --------------------------------------------------------------------------- plots


def _rows(values: dict[tuple[str, int], list[float]]) -> list[dict[str, str]]:
    return [
        {"agent": a, "trial": str(t), "episode": str(i + 1), "steps": str(v),
         "reward": "0", "seconds": str(v / 1000)}
        for (a, t), vs in values.items()
        for i, v in enumerate(vs)
    ]  # fmt: skip


def test_per_episode_moving_median_and_time_curves() -> None:
    rows = _rows({("a", 0): [9, 1, 5, 7, 3], ("a", 1): [1, 1, 1, 1, 1]})
    (plain,) = curves(rows, ["a"], "steps", "episode")
    assert plain.mean == [5, 1, 3, 4, 2]
    (median,) = curves(rows, ["a"], "steps", "episode", window=3)
    # trial 0 through a trailing median of 3: 9, 5, 5, 5, 5; trial 1 stays 1
    assert median.mean == [5, 3, 3, 3, 3]
    (ms,) = curves(rows, ["a"], "seconds", "episode")
    assert ms.mean == pytest.approx([5, 1, 3, 4, 2])  # seconds drawn as milliseconds
    (total,) = curves(rows, ["a"], "steps")
    assert total.mean == [5, 6, 9, 13, 15]


def test_plot_options_on_the_command_line(tiny_run, tmp_path, capsys) -> None:
    folder = tiny_run
    out = tmp_path / "steps.png"
    args = ["plot", str(folder), "--metric", "steps", "--median", "5", "--log", "--out", str(out)]
    assert main(args) == 0
    assert Image.open(out).size == (850, 600)
    bad = ["plot", str(folder), "--view", "cumulative", "--median", "5"]
    assert main(bad) == 2
    assert "a moving median applies to the per-episode view" in capsys.readouterr().err


# --------------------------------------------------------------------------- runs


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A run of deterministic classic Taxi, 2 trials of 40 episodes, without its report."""
    folder = tmp_path_factory.mktemp("tiny") / "run"
    args = ["run", "taxi-classic", "--trials", "2", "--episodes", "40", "--jobs", "1",
            "--quiet", "--out", str(folder), "--no-report"]  # fmt: skip
    assert main(args) == 0
    return folder


def test_inspect_counts_known_pairs_and_draws_navigate(tmp_path, capsys) -> None:
    folder = tmp_path / "run"
    args = ["run", "taxi-classic", "--trials", "1", "--episodes", "40", "--jobs", "1", "--quiet",
            "--agents", "palm-et", "--out", str(folder), "--no-report",
            "--save-models", str(tmp_path / "models")]  # fmt: skip
    assert main(args) == 0
    capsys.readouterr()
    assert main(["inspect", str(folder)]) == 0
    replayed = capsys.readouterr().out.splitlines()
    assert replayed[0] == "palm-et, trial 0: 7 model(s)"
    rows = {line.split()[0]: line.split()[1:] for line in replayed[2:9]}
    assert set(rows) == {"root", "get", "put", "navigate(R)", "navigate(G)", "navigate(B)",
                         "navigate(Y)"}  # fmt: skip
    states, known, unknown = (int(v) for v in rows["navigate(R)"])
    assert states == 25  # every cell of the 5 x 5 grid
    assert known + unknown == 25 * 4 - 4  # four moves in every cell but the goal
    picture = folder / "inspect" / "palm-et.png"
    assert Image.open(picture).format == "PNG"
    # the saved models hold the same counts as the replayed trial: replays are exact
    assert main(["inspect", str(tmp_path / "models")]) == 0
    saved = capsys.readouterr().out.splitlines()
    assert saved[0] == "palm-et/trial-0: 7 model(s)"
    assert sorted(saved[2:9]) == sorted(replayed[2:9])


def test_inspect_of_a_folder_without_models_is_exit_2(tmp_path, capsys) -> None:
    assert main(["inspect", str(tmp_path)]) == 2
    assert "neither a run folder" in capsys.readouterr().err


def test_report_and_inspect_bad_input_is_exit_2(tiny_run, tmp_path, capsys) -> None:
    assert main(["report", str(tmp_path)]) == 2
    assert "has no experiment.json" in capsys.readouterr().err
    assert main(["report", str(tiny_run), "--out", str(tmp_path / "r.txt")]) == 2
    assert "expected an .html file name" in capsys.readouterr().err
    assert main(["inspect", str(tiny_run), "--agent", "palm-xx"]) == 2
    assert "the run has palm-et, palm-ht, rmax-flat" in capsys.readouterr().err


def test_large_frames_are_shrunk_for_the_report() -> None:
    from palm_framework.pictures.frames import Frame

    task = _taxi(layout="large")
    frames = [Frame(task.render_rgb(task.initial_state()), f"{i}") for i in range(3)]
    assert frames[0].image.shape[1] > 1000
    gif = Image.open(io.BytesIO(gif_bytes(frames, max_width=480)))
    assert gif.size[0] == 480 and gif.n_frames == 3


def _images(page: str) -> list[tuple[str, bytes]]:
    return [
        (kind, base64.b64decode(data))
        for kind, data in re.findall(r"src='data:([^;]+);base64,([^']+)'", page)
    ]


def test_report_is_self_contained_and_shows_every_part(tiny_run, capsys) -> None:
    folder = tiny_run
    assert main(["report", str(folder)]) == 0
    page = (folder / "report.html").read_text(encoding="utf-8")
    # nothing is fetched: every src is inline data, no link goes out
    assert not re.search(r"(src|href)=['\"](?!data:)", page)
    assert "http://" not in page.replace("http://www.w3.org", "")
    images = _images(page)
    kinds = [k for k, _ in images]
    assert kinds.count("image/png") == 8  # four panels, linear and logarithmic
    assert kinds.count("image/svg+xml") == 3  # ET, HT, flat
    assert kinds.count("image/gif") == 3  # a settled episode per agent
    for kind, data in images:
        if kind == "image/svg+xml":
            assert ET.fromstring(data).tag.endswith("svg")
        else:
            Image.open(io.BytesIO(data)).verify()
    body = page.split("<table class='summary'>")[1].split("</table>")[0]
    assert body.count("<tr>") == 1 + 3  # the header and one row per agent
    # the exact optimum of deterministic classic Taxi: 15 steps, flat and recursive
    optimum = json.loads((folder / "pictures" / "optimum.json").read_text())
    assert optimum["flat"] == pytest.approx(15.0)
    assert optimum["agents"] == pytest.approx({"palm-et": 15.0, "palm-ht": 15.0,
                                               "rmax-flat": 15.0})  # fmt: skip
    caption = (folder / "pictures" / "episode-palm-et.txt").read_text()
    assert caption.startswith("episode 41 of trial 0: 15 steps")
    assert "palm-framework" in page and "value_iteration" in page


def test_report_side_by_side(tiny_run, tmp_path, capsys) -> None:
    a = tiny_run
    b = tmp_path / "b"
    args = ["run", "taxi-classic-fickle", "--trials", "2", "--episodes", "30", "--jobs", "1",
            "--quiet", "--agents", "palm-et", "--out", str(b), "--no-report"]  # fmt: skip
    assert main(args) == 0
    out = tmp_path / "both.html"
    assert main(["report", str(a), str(b), "--out", str(out), "--no-episodes"]) == 0
    page = out.read_text(encoding="utf-8")
    assert "taxi-classic vs taxi-classic-fickle" in page
    assert page.count("grid-template-columns: repeat(2,") >= 5
    assert page.count("<table class='summary'>") == 2


def test_palm_run_writes_the_report(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("PALM_REPORT", "1")
    folder = tmp_path / "run"
    args = ["run", "taxi-small", "--trials", "1", "--episodes", "10", "--jobs", "1", "--quiet",
            "--agents", "palm-et", "--out", str(folder)]  # fmt: skip
    assert main(args) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"report: {folder / 'report.html'}"
    with (folder / "episodes.csv").open(newline="") as handle:
        assert len(list(csv.DictReader(handle))) == 10  # the replay adds no row
    assert read_run(folder).labels == ["palm-et"]


# --------------------------------------------------------------------------- docs


@pytest.mark.parametrize(
    "name",
    ["taxi-expert", "taxi-hiergen", "taxi-learned", "cleanup-expert", "cleanup-amended",
     "cleanup-flat", "cleanup-learned-7x5", "cleanup-learned-5x5-2targets"],
)  # fmt: skip
def test_the_docs_show_each_drawing_as_palm_draw_makes_it(name: str, tmp_path, capsys) -> None:
    import matplotlib

    committed = ROOT / "docs" / "pictures" / f"{name}.svg"
    assert f"](pictures/{name}.svg)" in (ROOT / "docs" / "hierarchy-language.md").read_text()
    made = tmp_path / f"{name}.svg"
    assert main(["draw", name, "--layout", "networkx", "--out", str(made)]) == 0
    version = re.search(r"Matplotlib v([0-9.]+)", committed.read_text(encoding="utf-8"))
    if version is None or version.group(1) != matplotlib.__version__:
        pytest.skip("drawn with another matplotlib, whose glyph outlines differ")
    assert made.read_bytes() == committed.read_bytes(), (
        f"docs/pictures/{name}.svg is stale: palm draw {name} --layout networkx --out {committed}"
    )


def test_the_readme_shows_the_episode_gifs() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for name, frames in (("taxi-fickle-et", 16), ("cleanup-ac", 16)):
        assert f"(docs/pictures/{name}.gif)" in readme
        assert Image.open(ROOT / "docs" / "pictures" / f"{name}.gif").n_frames == frames


def test_report_leaves_out_an_optimum_too_big_to_enumerate(
    tiny_run, tmp_path, monkeypatch, registry
) -> None:
    from palm_framework.pictures import report

    folder = tmp_path / "copy"
    shutil.copytree(tiny_run, folder, ignore=shutil.ignore_patterns("pictures"))
    monkeypatch.setattr(report, "OPTIMUM_STATE_LIMIT", 100)  # classic Taxi: up to 500
    found = report.optimum_of(read_run(folder), registry, make=True)
    assert found["note"] == (
        "not computed: up to 500 ground states, over the report's limit of 100"
    )
