"""Weariness: curiosity that fades while a red object stays in view (the chapter's eqs. 6-7).

`wr ← (1 − ε) wr + ε Σcs`; the activation factor is 1 while wr ≤ P1 and falls linearly to 0 at
P2 (never below 0). With Σcs held at 5 and ε = 0.1, wr = 5 (1 − 0.9^n) passes P1 = 2 after 5
steps and P2 = 3 after 9; with Σcs ≤ P1 it never passes P1.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class WearinessParams:
    epsilon: float = 0.1
    p1: float = 2.0
    p2: float = 3.0

    def __post_init__(self) -> None:
        if not 0 < self.epsilon <= 1:
            raise ValueError(f"weariness epsilon must be in (0, 1], got {self.epsilon}")
        if not self.p2 > self.p1:
            raise ValueError(f"weariness needs P2 > P1, got P1={self.p1}, P2={self.p2}")


def weariness_factor(wr: float, params: WearinessParams) -> float:
    """1 for wr ≤ P1, (P2 − wr)/(P2 − P1) above, clipped at 0."""
    if wr <= params.p1:
        return 1.0
    return max(0.0, (params.p2 - wr) / (params.p2 - params.p1))


class Weariness:
    """The one piece of memory of the otherwise reactive policy."""

    def __init__(self, params: WearinessParams | None = None) -> None:
        self.params = params or WearinessParams()
        self.wr = 0.0

    def reset(self) -> None:
        self.wr = 0.0

    def update(self, sum_cs: float) -> float:
        """Feed this step's Σcs; return the activation factor after the update."""
        if sum_cs < 0:
            raise ValueError(f"sum of colour sensors must be >= 0, got {sum_cs}")
        eps = self.params.epsilon
        self.wr = (1.0 - eps) * self.wr + eps * sum_cs
        return self.factor

    @property
    def factor(self) -> float:
        return weariness_factor(self.wr, self.params)
