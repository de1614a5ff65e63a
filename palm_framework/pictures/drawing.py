"""Hierarchies drawn as the paper draws them: a box per subtask, arrows to its children.

Each subtask box shows its name and parameters, and in small type its goal, failure and
state abstraction; an arrow to each child carries the child's ``for``, its arguments (when
they are not simply the child's parameters) and its ``when``.  Primitives sit on the bottom
row in grey boxes.  Short arrow labels are written on the arrow; a long one gets a number
there and is written out in the notes under the picture, so the drawing stays readable.

The picture is laid out in layers (a subtask one below its deepest parent, primitives at
the bottom), ordered to cross few arrows: by Graphviz's ``dot`` where the ``dot`` program
is installed (Debian's ``graphviz`` package), otherwise by networkx and a barycentre sweep
here.  Drawn with matplotlib's Agg canvas in black, white and greys, so it prints.
"""

from __future__ import annotations

import itertools
import shutil
import subprocess
import textwrap
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any, Literal

import networkx as nx

from palm_framework.errors import Problem, ProblemsError
from palm_framework.hierarchy.grounding import Grounder
from palm_framework.hierarchy.loader import Hierarchy

Layout = Literal["auto", "dot", "networkx"]

TITLE_PT = 9.0
DETAIL_PT = 6.4
LABEL_PT = 6.4
#: arrow labels longer than this go to the notes
INLINE_LABEL = 26
DETAIL_WIDTH = 44
LAYER_GAP = 0.62  # inches between the bottom of a layer and the top of the next
NODE_GAP = 0.22  # inches between boxes of one layer
PAD = 0.07  # inches of padding inside a box
SERIF = "DejaVu Serif"
MONO = "DejaVu Sans Mono"


@dataclass
class Node:
    """A box: its title, its small-type lines, whether it is a primitive."""

    key: str
    title: str
    details: list[str] = field(default_factory=list)
    primitive: bool = False
    dashed: bool = False  # a child whose arguments are read from the state
    width: float = 0.0  # inches, set by measure()
    height: float = 0.0


@dataclass
class Edge:
    parent: str
    child: str
    label: str = ""


@dataclass
class Picture:
    """What is drawn: boxes, arrows, a title."""

    title: str
    nodes: dict[str, Node]
    edges: list[Edge]


# --------------------------------------------------------------------------- content


def lifted_picture(hierarchy: Hierarchy) -> Picture:
    """The lifted hierarchy: one box per subtask and per primitive its children name."""
    spec = hierarchy.spec
    domain = hierarchy.domain
    nodes: dict[str, Node] = {}
    edges: dict[tuple[str, str], list[str]] = {}
    for name, sub in spec.subtasks.items():
        params = ", ".join(f"{p}: {t}" for p, t in sub.params.items())
        details = []
        if sub.goal:
            details.append(f"goal: {sub.goal}")
        elif name == spec.root:
            details.append("goal: the task's goal")
        if sub.failure:
            details.append(f"fail: {sub.failure}")
        if sub.state == "*":
            details.append("state: the whole ground state")
        else:
            details.append("state: " + ", ".join(sub.state))
        if sub.share_model_across:
            details.append("one model across " + ", ".join(sub.share_model_across))
        nodes[name] = Node(name, f"{name}({params})" if params else name, details)
    for name, sub in spec.subtasks.items():
        for child in sub.children:
            if child.task not in nodes:
                prim = domain.primitives.get(child.task)
                params = ", ".join(prim.params) if prim is not None else ""
                nodes[child.task] = Node(
                    child.task, f"{child.task}({params})" if params else child.task, primitive=True
                )
            edges.setdefault((name, child.task), []).append(_child_label(child, spec))
    return Picture(
        f"{spec.name} (lifted)", nodes, [Edge(p, c, _join(ls)) for (p, c), ls in edges.items()]
    )


