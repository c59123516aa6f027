"""The chapter's measures of a trained EFSM network, beside the project's own.

- `recorded_mse`: the chapter's "prediction error" on a training or testing *set*, a recorded
  sequence: from every BP (the context of everything before it) the network predicts closed
  loop along the decisions the robot really took, and the k-th prediction is scored against
  the k-th recorded BP (MSE over s and d), k = 1..5. The chapter reports these as ranges over
  k ("from 0.01 to 0.02 on the training set and from 0.01 to 0.25 on the testing set").
  No ground truth is needed, so it is the measure a robot without a simulator has.
- `programs_from`: the chapter's 32-program prediction from one BP — every program of length
  k rolled out closed loop and scored against the true EFSM graph.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.efsm.data.dataset import EfsmDataset
from controller.efsm.data.symbols import UNCLEAR, SymbolScheme
from controller.efsm.models.forecaster import (
    FloatArray,
    Forecaster,
    all_programs,
    rollout_programs,
)
from controller.efsm.truth.graph import EfsmGraph


@dataclass(frozen=True)
class Recorded:
    """Per horizon k = 1..K over the starts of a recorded sequence."""

    mse: list[float]
    symbol_accuracy: list[float]
    starts: int


def recorded_mse(model: Forecaster, data: EfsmDataset, horizon: int = 5,
                 warmup: int = 0) -> Recorded:
    """Closed-loop predictions along the recorded decisions, from every start t ≥ `warmup`
    with t + horizon inside the sequence."""
    x = data.inputs()
    n_s = data.n_s
    scheme = SymbolScheme.from_meta(data.meta)
    starts = range(warmup, len(x) - horizon)
    if not starts:
        raise ValueError(f"{len(x)} BPs are too few for horizon {horizon} after warm-up "
                         f"{warmup}")
    sq = np.empty((len(starts), horizon))
    hit = np.empty((len(starts), horizon), dtype=bool)
    for i, t in enumerate(starts):
        program = x[t: t + horizon, -1].astype(np.int64)[None, :]
        pred = rollout_programs(model, x[:t], x[t, : n_s + 1], program)[0]  # (k, n_s + 1)
        true = x[t + 1: t + 1 + horizon, : n_s + 1]
        sq[i] = ((pred - true) ** 2).mean(axis=1)
        hit[i] = scheme.symbols(pred[:, :n_s]) == scheme.symbols(true[:, :n_s])
    return Recorded([float(v) for v in sq.mean(axis=0)],
                    [float(v) for v in hit.mean(axis=0)], len(starts))


@dataclass(frozen=True)
class ProgramPrediction:
    """All 2^k programs from one BP against the true graph, per step h = 1..k."""

    symbol_accuracy: list[float]
    mse: list[float]
    unclear: int  # predicted outputs that name no symbol (the chapter's E)
    outputs: int  # 2^k · k


def programs_from(model: Forecaster, history: FloatArray, current: FloatArray,
                  graph: EfsmGraph, state: str, horizon: int = 5) -> ProgramPrediction:
    """Every program of length `horizon` from BP `current` (after `history`), whose true state
    is `state` of `graph`."""
    programs = all_programs(horizon)
    pred = rollout_programs(model, history, current, programs)
    true = np.stack([graph.truth(state, p) for p in programs])
    n_s = len(graph.scheme.channels)
    got = graph.scheme.symbols(pred[..., :n_s])
    want = graph.scheme.symbols(true[..., :n_s])
    return ProgramPrediction([float(v) for v in (got == want).mean(axis=0)],
                             [float(v) for v in ((pred - true) ** 2).mean(axis=(0, 2))],
                             int((got == UNCLEAR).sum()), int(got.size))
