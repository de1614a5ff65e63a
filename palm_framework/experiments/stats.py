"""Means with 95% confidence intervals (Student's t), without a statistics dependency."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

# Two-sided 95% critical values of Student's t by degrees of freedom.
_T95 = {
    1: 12.706,
    2: 4.303,
    3: 3.182,
    4: 2.776,
    5: 2.571,
    6: 2.447,
    7: 2.365,
    8: 2.306,
    9: 2.262,
    10: 2.228,
    11: 2.201,
    12: 2.179,
    13: 2.160,
    14: 2.145,
    15: 2.131,
    16: 2.120,
    17: 2.110,
    18: 2.101,
    19: 2.093,
    20: 2.086,
    21: 2.080,
    22: 2.074,
    23: 2.069,
    24: 2.064,
    25: 2.060,
    26: 2.056,
    27: 2.052,
    28: 2.048,
    29: 2.045,
    30: 2.042,
    40: 2.021,
    60: 2.000,
    120: 1.980,
}


def t_critical(df: int) -> float:
    """The 95% two-sided t value for ``df`` degrees of freedom (conservative between rows)."""
    if df < 1:
        return math.inf
    for row in sorted(_T95):
        if df <= row:
            return _T95[row] if df == row else _T95[max(r for r in _T95 if r <= df)]
    return 1.960


@dataclass(frozen=True)
class MeanCI:
    """A mean and the half-width of its 95% confidence interval."""

    mean: float
    half_width: float
    n: int

    def __str__(self) -> str:
        return f"{self.mean:.3f} ± {self.half_width:.3f}"


def mean_ci(values: Sequence[float]) -> MeanCI:
    n = len(values)
    if n == 0:
        return MeanCI(math.nan, math.nan, 0)
    mean = sum(values) / n
    if n == 1:
        return MeanCI(mean, math.inf, 1)
    var = sum((v - mean) ** 2 for v in values) / (n - 1)
    return MeanCI(mean, t_critical(n - 1) * math.sqrt(var / n), n)


def mean_ci_over_trials(groups: Sequence[Sequence[float]]) -> MeanCI:
    """The mean over trials of each trial's mean, with a 95% interval over the trial means;
    with a single trial, over its values (so one trial still says how spread they are)."""
    groups = [g for g in groups if len(g)]
    if len(groups) == 1:
        return mean_ci(groups[0])
    return mean_ci([sum(g) / len(g) for g in groups])
