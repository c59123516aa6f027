"""K Elman networks trained at once, and the closed-loop loss that picks one of them.

Every weight carries a leading member axis K; the forward pass, the hand-written backward pass
(BPTT) and Adam run in NumPy over all members together, one call per operation for all of
them. Members never interact: each has its own initialisation, its own input-noise generator
and its own loss, so member k of an ensemble follows exactly the trajectory of a single
network trained alone with its seeds. Batching saves Python overhead but not arithmetic: with
~100 windows of 8 BPs the work is elementwise over K·L·B·H values and an iteration costs about
K single-network ones (see `StackTrainer.CHUNK`), against 1.1 ms for one network through
PyTorch autograd and 0.5 ms here.

The loss of a member is the teacher-forced one-step MSE on all overlapping windows of the
training sequence, each read from the blank context (see `TrainConfig`). The closed-loop loss
that picks a member (`closed_loop_loss`) instead feeds the network its own predictions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch

from controller.efsm.models.elman import ElmanConfig, ElmanNet
from controller.efsm.models.heads import SIGMOID, Head

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


def member_seed(seed: int, k: int) -> int:
    """Member 0 is the network built with `seed` itself; the others get seeds derived from
    (seed, k) that no other training seed's members share."""
    if k == 0:
        return seed
    return int(np.random.SeedSequence([seed, k]).generate_state(1, np.uint32)[0])


@dataclass
class ElmanStack:
    """Weights of K Elman networks: w (K,H,n_in), b (K,H), u (K,H,H), v (K,units,H), c (K,units).

    Shapes follow `ElmanNet`: h_t = tanh(x_t wᵀ + b + h_{t−1} uᵀ), y_t = head(h_t vᵀ + c); every
    member has the same output head."""

    w: FloatArray
    b: FloatArray
    u: FloatArray
    v: FloatArray
    c: FloatArray
    head: Head = SIGMOID

    NAMES = ("w", "b", "u", "v", "c")

    @property
    def members(self) -> int:
        return int(self.w.shape[0])

    def arrays(self) -> list[FloatArray]:
        return [getattr(self, n) for n in self.NAMES]

    @classmethod
    def from_nets(cls, nets: Sequence[ElmanNet]) -> ElmanStack:
        w, b, u, v, c = (np.stack([getattr(n, name).detach().numpy().copy() for n in nets])
                         for name in cls.NAMES)
        return cls(w, b, u, v, c, head=nets[0].head)

    def with_arrays(self, arrays: Sequence[FloatArray]) -> ElmanStack:
        """The same head on other weights (the order of `arrays()`)."""
        w, b, u, v, c = arrays
        return ElmanStack(w, b, u, v, c, head=self.head)

    def write_into(self, net: ElmanNet, k: int) -> None:
        with torch.no_grad():
            for name in self.NAMES:
                getattr(net, name).copy_(torch.from_numpy(getattr(self, name)[k]))


def init_stack(config: ElmanConfig, seeds: Sequence[int]) -> ElmanStack:
    """Member k initialised exactly as `ElmanNet(config, Generator(seeds[k]))`."""
    return ElmanStack.from_nets(
        [ElmanNet(config, torch.Generator().manual_seed(s)) for s in seeds])


