"""Batch training on the whole sequence: every iteration one gradient step on the full MSE
(the chapter's sigmoid output head; another head trains on its own loss, `heads.py`).

Two regimes, one switch (`TrainConfig.regime`): the project's default (windows from a blank
context, input noise, Adam, an ensemble with closed-loop selection; see `TrainConfig`) and
the chapter's (`chapter_config`): plain batch gradient descent on the MSE of the whole
unbroken sequence, read once from the blank context, 5,000 iterations, the lowest training
MSE of a few initialisations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
import torch
from rich.progress import BarColumn, TextColumn, TimeRemainingColumn
from torch import Tensor

from controller.efsm.data.dataset import EfsmDataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.evaluation.evaluate import one_step_mse
from controller.efsm.models.elman import ElmanConfig, ElmanNet
from controller.efsm.models.ensemble import (
    ElmanStack,
    FloatArray,
    StackTrainer,
    closed_loop_loss,
    init_stack,
    loss_and_grads,
    member_seed,
    unclear_rate,
)
from controller.efsm.models.forecaster import IntArray
from controller.efsm.models.gru import GruConfig, GruNet
from controller.efsm.models.heads import LEVELS, HeadName
from controller.progress import Progress

DTYPE = torch.float64
Regime = Literal["default", "chapter"]
REGIMES: tuple[Regime, ...] = ("default", "chapter")
#: the chapter's training: "5000 iterations ... the gradient of the MSE on the whole training
#: set ("batch" variant)"
CHAPTER_ITERATIONS = 5000
#: step of plain gradient descent; the chapter gives none. The MSE is a mean over T·(n_s + 1)
#: outputs behind sigmoids, so its gradient is small. Chapter arena, 101 → 86 and 101 → 80 BPs
#: of exploration seeds 0 and 1, 5,000 iterations, final one-step MSE (initialisation seed 0;
#: for seed 1's data also initialisation 1): 0.25 → – / 0.025, 0.5 → 0.020 / 0.014,
#: 1.0 → 0.0052 / 0.0080 and 0.095, 2.0 → 0.0068 / 0.11, 8.0 → 0.056, 32 → 0.16 (seed 0).
#: From 1.0 up the loss jumps tenfold now and then and may not come back (initialisation 1);
#: 0.5 descends smoothly and ends where the chapter's training error was (0.01–0.02).
CHAPTER_LEARNING_RATE = 0.5
#: initialisations trained side by side in the chapter regime; the one whose final MSE on the
#: training sequence (the chapter's measure, nothing held out) is lowest becomes the model.
#: The chapter reports training MSE "from 0.01 to 0.02"; plain descent from some
#: initialisations stalls far above it: chapter arena, exploration seed 0 (101 → 90 BPs),
#: initialisation 0 stops at 0.056 and plans nothing from the start, initialisations 1–5 end
#: at 0.015–0.023 and all plan 1-1-1 (bench/RESULTS.md, issue 14).
CHAPTER_RESTARTS = 3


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
    members, keep, select_at, select_horizon (Elman only): what one network learns depends
    strongly on its initialisation — efsm arena, 24 initialisations trained on the same 101
    BPs: mean held-out symbol accuracy (h1–h4, held-out seeds 1, 101..105) 0.65–0.95, one in
    five below 0.85. So `members` networks start from different seeds (member 0 is the model
    passed in); after `select_at` × iterations only the best `keep` go on, and at the end the
    best one is the model. "Best" is judged closed loop on the training sequence, from every
    BP with the context of everything before it, `select_horizon` BPs ahead: first the share
    of all 2^select_horizon programs' predictions that name no output symbol (`unclear_rate`:
    certainly wrong, and it covers decisions the run never took), then the MSE over the
    decisions really taken (`closed_loop_loss`). Rank correlation with held-out accuracy over
    16 initialisations: −0.57/−0.64 for the unclear share, −0.02/−0.52 for that MSE (training
    seeds 0/1). Members never interact, so the model is exactly the network its seeds give
    trained alone. Cost: members × select_at + keep × (1 − select_at) single trainings (the
    arithmetic is elementwise, batching members saves only Python overhead): 8, 4, 0.1 cost
    4.4 and took ~8 s here. Over torch seeds 0–5 × exploration seeds 0/1 the mean held-out
    accuracy went from 0.735–0.952 (one network) to 0.882–0.952, the worst seed-and-horizon
    from 0.57 to 0.77 (bench/RESULTS.md). Measured and rejected (mean held-out accuracy of 8
    initialisations, exploration seed 0 / 1, against 0.87 / 0.86 for this configuration with
    one member): a free-running multi-step term in the loss (0.76: lower closed-loop training
    error, worse held-out), 12 hidden units (0.84 / 0.88), 16 (0.88 / 0.90; not tried with the
    selection), weight decay 1e-4 (0.85), lr 0.003 / 0.02 (0.83 / 0.88), selecting on a
    held-out last fifth of the run (the network lacks that fifth); σ = 0.2 with the selection
    (0.90 / 0.89 against 0.92 / 0.92, 6 torch seeds); averaging the members' predictions
    (no better than the selected member).
    """

    iterations: int = 5000
    #: "chapter": plain gradient descent at `learning_rate` on the whole sequence, every
    #: other field but `iterations` and `seed` ignored (build it with `chapter_config`)
    regime: Regime = "default"
    learning_rate: float = 0.01  # Adam; the last fifth of the run decays it tenfold
    weight_decay: float = 0.0
    window: int | None = 8
    input_noise: float = 0.1
    seed: int = 0
    members: int = 8
    keep: int = 4
    select_at: float = 0.1
    select_horizon: int = 5

    def __post_init__(self) -> None:
        if self.iterations < 1 or self.learning_rate <= 0 or self.weight_decay < 0 or \
                self.input_noise < 0 or (self.window is not None and self.window < 1):
            raise ValueError(f"bad training configuration: {self}")
        if self.regime not in REGIMES:
            raise ValueError(f"regime {self.regime!r}: expected one of {', '.join(REGIMES)}")
        if self.members < 1 or not 1 <= self.keep <= self.members or \
                not 0.0 <= self.select_at <= 1.0 or self.select_horizon < 1:
            raise ValueError(f"bad member selection: {self}")