def _child_label(child: Any, spec: Any) -> str:
    """``for``, the arguments computed from the state, and ``when``."""
    parts = []
    if child.for_:
        loops = ", ".join(
            f"{v} in {t}" if isinstance(t, str) else f"{v} in {{{', '.join(map(str, t))}}}"
            for v, t in child.for_.items()
        )
        parts.append(f"for {loops}")
    # a bare name (a parameter or loop variable) says nothing the box does not
    args = [f"{p}={a}" for p, a in child.args.items() if not str(a).isidentifier()]
    if args:
        parts.append(f"{child.task}({', '.join(args)})")
    if child.when:
        parts.append(f"when {child.when}")
    return "; ".join(parts)


def _join(labels: list[str]) -> str:
    labels = [label for label in labels if label]
    return " | ".join(dict.fromkeys(labels))


def grounded_picture(hierarchy: Hierarchy, task: Any) -> Picture:
    """The hierarchy grounded on ``task``: one box per grounding reachable from the root
    through children with constant arguments; children whose arguments are read from the
    state are dashed boxes showing their argument expressions."""
    grounder = Grounder(hierarchy, task)
    nodes: dict[str, Node] = {}
    edges: dict[tuple[str, str], list[str]] = {}
    pending = [grounder.root]
    while pending:
        node = pending.pop(0)
        if node.label in nodes:
            continue
        spec = node.spec
        model = node.model_key[0] + (
            f"({', '.join(map(str, node.model_key[1]))})" if node.model_key[1] else ""
        )
        across = spec.share_model_across
        shared = f", shared across {', '.join(across)}" if across else ""
        details = [f"model {model}{shared}"]
        if spec.features is not None:
            details.append("state: " + ", ".join(n for n, _ in spec.features))
        nodes[node.label] = Node(node.label, node.label, details)
        for option in node.options:
            when = f"when {option.spec.when.text}" if option.spec.when is not None else ""
            if option.fixed is not None:
                ref = option.fixed
                key = ref.label
                if ref.subtask is not None:
                    pending.append(ref.subtask)
                elif key not in nodes:
                    nodes[key] = Node(key, key, primitive=True)
            else:
                args = ", ".join(f"{p}={e.text}" for p, e in option.spec.args)
                key = f"{option.spec.task}({args})"
                if key not in nodes:
                    nodes[key] = Node(
                        key,
                        key,
                        ["arguments read from the state"],
                        primitive=option.spec.is_primitive,
                        dashed=True,
                    )
            edges.setdefault((node.label, key), []).append(when)
    # a dashed box stands for groundings made at run time: draw what it grounds to
    for key, box in list(nodes.items()):
        if box.dashed and not box.primitive:
            name = key.split("(", 1)[0]
            for child in hierarchy.subtasks[name].children:
                target = child.task
                if target not in nodes:
                    nodes[target] = Node(target, target, primitive=child.is_primitive)
                edges.setdefault((key, target), []).append(
                    f"when {child.when.text}" if child.when is not None else ""
                )
    edge_list = [Edge(p, c, _join(ls)) for (p, c), ls in edges.items()]
    return Picture(f"{hierarchy.name} grounded on {task!r}", nodes, edge_list)


# --------------------------------------------------------------------------- layout


@cache
def _measurer() -> Any:
    from matplotlib.textpath import TextToPath

    return TextToPath()


@cache
def _props(points: float, family: str, bold: bool) -> Any:
    from matplotlib.font_manager import FontProperties

    return FontProperties(family=family, size=points, weight="bold" if bold else "normal")


def _text_size(text: str, points: float, family: str, bold: bool = False) -> tuple[float, float]:
    """Width and height of one line of text in inches (from the font's metrics: quick)."""
    width, _, _ = _measurer().get_text_width_height_descent(
        text or " ", _props(points, family, bold), ismath=False
    )
    return width / 72.0, points * 1.25 / 72.0


def _wrapped(lines: list[str], width: int) -> list[str]:
    out: list[str] = []
    for line in lines:
        out += textwrap.wrap(line, width, subsequent_indent="  ", break_on_hyphens=False) or [""]
    return out


