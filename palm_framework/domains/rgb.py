"""Pictures of Taxi and Cleanup states as RGB arrays: their ``render_rgb`` capability.

Drawn with Pillow (which matplotlib already brings) on a plain raster, so a frame costs a
millisecond or two and needs no display.  Every thing is told apart by shape and letter as
well as by color, so the pictures read in greyscale and on paper: depots carry their
letter, the goal depot a thick frame, blocks their shape and color initial, rooms the
initial of their color on a wall cell.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from PIL import ImageDraw, ImageFont

    from palm_framework.domains.cleanup import CleanupTask
    from palm_framework.domains.taxi import TaxiTask
    from palm_framework.state import State

#: Saturated colors, chosen to differ in lightness too (so greyscale keeps them apart).
PALETTE: dict[str, tuple[int, int, int]] = {
    "red": (204, 65, 37),
    "green": (106, 168, 79),
    "blue": (61, 133, 198),
    "yellow": (241, 194, 50),
    "magenta": (166, 77, 121),
    "gray": (160, 160, 160),
}
DEPOT_COLORS = {"R": "red", "G": "green", "B": "blue", "Y": "yellow"}
INK = (20, 20, 20)
PAPER = (255, 255, 255)
GRID = (205, 205, 205)
WALL = (70, 70, 70)
TAXI = (250, 200, 40)


@cache
def font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """Pillow's built-in scalable font (no font file needed)."""
    from PIL import ImageFont

    return ImageFont.load_default(size=size)


def tint(color: tuple[int, int, int], amount: float) -> tuple[int, int, int]:
    """``color`` mixed with white: ``amount`` 0 keeps it, 1 gives white."""
    r, g, b = (round(c + (255 - c) * amount) for c in color)
    return (r, g, b)


def _canvas(width: int, height: int) -> tuple[Any, ImageDraw.ImageDraw]:
    from PIL import Image, ImageDraw

    image = Image.new("RGB", (width, height), PAPER)
    return image, ImageDraw.Draw(image)


def _centered(
    draw: ImageDraw.ImageDraw,
    xy: tuple[float, float],
    text: str,
    size: int,
    fill: tuple[int, int, int] = INK,
) -> None:
    draw.text(xy, text, fill=fill, font=font(size), anchor="mm")


# --------------------------------------------------------------------------- Taxi

TAXI_CELL = 64
_MARGIN = 8


def taxi_rgb(task: TaxiTask, state: State) -> np.ndarray:
    """Taxi: walls as thick lines, depots as tinted squares with their letter, the goal
    depot of each passenger framed, waiting passengers as numbered discs, the taxi as a
    rounded box holding the numbers of its riders; a line per passenger below the grid."""
    from palm_framework.domains.taxi import SOUTH, WEST

    c, m = TAXI_CELL, _MARGIN
    w, h = task.width, task.height
    lines = 1 + len(task.passenger_names)
    image, draw = _canvas(w * c + 2 * m, h * c + 2 * m + 18 * lines + 6)
    v = state.values

    def box(x: int, y: int) -> tuple[int, int, int, int]:
        top = m + (h - 1 - y) * c
        return m + x * c, top, m + (x + 1) * c, top + c

    goals: dict[str, list[int]] = {}
    riders: list[int] = []
    waiting: dict[tuple[int, int], list[int]] = {}
    base = 3 if task.fuel else 2
    for i, _ in enumerate(task.passenger_names):
        b = base + 5 * i
        goals.setdefault(v[b + 3], []).append(i)
        if v[b + 2]:
            riders.append(i)
        else:
            waiting.setdefault((v[b], v[b + 1]), []).append(i)
    for x in range(w):
        for y in range(h):
            draw.rectangle(box(x, y), outline=GRID, width=1)
    for name, (x, y) in task.depots.items():
        x0, y0, x1, y1 = box(x, y)
        color = PALETTE[DEPOT_COLORS.get(name, "gray")]
        draw.rectangle((x0 + 2, y0 + 2, x1 - 2, y1 - 2), fill=tint(color, 0.55))
        _centered(draw, (x0 + 15, y0 + 17), name, 15)
        if name in goals:
            draw.rectangle((x0 + 3, y0 + 3, x1 - 3, y1 - 3), outline=INK, width=4)
            who = "" if len(task.passenger_names) == 1 else " " + ",".join(map(str, goals[name]))
            label = "goal" + who
            tab = draw.textlength(label, font=font(10)) + 8
            draw.rectangle((x1 - 3 - tab, y0 + 3, x1 - 3, y0 + 17), fill=INK)
            _centered(draw, (x1 - 3 - tab / 2, y0 + 10), label, 10, PAPER)
    if task.station is not None:
        x0, y0, x1, y1 = box(*task.station)
        draw.rectangle((x0 + 2, y0 + 2, x1 - 2, y1 - 2), fill=(225, 225, 225))
        _centered(draw, (x0 + 12, y0 + 12), "F", 16)
    for (x, y), numbers in waiting.items():
        x0, y0, x1, y1 = box(x, y)
        for k, i in enumerate(numbers[:3]):
            cx, cy = x0 + 13 + 13 * k, y1 - 12
            draw.ellipse((cx - 8, cy - 8, cx + 8, cy + 8), fill=PAPER, outline=INK, width=2)
            _centered(draw, (cx, cy), str(i), 11)
    x0, y0, x1, y1 = box(v[0], v[1])
    draw.rounded_rectangle(
        (x0 + 24, y0 + 26, x1 - 5, y1 - 5), radius=6, fill=TAXI, outline=INK, width=2
    )
    _centered(draw, (x0 + 44, y0 + 34), "taxi", 9)
    if riders:
        _centered(draw, (x0 + 44, y0 + 48), ",".join(map(str, riders)), 14)
    for x, y, move in task.blocked:  # inner walls and the border, once each
        if move == SOUTH:
            bx0, _, bx1, by1 = box(x, y)
            draw.line((bx0 - 2, by1, bx1 + 2, by1), fill=INK, width=4)
        elif move == WEST:
            bx0, by0, _, by1 = box(x, y)
            draw.line((bx0, by0 - 2, bx0, by1 + 2), fill=INK, width=4)
    draw.line((m - 2, m, w * c + m + 2, m), fill=INK, width=4)  # north border
    draw.line((w * c + m, m, w * c + m, h * c + m), fill=INK, width=4)  # east border
    text_y = h * c + 2 * m + 2
    status = f"taxi ({v[0]}, {v[1]})" + (f"  fuel {v[2]}/{task.fuel}" if task.fuel else "")
    draw.text((m, text_y), status, fill=INK, font=font(13))
    for i in range(len(task.passenger_names)):
        b = base + 5 * i
        where = "in taxi" if v[b + 2] else f"at ({v[b]}, {v[b + 1]})"
        draw.text(
            (m, text_y + 18 * (i + 1)), f"{i}: {where}, goal {v[b + 3]}", fill=INK, font=font(13)
        )
    return np.asarray(image)


