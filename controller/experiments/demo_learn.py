"""The learning side of `khepera demo`: exploration with on-line training, preprocessing and the
final training, and the baselines; each callable in a worker process.

In simulation nothing the learning side does depends on the test side (held-out run, true
graph, robustness runs, RL), nor the other way round until scoring: the demo runs the two
sides at once on two cores. Every random choice comes from the seed and lock-step simulation
keeps no wall clock, so the numbers are those of the one-process run, bit for bit.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from controller.efsm.data.dataset import EfsmDataset
    from controller.efsm.evaluation.report import Baselines
    from controller.efsm.models.elman import ElmanNet
    from controller.efsm.models.gru import GruNet

#: (text) → None: announces a stage (`demo.run_demo`'s on_stage)
Announce = Callable[[str], None]


@dataclass
class Learned:
    """What the learning side hands to the test side."""

    clean: EfsmDataset  # the explored run after preprocessing: the training data
    before: int  # BPs before preprocessing
    exploration: dict[str, Any]
    model: ElmanNet | GruNet
    train_mse: float
    train_seconds: float


async def learn(out: Path, seed: int, bps: int | None, max_bps: int, iters: int,
                serial_speed: float | None, on_stage: Announce = lambda text: None,
                progress: bool = True) -> Learned:
    """Explore (`demo.explore_stage`), drop re-observations, train the Elman network for
    `iters` iterations; writes dataset.json, dataset_clean.json and model.pt into `out`."""
    from controller.efsm.data.dataset import save_dataset
    from controller.efsm.data.preprocess import drop_reobservations
    from controller.efsm.models.modelfile import save_model
    from controller.efsm.models.train import TrainConfig, make_model, train
    from controller.experiments.demo import explore_stage

    data, exploration = await explore_stage(out / "dataset.json", seed, bps, serial_speed,
                                            max_bps)
    clean, pre = drop_reobservations(data)
    save_dataset(clean, out / "dataset_clean.json")
    on_stage(f"training ({iters} iterations)")
    model = make_model("elman", clean.n_s, 8, seed)
    fit = train(model, clean, TrainConfig(iterations=iters, seed=seed), progress=progress)
    save_model(model, out / "model.pt", clean, {"train_mse": fit.mse, "seconds": fit.seconds})
    return Learned(clean, pre.before, exploration, model, fit.mse, fit.seconds)


def learn_in_worker(out: Path, seed: int, bps: int | None, max_bps: int, iters: int
                    ) -> Learned:
    """`learn` in simulation, silent (another process draws the progress bars)."""
    with torch_threads(1):
        return asyncio.run(learn(out, seed, bps, max_bps, iters, None, progress=False))


def baselines_in_worker(clean: EfsmDataset, gru_iterations: int) -> Baselines:
    """The evaluation's baselines (`report.fit_baselines`, its default seed), silent."""
    from controller.efsm.evaluation.report import fit_baselines
    with torch_threads(1):
        return fit_baselines(clean, gru_iterations=gru_iterations)


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """PyTorch's intra-op threads set to `n` inside the block.

    The demo's networks are tiny (4–8 hidden units, a few hundred rows): a second thread buys
    nothing, and where the other core is busy (another program, or the demo's own worker
    process) every op waits for a thread that is not scheduled. Under a load average of 6.8
    on 2 cores one thread trained the GRU 4× and rolled programs out 60× faster than two,
    with the same numbers to the last bit (bench/RESULTS.md, "Demo time")."""
    import torch
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@contextlib.contextmanager
def worker(wanted: bool) -> Iterator[Executor | None]:
    """One spawned worker process when `wanted`, shut down on leaving; else None."""
    if not wanted:
        yield None
        return
    # spawn: a fresh interpreter, no copy of the event loop or of torch's threads
    pool = ProcessPoolExecutor(1, multiprocessing.get_context("spawn"))
    try:
        yield pool
    except BaseException:
        # Ctrl-C or a failure on this side: do not sit out the worker's minute of exploration
        # (the executor has no public way to stop a running task before Python 3.14).
        for proc in (getattr(pool, "_processes", None) or {}).values():
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


class Stages:
    """Wall seconds of the demo's pieces, for the summary's "stage_seconds" (pieces run at once
    overlap, so they need not add up to the total)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextlib.contextmanager
    def timed(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = round(time.perf_counter() - t0, 1)

    def add(self, name: str, seconds: float) -> None:
        self.seconds[name] = round(seconds, 1)
