"""Uniform random numbers fetched from a generator in blocks.

A planner that breaks ties or samples outcomes thousands of times per decision pays more for
``rng.random()``'s call overhead than for the numbers; fetching a block at a time and handing
them out one by one gives the same numbers in the same order (``rng.random(n)`` is ``n``
single draws) at a fraction of the cost.  The generator is advanced a block at a time, so
anything else drawing from the same generator sees it moved by whole blocks.
"""

from __future__ import annotations

import numpy as np

__all__ = ["BLOCK", "BufferedDraws"]

#: Uniform draws fetched from the generator at a time.
BLOCK = 4096


class BufferedDraws:
    """Uniform draws in [0, 1) from ``rng``, fetched ``block`` at a time.

    A hot loop may read :attr:`values` and :attr:`at` into locals, call :meth:`refill` when
    ``at`` reaches the end, and store ``at`` back: the stream stays the same.
    """

    __slots__ = ("at", "block", "rng", "values")

    def __init__(self, rng: np.random.Generator, block: int = BLOCK) -> None:
        if block < 1:
            raise ValueError(f"block must be at least 1, got {block}")
        self.rng = rng
        self.block = block
        #: the current block; ``values[at:]`` are not handed out yet
        self.values: list[float] = []
        self.at = 0

    def refill(self) -> list[float]:
        """Fetch the next block (the rest of the current one is dropped) and return it."""
        self.values = self.rng.random(self.block).tolist()
        self.at = 0
        return self.values

    def draw(self) -> float:
        """The next uniform draw in [0, 1)."""
        if self.at >= len(self.values):
            self.refill()
        u = self.values[self.at]
        self.at += 1
        return u

    def shuffled(self, n: int) -> list[int]:
        """A uniformly random permutation of ``range(n)`` (Fisher-Yates on these draws)."""
        order = list(range(n))
        for i in range(n - 1, 0, -1):
            j = int(self.draw() * (i + 1))
            order[i], order[j] = order[j], order[i]
        return order