def chapter_config(seed: int = 0, iterations: int = CHAPTER_ITERATIONS,
                   restarts: int = CHAPTER_RESTARTS) -> TrainConfig:
    """The chapter's regime: plain batch gradient descent on the whole sequence from the blank
    context, no input noise, no weight decay; `restarts` initialisations, one network kept
    (the lowest training MSE, see `CHAPTER_RESTARTS`)."""
    return TrainConfig(iterations=iterations, regime="chapter",
                       learning_rate=CHAPTER_LEARNING_RATE, window=None, input_noise=0.0,
                       seed=seed, members=restarts, keep=1)


@dataclass
class TrainResult:
    mse: float  # final one-step (teacher-forced) MSE on the training sequence
    seconds: float
    iterations: int
    losses: list[float] = field(default_factory=list)  # every 100 iterations (of the model)
    selected: int = 0  # which member became the model (Elman)
    member_seeds: list[int] = field(default_factory=list)
    #: closed-loop training loss of each member when it was dropped or at the end (None: no
    #: closed-loop loss computed, e.g. a GRU)
    closed_loop: list[float | None] = field(default_factory=list)
    #: share of unclear closed-loop outputs over all programs, same moments (see `unclear_rate`)
    unclear: list[float | None] = field(default_factory=list)
    survivors: list[int] = field(default_factory=list)  # members trained to the end
    optimiser: str = "adam"  # "gd": the chapter's plain gradient descent


