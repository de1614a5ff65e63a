"""The array kernels of R-MAXQ's solvers: value iteration, the greedy choice, option models.

A subtask's decisions are *pairs* (a state and one applicable child), grouped by state in
order; each pair has a reward (ends folded in) and up to K successors in the domain, as
padded ``(pairs, K)`` arrays with weight 0 in the padding.  These functions know nothing of
ground states or hierarchies: ``rmaxq_solver`` builds their arrays.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from palm_framework.baselines.primitive_models import Row
from palm_framework.util.ties import TIE_TOLERANCE

#: Option-model weights below this are dropped.
PRUNE = 1e-12


def segments(pair_state: np.ndarray) -> np.ndarray:
    """The first pair of each state that has pairs (``pair_state`` is sorted)."""
    return np.flatnonzero(np.r_[True, pair_state[1:] != pair_state[:-1]])


def value_iteration(
    reward: np.ndarray,
    successor: np.ndarray,
    weight: np.ndarray,
    pair_state: np.ndarray,
    values: np.ndarray,
    max_delta: float,
    max_sweeps: int,
) -> np.ndarray:
    """Bellman sweeps from ``values`` (updated in place) until no value moves by
    ``max_delta`` or ``max_sweeps`` sweeps; returns the final Q of every pair."""
    starts = segments(pair_state)
    has = pair_state[starts]
    for _ in range(max_sweeps):
        q = reward + (weight * values[successor]).sum(axis=1)
        best = np.maximum.reduceat(q, starts)
        change = np.max(np.abs(best - values[has]))
        values[has] = best
        if change < max_delta:
            break
    return reward + (weight * values[successor]).sum(axis=1)


def greedy(
    pair_state: np.ndarray,
    q: np.ndarray,
    previous: np.ndarray,
    n_states: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Per state, a pair with the best Q (-1 for a state without pairs): the ``previous``
    choice while it is still among the best, else one of the best uniformly at random."""
    starts = segments(pair_state)
    segment = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, len(q)]))
    top = np.maximum.reduceat(q, starts)[segment]
    tied = q >= top - TIE_TOLERANCE * np.maximum(1.0, np.abs(top))
    keys = rng.random(len(q))
    kept = previous[previous >= 0]
    keys[kept[tied[kept]]] = 2.0
    keys[~tied] = -1.0
    picked = np.flatnonzero(keys == np.maximum.reduceat(keys, starts)[segment])
    _, first = np.unique(segment[picked], return_index=True)
    chosen = picked[first]
    choice = np.full(n_states, -1, dtype=np.int64)
    choice[pair_state[chosen]] = chosen
    return choice


def option_rows(
    ends: np.ndarray,
    weights: np.ndarray,
    reward: np.ndarray,
    imagined: np.ndarray,
    position: np.ndarray,
    ending: np.ndarray,
    known: Mapping[int, Row],
) -> list[Row]:
    """The option model rows of n states under fixed choices, solving ``X = B + M X``.

    Row i of ``ends``/``weights`` (padded with -1/0) is state i's chosen child row; an end
    is one of the n states (``position[end] >= 0``), a state where the subtask ends
    (``ending``), or a state already solved, whose row in ``known`` is folded in.
    """
    n = len(reward)
    r, z = reward.copy(), imagined.copy()
    valid = ends >= 0
    safe = np.where(valid, ends, 0)
    inside = valid & (position[safe] >= 0)
    ending = valid & ending
    outside = valid & ~inside & ~ending
    at, end, mass = [np.nonzero(ending)[0]], [ends[ending]], [weights[ending]]
    for i, k in zip(*np.nonzero(outside), strict=True):
        row, w = known[int(ends[i, k])], float(weights[i, k])
        r[i] += w * row.reward
        z[i] += w * row.imagined
        at.append(np.full(len(row.ends), i))
        end.append(row.ends)
        mass.append(w * row.weights)
    cols, inverse = np.unique(np.concatenate(end), return_inverse=True)
    b: np.ndarray = np.zeros((n, 2 + len(cols)))
    b[:, 0], b[:, 1] = r, z
    np.add.at(b, (np.concatenate(at), 2 + inverse), np.concatenate(mass))
    if inside.any():
        a = np.eye(n)
        ii, kk = np.nonzero(inside)
        np.add.at(a, (ii, position[ends[ii, kk]]), -weights[ii, kk])
        b = np.linalg.solve(a, b)  # gamma < 1 folded into the weights: I - M is regular
    p = b[:, 2:]
    out = []
    for i in range(n):
        keep = p[i] > PRUNE
        out.append(Row(float(b[i, 0]), float(b[i, 1]), cols[keep], p[i][keep]))
    return out


def reaching(marked: np.ndarray, source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``marked`` and every state with a path to one of them along edges source -> target."""
    reached = marked.copy()
    count = int(reached.sum())
    while True:
        reached[source[reached[target]]] = True
        now = int(reached.sum())
        if now == count:
            return reached
        count = now
