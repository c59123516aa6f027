"""The Elman network: a hidden layer whose previous activations are the context units.

    h_t = tanh(W x_t + b + U h_{t−1})        (δ: the context c_{t+1} is h_t)
    y_t = sigmoid(V h_t + c)                 (λ1, λ2: predicted s_{t+1}, d_{t+1} ∈ [0,1])

Training runs the recurrence over one whole sequence (BPTT, batch). Eager PyTorch pays about
20 µs per tiny op, which made 5,000 iterations on 87 points take ~15 s; the recurrence's forward
and backward loops therefore run in NumPy inside one autograd Function (checked against
autograd by a gradcheck test), everything vectorisable over time stays in torch.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from controller.efsm.forecaster import FloatArray, IntArray

DTYPE = torch.float64


@dataclass(frozen=True)
class ElmanConfig:
    n_s: int = 3  # sensory channels
    hidden: int = 8  # hidden units = context units

    def __post_init__(self) -> None:
        if self.n_s < 1 or self.hidden < 1:
            raise ValueError(f"sizes must be positive: {self}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class _TanhRecurrence(torch.autograd.Function):
    """hs[t] = tanh(pre[t] + hs[t−1] @ U), hs[−1] = h0; pre (T, B, H), U (H, H), h0 (B, H)."""

    @staticmethod
    def forward(ctx: Any, pre: Tensor, u: Tensor, h0: Tensor) -> Tensor:
        a = pre.detach().numpy()
        um = u.detach().numpy()
        h = h0.detach().numpy().copy()
        hs = np.empty_like(a)
        for t in range(a.shape[0]):
            h = np.tanh(a[t] + h @ um)
            hs[t] = h
        out = torch.from_numpy(hs)
        ctx.save_for_backward(out, u, h0)
        return out

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        hs_t, u, h0 = ctx.saved_tensors
        hs = hs_t.numpy()
        g = np.ascontiguousarray(grad.detach().numpy())
        ut = np.ascontiguousarray(u.detach().numpy().T)
        dz = np.empty_like(g)
        carry = np.zeros(g.shape[1:])
        for t in range(g.shape[0] - 1, -1, -1):
            carry = (g[t] + carry @ ut) * (1.0 - hs[t] * hs[t])
            dz[t] = carry
        prev = np.concatenate([h0.detach().numpy()[None], hs[:-1]])
        du = np.einsum("tbi,tbj->ij", prev, dz)
        return torch.from_numpy(dz), torch.from_numpy(du), torch.from_numpy(dz[0] @ ut)


class ElmanNet(nn.Module):
    kind = "elman"
    h0: Tensor

    def __init__(self, config: ElmanConfig, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.config = config
        self.n_s = config.n_s
        n_in, n_out, h = config.n_s + 2, config.n_s + 1, config.hidden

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

    def hidden_states(self, inputs: Tensor) -> Tensor:
        """(T, [B,] n_in) teacher-forced inputs from the blank context → (T, [B,] H)."""
        batched = inputs.dim() == 3
        x = inputs if batched else inputs[:, None, :]
        pre = x @ self.w.T + self.b
        h0 = self.h0.expand(x.shape[1], -1)
        out: Tensor = _TanhRecurrence.apply(pre, self.u.T, h0)  # type: ignore[no-untyped-call]
        return out if batched else out[:, 0, :]

    def sequence(self, inputs: Tensor) -> Tensor:
        """(T, [B,] n_in) → (T, [B,] n_out) one-step predictions (the training path)."""
        return torch.sigmoid(self.hidden_states(inputs) @ self.v.T + self.c)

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
            self.last = torch.sigmoid(self.h @ net.v.T + net.c)
        return self.last.numpy().copy()

    def select(self, rows: IntArray) -> ElmanRollout:
        idx = torch.as_tensor(np.asarray(rows, dtype=np.int64))
        return ElmanRollout(self.net, self.h[idx], self.last[idx])