def make_model(kind: str, n_s: int, hidden: int, seed: int, head: HeadName = "sigmoid",
               levels: tuple[float, float] = LEVELS) -> ElmanNet | GruNet:
    """A fresh network; `head` and `levels` (the symbols' observed and reached levels) are
    the Elman network's output layer (`heads.py`; the GRU has the sigmoid one only)."""
    gen = torch.Generator().manual_seed(seed)
    if kind == "elman":
        return ElmanNet(ElmanConfig(n_s=n_s, hidden=hidden, head=head, levels=levels), gen)
    if kind == "gru":
        if head != "sigmoid":
            raise ValueError(f"the GRU has the sigmoid output head only, not {head!r}")
        return GruNet(GruConfig(n_s=n_s, hidden=hidden), gen)
    raise ValueError(f"model kind {kind!r}: expected 'elman' or 'gru'")


def matched_gru_hidden(n_s: int, elman_hidden: int) -> int:
    """The GRU size whose weight count is nearest an Elman network's of `elman_hidden` units
    (a tie: the smaller): a baseline of the same capacity. A GRU unit has three gates' weights,
    so the same width would give it three times the network's (8 Elman units: a 4-unit GRU,
    152 weights against 148; 32 units: 17, 1,296 against 1,348)."""
    def weights(kind: str, hidden: int) -> int:
        return sum(p.numel() for p in make_model(kind, n_s, hidden, 0).parameters())

    target = weights("elman", elman_hidden)
    return min(range(1, elman_hidden + 1), key=lambda h: (abs(weights("gru", h) - target), h))


def windows(x: Tensor, y: Tensor, window: int | None) -> tuple[Tensor, Tensor]:
    """(T, n) pairs → (L, B, n) batches: every window of length L = min(window, T)."""
    if window is None or window >= len(x):
        return x[:, None, :], y[:, None, :]
    idx = torch.arange(len(x) - window + 1)[None, :] + torch.arange(window)[:, None]
    return x[idx], y[idx]


def _bar(kind: str, progress: bool) -> Progress:
    return Progress(TextColumn(f"training {kind}"), BarColumn(),
                    TextColumn("{task.completed}/{task.total} mse {task.fields[mse]:.4f}"),
                    TimeRemainingColumn(), disable=not progress, transient=True)


def train(model: ElmanNet | GruNet, data: EfsmDataset, config: TrainConfig = TrainConfig(),
          progress: bool = False) -> TrainResult:
    """Train `model` in place. An Elman network is member 0 of the ensemble (its own initial
    weights); the chosen member's weights are written back into it. The chapter regime
    trains `model` and `config.members − 1` other initialisations by plain gradient descent
    and keeps the lowest training MSE."""
    if config.regime == "chapter":
        if not isinstance(model, ElmanNet):
            raise ValueError("the chapter regime trains an Elman network (the chapter's RNN "
                             "with a hidden layer)")
        return _train_chapter(model, data, config, progress)
    if isinstance(model, ElmanNet):
        return _train_elman(model, data, config, progress)
    return _train_torch(model, data, config, progress)


