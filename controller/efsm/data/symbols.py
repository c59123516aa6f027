"""Output symbols ("red observed", "green reached", unclear → "E") derived from s.

A sensory vector names a symbol when one channel dominates and its value lies within
`tolerance` of the 'observed' or the 'reached' level; anything else is unclear ("E"). A
channel's letter is its landmark colour's initial (`protocol.palette`: R, G, B, O for orange,
…), else its name's first letter; the letters of a scheme must differ, and none be "E".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.efsm.data.dataset import DatasetMeta
from protocol.palette import initial

UNCLEAR = "E"


@dataclass(frozen=True)
class SymbolScheme:
    channels: tuple[str, ...] = ("red", "green", "blue")
    observed: float = 0.5
    reached: float = 1.0
    tolerance: float = 0.2

    def __post_init__(self) -> None:
        letters = [initial(c) for c in self.channels]
        if len(set(letters)) != len(letters) or UNCLEAR in letters:
            raise ValueError(
                f"channels {list(self.channels)} give the symbol letters {letters}: they must "
                f"differ, and none be {UNCLEAR!r} (unclear)")
        if abs(self.reached - self.observed) <= 2 * self.tolerance:
            raise ValueError(
                f"levels observed={self.observed} and reached={self.reached} are closer than "
                f"twice the tolerance {self.tolerance}: symbols would be ambiguous")

    @classmethod
    def from_meta(cls, meta: DatasetMeta) -> SymbolScheme:
        return cls(meta.channels, meta.observed_level, meta.reached_level, meta.symbol_tolerance)

    def short(self, channel: int, reached: bool) -> str:
        """The chapter's Figure 13 labels: Ro red observed, R red reached, Go, G, Bo, B."""
        letter = initial(self.channels[channel])
        return letter if reached else letter + "o"

    def long(self, symbol: str) -> str:
        for i in range(len(self.channels)):
            for reached in (False, True):
                if self.short(i, reached) == symbol:
                    return f"{self.channels[i]} {'reached' if reached else 'observed'}"
        return "unclear"

    def symbol(self, s: npt.ArrayLike) -> str:
        v = np.asarray(s, dtype=np.float64)
        i = int(np.argmax(v))
        top = float(v[i])
        others = np.delete(v, i)
        if others.size and float(others.max()) > top - self.tolerance:
            return UNCLEAR
        if abs(top - self.reached) <= self.tolerance:
            return self.short(i, reached=True)
        if abs(top - self.observed) <= self.tolerance:
            return self.short(i, reached=False)
        return UNCLEAR

    def clear(self, s: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """Vectorised `symbol(row) != UNCLEAR` over an array (..., n_s), shape (...)."""
        v = np.asarray(s, dtype=np.float64)
        top = v.max(axis=-1)
        second = np.sort(v, axis=-1)[..., -2] if v.shape[-1] > 1 else np.full(top.shape, -np.inf)
        near = (np.abs(top - self.reached) <= self.tolerance) | \
            (np.abs(top - self.observed) <= self.tolerance)
        out: npt.NDArray[np.bool_] = ~(second > top - self.tolerance) & near
        return out

    def symbols(self, s: npt.ArrayLike) -> npt.NDArray[np.str_]:
        """Symbols of an array (..., n_s) of sensory vectors, shape (...)."""
        # Vectorised: horizon-10 evaluation names millions of predictions, one Python call
        # each cost seconds per model. Row by row it is exactly `symbol`.
        v = np.asarray(s, dtype=np.float64)
        n = v.shape[-1]
        i = np.argmax(v, axis=-1)
        top = np.take_along_axis(v, i[..., None], axis=-1)[..., 0]
        second = np.sort(v, axis=-1)[..., -2] if n > 1 else np.full(top.shape, -np.inf)
        reached = np.array([self.short(c, True) for c in range(n)], dtype="<U4")
        observed = np.array([self.short(c, False) for c in range(n)], dtype="<U4")
        out = np.full(top.shape, UNCLEAR, dtype="<U4")
        is_obs = np.abs(top - self.observed) <= self.tolerance
        out[is_obs] = observed[i[is_obs]]
        is_reached = np.abs(top - self.reached) <= self.tolerance
        out[is_reached] = reached[i[is_reached]]
        out[second > top - self.tolerance] = UNCLEAR
        return out

    def prototype(self, symbol: str) -> npt.NDArray[np.float64]:
        """The ideal s of a symbol (used by the lookup baseline and synthetic machines)."""
        for i in range(len(self.channels)):
            for reached in (False, True):
                if self.short(i, reached) == symbol:
                    v = np.zeros(len(self.channels))
                    v[i] = self.reached if reached else self.observed
                    return v
        raise ValueError(f"symbol {symbol!r} has no prototype")

    def goal(self, symbol: str) -> GoalPredicate:
        """A planner goal: the predicted output's symbol is `symbol`, e.g. 'G' (green reached)."""
        self.prototype(symbol)  # validates the name
        return GoalPredicate(self, symbol)


@dataclass(frozen=True)
class GoalPredicate:
    scheme: SymbolScheme
    symbol: str

    def __call__(self, y: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
        """y: (B, n_out) predicted outputs (s then d) → (B,) goal met."""
        n_s = len(self.scheme.channels)
        return np.asarray(self.scheme.symbols(y[:, :n_s]) == self.symbol)


def parse_goal(text: str, scheme: SymbolScheme) -> GoalPredicate:
    """'green-reached' / 'green reached' / 'G' / 'red-observed' / 'Ro' → a goal predicate."""
    t = text.strip().replace("-", " ").replace("_", " ")
    for i, name in enumerate(scheme.channels):
        for reached in (False, True):
            sym = scheme.short(i, reached)
            if t in (sym, f"{name} {'reached' if reached else 'observed'}"):
                return scheme.goal(sym)
    raise ValueError(f"goal {text!r}: expected e.g. 'green-reached' or 'red-observed'")
