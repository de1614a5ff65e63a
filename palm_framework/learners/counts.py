"""The counts format that count-based learners (R-MAX, E3) export and load.

A learner's counts are, per tried ``(state, action)`` pair, how often it was tried and, per
outcome ``(next state, duration k)``, how often that outcome was seen and the reward summed
over those times.  Exported as JSON-able data (ids of the learner's space; the model files of
:mod:`palm_framework.transfer.store` rewrite them as keys)::

    {"format": "rmax-counts/1", "m": 5, "vmax": 10.0,
     "pairs": [{"state": 0, "action": 1, "n": 5,
                "outcomes": [{"next": 4, "k": 1, "count": 5, "reward_sum": 0.0}]}]}

``format`` names the learner whose estimates the counts are meant for; ``m`` and ``vmax`` are
informational (the loading learner's settings rule).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypedDict

__all__ = [
    "CountsData",
    "OutcomeCounts",
    "Pair",
    "PairCounts",
    "Tally",
    "counts_data",
    "read_counts",
]

Pair = tuple[int, int]
#: per (s', k): [count, summed reward]
Tally = dict[tuple[int, int], list[float]]


class OutcomeCounts(TypedDict):
    next: int
    k: int
    count: int
    reward_sum: float


class PairCounts(TypedDict):
    state: int
    action: int
    n: int
    outcomes: list[OutcomeCounts]


class CountsData(TypedDict):
    format: str
    m: int
    vmax: float
    pairs: list[PairCounts]


def counts_data(
    format: str, m: int, vmax: float, tries: Mapping[Pair, int], tallies: Mapping[Pair, Tally]
) -> CountsData:
    """Every pair's counts, pairs and outcomes in sorted order (so exports are stable)."""
    pairs: list[PairCounts] = [
        {
            "state": s,
            "action": a,
            "n": tries[(s, a)],
            "outcomes": [
                {"next": s2, "k": k, "count": int(c), "reward_sum": rsum}
                for (s2, k), (c, rsum) in sorted(tally.items())
            ],
        }
        for (s, a), tally in sorted(tallies.items())
    ]
    return {"format": format, "m": m, "vmax": vmax, "pairs": pairs}


def read_counts(
    data: Mapping[str, Any], format: str, what: str
) -> tuple[dict[Pair, int], dict[Pair, Tally]]:
    """The tries and tallies of exported counts; ValueError if ``data`` is not ``format``
    (``what`` names it in the message, e.g. "R-MAX counts") or a pair's ``n`` disagrees with
    its outcome counts."""
    if data.get("format") != format:
        raise ValueError(f"not {what}: format {data.get('format')!r}")
    tries: dict[Pair, int] = {}
    tallies: dict[Pair, Tally] = {}
    for entry in data["pairs"]:
        pair = (int(entry["state"]), int(entry["action"]))
        tally: Tally = {}
        for o in entry["outcomes"]:
            tally[(int(o["next"]), int(o["k"]))] = [int(o["count"]), float(o["reward_sum"])]
        n = int(entry["n"])
        if n != sum(c for c, _ in tally.values()) or n < 1:
            raise ValueError(f"pair {pair}: n={n} disagrees with its outcome counts")
        tries[pair] = n
        tallies[pair] = tally
    return tries, tallies