def _train_elman(model: ElmanNet, data: EfsmDataset, config: TrainConfig,
                 progress: bool) -> TrainResult:
    x_np, y_np = data.training_pairs()
    xw, yw = windows(torch.as_tensor(x_np, dtype=DTYPE), torch.as_tensor(y_np, dtype=DTYPE),
                     config.window)
    seeds = [member_seed(config.seed, k) for k in range(config.members)]
    nets = [model] + [ElmanNet(model.config, torch.Generator().manual_seed(s))
                      for s in seeds[1:]]
    noise = np.zeros(xw.shape[-1])
    noise[: data.n_s + 1] = config.input_noise  # the decision stays exact
    trainer = StackTrainer(ElmanStack.from_nets(nets), xw.numpy(), yw.numpy(),
                           config.iterations, config.learning_rate, noise,
                           [np.random.default_rng([config.seed, k]) for k in range(config.members)],
                           weight_decay=config.weight_decay)
    full = data.inputs()
    clear = SymbolScheme.from_meta(data.meta).clear
    alive = list(range(config.members))
    closed: list[float | None] = [None] * config.members
    unclear: list[float | None] = [None] * config.members

    def ranking() -> IntArray:
        """Current members, best first: fewest unclear outputs, then closed-loop MSE."""
        cl = closed_loop_loss(trainer.stack, full, config.select_horizon)
        un = unclear_rate(trainer.stack, full, clear, config.select_horizon)
        for j, k in enumerate(alive):
            closed[k], unclear[k] = float(cl[j]), float(un[j])
        return np.lexsort((cl, un))

    cut = min(config.iterations, round(config.iterations * config.select_at))
    if config.keep == config.members or cut == 0:
        cut = config.iterations  # nothing to drop on the way
    losses: list[float] = []
    t0 = time.perf_counter()
    with _bar(model.kind, progress) as bar:
        task = bar.add_task("train", total=config.iterations, mse=float("nan"))

        def tick(it: int, loss: FloatArray) -> None:
            if it % 100 == 0:
                losses.append(float(loss.min()))
                bar.update(task, completed=it, mse=losses[-1])

        trainer.run(cut, tick)
        if cut < config.iterations:
            survivors = sorted(int(j) for j in ranking()[: config.keep])
            alive = [alive[j] for j in survivors]
            trainer.keep(survivors)
            trainer.run(config.iterations - cut, tick)
        chosen = int(ranking()[0])
        trainer.stack.write_into(model, chosen)
        bar.update(task, completed=config.iterations)
    seconds = time.perf_counter() - t0
    return TrainResult(mse=one_step_mse(model, data), seconds=seconds,
                       iterations=config.iterations, losses=losses, selected=alive[chosen],
                       member_seeds=seeds, closed_loop=closed, unclear=unclear,
                       survivors=alive)


def _train_chapter(model: ElmanNet, data: EfsmDataset, config: TrainConfig,
                   progress: bool) -> TrainResult:
    """w ← w − lr · ∇MSE over the whole sequence, `config.iterations` times (BPTT through all
    of it; the gradients are `ensemble.loss_and_grads`' with one window), for `config.members`
    initialisations at once (member 0 is `model` itself, the others `member_seed`'s; each
    descends alone); the lowest final MSE is written into `model`."""
    x_np, y_np = data.training_pairs()
    seeds = [member_seed(config.seed, k) for k in range(config.members)]
    nets = [model] + [ElmanNet(model.config, torch.Generator().manual_seed(s))
                      for s in seeds[1:]]
    stack = ElmanStack.from_nets(nets)
    x = np.broadcast_to(x_np[None, :, None, :], (config.members, len(x_np), 1, x_np.shape[1]))
    y = y_np[:, None, :]  # (K, L=T, B=1, n) and (L, B, n)
    losses: list[float] = []
    t0 = time.perf_counter()
    with _bar(model.kind, progress) as bar:
        task = bar.add_task("train", total=config.iterations, mse=float("nan"))
        for it in range(config.iterations):
            loss, grads = loss_and_grads(stack, x, y)
            for p, g in zip(stack.arrays(), grads, strict=True):
                p -= config.learning_rate * g
            if it % 100 == 0:
                losses.append(float(loss.min()))
                bar.update(task, completed=it, mse=losses[-1])
        bar.update(task, completed=config.iterations)
    final, _ = loss_and_grads(stack, x, y)
    chosen = int(np.argmin(final))
    stack.write_into(model, chosen)
    return TrainResult(mse=one_step_mse(model, data), seconds=time.perf_counter() - t0,
                       iterations=config.iterations, losses=losses, selected=chosen,
                       member_seeds=seeds, closed_loop=[None] * config.members,
                       unclear=[None] * config.members, survivors=list(range(config.members)),
                       optimiser="gd")


