"""Closed-loop multi-step evaluation against ground truth, and re-situation after a blank context.

For every starting branching point t of a held-out sequence the forecaster reads x_0..x_{t−1}
(its context), is given the observed (s_t, d_t), and predicts all 2^k programs closed loop;
`truth(t, programs)` says what really follows (simulator rollouts or a known EFSM graph).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch

from controller.efsm.data.dataset import EfsmDataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.models.cscg import Cscg
from controller.efsm.models.elman import ElmanNet
from controller.efsm.models.forecaster import (
    FloatArray,
    Forecaster,
    IntArray,
    all_programs,
    rollout_programs,
)
from controller.efsm.models.gru import GruNet
from controller.efsm.models.lookup import LookupTable
from controller.threads import compute_threads

GroundTruth = Callable[[int, IntArray], FloatArray]  # (t, programs (P,k)) → (P, k, n_s + 1)


@dataclass(frozen=True)
class ProgramErrors:
    """Per (start, program) row — starts in order, programs in `all_programs` order within a
    start — and per step h: squared errors of s (mean over channels) and d, and symbol hits."""

    sq_s: FloatArray  # (S·P, k)
    sq_d: FloatArray
    hits: npt.NDArray[np.bool_]
    n_s: int

    def metrics(self, rows: npt.NDArray[np.bool_] | None = None) -> dict[str, dict[str, float]]:
        """Per horizon h = 1..k over the rows where rows[:, h−1] (all rows when None): mse,
        rmse, mse_s, mse_d, symbol_accuracy; a horizon with no row is left out."""
        n_s = self.n_s
        mask = np.ones(self.hits.shape, dtype=bool) if rows is None else rows
        out: dict[str, dict[str, float]] = {}
        for h in range(self.hits.shape[1]):
            m = mask[:, h]
            if not m.any():
                continue
            es, ed = self.sq_s[m, h], self.sq_d[m, h]
            mse = float((es * n_s + ed).mean() / (n_s + 1))
            out[str(h + 1)] = {"mse": mse, "rmse": float(np.sqrt(mse)),
                               "mse_s": float(es.mean()), "mse_d": float(ed.mean()),
                               "symbol_accuracy": float(self.hits[m, h].mean())}
        return out


@contextmanager
def one_thread() -> Iterator[None]:
    """One thread for the duration (`controller.threads`): closed-loop rollouts are many tiny
    ops on batches of a few hundred rows, and on this shared 2-core machine waiting for a
    second thread made each rollout 6–9 times slower (efsm arena, 287 programs × 10 steps:
    33–47 ms on 2 threads, 5–6 ms on 1, load average 2)."""
    with compute_threads(1):
        yield

def program_errors(model: Forecaster, data: EfsmDataset, truth: GroundTruth, horizon: int,
                   starts: Sequence[int], scheme: SymbolScheme,
                   programs: IntArray | None = None) -> ProgramErrors:
    """Closed-loop predictions of `programs` (P, horizon) — default every program — from
    every start, scored against `truth`."""
    if not starts:
        raise ValueError("no starting branching points to evaluate from")
    n_s = data.n_s
    x = data.inputs()
    if programs is None:
        programs = all_programs(horizon)
    elif programs.ndim != 2 or programs.shape[1] != horizon:
        raise ValueError(f"programs of shape {programs.shape} are not of length {horizon}")
    sq_s, sq_d, hits = [], [], []
    for t in starts:
        with one_thread():
            pred = rollout_programs(model, x[:t], x[t, : n_s + 1], programs)
        true = truth(t, programs)
        if true.shape != pred.shape:
            raise ValueError(f"ground truth at BP {t} has shape {true.shape}, not {pred.shape}")
        err = (pred - true) ** 2
        sq_s.append(err[..., :n_s].mean(axis=-1))  # (P, k)
        sq_d.append(err[..., n_s])
        hits.append(scheme.symbols(pred[..., :n_s]) == scheme.symbols(true[..., :n_s]))
    return ProgramErrors(np.concatenate(sq_s), np.concatenate(sq_d), np.concatenate(hits), n_s)


def horizon_metrics(model: Forecaster, data: EfsmDataset, truth: GroundTruth, horizon: int,
                    starts: Sequence[int], scheme: SymbolScheme,
                    programs: IntArray | None = None) -> dict[str, dict[str, float]]:
    """Per horizon h = 1..k: mse, rmse, mse_s, mse_d and symbol_accuracy over starts × programs."""
    return program_errors(model, data, truth, horizon, starts, scheme, programs).metrics()


def one_step_mse(model: ElmanNet | GruNet | LookupTable | Cscg, data: EfsmDataset,
                 t: int | None = None, window: int | None = None) -> float:
    """MSE of one-step predictions of (s, d).

    t None: over the whole sequence, teacher-forced from the blank context, no noise (the
    reported training MSE; the lookup table reads its last `order` symbols at each BP).
    t given: of BP t+1 alone, predicted from BP t through the closed-loop interface, having
    read only the last `window` BPs before t from a blank context (None: the whole history,
    a warm context).
    """
    if t is None:
        return _sequence_mse(model, data)
    x = data.inputs()
    n_s = data.n_s
    lo = 0 if window is None else max(0, t - window)
    roll = model.start(x[lo:t], x[t, : n_s + 1])
    pred = roll.step(np.array([int(x[t, -1])], dtype=np.int64))[0]
    return float(np.mean((pred - x[t + 1, : n_s + 1]) ** 2))


def _sequence_mse(model: ElmanNet | GruNet | LookupTable | Cscg, data: EfsmDataset) -> float:
    x, y = data.training_pairs()
    if isinstance(model, LookupTable | Cscg):
        return float(np.mean((model.sequence_predictions(data) - y) ** 2))
    with torch.no_grad():
        out = model.sequence(torch.as_tensor(x, dtype=torch.float64))
        return float(torch.mean((out - torch.as_tensor(y, dtype=torch.float64)) ** 2))


def situatedness(model: ElmanNet | GruNet | LookupTable, data: EfsmDataset, max_window: int = 8,
                 tolerance: float = 0.1) -> dict[str, object]:
    """How many BPs after a blank context until one-step predictions are as good as warm ones.

    'As good' = mean one-step MSE within (1 + tolerance) × warm MSE + 0.001.
    """
    starts = range(max_window, len(data) - 1)
    if not starts:
        raise ValueError(f"sequence of {len(data)} BPs is too short for windows up to "
                         f"{max_window}")
    warm = float(np.mean([one_step_mse(model, data, t, None) for t in starts]))
    by_window = {w: float(np.mean([one_step_mse(model, data, t, w) for t in starts]))
                 for w in range(max_window + 1)}
    good = [w for w, m in by_window.items() if m <= warm * (1 + tolerance) + 1e-3]
    return {"warm_mse": warm, "blank_mse_by_window": {str(w): m for w, m in by_window.items()},
            "resituated_after": min(good) if good else None}