def measure(picture: Picture) -> None:
    """Give every box the size its text needs."""
    for node in picture.nodes.values():
        node.details = _wrapped(node.details, DETAIL_WIDTH)
        tw, th = _text_size(node.title, TITLE_PT, SERIF, bold=not node.primitive)
        widths = [tw] + [_text_size(d, DETAIL_PT, MONO)[0] for d in node.details]
        node.width = max(widths) * 1.04 + 2 * PAD
        node.height = th + len(node.details) * DETAIL_PT * 1.25 / 72.0 + 2 * PAD


Point = tuple[float, float]
VIRTUAL_WIDTH = 0.12  # inches a long arrow takes in a layer it passes through


def _layers(picture: Picture) -> dict[str, int]:
    """Subtasks one layer below their deepest parent; primitives on the bottom layer."""
    graph: nx.DiGraph[str] = nx.DiGraph()
    graph.add_nodes_from(picture.nodes)
    graph.add_edges_from((e.parent, e.child) for e in picture.edges)
    layer: dict[str, int] = {}
    for name in nx.topological_sort(graph):
        parents = [layer[p] for p in graph.predecessors(name)]
        layer[name] = max(parents) + 1 if parents else 0
    inner = [layer[n] for n, node in picture.nodes.items() if not node.primitive]
    bottom = max(inner, default=-1) + 1
    for name, node in picture.nodes.items():
        if node.primitive:
            layer[name] = bottom
    return layer


def _order(rows: list[list[str]], links: list[tuple[str, str]]) -> list[list[str]]:
    """Rows reordered by a few down-and-up barycentre sweeps (links join adjacent rows)."""
    parents: dict[str, list[str]] = {n: [] for row in rows for n in row}
    children: dict[str, list[str]] = {n: [] for row in rows for n in row}
    for a, b in links:
        children[a].append(b)
        parents[b].append(a)

    def sweep(index: int, neighbours: dict[str, list[str]], ref: list[str]) -> None:
        pos = {n: i for i, n in enumerate(ref)}
        row = rows[index]

        def key(n: str) -> tuple[float, int]:
            found = [pos[m] for m in neighbours[n] if m in pos]
            return (sum(found) / len(found) if found else row.index(n), row.index(n))

        rows[index] = sorted(row, key=key)

    for _ in range(6):
        for d in range(1, len(rows)):
            sweep(d, parents, rows[d - 1])
        for d in range(len(rows) - 2, -1, -1):
            sweep(d, children, rows[d + 1])
    return rows


def _layout_networkx(picture: Picture) -> tuple[dict[str, Point], list[list[Point]]]:
    """Box centres in inches (y grows upwards) and each arrow's route: layered rows, an
    arrow that skips rows passing through a thin virtual box in each (so it goes round
    the boxes between), rows ordered by barycentres and centred."""
    layer = _layers(picture)
    depth = max(layer.values(), default=0) + 1
    rows: list[list[str]] = [[n for n in picture.nodes if layer[n] == d] for d in range(depth)]
    widths = {n: node.width for n, node in picture.nodes.items()}
    heights = {n: node.height for n, node in picture.nodes.items()}
    chains: list[list[str]] = []
    links: list[tuple[str, str]] = []
    for i, e in enumerate(picture.edges):
        chain = [e.parent]
        for d in range(layer[e.parent] + 1, layer[e.child]):
            virtual = f"\0{i}:{d}"
            rows[d].append(virtual)
            widths[virtual], heights[virtual] = VIRTUAL_WIDTH, 0.0
            chain.append(virtual)
        chain.append(e.child)
        chains.append(chain)
        links += list(itertools.pairwise(chain))
    rows = _order(rows, links)
    totals = [sum(widths[n] for n in row) + NODE_GAP * (len(row) - 1) for row in rows]
    widest = max(totals, default=0.0)
    xy: dict[str, Point] = {}
    y = 0.0
    row_heights = [max((heights[n] for n in row), default=0.0) for row in rows]
    band: dict[str, float] = {}
    for row, total, height in zip(rows, totals, row_heights, strict=True):
        x = (widest - total) / 2
        for n in row:
            xy[n] = (x + widths[n] / 2, y - height / 2)
            band[n] = height
            x += widths[n] + NODE_GAP
        y -= height + LAYER_GAP
    routes = []
    for chain in chains:
        first, last = chain[0], chain[-1]
        (px, py), (cx, cy) = xy[first], xy[last]
        toward = xy[chain[1]][0] if len(chain) > 2 else cx
        # arrows leave a box spread along its bottom edge, towards where they go
        lean = max(-0.4, min(0.4, (toward - px) / (4 * widths[first]))) * widths[first]
        route = [(px + lean, py - heights[first] / 2)]
        for v in chain[1:-1]:  # straight down through the rows it crosses, beside the boxes
            (vx, vy), half = xy[v], band[v] / 2
            route += [(vx, vy + half), (vx, vy - half)]
        back = route[-1][0]
        lean = max(-0.3, min(0.3, (back - cx) / (6 * widths[last]))) * widths[last]
        route.append((cx + lean, cy + heights[last] / 2))
        routes.append(route)
    return {n: xy[n] for n in picture.nodes}, routes