def _train_torch(model: GruNet, data: EfsmDataset, config: TrainConfig,
                 progress: bool) -> TrainResult:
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
    with _bar(getattr(model, "kind", "model"), progress) as bar:
        task = bar.add_task("train", total=config.iterations, mse=float("nan"))
        for it in range(config.iterations):
            if it == decay_at:
                for group in opt.param_groups:
                    group["lr"] = config.learning_rate * 0.1
            opt.zero_grad()
            xi = x + torch.randn(x.shape, generator=gen, dtype=DTYPE) * noise_mask \
                if config.input_noise else x
            loss = torch.mean((model.sequence(xi) - y) ** 2)
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            if it % 100 == 0:
                losses.append(float(loss.detach()))
                bar.update(task, completed=it, mse=losses[-1])
        bar.update(task, completed=config.iterations)
    seconds = time.perf_counter() - t0
    return TrainResult(mse=one_step_mse(model, data), seconds=seconds,
                       iterations=config.iterations, losses=losses)


@dataclass(frozen=True)
class Ensemble:
    """Elman members between rounds of on-line training: their weights, which of the original
    members they are (the noise generators' identity), and which one is the model."""

    stack: ElmanStack
    members: tuple[int, ...]  # original member index k of each row of the stack
    chosen: int  # row of the model
    rounds: int
    config: ElmanConfig

    def net(self, row: int | None = None) -> ElmanNet:
        """Member `row` (default: the chosen one) as a network of its own."""
        net = ElmanNet(self.config)
        self.stack.write_into(net, self.chosen if row is None else row)
        return net


def train_round(prev: Ensemble | None, data: EfsmDataset, config: TrainConfig,
                hidden: int = 8) -> Ensemble:
    """One round of on-line training: `config.iterations` full-batch steps on all of `data`.

    The first round (prev None) is `train`'s Elman training: `config.members` networks from
    `member_seed(config.seed, k)`, the best `config.keep` carried on from `select_at`. Later
    rounds warm-start the surviving members from their previous weights (fresh Adam moments;
    the last fifth of each round at a tenth of the rate) and choose the model among them again
    by the same closed-loop ranking. Round r draws member k's input noise from the generator
    seeded (seed, k, r): the same data and rounds give the same ensemble."""
    x_np, y_np = data.training_pairs()
    xw, yw = windows(torch.as_tensor(x_np, dtype=DTYPE), torch.as_tensor(y_np, dtype=DTYPE),
                     config.window)
    if prev is None:
        net_config = ElmanConfig(n_s=data.n_s, hidden=hidden)
        members = tuple(range(config.members))
        stack = init_stack(net_config, [member_seed(config.seed, k) for k in members])
        rounds = 0
    else:
        net_config, members, rounds = prev.config, prev.members, prev.rounds
        stack = prev.stack.with_arrays([a.copy() for a in prev.stack.arrays()])
    noise = np.zeros(xw.shape[-1])
    noise[: data.n_s + 1] = config.input_noise
    trainer = StackTrainer(stack, xw.numpy(), yw.numpy(), config.iterations,
                           config.learning_rate, noise,
                           [np.random.default_rng([config.seed, k, rounds]) for k in members],
                           weight_decay=config.weight_decay)
    full = data.inputs()
    clear = SymbolScheme.from_meta(data.meta).clear

    def ranking() -> IntArray:
        cl = closed_loop_loss(trainer.stack, full, config.select_horizon) \
            if len(full) > config.select_horizon + 3 else np.zeros(trainer.stack.members)
        un = unclear_rate(trainer.stack, full, clear, config.select_horizon) \
            if len(full) > 3 else np.zeros(trainer.stack.members)
        return np.lexsort((cl, un))

    cut = round(config.iterations * config.select_at)
    if prev is None and config.keep < len(members) and 0 < cut < config.iterations:
        trainer.run(cut)
        survivors = sorted(int(j) for j in ranking()[: config.keep])
        members = tuple(members[j] for j in survivors)
        trainer.keep(survivors)
        trainer.run(config.iterations - cut)
    else:
        trainer.run(config.iterations)
    return Ensemble(trainer.stack, members, int(ranking()[0]), rounds + 1, net_config)
