"""The Elman network's output layer: what its output units mean, and their loss.

`SigmoidHead` is the chapter's: n_s + 1 sigmoid units predict (s_{t+1}, d_{t+1}) and are
trained on their squared error. Where one history leads to several outcomes with some
probability each (two posts of one colour, and the network unsure which it stands at), the
squared error's optimum is their mean: for "red observed" or "green observed" about
(0.25, 0.25, 0), a vector that names no symbol and so is certainly wrong, and that, fed back
in closed loop, leaves the next step no outcome to continue from.

`SymbolHead` instead has one unit per symbol (each channel observed and reached: 2·n_s
logits) under a softmax, trained on cross-entropy, plus one sigmoid unit for d on its squared
error. Its prediction is the most probable symbol's clean vector (the levels of the scheme)
and d; so it always names a symbol and feeds a clean input back (the member selection's
unclear share is then 0, and the closed-loop MSE alone ranks). Two generated N = 10 layouts,
600 BPs, 32 units, `train_run`'s 8 members (bench/RESULTS.md, issue 15 round 10), h1 / h5 /
h10: sigmoid 0.877 / 0.674 / 0.512 and 0.718 / 0.468 / 0.405, symbols 0.956 / 0.786 / 0.636
and 0.815 / 0.591 / 0.475. Training takes ~1.7 times as long.

Both work on NumPy arrays with any leading axes; `z` are the output units' pre-activations.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
HeadName = Literal["sigmoid", "symbols"]
HEADS: tuple[HeadName, ...] = ("sigmoid", "symbols")
LEVELS = (0.5, 1.0)  # the symbol scheme's default observed and reached levels
#: weight of d's squared error beside the symbols' cross-entropy (the MSE of d is ~0.01 where
#: the cross-entropy is ~0.2; 1 and 5 gave h5 within 0.01 of each other, round 10)
D_WEIGHT = 5.0


def sigmoid(z: FloatArray) -> FloatArray:
    out: FloatArray = 0.5 * (1.0 + np.tanh(0.5 * z))  # overflow-free logistic
    return out


@dataclass(frozen=True)
class SigmoidHead:
    name: HeadName = "sigmoid"

    def units(self, n_s: int) -> int:
        return n_s + 1

    def outputs(self, z: FloatArray) -> FloatArray:
        """(..., n_s + 1) the predicted (s, d)."""
        return sigmoid(z)

    def loss_and_grad(self, z: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        """z (K, R, units), y (1, R, n_s + 1) targets → per-member MSE (K,) and dloss/dz."""
        yh = sigmoid(z)
        n = z.shape[1] * z.shape[2]
        err = yh - y
        loss: FloatArray = np.einsum("kno,kno->k", err, err) / n
        dz: FloatArray = err * (2.0 / n) * yh * (1.0 - yh)
        return loss, dz


@dataclass(frozen=True)
class SymbolHead:
    n_s: int
    observed: float = LEVELS[0]
    reached: float = LEVELS[1]
    name: HeadName = "symbols"

    def units(self, n_s: int) -> int:
        return 2 * n_s + 1

    @functools.cached_property
    def vectors(self) -> FloatArray:
        """(2·n_s, n_s) each symbol's clean sensory vector: channel i observed at row 2i,
        reached at 2i + 1 (the order of `SymbolScheme.short`)."""
        out = np.zeros((2 * self.n_s, self.n_s))
        for i in range(self.n_s):
            out[2 * i, i], out[2 * i + 1, i] = self.observed, self.reached
        return out

    def symbol_index(self, s: FloatArray) -> npt.NDArray[np.int64]:
        """(...) the symbol whose clean vector is nearest each sensory vector (..., n_s)."""
        gap = ((s[..., None, :] - self.vectors) ** 2).sum(axis=-1)
        out: npt.NDArray[np.int64] = np.argmin(gap, axis=-1)
        return out

    def outputs(self, z: FloatArray) -> FloatArray:
        m = 2 * self.n_s
        s = self.vectors[np.argmax(z[..., :m], axis=-1)]
        out: FloatArray = np.concatenate([s, sigmoid(z[..., m:])], axis=-1)
        return out

    def loss_and_grad(self, z: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Per-member cross-entropy of the symbols plus `D_WEIGHT` × d's MSE, and dloss/dz."""
        m, rows = 2 * self.n_s, z.shape[1]
        logits = z[..., :m]
        shifted = logits - logits.max(axis=-1, keepdims=True)
        log_p = shifted - np.log(np.exp(shifted).sum(axis=-1, keepdims=True))
        onehot = np.zeros((*y.shape[:-1], m))
        np.put_along_axis(onehot, self.symbol_index(y[..., : self.n_s])[..., None], 1.0, -1)
        yd = sigmoid(z[..., m])
        err_d = yd - y[..., self.n_s]
        loss: FloatArray = (-(onehot * log_p).sum(axis=(1, 2)) / rows
                            + D_WEIGHT * (err_d * err_d).sum(axis=1) / rows)
        dz = np.empty_like(z)
        dz[..., :m] = (np.exp(log_p) - onehot) / rows
        dz[..., m] = D_WEIGHT * 2.0 * err_d * yd * (1.0 - yd) / rows
        return loss, dz


Head = SigmoidHead | SymbolHead
SIGMOID = SigmoidHead()


def check_head(name: str) -> None:
    """ValueError naming `name` unless it is one of `HEADS`."""
    if name not in HEADS:
        raise ValueError(f"output head {name!r}: expected one of {', '.join(HEADS)}")


def make_head(name: str, n_s: int, levels: tuple[float, float] = LEVELS) -> Head:
    """The head called `name`; `levels` (observed, reached) are the symbol scheme's."""
    check_head(name)
    return SigmoidHead() if name == "sigmoid" else SymbolHead(n_s, levels[0], levels[1])