# --------------------------------------------------------------------------- Cleanup

CLEANUP_CELL = 44
_ARROW = {
    "north": ((0, -1), (-1, 1), (1, 1)),
    "south": ((0, 1), (-1, -1), (1, -1)),
    "east": ((1, 0), (-1, -1), (-1, 1)),
    "west": ((-1, 0), (1, -1), (1, 1)),
}


def cleanup_rgb(task: CleanupTask, state: State) -> np.ndarray:
    """Cleanup: walls dark, doors light grey, rooms tinted with their color and its
    initial on their top-left wall cell; blocks by shape (bag a disc, backpack a rounded
    box, chair a triangle, basket a diamond) with their color's initial, targets with a
    thick outline; the agent as a black arrow-head facing its direction."""
    from palm_framework.domains.cleanup import TARGET_SHAPES

    c, m = CLEANUP_CELL, _MARGIN
    w, h = task.width, task.height
    image, draw = _canvas(w * c + 2 * m, h * c + 2 * m)
    v = state.values

    def box(x: int, y: int) -> tuple[int, int, int, int]:
        top = m + (h - 1 - y) * c
        return m + x * c, top, m + (x + 1) * c, top + c

    doors = set(task.doors)
    for x in range(w):
        for y in range(h):
            if (x, y) in task.walls:
                draw.rectangle(box(x, y), fill=WALL)
            elif (x, y) in doors:
                draw.rectangle(box(x, y), fill=(215, 215, 215), outline=GRID)
            else:
                room = task.room_at(x, y)
                fill = tint(PALETTE.get(room.color, PALETTE["gray"]), 0.72) if room else PAPER
                draw.rectangle(box(x, y), fill=fill, outline=GRID)
    for room in task.rooms:
        x0, y0, x1, y1 = box(room.left, room.top)
        _centered(draw, ((x0 + x1) / 2, (y0 + y1) / 2), room.color[0].upper(), 18, PAPER)
    for b in range(3, len(v), 4):
        x0, y0, x1, y1 = box(v[b], v[b + 1])
        _block(draw, (x0, y0, x1, y1), v[b + 2], v[b + 3], v[b + 2] in TARGET_SHAPES)
    x0, y0, x1, y1 = box(v[0], v[1])
    cx, cy, r = (x0 + x1) / 2, (y0 + y1) / 2, c * 0.36
    tip, left, right = _ARROW[v[2]]
    draw.polygon(
        [
            (cx + r * tip[0], cy + r * tip[1]),
            (cx + r * left[0] * 0.8, cy + r * left[1] * 0.8),
            (cx, cy),
            (cx + r * right[0] * 0.8, cy + r * right[1] * 0.8),
        ],
        fill=INK,
    )
    return np.asarray(image)


def _block(
    draw: ImageDraw.ImageDraw, cell: Sequence[int], shape: str, color: str, target: bool
) -> None:
    x0, y0, x1, y1 = cell
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    r = (x1 - x0) * 0.36
    fill = PALETTE.get(color, PALETTE["gray"])
    width = 4 if target else 1
    if shape == "bag":
        draw.ellipse((cx - r, cy - r, cx + r, cy + r), fill=fill, outline=INK, width=width)
    elif shape == "backpack":
        draw.rounded_rectangle(
            (cx - r, cy - r, cx + r, cy + r), radius=r * 0.4, fill=fill, outline=INK, width=width
        )
    elif shape == "chair":
        draw.polygon(
            [(cx, cy - r), (cx - r, cy + r), (cx + r, cy + r)], fill=fill, outline=INK, width=width
        )
    else:
        draw.polygon(
            [(cx, cy - r), (cx + r, cy), (cx, cy + r), (cx - r, cy)],
            fill=fill,
            outline=INK,
            width=width,
        )
    light = sum(fill) / 3 > 140
    _centered(
        draw,
        (cx, cy + (r * 0.25 if shape == "chair" else 0)),
        color[0].upper(),
        13,
        INK if light else PAPER,
    )
