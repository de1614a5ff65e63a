"""Exact yardsticks from a toy-text env's own ``P`` table, by value iteration.

``P[s][a] = [(probability, next state, reward, terminated), ...]``: a terminated outcome
ends the episode (its value is its reward).  :func:`optimal_values` gives the optimal
expected return of every state, over an unbounded horizon or within ``horizon`` steps (an
env's ``TimeLimit``); :func:`start_mean` weighs them by the env's start distribution.
Written against the table alone, so it checks the framework rather than reusing it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

Table = Mapping[int, Mapping[int, Sequence[tuple[float, int, float, bool]]]]


def arrays(table: Table) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The table as padded arrays ``(p, next, reward, continues)`` of shape ``(S, A, K)``."""
    n_states = len(table)
    n_actions = max(len(table[s]) for s in table)
    width = max(len(outs) for s in table for outs in table[s].values())
    p = np.zeros((n_states, n_actions, width))
    nxt = np.zeros((n_states, n_actions, width), dtype=np.int64)
    reward = np.zeros((n_states, n_actions, width))
    cont = np.zeros((n_states, n_actions, width))
    for s in range(n_states):
        for a, outcomes in table[s].items():
            for k, (prob, ns, r, done) in enumerate(outcomes):
                p[s, a, k], nxt[s, a, k], reward[s, a, k] = prob, ns, r
                cont[s, a, k] = 0.0 if done else 1.0
    return p, nxt, reward, cont


def optimal_values(
    table: Table,
    *,
    gamma: float = 1.0,
    horizon: int | None = None,
    reward: Callable[[int, int, float, bool], float] | None = None,
    tolerance: float = 1e-10,
    max_sweeps: int = 1_000_000,
) -> np.ndarray:
    """The optimal expected (discounted) return of every state.

    With ``horizon``, within that many steps (a step cap ends the episode with nothing
    more); without, until termination, iterated to ``tolerance``.  ``reward(s, s', r,
    terminated)`` replaces the table's reward (e.g. 1 on reaching the goal: the success
    probability).
    """
    p, nxt, r, cont = arrays(table)
    if reward is not None:
        given = r.copy()
        for s, a, k in np.ndindex(*p.shape):
            r[s, a, k] = reward(s, int(nxt[s, a, k]), float(given[s, a, k]), not cont[s, a, k])
    v = np.zeros(p.shape[0])
    sweeps = horizon if horizon is not None else max_sweeps
    for _ in range(sweeps):
        q = (p * (r + gamma * cont * v[nxt])).sum(axis=2)
        new = q.max(axis=1)
        if horizon is None and np.max(np.abs(new - v)) < tolerance:
            return new
        v = new
    return v


def start_mean(env: Any, values: np.ndarray) -> float:
    """The mean of ``values`` over the env's start distribution (``initial_state_distrib``)."""
    dist = np.asarray(env.unwrapped.initial_state_distrib, dtype=float)
    return float(dist @ values)


def optimal_policy_values(
    table: Table, policy: Sequence[int], *, horizon: int | None = None, gamma: float = 1.0
) -> np.ndarray:
    """The expected return of every state under a fixed ``policy`` (state -> action)."""
    p, nxt, r, cont = arrays(table)
    index = np.arange(p.shape[0])
    chosen = np.asarray(policy)
    p, nxt, r, cont = p[index, chosen], nxt[index, chosen], r[index, chosen], cont[index, chosen]
    v = np.zeros(p.shape[0])
    for _ in range(horizon if horizon is not None else 1_000_000):
        new = (p * (r + gamma * cont * v[nxt])).sum(axis=1)
        if horizon is None and np.max(np.abs(new - v)) < 1e-10:
            return new
        v = new
    return v