def loss_and_grads(p: ElmanStack, x: FloatArray, y: FloatArray
                   ) -> tuple[FloatArray, list[FloatArray]]:
    """Per-member teacher-forced loss (K,) and its gradients (same shapes as `p.arrays()`):
    the MSE for the sigmoid head, the head's own for another (`heads.py`).

    x: (K, L, B, n_in) inputs (noise already added, one copy per member), y: (L, B, n_s + 1)
    targets; every window starts from the blank context."""
    k_, length, batch, n_in = x.shape
    n_out = y.shape[-1]
    hid = p.w.shape[1]
    ut = p.u.transpose(0, 2, 1)
    pre = (x.reshape(k_, length * batch, n_in) @ p.w.transpose(0, 2, 1)
           ).reshape(k_, length, batch, hid) + p.b[:, None, None, :]
    hs = np.empty_like(pre)
    h = np.zeros((k_, batch, hid))
    for t in range(length):
        h = np.tanh(pre[:, t] + h @ ut)
        hs[:, t] = h
    hs2 = hs.reshape(k_, length * batch, hid)
    z = hs2 @ p.v.transpose(0, 2, 1) + p.c[:, None, :]  # (K, L·B, units)
    loss, dz = p.head.loss_and_grad(z, y.reshape(1, length * batch, n_out))
    dv = dz.transpose(0, 2, 1) @ hs2
    dc = dz.sum(axis=1)
    dh = (dz @ p.v).reshape(k_, length, batch, hid)
    dpre = np.empty_like(pre)
    carry = np.zeros((k_, batch, hid))
    for t in range(length - 1, -1, -1):  # BPTT through the context units
        carry = (dh[:, t] + carry @ p.u) * (1.0 - hs[:, t] * hs[:, t])
        dpre[:, t] = carry
    prev = np.concatenate([np.zeros((k_, 1, batch, hid)), hs[:, :-1]], axis=1)
    dpre2 = dpre.reshape(k_, length * batch, hid).transpose(0, 2, 1)
    du = dpre2 @ prev.reshape(k_, length * batch, hid)
    dw = dpre2 @ x.reshape(k_, length * batch, n_in)
    db = dpre.sum(axis=(1, 2))
    return loss, [dw, db, du, dv, dc]


class Adam:
    """torch.optim.Adam's update (L2 weight decay added to the gradient as torch does, no
    amsgrad), on NumPy arrays in place."""

    def __init__(self, params: list[FloatArray], lr: float, betas: tuple[float, float] = (
            0.9, 0.999), eps: float = 1e-8, weight_decay: float = 0.0) -> None:
        self.params, self.lr, self.betas, self.eps = params, lr, betas, eps
        self.weight_decay = weight_decay
        self.m = [np.zeros_like(q) for q in params]
        self.v = [np.zeros_like(q) for q in params]
        self.t = 0

    def step(self, grads: list[FloatArray]) -> None:
        self.t += 1
        b1, b2 = self.betas
        c1, c2 = 1.0 - b1**self.t, np.sqrt(1.0 - b2**self.t)
        for q, g, m, v in zip(self.params, grads, self.m, self.v, strict=True):
            if self.weight_decay:
                g = g + self.weight_decay * q
            m *= b1
            m += (1.0 - b1) * g
            v *= b2
            v += (1.0 - b2) * g * g
            q -= (self.lr / c1) * m / (np.sqrt(v) / c2 + self.eps)


def closed_loop_loss(p: ElmanStack, inputs: FloatArray, horizon: int, warmup: int = 3
                     ) -> FloatArray:
    """Per-member MSE (K,) of free-running predictions along a recorded sequence.

    inputs: (N, n_in) the rows (s, d, a). From every start t ≥ warmup with t + horizon < N the
    member reads x_0..x_{t−1} from the blank context (as the evaluation does), is given the
    observed (s_t, d_t), and predicts `horizon` BPs ahead closed loop over the decisions that
    were really taken; the squared error against what was recorded, averaged over starts,
    horizons and outputs."""
    n, n_in = inputs.shape
    n_out = n_in - 1
    starts = np.arange(warmup, n - horizon)
    if len(starts) == 0:
        raise ValueError(f"a sequence of {n} BPs has no start for horizon {horizon}")
    k_ = p.members
    ut = p.u.transpose(0, 2, 1)
    vt = p.v.transpose(0, 2, 1)
    h = np.zeros((k_, 1, p.w.shape[1]))
    warm = []
    pre = inputs[None] @ p.w.transpose(0, 2, 1) + p.b[:, None, :]  # (K, N, H)
    for t in range(n):
        h = np.tanh(pre[:, t: t + 1] + h @ ut)
        warm.append(h)
    hs = np.concatenate(warm, axis=1)  # (K, N, H): context after reading x_0..x_t
    g = hs[:, starts]
    yh = p.head.outputs(g @ vt + p.c[:, None, :])
    total = np.zeros(k_)
    w_s, w_a = p.w[:, :, :n_out].transpose(0, 2, 1), p.w[:, :, n_out:].transpose(0, 2, 1)
    for j in range(horizon):
        e = yh - inputs[None, starts + j + 1, :n_out]
        total += np.einsum("kbo,kbo->k", e, e)
        if j + 1 < horizon:
            a = inputs[None, starts + j + 1, n_out:]
            g = np.tanh(yh @ w_s + a @ w_a + p.b[:, None, :] + g @ ut)
            yh = p.head.outputs(g @ vt + p.c[:, None, :])
    out: FloatArray = total / (len(starts) * horizon * n_out)
    return out


