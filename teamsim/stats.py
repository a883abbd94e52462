"""Means with 95 % intervals over seeds, and how many seeds hold an ordering.

Intervals are Student-t intervals on the mean (two-sided 95 %); the quantiles are tabulated
here rather than pulling in scipy for one function.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

# two-sided 95 % quantiles of Student's t, by degrees of freedom
_T95 = {
    1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
    9: 2.262, 10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 16: 2.120,
    17: 2.110, 18: 2.101, 19: 2.093, 20: 2.086, 25: 2.060, 30: 2.042, 40: 2.021, 60: 2.000,
    120: 1.980,
}  # fmt: skip


def t95(df: int) -> float:
    """The 97.5 % quantile of t with ``df`` degrees of freedom (conservative between rows)."""
    if df < 1:
        raise ValueError("df: needs at least one degree of freedom")
    for k in sorted(_T95):
        if df <= k:
            return _T95[k] if df == k else _T95[max(j for j in _T95 if j <= df)]
    return 1.960


def mean_ci(values: Sequence[float]) -> tuple[float, float | None, float | None]:
    """(mean, low, high) of the 95 % interval on the mean; no interval from one value."""
    n = len(values)
    if n == 0:
        raise ValueError("values: need at least one")
    mean = math.fsum(values) / n
    if n < 2:
        return mean, None, None
    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (n - 1))
    half = t95(n - 1) * sd / math.sqrt(n)
    return mean, mean - half, mean + half


def ordered(values: Sequence[float | None]) -> bool:
    """Is every value present and strictly smaller than the one before it?"""
    if any(v is None for v in values):
        return False
    return all(b < a for a, b in itertools.pairwise(values))  # type: ignore[operator]


def seeds_holding(per_seed: Sequence[Sequence[float | None]]) -> int:
    """How many seeds' rows (one value per case, in the expected descending order) hold."""
    return sum(1 for row in per_seed if ordered(row))
