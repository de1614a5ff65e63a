"""Episodes as pictures: one frame per step, captioned with the subtask path that chose it.

A frame is the task's ``render_rgb`` picture (an optional capability of a task, see
:class:`palm_framework.protocols.RendersRGB`) with a caption strip below.  Frames are kept
as RGB arrays and only turned into a GIF (animated) or a PNG (a contact sheet) when saved,
with Pillow, so recording costs one ``render_rgb`` call per step and nothing in the
learning loop changes: the recorder is the agent's ``on_step`` observer.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from palm_framework.agent.episode import run_episode
from palm_framework.errors import Problem, ProblemsError
from palm_framework.protocols import RendersRGB

#: milliseconds a frame is shown in a GIF; the last one stays longer
FRAME_MS = 350
LAST_FRAME_MS = 2000
CAPTION_SIZE = 12


@dataclass(frozen=True)
class Frame:
    """One picture of an episode and what it says."""

    image: np.ndarray  # height x width x 3, uint8
    caption: str


@dataclass
class Recording:
    """The frames of one episode and its outcome."""

    frames: list[Frame]
    steps: int
    reward: float
    reached_goal: bool

    @property
    def summary(self) -> str:
        shown = len(self.frames) - 1
        more = f" (first {shown} shown)" if shown < self.steps else ""
        goal = "goal reached" if self.reached_goal else "goal not reached"
        return f"{self.steps} steps{more}, reward {self.reward:+.3f}, {goal}"


def require_rgb(task: Any, where: str) -> RendersRGB:
    """``task`` if it can draw itself; otherwise a problem saying which capability is
    missing (exit status 2 on the command line)."""
    if not isinstance(task, RendersRGB):
        raise ProblemsError(
            [
                Problem(
                    where,
                    "",
                    f"the {getattr(task, 'domain', '?')} task cannot draw itself: it lacks the "
                    "optional capability render_rgb (see palm_framework.protocols.RendersRGB); "
                    "use palm play without --out for its text rendering",
                )
            ]
        )
    return task


def record_episode(
    agent: Any, task: Any, env_rng: np.random.Generator, max_frames: int = 200
) -> Recording:
    """Run one episode of ``agent`` and keep a frame of the start and of each of its first
    ``max_frames`` steps; the episode itself runs to its end."""
    drawer = require_rgb(task, "episode pictures")
    frames = [Frame(drawer.render_rgb(task.initial_state()), "start")]
    count = 0

    def observe(stack: list[str], action: Any, state: Any, reward: float) -> None:
        nonlocal count
        count += 1
        if count <= max_frames:
            path = " > ".join([*stack, str(action)])
            frames.append(Frame(drawer.render_rgb(state), f"{count}: {path}  ({reward:+g})"))

    previous = agent.on_step
    agent.on_step = observe
    try:
        result = run_episode(agent, env_rng)
    finally:
        agent.on_step = previous
    return Recording(frames, result.steps, result.reward, result.reached_goal)


def _wrap(text: str, width: int, draw: Any, font: Any) -> list[str]:
    """Break ``text`` at `` > `` (then at spaces) so each line fits ``width`` pixels."""
    words = text.replace(" > ", " >\u00a0").split(" ")
    lines: list[str] = []
    for word in words:
        word = word.replace("\u00a0", " ")
        trial = f"{lines[-1]} {word}" if lines else word
        if lines and draw.textlength(trial, font=font) <= width:
            lines[-1] = trial
        else:
            lines.append(word)
    return lines


def captioned(frame: Frame, lines: int = 2) -> Any:
    """The frame as a Pillow image with its caption in a white strip of ``lines`` lines."""
    from PIL import Image, ImageDraw

    from palm_framework.domains.rgb import INK, PAPER, font

    top = Image.fromarray(frame.image)
    face = font(CAPTION_SIZE)
    probe = ImageDraw.Draw(top)
    text = _wrap(frame.caption, top.width - 12, probe, face)[:lines]
    out = Image.new("RGB", (top.width, top.height + 6 + (CAPTION_SIZE + 4) * lines), PAPER)
    out.paste(top, (0, 0))
    draw = ImageDraw.Draw(out)
    for i, line in enumerate(text):
        draw.text((6, top.height + 2 + (CAPTION_SIZE + 4) * i), line, fill=INK, font=face)
    return out


def _caption_lines(frames: list[Frame]) -> int:
    """Lines the longest caption needs (at most 3), so every frame has the same size."""
    from PIL import Image, ImageDraw

    from palm_framework.domains.rgb import font

    width = frames[0].image.shape[1] - 12
    draw = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    face = font(CAPTION_SIZE)
    return min(3, max(len(_wrap(f.caption, width, draw, face)) for f in frames))


def shrunk(frames: list[Frame], max_width: int) -> list[Frame]:
    """``frames`` scaled down to at most ``max_width`` pixels wide (a large grid's frames
    would make a heavy page)."""
    from PIL import Image

    width = frames[0].image.shape[1]
    if width <= max_width:
        return frames
    height = round(frames[0].image.shape[0] * max_width / width)
    return [
        Frame(
            np.asarray(
                Image.fromarray(f.image).resize((max_width, height), Image.Resampling.LANCZOS)
            ),
            f.caption,
        )
        for f in frames
    ]


def gif_bytes(frames: list[Frame], max_width: int | None = None) -> bytes:
    """An animated GIF of ``frames`` that loops; the last frame lingers.  With
    ``max_width``, wider frames are scaled down first (their captions keep their size)."""
    if max_width is not None:
        frames = shrunk(frames, max_width)
    lines = _caption_lines(frames)
    images = [captioned(f, lines) for f in frames]
    durations = [FRAME_MS] * (len(images) - 1) + [LAST_FRAME_MS]
    buffer = io.BytesIO()
    images[0].save(
        buffer,
        format="GIF",
        save_all=True,
        append_images=images[1:],
        duration=durations,
        loop=0,
        optimize=False,
    )
    return buffer.getvalue()


def sheet_png(frames: list[Frame], columns: int = 6) -> bytes:
    """A PNG contact sheet: the frames in reading order, ``columns`` to a row."""
    from PIL import Image

    lines = _caption_lines(frames)
    images = [captioned(f, lines) for f in frames]
    w, h = images[0].size
    cols = min(columns, len(images))
    rows = -(-len(images) // cols)
    gap = 6
    sheet = Image.new("RGB", (cols * w + (cols - 1) * gap, rows * h + (rows - 1) * gap), "white")
    for i, image in enumerate(images):
        sheet.paste(image, ((i % cols) * (w + gap), (i // cols) * (h + gap)))
    buffer = io.BytesIO()
    sheet.save(buffer, format="PNG", optimize=True)
    return buffer.getvalue()


def save_frames(frames: list[Frame], path: Path) -> Path:
    """Write ``frames`` to ``path``: ``.gif`` animated, ``.png`` a contact sheet."""
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".png"):
        raise ProblemsError(
            [Problem("command line", "--out", "expected a .gif or .png file name", str(path))]
        )
    data = gif_bytes(frames) if suffix == ".gif" else sheet_png(frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def play_to_file(
    agent: Any,
    task: Any,
    env_rng: np.random.Generator,
    out: Path,
    max_frames: int,
    label: str,
    train: int = 0,
) -> str:
    """``palm play --out``: check that the task can draw itself and ``out`` names a GIF or
    PNG, learn ``train`` episodes, then record the next one into ``out``; the line saying
    what was written."""
    require_rgb(task, "command line")
    if out.suffix.lower() not in (".gif", ".png"):
        raise ProblemsError(
            [Problem("command line", "--out", "expected a .gif or .png file name", str(out))]
        )
    for _ in range(train):
        run_episode(agent, env_rng)
    recording = record_episode(agent, task, env_rng, max_frames)
    save_frames(recording.frames, out)
    return f"{label}: {recording.summary} -> {out}"
