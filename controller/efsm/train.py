"""Batch training on the whole sequence: every iteration one gradient step on the full MSE."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import torch
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from torch import Tensor, nn

from controller.efsm.dataset import EfsmDataset
from controller.efsm.elman import ElmanConfig, ElmanNet
from controller.efsm.gru import GruConfig, GruNet

DTYPE = torch.float64


class SequenceModel(Protocol):
    kind: str

    def sequence(self, inputs: Tensor) -> Tensor: ...

    def parameters(self, recurse: bool = True) -> object: ...


@dataclass(frozen=True)
class TrainConfig:
    """Every iteration is one gradient step on the MSE over the whole sequence.

    window: the sequence is cut into all overlapping windows of this many BPs, each read from
    the blank context, and all of them form one batch. Trained on one unbroken run, the
    network "invents" context (the chapter's dynamic overfitting) and its long-run context
    generalises badly (chapter-like graph, 87 BPs: horizon-1 symbol accuracy 0.52 against 0.97
    with windows of 8); None trains on the single unbroken sequence.
    input_noise: Gaussian σ added to the (s, d) inputs at every iteration, so the network
    learns to tolerate its own imperfect predictions fed back in closed loop (efsm arena,
    trained on seed 1, held-out seeds 101/102: symbol accuracy at horizon 4 0.82/0.88 with
    σ = 0.05, 0.88/0.93 with σ = 0.1).
    """

    iterations: int = 5000
    learning_rate: float = 0.01  # Adam; the last fifth of the run decays it tenfold
    weight_decay: float = 0.0
    window: int | None = 8
    input_noise: float = 0.1
    seed: int = 0

    def __post_init__(self) -> None:
        if self.iterations < 1 or self.learning_rate <= 0 or self.weight_decay < 0 or \
                self.input_noise < 0 or (self.window is not None and self.window < 1):
            raise ValueError(f"bad training configuration: {self}")


@dataclass
class TrainResult:
    mse: float  # final one-step (teacher-forced) MSE on the training sequence
    seconds: float
    iterations: int
    losses: list[float] = field(default_factory=list)  # every 100 iterations


def make_model(kind: str, n_s: int, hidden: int, seed: int) -> ElmanNet | GruNet:
    gen = torch.Generator().manual_seed(seed)
    if kind == "elman":
        return ElmanNet(ElmanConfig(n_s=n_s, hidden=hidden), gen)
    if kind == "gru":
        return GruNet(GruConfig(n_s=n_s, hidden=hidden), gen)
    raise ValueError(f"model kind {kind!r}: expected 'elman' or 'gru'")


def windows(x: Tensor, y: Tensor, window: int | None) -> tuple[Tensor, Tensor]:
    """(T, n) pairs → (L, B, n) batches: every window of length L = min(window, T)."""
    if window is None or window >= len(x):
        return x[:, None, :], y[:, None, :]
    idx = torch.arange(len(x) - window + 1)[None, :] + torch.arange(window)[:, None]
    return x[idx], y[idx]


def train(model: nn.Module, data: EfsmDataset, config: TrainConfig = TrainConfig(),
          progress: bool = False) -> TrainResult:
    x_np, y_np = data.training_pairs()
    x, y = windows(torch.as_tensor(x_np, dtype=DTYPE), torch.as_tensor(y_np, dtype=DTYPE),
                   config.window)
    gen = torch.Generator().manual_seed(config.seed)
    noise_mask = torch.zeros(x.shape[-1], dtype=DTYPE)
    noise_mask[: data.n_s + 1] = config.input_noise  # the decision stays exact
    opt = torch.optim.Adam(model.parameters(), lr=config.learning_rate,
                           weight_decay=config.weight_decay, foreach=True)
    decay_at = int(config.iterations * 0.8)
    losses: list[float] = []
    t0 = time.perf_counter()
    with Progress(TextColumn(f"training {getattr(model, 'kind', 'model')}"), BarColumn(),
                  TextColumn("{task.completed}/{task.total} mse {task.fields[mse]:.4f}"),
                  TimeRemainingColumn(), disable=not progress, transient=True) as bar:
        task = bar.add_task("train", total=config.iterations, mse=float("nan"))
        for it in range(config.iterations):
            if it == decay_at:
                for group in opt.param_groups:
                    group["lr"] = config.learning_rate * 0.1
            opt.zero_grad()
            xi = x + torch.randn(x.shape, generator=gen, dtype=DTYPE) * noise_mask \
                if config.input_noise else x
            loss = torch.mean((model.sequence(xi) - y) ** 2)  # type: ignore[operator]
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            if it % 100 == 0:
                losses.append(float(loss.detach()))
                bar.update(task, completed=it, mse=losses[-1])
        bar.update(task, completed=config.iterations)
    seconds = time.perf_counter() - t0
    with torch.no_grad():  # the reported training MSE: the unbroken sequence, no noise
        mse = float(torch.mean((model.sequence(torch.as_tensor(x_np, dtype=DTYPE))  # type: ignore[operator]
                                - torch.as_tensor(y_np, dtype=DTYPE)) ** 2))
    return TrainResult(mse=mse, seconds=seconds, iterations=config.iterations, losses=losses)
