"""The lookup-table baseline: (last k output symbols, decision) → mean next (s, d).

Unseen keys back off to shorter histories, down to (current symbol, decision), then to the
decision alone. Predictions are fed back as their symbol, like the network's outputs.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from controller.efsm.data.dataset import EfsmDataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.models.forecaster import FloatArray, IntArray

Key = tuple[tuple[str, ...], int]


class LookupTable:
    kind = "lookup"

    def __init__(self, scheme: SymbolScheme, order: int = 2) -> None:
        if order < 1:
            raise ValueError(f"lookup order must be ≥ 1, got {order}")
        self.scheme, self.order = scheme, order
        self.n_s = len(scheme.channels)
        self.table: dict[Key, FloatArray] = {}

    def fit(self, data: EfsmDataset) -> LookupTable:
        x = data.inputs()
        syms = [self.scheme.symbol(row[: self.n_s]) for row in x]
        sums: dict[Key, list[FloatArray]] = defaultdict(list)
        for t in range(len(x) - 1):
            a = int(x[t, -1])
            for n in range(min(self.order, t + 1) + 1):  # n = 0: the decision alone
                sums[(tuple(syms[t + 1 - n: t + 1]), a)].append(x[t + 1, : self.n_s + 1])
        self.table = {k: np.mean(v, axis=0) for k, v in sums.items()}
        return self

    def predict(self, symbols: tuple[str, ...], decision: int) -> FloatArray:
        for n in range(min(self.order, len(symbols)), -1, -1):
            key = (symbols[len(symbols) - n:], decision)
            if key in self.table:
                return self.table[key]
        raise ValueError("lookup table is empty: fit it on a dataset first")

    def sequence_predictions(self, data: EfsmDataset) -> FloatArray:
        """(T − 1, n_s + 1) each BP's (s, d) predicted from the `order` symbols before it."""
        x = data.inputs()
        syms = [self.scheme.symbol(r[: self.n_s]) for r in x]
        return np.array([self.predict(tuple(syms[max(0, t - self.order + 1): t + 1]),
                                      int(x[t, -1])) for t in range(len(x) - 1)])

    def start(self, history: FloatArray, current: FloatArray) -> LookupRollout:
        hist = np.asarray(history, dtype=np.float64).reshape(-1, self.n_s + 2)
        seen = [self.scheme.symbol(r[: self.n_s]) for r in hist]
        seen.append(self.scheme.symbol(np.asarray(current)[: self.n_s]))
        return LookupRollout(self, [tuple(seen[-self.order:])])


class LookupRollout:
    def __init__(self, table: LookupTable, rows: list[tuple[str, ...]]) -> None:
        self.table, self.rows = table, rows

    @property
    def size(self) -> int:
        return len(self.rows)

    def step(self, decisions: IntArray) -> FloatArray:
        # Rows of a batch of programs share few (history, decision) keys: each is looked up
        # once, and the fed-back symbols are named in one vectorised call.
        t = self.table
        out = np.empty((len(self.rows), t.n_s + 1))
        first: dict[Key, int] = {}
        for i, (hist, a) in enumerate(zip(self.rows, np.asarray(decisions), strict=True)):
            j = first.setdefault((hist, int(a)), i)
            out[i] = t.predict(hist, int(a)) if j == i else out[j]
        names = t.scheme.symbols(out[:, : t.n_s])
        self.rows = [(*hist, str(s))[-t.order:] for hist, s in zip(self.rows, names,
                                                                    strict=True)]
        return out

    def select(self, rows: IntArray) -> LookupRollout:
        return LookupRollout(self.table, [self.rows[int(i)] for i in rows])