def _layout_dot(picture: Picture, dot: str) -> tuple[dict[str, Point], list[list[Point]]]:
    """Box centres and arrow splines (Bezier control points) in inches from
    ``dot -Tplain``, every box at its measured size."""
    ids = {name: f"n{i}" for i, name in enumerate(picture.nodes)}
    lines = [
        "digraph H {",
        f"  nodesep={NODE_GAP}; ranksep={LAYER_GAP};",
        '  node [shape=box, fixedsize=true, label=""];',
    ]
    for name, node in picture.nodes.items():
        lines.append(f"  {ids[name]} [width={node.width:.3f}, height={node.height:.3f}];")
    prims = " ".join(ids[n] for n, node in picture.nodes.items() if node.primitive)
    if prims:
        lines.append(f"  {{ rank=sink; {prims} }}")
    for i, e in enumerate(picture.edges):
        lines.append(f"  {ids[e.parent]} -> {ids[e.child]} [id=e{i}];")
    lines.append("}")
    result = subprocess.run(
        [dot, "-Tplain"], input="\n".join(lines), capture_output=True, text=True, timeout=30
    )
    if result.returncode != 0:
        raise RuntimeError(result.stderr.strip() or "dot failed")
    back = {v: k for k, v in ids.items()}
    xy: dict[str, Point] = {}
    found: dict[tuple[str, str], list[list[Point]]] = {}
    for line in result.stdout.splitlines():
        parts = line.split()
        if parts and parts[0] == "node":
            xy[back[parts[1]]] = (float(parts[2]), float(parts[3]))
        elif parts and parts[0] == "edge":
            n = int(parts[3])
            points = [(float(parts[4 + 2 * k]), float(parts[5 + 2 * k])) for k in range(n)]
            found.setdefault((back[parts[1]], back[parts[2]]), []).append(points)
    routes = []
    for e in picture.edges:
        points = found[(e.parent, e.child)].pop(0)
        # dot stops a spline where its own arrowhead would start: reach the box itself
        child = picture.nodes[e.child]
        (ax, ay), (bx, by) = points[-2], points[-1]
        top = xy[e.child][1] + child.height / 2
        reach = (by - top) / (ay - by) if ay != by else 0.0  # along the last tangent
        points.append((bx + (bx - ax) * reach, top))
        routes.append(points)
    return xy, routes


def layout(
    picture: Picture, how: Layout = "auto"
) -> tuple[dict[str, Point], list[list[Point]], str]:
    """Box centres, arrow routes (inches) and the name of the layout that made them."""
    dot = shutil.which("dot")
    if how == "dot" and dot is None:
        raise ProblemsError(
            [
                Problem(
                    "command line",
                    "--layout",
                    "dot is not installed (apt-get install graphviz); use --layout networkx",
                    "dot",
                )
            ]
        )
    if how != "networkx" and dot is not None:
        try:
            return (*_layout_dot(picture, dot), "dot")
        except (OSError, RuntimeError, subprocess.TimeoutExpired, KeyError, ValueError, IndexError):
            if how == "dot":
                raise
    return (*_layout_networkx(picture), "networkx")


