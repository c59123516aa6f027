"""Mean and 95 % confidence interval (Student t) over independent runs."""

from __future__ import annotations

import math
from collections.abc import Sequence

# two-sided 95 % quantiles t_{0.975, df} for df = 1..30; beyond, the normal 1.96 is within 2 %
_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def t975(df: int) -> float:
    if df < 1:
        raise ValueError(f"degrees of freedom must be >= 1, got {df}")
    return _T975[df - 1] if df <= len(_T975) else 1.96


def mean_ci95(values: Sequence[float]) -> dict[str, float | list[float]]:
    """{"mean": m, "ci95": [lo, hi]}; one value gives a zero-width interval."""
    if not values:
        raise ValueError("no values to summarise")
    n = len(values)
    m = sum(values) / n
    if n == 1:
        return {"mean": m, "ci95": [m, m]}
    sd = math.sqrt(sum((v - m) ** 2 for v in values) / (n - 1))
    half = t975(n - 1) * sd / math.sqrt(n)
    return {"mean": m, "ci95": [m - half, m + half]}