class StackTrainer:
    """Adam on every member of a stack, one full-batch step per iteration; members can be
    dropped between iterations (their Adam moments and noise generators go with them).

    x (L, B, n_in), y (L, B, n_out): the windows; noise (n_in,): the σ added to each input
    column at every iteration, drawn for member k from rngs[k]. From iteration
    `decay_at` × `iterations` on, the learning rate is a tenth."""

    #: members per NumPy call: past ~4, the (K, L, B, H) arrays of a call leave the L1/L2
    #: caches and an iteration costs more than K single-member ones (8 in one call: 6.5 ms,
    #: in two calls of 4: 3.8 ms, on the 2-core Xeon of bench/RESULTS.md)
    CHUNK = 4

    def __init__(self, stack: ElmanStack, x: FloatArray, y: FloatArray, iterations: int,
                 lr: float, noise: FloatArray, rngs: Sequence[np.random.Generator],
                 decay_at: float = 0.8, weight_decay: float = 0.0) -> None:
        if len(rngs) != stack.members:
            raise ValueError(f"{len(rngs)} noise generators for {stack.members} members")
        self.stack, self.x, self.y, self.iterations = stack, x, y, iterations
        self.lr, self.noise, self.rngs = lr, noise, list(rngs)
        self.decay = int(iterations * decay_at)
        self.opt = Adam(stack.arrays(), lr, weight_decay=weight_decay)
        self.it = 0
        self._cols = np.flatnonzero(noise)

    def keep(self, members: Sequence[int]) -> None:
        """Go on with these members only (indices into the current stack)."""
        idx = np.asarray(members, dtype=np.int64)
        self.stack = self.stack.with_arrays([a[idx] for a in self.stack.arrays()])
        self.rngs = [self.rngs[i] for i in idx]
        opt = self.opt
        self.opt = Adam(self.stack.arrays(), opt.lr, opt.betas, opt.eps, opt.weight_decay)
        self.opt.m = [m[idx] for m in opt.m]
        self.opt.v = [v[idx] for v in opt.v]
        self.opt.t = opt.t

    def run(self, n: int, on_iteration: Callable[[int, FloatArray], None] | None = None
            ) -> None:
        """n more iterations; on_iteration(global iteration, per-member loss)."""
        k_ = self.stack.members
        for _ in range(n):
            if self.it >= self.iterations:
                raise ValueError(f"all {self.iterations} iterations are done")
            if self.it == self.decay:
                self.opt.lr = self.lr * 0.1
            xi = np.broadcast_to(self.x, (k_, *self.x.shape))
            if len(self._cols):
                xi = xi.copy()
                for k, r in enumerate(self.rngs):
                    xi[k][..., self._cols] += r.standard_normal(
                        (*self.x.shape[:-1], len(self._cols))) * self.noise[self._cols]
            parts = [loss_and_grads(self.stack.with_arrays([a[j: j + self.CHUNK]
                                                             for a in self.stack.arrays()]),
                                    xi[j: j + self.CHUNK], self.y)
                     for j in range(0, k_, self.CHUNK)]
            loss = np.concatenate([q[0] for q in parts])
            grads = [np.concatenate([q[1][i] for q in parts]) for i in range(5)] \
                if len(parts) > 1 else parts[0][1]
            self.opt.step(grads)
            if on_iteration is not None:
                on_iteration(self.it, loss)
            self.it += 1