# --------------------------------------------------------------------------- drawing


def _notes(picture: Picture) -> tuple[dict[int, str], list[str]]:
    """Which edges carry a number instead of their label (a long label, or one of several
    from a parent, which would crowd each other), and the notes' lines."""
    numbers: dict[str, int] = {}
    marks: dict[int, str] = {}
    fan: dict[str, int] = {}
    for e in picture.edges:
        fan[e.parent] = fan.get(e.parent, 0) + bool(e.label)
    for i, e in enumerate(picture.edges):
        if e.label and (len(e.label) > INLINE_LABEL or fan[e.parent] > 1):
            n = numbers.setdefault(e.label, len(numbers) + 1)
            marks[i] = f"({n})"
        elif e.label:
            marks[i] = e.label
    notes = []
    for label, n in numbers.items():
        notes += textwrap.wrap(
            f"({n}) {label}", 110, subsequent_indent="     ", break_on_hyphens=False
        )
    return marks, notes


Box = tuple[float, float, float, float]  # left, bottom, right, top in inches


def _overlap(a: Box, b: Box) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _label_spot(mark: str, a: Point, b: Point, placed: list[Box], boxes: list[Box]) -> Point:
    """Where on the segment a-b the label ``mark`` goes: the first of a few spots (from
    about two thirds down) where it covers no label placed before and no box; ``placed``
    gains its box."""
    width = _text_size(mark, LABEL_PT, MONO)[0] + 0.05
    height = LABEL_PT * 1.4 / 72.0
    spots = (0.62, 0.45, 0.78, 0.32, 0.88, 0.2)
    for t in spots:
        x, y = a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t
        box = (x - width / 2, y - height / 2, x + width / 2, y + height / 2)
        if not any(_overlap(box, other) for other in (*placed, *boxes)):
            break
    else:
        x, y = a[0] + (b[0] - a[0]) * spots[0], a[1] + (b[1] - a[1]) * spots[0]
        box = (x - width / 2, y - height / 2, x + width / 2, y + height / 2)
    placed.append(box)
    return x, y


