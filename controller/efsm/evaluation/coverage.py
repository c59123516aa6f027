"""Coverage: which (state, decision) pairs the training run visited, and what that allows.

A learner cannot know where a decision leads from a state it never took that decision in, so
part of the held-out error belongs to the data, not to the learner. This module splits it:

- *Visited pairs*: the true state q_t of every training BP t that has a successor (t < N−1),
  with its decision a_t, restricted to the pairs of the true graph. Training BPs are given
  the graph's state names by a `Locator`: `by_place` puts a simulated BP into the cluster of
  the graph's own `StateNamer` (same object and kind, within its radius) — the training run's
  recorded names come from another namer, whose numbering need not match; `by_name` keeps
  the recorded names (walks of a hand-written graph).
- *Covered*: a held-out (start, program) row is covered at horizon h when the first h pairs of
  its true path were all visited. `covered_fraction` is the share covered at the full horizon.
- *Ceiling*: an oracle that knows the true start state and the true graph restricted to the
  visited pairs. On a visited pair it predicts the true (s, d) and knows the next state; on
  any other pair it guesses and is lost for the rest of the program. The guess for decision a
  after symbol σ (the true one while the state is known, else the last guessed one) is the
  most frequent next symbol among training transitions from σ with a, ties to the first name
  in sorted order, predicted as the mean (s, d) of those transitions that led to it; with no
  such transition, from all transitions with a; with none, from all transitions.

The JSON block (`coverage_block`) reports per horizon the ceiling's symbol accuracy and the
model's mse and symbol accuracy over covered and over uncovered rows; a horizon without any
such row has null values (the keys are always there).
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.efsm.data.dataset import BranchingPoint, EfsmDataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.evaluation.evaluate import ProgramErrors
from controller.efsm.models.forecaster import FloatArray, IntArray, all_programs
from controller.efsm.truth.graph import EfsmGraph
from controller.efsm.truth.sim import StateNamer

Pair = tuple[str, int]
#: A training BP → its true state among the graph's states, or None when it is not one.
Locator = Callable[[BranchingPoint], str | None]
BoolArray = npt.NDArray[np.bool_]
Key = tuple[str | None, int | None]  # (symbol, decision); None: any


def by_name(graph: EfsmGraph) -> Locator:
    """The BP's recorded state name, when the graph has that state."""
    return lambda p: p.state if p.state in graph.outputs else None


def by_place(namer: StateNamer, scheme: SymbolScheme) -> Locator:
    """The graph namer's cluster of the BP's object and kind nearest its recorded pose."""
    def locate(p: BranchingPoint) -> str | None:
        kind = kind_colour(scheme, p.s)
        if p.pose is None or kind is None:
            return None
        return namer.find(kind[0], kind[1], p.pose)
    return locate


def kind_colour(scheme: SymbolScheme, s: Sequence[float]) -> tuple[str, str] | None:
    """('observed' | 'reached', channel name) of a clear sensory vector; None if unclear."""
    symbol = scheme.symbol(s)
    for i, channel in enumerate(scheme.channels):
        for reached in (False, True):
            if scheme.short(i, reached) == symbol:
                return ("reached" if reached else "observed"), channel
    return None


def visited_pairs(graph: EfsmGraph, train: EfsmDataset, locate: Locator) -> set[Pair]:
    """The graph's (state, decision) pairs the training run took and saw the outcome of."""
    states = [locate(p) for p in train.points[:-1]]
    return {(q, p.a) for q, p in zip(states, train.points, strict=False)
            if q is not None and (q, p.a) in graph.transitions}


class Guess:
    """The ceiling oracle's prediction for a pair it does not know (see the module doc)."""

    def __init__(self, train: EfsmDataset, scheme: SymbolScheme) -> None:
        if len(train) < 2:
            raise ValueError(f"training data of {len(train)} BPs hold no transition")
        x = train.inputs()
        n_s = train.n_s
        syms = [scheme.symbol(r[:n_s]) for r in x]
        groups: dict[Key, list[int]] = defaultdict(list)
        for t in range(len(x) - 1):
            a = int(x[t, -1])
            keys: tuple[Key, ...] = ((syms[t], a), (None, a), (None, None))
            for key in keys:
                groups[key].append(t + 1)
        self.table: dict[Key, tuple[FloatArray, str]] = {}
        for key, targets in groups.items():
            counts = Counter(syms[i] for i in targets)
            top = min(counts, key=lambda s: (-counts[s], s))
            row = x[[i for i in targets if syms[i] == top], : n_s + 1].mean(axis=0)
            self.table[key] = row, scheme.symbol(row[:n_s])  # a mean can blur the symbol

    def __call__(self, symbol: str, decision: int) -> tuple[FloatArray, str]:
        """The guessed (s, d) and its symbol."""
        keys: tuple[Key, ...] = ((symbol, decision), (None, decision), (None, None))
        for key in keys:
            if key in self.table:
                return self.table[key]
        raise AssertionError("the (None, None) entry exists for any training data")


@dataclass(frozen=True)
class Paths:
    """From one start state, for each program (P) and step (k)."""

    true: FloatArray  # (P, k, n_s + 1) the true (s, d)
    ceiling: FloatArray  # the ceiling oracle's prediction
    hits: BoolArray  # (P, k) the oracle's symbol is the true one
    covered: BoolArray  # the first h+1 pairs of the true path were all visited