def unclear_rate(p: ElmanStack, inputs: FloatArray, clear: Callable[[FloatArray], BoolArray],
                 horizon: int, warmup: int = 3) -> FloatArray:
    """Per-member share (K,) of closed-loop predictions that name no output symbol.

    From every BP t ≥ warmup of a recorded sequence, with the context of x_0..x_{t−1}, all
    2^horizon programs are predicted closed loop (as the evaluation does, but on training
    data); `clear(s)` says which predicted sensory vectors name a symbol. Every BP of the true
    machine has a clear output, so each unclear prediction is certainly wrong: the rate is a
    label-free lower bound on the closed-loop error, and it covers the decisions that were
    never taken in the recorded run, where `closed_loop_loss` sees nothing."""
    n, n_in = inputs.shape
    n_out = n_in - 1
    starts = np.arange(warmup, n)
    if len(starts) == 0:
        raise ValueError(f"a sequence of {n} BPs has no start after a warm-up of {warmup}")
    progs = ((np.arange(2**horizon)[:, None] >> np.arange(horizon - 1, -1, -1)) & 1
             ).astype(np.float64)  # (P, horizon), the order of forecaster.all_programs
    k_, hid = p.members, p.w.shape[1]
    ut = p.u.transpose(0, 2, 1)
    vt = p.v.transpose(0, 2, 1)
    pre = inputs[None, :, :n_out] @ p.w[:, :, :n_out].transpose(0, 2, 1) + p.b[:, None, :]
    h = np.zeros((k_, 1, hid))
    warm = [h]
    for t in range(n - 1):  # contexts after x_0..x_{t}: warm[t + 1]
        h = np.tanh(pre[:, t: t + 1] + inputs[None, t: t + 1, n_out:] @
                    p.w[:, :, n_out:].transpose(0, 2, 1) + h @ ut)
        warm.append(h)
    ctx = np.concatenate(warm, axis=1)[:, starts]  # (K, S, H): context before BP t
    n_p = len(progs)
    g = np.repeat(ctx, n_p, axis=1)  # (K, S·P, H)
    last = np.repeat(inputs[None, starts, :n_out], n_p, axis=1)
    a_all = np.tile(progs, (len(starts), 1))  # (S·P, horizon)
    w_s = p.w[:, :, :n_out].transpose(0, 2, 1)
    w_a = p.w[:, :, n_out:].transpose(0, 2, 1)
    unclear = np.zeros(k_)
    for j in range(horizon):
        g = np.tanh(last @ w_s + a_all[None, :, j: j + 1] @ w_a + p.b[:, None, :] + g @ ut)
        last = p.head.outputs(g @ vt + p.c[:, None, :])
        unclear += (~clear(last[..., : n_out - 1])).sum(axis=1)
    out: FloatArray = unclear / (len(starts) * n_p * horizon)
    return out


def member_rollouts(p: ElmanStack, history: FloatArray, current: FloatArray,
                    programs: npt.NDArray[np.int64]) -> FloatArray:
    """(K, P, k, n_out) every member's closed-loop predictions of the programs (P, k).

    As `forecaster.rollout_programs` for each member: the context from reading `history`
    (t, n_in) from the blank context, then the observed `current` (n_out,) and the programs'
    decisions, each prediction fed back as the next input."""
    k_, hid = p.members, p.w.shape[1]
    n_out = p.w.shape[2] - 1  # (s, d): the inputs but the decision
    ut = p.u.transpose(0, 2, 1)
    vt = p.v.transpose(0, 2, 1)
    h = np.zeros((k_, 1, hid))
    if len(history):
        pre = np.asarray(history)[None] @ p.w.transpose(0, 2, 1) + p.b[:, None, :]
        for t in range(pre.shape[1]):
            h = np.tanh(pre[:, t: t + 1] + h @ ut)
    n_p, steps = programs.shape
    g = np.repeat(h, n_p, axis=1)  # (K, P, H)
    last = np.broadcast_to(np.asarray(current, dtype=np.float64), (k_, n_p, n_out))
    w_s = p.w[:, :, :n_out].transpose(0, 2, 1)
    w_a = p.w[:, :, n_out:].transpose(0, 2, 1)
    out = np.empty((k_, n_p, steps, n_out))
    a_all = programs.astype(np.float64)
    for j in range(steps):
        g = np.tanh(last @ w_s + a_all[None, :, j: j + 1] @ w_a + p.b[:, None, :] + g @ ut)
        last = p.head.outputs(g @ vt + p.c[:, None, :])
        out[:, :, j] = last
    return out
