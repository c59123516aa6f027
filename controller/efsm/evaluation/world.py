"""The world's share of the error: transitions the state's name does not decide.

The true graph (`heldout.complete_graph`) keeps one outcome per (state, decision): the one its
exploration of the simulator saw first. Where the simulated world does not decide the outcome
by the state the graph names — "find another" from a red object seen from one side may end at
any of several objects, depending on the exact pose and the camera's noise — that outcome is a
single sample, and a model that predicts the more frequent one is scored wrong on every
program through the pair (efsm arena, exploration seed 1003: from R2sw, decision 0 led to four
different states in 53 tries; the graph's outcome for R1nw-0 was the one seen 3 times in 14).

This module counts the outcomes each (state, decision) pair had in the labelled runs (every BP
with a successor, of the training and the test run; a pair neither took counts the graph's
one outcome once) and scores closed-loop predictions against that distribution: from a start
state, a program's steps form a Markov chain over the graph's states, so each step has a
distribution of (state, distance) outcomes. Per horizon:

- `expected`: the model's expected symbol accuracy and MSE under those distributions;
- `ceiling`: the expected accuracy of the best predictor that knows the start state and the
  true distributions (the most probable symbol of each step): what no model given only the
  state could beat. (A model reads the whole history, which may tell poses apart that the
  name does not, so this ceiling is a guide, not a hard bound.)
- `history_ceiling`: the same predictor told the history's symbols and decisions instead of
  the start state — the Bayes filter on those distributions from a uniform belief over the
  graph's states (`history_beliefs`). Models see no more than the history, so where they fall
  short of it the learner is to blame, not what the history allows; where it falls short of
  `ceiling`, the start cannot be told from its symbols (a model also reads the distances d,
  which may tell more, so this too is a guide).

`stochastic_pairs` lists the pairs seen with more than one outcome, with their counts.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.efsm.data.dataset import EfsmDataset
from controller.efsm.data.symbols import UNCLEAR, SymbolScheme
from controller.efsm.evaluation.coverage import Locator, Pair
from controller.efsm.models.forecaster import (
    FloatArray,
    Forecaster,
    IntArray,
    all_programs,
    rollout_programs,
)
from controller.efsm.truth.graph import EfsmGraph

#: per pair: next state → (count, summed distance d)
Outcomes = dict[Pair, dict[str, list[float]]]


def outcome_counts(graph: EfsmGraph, runs: Sequence[tuple[EfsmDataset, Locator]]) -> Outcomes:
    """Outcomes of every graph pair in the labelled `runs` (each with the locator that names
    its BPs as the graph's states); the graph's own outcome once for a pair no run took."""
    out: Outcomes = defaultdict(dict)
    for data, locate in runs:
        states = [locate(p) for p in data.points]
        for t in range(len(data) - 1):
            q, nxt = states[t], states[t + 1]
            if q is None or nxt is None or (q, data.points[t].a) not in graph.transitions:
                continue
            cell = out[(q, data.points[t].a)].setdefault(nxt, [0.0, 0.0])
            cell[0] += 1
            cell[1] += data.points[t + 1].d
    for pair, tr in graph.transitions.items():
        if pair not in out:
            out[pair][tr.target] = [1.0, tr.d]
    return dict(out)


@dataclass(frozen=True)
class WorldScores:
    expected_hits: FloatArray  # (S·P, k) the model's probability of the right symbol
    expected_sq: FloatArray  # (S·P, k) its expected squared error, mean over (s, d)
    ceiling_hits: FloatArray  # (S·P, k) the best state-knowing predictor's
    history_hits: FloatArray  # (S·P, k) the best predictor's that knows only the history
    stochastic: list[tuple[Pair, dict[str, int]]]

    def block(self) -> dict[str, Any]:
        k = self.expected_hits.shape[1]
        return {
            "stochastic_pairs": [[q, a, counts] for (q, a), counts in self.stochastic],
            "ceiling": {str(h + 1): float(self.ceiling_hits[:, h].mean()) for h in range(k)},
            "history_ceiling": {str(h + 1): float(self.history_hits[:, h].mean())
                                for h in range(k)},
            "expected": {
                str(h + 1): {
                    "symbol_accuracy": float(self.expected_hits[:, h].mean()),
                    "mse": float(self.expected_sq[:, h].mean()),
                }
                for h in range(k)
            },
        }


@dataclass(frozen=True)
class Chain:
    """The outcome distributions as matrices over the graph's states (in `states` order)."""

    states: list[str]
    symbols: npt.NDArray[np.str_]  # (n,) each state's symbol
    step: FloatArray  # (2, n, n): P(next state | state, decision); a zero row: pair unknown

    @classmethod
    def of(cls, graph: EfsmGraph, scheme: SymbolScheme, outcomes: Outcomes) -> Chain:
        states = list(graph.outputs)
        index = {q: i for i, q in enumerate(states)}
        step = np.zeros((2, len(states), len(states)))
        for (q, a), o in outcomes.items():
            total = sum(c for c, _ in o.values())
            for target, (count, _) in o.items():
                step[a, index[q], index[target]] += count / total
        return cls(states, np.array([scheme.symbol(graph.outputs[q]) for q in states]), step)

    def condition(self, belief: FloatArray, symbol: str) -> FloatArray:
        """The belief given that `symbol` was observed; an unclear symbol tells nothing, and
        one the belief rules out (a noisy reading, an outcome no run saw) restarts it from
        every state of that symbol."""
        if symbol == UNCLEAR or not (self.symbols == symbol).any():
            return belief
        b = belief * (self.symbols == symbol)
        if b.sum() == 0.0:
            b = (self.symbols == symbol).astype(np.float64)
        out: FloatArray = b / b.sum()
        return out

    def advance(self, belief: FloatArray, a: int) -> FloatArray:
        b: FloatArray = belief @ self.step[a]
        return b / b.sum() if b.sum() > 0.0 else np.full(len(b), 1.0 / len(b))


def history_beliefs(chain: Chain, test: EfsmDataset, scheme: SymbolScheme) -> FloatArray:
    """(T, n): row t is P(state at BP t | the symbols of BPs 0..t and the decisions of BPs
    0..t−1), the filter run once along the whole test run."""
    observed = scheme.symbols(test.inputs()[:, : test.n_s])
    out = np.empty((len(test), len(chain.states)))
    belief = chain.condition(np.full(len(chain.states), 1.0 / len(chain.states)),
                             str(observed[0]))
    out[0] = belief
    for i in range(1, len(test)):
        belief = chain.condition(chain.advance(belief, test.points[i - 1].a), str(observed[i]))
        out[i] = belief
    return out


def world_scores(
    model: Forecaster,
    graph: EfsmGraph,
    test: EfsmDataset,
    starts: Sequence[int],
    horizon: int,
    scheme: SymbolScheme,
    outcomes: Outcomes,
    programs: IntArray | None = None,
) -> WorldScores:
    """The model's closed-loop predictions of every program from every start (rows as in
    `evaluate.program_errors`) scored against the outcome distributions; `programs`
    (P, horizon): the rows' programs, default every program."""
    programs = all_programs(horizon) if programs is None else programs
    x = test.inputs()
    symbol = {q: scheme.symbol(s) for q, s in graph.outputs.items()}
    probs = {pair: (sum(c for c, _ in o.values()), o) for pair, o in outcomes.items()}
    n = len(starts) * len(programs)
    hits, sq, ceil = np.zeros((n, horizon)), np.zeros((n, horizon)), np.zeros((n, horizon))
    history = np.zeros((n, horizon))
    chain = Chain.of(graph, scheme, outcomes)
    names = sorted(set(chain.symbols.tolist()))
    of_symbol = np.array([[s == name for s in chain.symbols] for name in names], dtype=float)
    beliefs = history_beliefs(chain, test, scheme)
    row = 0
    for t in starts:
        pred = rollout_programs(model, x[:t], x[t, : test.n_s + 1], programs)
        pred_sym = scheme.symbols(pred[..., : test.n_s])
        state = test.points[t].state
        if state is None or state not in graph.outputs:
            raise ValueError(f"test BP {t} has state {state!r}, which the graph does not know")
        for i, program in enumerate(programs):
            dist = {state: 1.0}
            belief = beliefs[t]
            for j, a in enumerate(int(v) for v in program):
                belief = belief @ chain.step[a]  # mass on unknown pairs is lost, not guessed
                guess = names[int(np.argmax(of_symbol @ belief))]
                nxt: dict[str, float] = defaultdict(float)
                by_symbol: dict[str, float] = defaultdict(float)
                for q, p in dist.items():
                    total, o = probs[(q, a)]
                    for target, (count, d_sum) in o.items():
                        w = p * count / total
                        nxt[target] += w
                        by_symbol[symbol[target]] += w
                        truth = np.array([*graph.outputs[target], d_sum / count])
                        sq[row + i, j] += w * float(np.mean((pred[i, j] - truth) ** 2))
                hits[row + i, j] = by_symbol.get(str(pred_sym[i, j]), 0.0)
                ceil[row + i, j] = max(by_symbol.values())
                history[row + i, j] = by_symbol.get(guess, 0.0)
                dist = nxt
        row += len(programs)
    stochastic = [
        (pair, {q: int(c) for q, (c, _) in sorted(o.items())})
        for pair, o in sorted(outcomes.items())
        if len(o) > 1
    ]
    return WorldScores(hits, sq, ceil, history, stochastic)


def world_lines(block: dict[str, Any]) -> list[str]:
    """What the block says, for people."""
    k = str(len(block["ceiling"]))
    ceiling = " ".join(f"{v:.2f}" for v in block["ceiling"].values())
    history = " ".join(f"{v:.2f}" for v in block["history_ceiling"].values())
    expected = " ".join(f"{v['symbol_accuracy']:.2f}" for v in block["expected"].values())
    pairs = ", ".join(f"{q}-{a} ({'/'.join(str(c) for c in counts.values())})"
                      for q, a, counts in block["stochastic_pairs"]) or "none"
    return [f"world: pairs seen with more than one outcome: {pairs}",
            f"expected symbol accuracy over those outcomes h1..h{k}: {expected}; ceiling "
            f"of a predictor that knows the state: {ceiling}; of one that knows only the "
            f"history's symbols: {history}"]
