"""Which (start, program) rows an evaluation scores, and how sure its accuracies are.

Exhaustive scoring has starts × 2^k rows: at horizon 5 on a 60-BP held-out run that is 1,824
rows, at horizon 10 already 58,000, at 16 about 3.7 million (each of k predicted steps).
`choose_rows` keeps every row while there are at most `max_rows`; beyond, it draws programs
(without replacement, the same programs for every start, so the row layout of
`evaluate.ProgramErrors` stays starts × programs) and, when even `min_programs` per start would
exceed the budget, starts as well — all from one seed.

Intervals. The rows of one start share its context and its true state, so their hits are
correlated: a model that is lost at one start misses most of its programs. The interval to
quote is therefore a percentile bootstrap over *starts* (each resampled start brings all its
programs along), which also covers the program sampling when programs were drawn. The Wilson
score interval treats the rows as independent draws; it is given beside, and it is too narrow
whenever the starts disagree.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.efsm.models.forecaster import FloatArray, IntArray, all_programs

#: Rows scored exhaustively at most: horizon 5 and 8 stay exhaustive on 60 held-out BPs,
#: horizon 10 (58,000 rows) is sampled down to about 280 programs per start.
DEFAULT_MAX_ROWS = 16_384
MIN_PROGRAMS = 64  # fewer programs per start would leave most first decisions unexplored
LEVEL = 0.95
Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile
RESAMPLES = 2000


@dataclass(frozen=True)
class RowSample:
    programs: IntArray  # (P, k) in binary order
    starts: list[int]
    of_programs: int  # 2^k
    of_starts: int
    seed: int

    @property
    def exhaustive(self) -> bool:
        return len(self.programs) == self.of_programs and len(self.starts) == self.of_starts

    def block(self) -> dict[str, Any]:
        """The report's "sampled" entry."""
        return {"programs": len(self.programs), "of_programs": self.of_programs,
                "starts": len(self.starts), "of_starts": self.of_starts,
                "exhaustive": self.exhaustive, "seed": self.seed}


def choose_rows(starts: Sequence[int], horizon: int, max_rows: int = DEFAULT_MAX_ROWS,
                seed: int = 0) -> RowSample:
    """Every row when starts × 2^horizon ≤ max_rows, else programs (and starts) drawn."""
    if not starts:
        raise ValueError("no starting branching points to evaluate from")
    if max_rows < 1:
        raise ValueError(f"max_rows must be ≥ 1, got {max_rows}")
    n_prog = 2**horizon
    chosen = list(starts)
    if len(chosen) * n_prog <= max_rows:
        return RowSample(all_programs(horizon), chosen, n_prog, len(chosen), seed)
    rng = np.random.default_rng(seed)
    per_start = min(n_prog, max(max_rows // len(chosen), MIN_PROGRAMS))
    if len(chosen) * per_start > max_rows:
        keep = max(1, max_rows // per_start)
        picked = np.sort(rng.choice(len(chosen), size=keep, replace=False))
        chosen = [chosen[int(i)] for i in picked]
    codes = np.sort(rng.choice(n_prog, size=per_start, replace=False)).astype(np.int64)
    programs = ((codes[:, None] >> np.arange(horizon - 1, -1, -1)) & 1).astype(np.int64)
    return RowSample(programs, chosen, n_prog, len(starts), seed)


def wilson(successes: float, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a proportion of n independent trials."""
    if n < 1:
        raise ValueError("a proportion of no trial has no interval")
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))


def bootstrap_starts(hits: npt.NDArray[np.bool_] | FloatArray, n_starts: int,
                     resamples: int = RESAMPLES, seed: int = 0,
                     level: float = LEVEL) -> FloatArray:
    """(k, 2) percentile intervals of the mean per step of `hits` (S·P, k), rows grouped in
    S consecutive blocks of P (one block per start), the blocks resampled with replacement."""
    rows, k = hits.shape
    if n_starts < 1 or rows % n_starts:
        raise ValueError(f"{rows} rows do not split into {n_starts} starts")
    per_start = np.asarray(hits, dtype=np.float64).reshape(n_starts, rows // n_starts, k)
    means = per_start.mean(axis=1)  # (S, k); equal block sizes: the mean of means is the mean
    draws = np.random.default_rng(seed).integers(0, n_starts, size=(resamples, n_starts))
    boot = means[draws].mean(axis=1)  # (R, k)
    tail = (1 - level) / 2 * 100
    out: FloatArray = np.percentile(boot, [tail, 100 - tail], axis=0).T
    return out


def add_intervals(horizons: dict[str, dict[str, Any]], hits: npt.NDArray[np.bool_],
                  n_starts: int, seed: int = 0) -> dict[str, dict[str, Any]]:
    """`horizons` (as `ProgramErrors.metrics`) with each horizon's symbol accuracy intervals:
    "symbol_accuracy_95" (bootstrap over starts) and "symbol_accuracy_wilson_95" (rows)."""
    boot = bootstrap_starts(hits, n_starts, seed=seed)
    out = {}
    for h, m in horizons.items():
        j = int(h) - 1
        lo, hi = boot[j]
        out[h] = {**m, "symbol_accuracy_95": [float(lo), float(hi)],
                  "symbol_accuracy_wilson_95": list(wilson(float(hits[:, j].sum()),
                                                           len(hits)))}
    return out


def interval_block(seed: int) -> dict[str, Any]:
    """What the intervals are, for the report."""
    return {"level": LEVEL,
            "symbol_accuracy_95": f"percentile bootstrap over starts ({RESAMPLES} resamples, "
                                  f"seed {seed}); a start's programs resampled together",
            "symbol_accuracy_wilson_95": "Wilson score over (start, program) rows taken as "
                                         "independent; too narrow when starts disagree"}