def paths(graph: EfsmGraph, seen: set[Pair], guess: Guess, symbols: dict[str, str],
          state: str, programs: IntArray) -> Paths:
    """True paths and ceiling-oracle predictions of `programs` from `state`; `symbols` names
    the graph's states' symbols (computed once: symbol() is the costly part)."""
    shape = (*programs.shape, len(graph.outputs[state]) + 1)
    true, pred = np.empty(shape), np.empty(shape)
    hits, covered = np.zeros(programs.shape, bool), np.zeros(programs.shape, bool)
    for i, program in enumerate(programs):
        q, known, ok = state, True, True  # q: the true state; known: the oracle knows it
        symbol = symbols[state]  # what the oracle takes the current symbol for
        for j, a in enumerate(int(v) for v in program):
            ok = ok and (q, a) in seen
            covered[i, j] = ok
            tr = graph.transitions[(q, a)]
            true[i, j] = [*graph.outputs[tr.target], tr.d]
            known = known and (q, a) in seen
            if known:
                pred[i, j], symbol = true[i, j], symbols[tr.target]
            else:
                pred[i, j], symbol = guess(symbol, a)
            hits[i, j] = symbol == symbols[tr.target]
            q = tr.target
    return Paths(true, pred, hits, covered)


@dataclass(frozen=True)
class Coverage:
    pairs_seen: int
    pairs_total: int
    covered: BoolArray  # (S·P, k) rows as in ProgramErrors
    ceiling: ProgramErrors  # the oracle's errors on the same rows
    unplaced: int  # training BPs (with a successor) that no graph state was found for

    @property
    def covered_fraction(self) -> float:
        return float(self.covered[:, -1].mean())


def coverage(graph: EfsmGraph, train: EfsmDataset, test: EfsmDataset, starts: Sequence[int],
             horizon: int, scheme: SymbolScheme, locate: Locator,
             programs: IntArray | None = None) -> Coverage:
    """Visited pairs of `train`, covered rows and the ceiling oracle from the test `starts`
    (whose recorded states are the graph's), on the graph alone: no simulation. `programs`
    (P, horizon): the rows' programs, default every program."""
    seen = visited_pairs(graph, train, locate)
    guess = Guess(train, scheme)
    programs = all_programs(horizon) if programs is None else programs
    symbols = {q: scheme.symbol(out) for q, out in graph.outputs.items()}
    n_s = test.n_s
    by_state: dict[str, Paths] = {}
    cov, sq_s, sq_d, hits = [], [], [], []
    for t in starts:
        state = test.points[t].state
        if state is None or state not in graph.outputs:
            raise ValueError(f"test BP {t} has state {state!r}, which the graph does not know")
        if state not in by_state:
            by_state[state] = paths(graph, seen, guess, symbols, state, programs)
        p = by_state[state]
        err = (p.ceiling - p.true) ** 2
        sq_s.append(err[..., :n_s].mean(axis=-1))
        sq_d.append(err[..., n_s])
        hits.append(p.hits)
        cov.append(p.covered)
    unplaced = sum(locate(p) is None for p in train.points[:-1])
    return Coverage(len(seen), len(graph.transitions), np.concatenate(cov),
                    ProgramErrors(np.concatenate(sq_s), np.concatenate(sq_d),
                                  np.concatenate(hits), n_s), unplaced)


def coverage_block(cov: Coverage, model: ProgramErrors) -> dict[str, Any]:
    """The report's "coverage" entry for `model`'s errors on the same rows as `cov`."""
    if model.hits.shape != cov.covered.shape:
        raise ValueError(f"model errors have shape {model.hits.shape}, coverage "
                         f"{cov.covered.shape}: not the same starts and programs")
    horizons = [str(h + 1) for h in range(cov.covered.shape[1])]
    blank = {"mse": None, "symbol_accuracy": None}

    def split(rows: BoolArray) -> dict[str, dict[str, float | None]]:
        got = model.metrics(rows)
        return {h: ({"mse": got[h]["mse"], "symbol_accuracy": got[h]["symbol_accuracy"]}
                    if h in got else dict(blank)) for h in horizons}

    ceiling = cov.ceiling.metrics()
    return {"pairs_seen": cov.pairs_seen, "pairs_total": cov.pairs_total,
            "covered_fraction": cov.covered_fraction,
            "ceiling": {h: ceiling[h]["symbol_accuracy"] for h in horizons},
            "covered": split(cov.covered), "uncovered": split(~cov.covered)}


def coverage_lines(block: dict[str, Any]) -> list[str]:
    """What the block says, for people: at the full horizon the error rate splits into the
    learner's part (covered rows predicted wrong) and the data's (uncovered rows wrong)."""
    k = str(len(block["ceiling"]))
    f = block["covered_fraction"]
    wrong_cov = 1.0 - (block["covered"][k]["symbol_accuracy"] or 0.0)
    wrong_unc = 1.0 - (block["uncovered"][k]["symbol_accuracy"] or 0.0)
    learner, data = f * wrong_cov, (1.0 - f) * wrong_unc
    ceiling = " ".join(f"{v:.2f}" for v in block["ceiling"].values())
    return [f"coverage: training visited {block['pairs_seen']} of {block['pairs_total']} "
            f"(state, decision) pairs; {f:.0%} of held-out programs stay on them",
            f"horizon {k}: symbol error {learner + data:.2f} = learner {learner:.2f} "
            f"(covered, wrong) + data {data:.2f} (uncovered, wrong)",
            f"ceiling (true graph on visited pairs, guesses elsewhere) h1..h{k}: {ceiling}"]