def render(picture: Picture, path: Path | None = None, how: Layout = "auto") -> Any:
    """Draw ``picture``; save it to ``path`` (suffix picks the format) and return the
    matplotlib figure."""
    from matplotlib import rc_context
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch
    from matplotlib.path import Path as Curve

    measure(picture)
    xy, routes, kind = layout(picture, how)
    nodes = picture.nodes
    marks, notes = _notes(picture)
    bends = [x for route in routes for x, _ in route]  # arrows may pass outside the boxes
    left = min([xy[n][0] - nodes[n].width / 2 for n in nodes] + bends)
    right = max([xy[n][0] + nodes[n].width / 2 for n in nodes] + bends)
    top = max(xy[n][1] + nodes[n].height / 2 for n in nodes)
    bottom = min(xy[n][1] - nodes[n].height / 2 for n in nodes)
    note_h = len(notes) * LABEL_PT * 1.3 / 72.0
    note_w = max((_text_size(t, LABEL_PT, MONO)[0] for t in notes), default=0.0)
    margin = 0.12
    title_h = 0.28
    width = max(right - left, note_w) + 2 * margin
    height = (top - bottom) + title_h + note_h + 2 * margin + (0.1 if notes else 0)
    figure = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(figure)
    axes = figure.add_axes((0, 0, 1, 1))
    axes.set_xlim(left - margin, left - margin + width)
    axes.set_ylim(top + title_h + margin - height, top + title_h + margin)
    axes.set_axis_off()
    axes.text(
        left,
        top + title_h / 2 + 0.02,
        picture.title,
        fontsize=TITLE_PT,
        family=SERIF,
        style="italic",
        va="center",
    )
    placed: list[Box] = []
    boxes = {
        n: (
            xy[n][0] - b.width / 2,
            xy[n][1] - b.height / 2,
            xy[n][0] + b.width / 2,
            xy[n][1] + b.height / 2,
        )
        for n, b in nodes.items()
    }
    for i, route in enumerate(routes):
        if kind == "dot":  # Bezier pieces, then the straight last bit to the box
            codes = [Curve.MOVETO] + [Curve.CURVE4] * (len(route) - 2) + [Curve.LINETO]
        else:
            codes = [Curve.MOVETO] + [Curve.LINETO] * (len(route) - 1)
        axes.add_patch(
            FancyArrowPatch(
                path=Curve(route, codes),
                arrowstyle="-|>",
                mutation_scale=7,
                linewidth=0.7,
                color="0.25",
                shrinkA=0,
                shrinkB=0,
            )
        )
        mark = marks.get(i)
        if mark:
            if kind == "dot":
                (ax, ay) = (bx, by) = route[len(route) // 2]
            else:
                (ax, ay), (bx, by) = route[0], route[1]
            lx, ly = _label_spot(mark, (ax, ay), (bx, by), placed, list(boxes.values()))
            axes.text(
                lx,
                ly,
                mark,
                fontsize=LABEL_PT,
                family=MONO,
                ha="center",
                va="center",
                bbox={"boxstyle": "round,pad=0.12", "fc": "white", "ec": "none"},
            )
    for name, node in nodes.items():
        x, y = xy[name]
        w, h = node.width, node.height
        axes.add_patch(
            FancyBboxPatch(
                (x - w / 2, y - h / 2),
                w,
                h,
                boxstyle="round,pad=0,rounding_size=0.05",
                fc="0.88" if node.primitive else "white",
                ec="black",
                lw=0.6 if node.primitive else 0.9,
                ls=(0, (3, 2)) if node.dashed else "solid",
            )
        )
        ty = y + h / 2 - PAD - TITLE_PT * 0.62 / 72.0
        if node.details:
            axes.text(
                x - w / 2 + PAD,
                ty,
                node.title,
                fontsize=TITLE_PT,
                family=SERIF,
                weight="normal" if node.primitive else "bold",
                va="center",
            )
            detail = "\n".join(node.details)
            axes.text(
                x - w / 2 + PAD,
                ty - TITLE_PT * 0.7 / 72.0,
                detail,
                fontsize=DETAIL_PT,
                family=MONO,
                va="top",
                linespacing=1.1,
                color="0.15",
            )
        else:
            axes.text(
                x,
                y,
                node.title,
                fontsize=TITLE_PT,
                family=SERIF,
                ha="center",
                va="center",
                weight="normal" if node.primitive else "bold",
            )
    if notes:
        axes.text(
            left,
            bottom - 0.1,
            "\n".join(notes),
            fontsize=LABEL_PT,
            family=MONO,
            va="top",
            linespacing=1.2,
            color="0.1",
        )
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        suffix = path.suffix.lstrip(".").lower() or "png"
        # no date stamp in the file, so drawing the same hierarchy gives the same file
        stamp = {"Date": None} if suffix in ("svg", "pdf") else {}
        with rc_context({"svg.hashsalt": "palm"}):  # and the same ids inside it
            figure.savefig(
                str(path), format=suffix, dpi=200 if suffix == "png" else 100, metadata=stamp
            )
    return figure


def draw_hierarchy(
    hierarchy: Hierarchy,
    out: Path,
    task: Any | None = None,
    layout: Layout = "auto",
) -> Path:
    """``palm draw``: the lifted hierarchy, or with ``task`` its grounding there."""
    suffix = out.suffix.lower()
    if suffix not in (".svg", ".png", ".pdf"):
        raise ProblemsError(
            [Problem("command line", "--out", "expected a .svg, .png or .pdf file name", str(out))]
        )
    picture = lifted_picture(hierarchy) if task is None else grounded_picture(hierarchy, task)
    render(picture, out, layout)
    return out
