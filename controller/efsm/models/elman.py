"""The Elman network: a hidden layer whose previous activations are the context units.

    h_t = tanh(W x_t + b + U h_{t−1})        (δ: the context c_{t+1} is h_t)
    y_t = sigmoid(V h_t + c)                 (λ1, λ2: predicted s_{t+1}, d_{t+1} ∈ [0,1])

That readout is the chapter's (`head="sigmoid"`); `head="symbols"` reads V h_t + c as one
logit per symbol and one for d instead (`heads.py`). Either way a prediction is (s, d).

This module is the inference path; the network is trained by `ensemble.py` (BPTT and Adam in
NumPy over all members at once), because eager PyTorch pays about 20 µs per tiny op. So the
recurrence runs in NumPy here too, and no path records gradients: a `backward()` through
`sequence` fails loudly instead of returning gradients that miss W, b and U.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from controller.efsm.models.forecaster import FloatArray, IntArray
from controller.efsm.models.heads import LEVELS, Head, HeadName, check_head, make_head

DTYPE = torch.float64


@dataclass(frozen=True)
class ElmanConfig:
    n_s: int = 3  # sensory channels
    hidden: int = 8  # hidden units = context units
    head: HeadName = "sigmoid"  # the output layer (`heads.py`)
    levels: tuple[float, float] = LEVELS  # the symbols' observed and reached levels

    def __post_init__(self) -> None:
        if self.n_s < 1 or self.hidden < 1:
            raise ValueError(f"sizes must be positive: {self}")
        check_head(self.head)

    @property
    def output_head(self) -> Head:
        return make_head(self.head, self.n_s, self.levels)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _tanh_recurrence(pre: Tensor, u: Tensor, h0: Tensor) -> Tensor:
    """hs[t] = tanh(pre[t] + hs[t−1] @ U), hs[−1] = h0; pre (T, B, H), U (H, H), h0 (B, H)."""
    a = pre.detach().numpy()
    um = u.detach().numpy()
    h = h0.detach().numpy().copy()
    hs = np.empty_like(a)
    for t in range(a.shape[0]):
        h = np.tanh(a[t] + h @ um)
        hs[t] = h
    return torch.from_numpy(hs)


class ElmanNet(nn.Module):
    kind = "elman"
    h0: Tensor

    def __init__(self, config: ElmanConfig, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.config = config
        self.n_s = config.n_s
        self.head = config.output_head
        n_in, n_out, h = config.n_s + 2, self.head.units(config.n_s), config.hidden

        def uniform(*shape: int, fan_in: int) -> nn.Parameter:
            bound = 1.0 / np.sqrt(fan_in)
            w = torch.rand(*shape, generator=generator, dtype=DTYPE) * 2 * bound - bound
            return nn.Parameter(w)

        self.w = uniform(h, n_in, fan_in=n_in)
        self.b = uniform(h, fan_in=n_in)
        self.u = uniform(h, h, fan_in=h)
        self.v = uniform(n_out, h, fan_in=h)
        self.c = uniform(n_out, fan_in=h)
        # The blank context: the middle of tanh's range, no memory of anything.
        self.register_buffer("h0", torch.zeros(h, dtype=DTYPE))

    @torch.no_grad()
    def hidden_states(self, inputs: Tensor) -> Tensor:
        """(T, [B,] n_in) teacher-forced inputs from the blank context → (T, [B,] H)."""
        batched = inputs.dim() == 3
        x = inputs if batched else inputs[:, None, :]
        pre = x @ self.w.T + self.b
        h0 = self.h0.expand(x.shape[1], -1)
        out = _tanh_recurrence(pre, self.u.T, h0)
        return out if batched else out[:, 0, :]

    @torch.no_grad()
    def sequence(self, inputs: Tensor) -> Tensor:
        """(T, [B,] n_in) → (T, [B,] n_s + 1) teacher-forced one-step predictions."""
        return self.readout(self.hidden_states(inputs) @ self.v.T + self.c)

    def readout(self, z: Tensor) -> Tensor:
        """The predicted (s, d) from the output units' pre-activations."""
        if self.head.name == "sigmoid":  # torch's own: the chapter's numbers to the last bit
            return torch.sigmoid(z)
        return torch.from_numpy(self.head.outputs(z.numpy()))

    def context(self, history: FloatArray) -> Tensor:
        """The context after reading `history` (t, n_in) from the blank context, shape (H,)."""
        if len(history) == 0:
            return self.h0.clone()
        with torch.no_grad():
            return self.hidden_states(torch.as_tensor(history, dtype=DTYPE))[-1].clone()

    def start(self, history: FloatArray, current: FloatArray) -> ElmanRollout:
        h = self.context(np.asarray(history, dtype=np.float64).reshape(-1, self.n_s + 2))
        x = torch.as_tensor(np.asarray(current, dtype=np.float64).reshape(1, self.n_s + 1))
        return ElmanRollout(self, h[None], x)


class ElmanRollout:
    def __init__(self, net: ElmanNet, h: Tensor, last: Tensor) -> None:
        self.net, self.h, self.last = net, h, last

    @property
    def size(self) -> int:
        return int(self.h.shape[0])

    def step(self, decisions: IntArray) -> FloatArray:
        net = self.net
        a = torch.as_tensor(np.asarray(decisions, dtype=np.float64)).reshape(-1, 1)
        with torch.no_grad():
            x = torch.cat([self.last, a], dim=1)
            self.h = torch.tanh(x @ net.w.T + net.b + self.h @ net.u.T)
            self.last = net.readout(self.h @ net.v.T + net.c)
        return self.last.numpy().copy()

    def select(self, rows: IntArray) -> ElmanRollout:
        idx = torch.as_tensor(np.asarray(rows, dtype=np.int64))
        return ElmanRollout(self.net, self.h[idx], self.last[idx])
