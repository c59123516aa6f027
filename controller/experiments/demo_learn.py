"""The learning side of `khepera demo`: exploration with on-line training and preprocessing,
the model, the baselines and the RL stage; each callable in a worker process.

The model is the on-line learner's when the stopping rule ended the exploration (its last
round trains 1,500 iterations on every BP): training a fresh ensemble again on the same data
was measured no better (bench/RESULTS.md, issue 13 round 3: 4003 worse, 4001 the same) and
cost the worker 17–20 s (beside this process's planning, so it hardly delayed the demo).

In simulation nothing the learning side does depends on the test side (held-out run, true
graph, robustness runs, RL), nor the other way round until planning and scoring: the demo
runs the two sides at once on two cores (the lookup table's planning while the network
trains, the baselines while the network plans). Every random choice comes from the seed and
lock-step simulation keeps no wall clock, so the numbers are those of the one-process run,
bit for bit.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import time
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller.threads import compute_threads

if TYPE_CHECKING:
    from controller.efsm.data.dataset import EfsmDataset
    from controller.efsm.evaluation.report import Baselines
    from controller.efsm.models.elman import ElmanNet
    from controller.efsm.models.gru import GruNet


@dataclass
class Trained:
    model: ElmanNet | GruNet
    train_mse: float  # one-step (teacher-forced) MSE on the preprocessed run
    train_seconds: float


@dataclass
class Explored:
    """The exploration as the rest of the demo needs it."""

    clean: EfsmDataset  # the explored run after preprocessing: the baselines' training data
    before: int  # BPs before preprocessing
    exploration: dict[str, Any]
    trained: Trained  # the on-line learner's model at the end (written to model.pt)


async def explore_clean(out: Path, seed: int, bps: int | None, max_bps: int,
                        serial_speed: float | None, command_delay_s: float = 0.0) -> Explored:
    """Explore (`explore_stage`) and drop re-observations; writes dataset.json,
    dataset_clean.json and the on-line model, model.pt, into `out`."""
    from controller.efsm.data.dataset import save_dataset
    from controller.efsm.data.preprocess import drop_reobservations
    from controller.efsm.evaluation.evaluate import one_step_mse
    from controller.efsm.models.modelfile import save_model

    data, exploration, model = await explore_stage(out / "dataset.json", seed, bps,
                                                   serial_speed, max_bps, command_delay_s)
    clean, pre = drop_reobservations(data)
    save_dataset(clean, out / "dataset_clean.json")
    seconds = float(exploration["training_seconds"])
    mse = one_step_mse(model, clean)
    save_model(model, out / "model.pt", clean, {"train_mse": mse, "seconds": seconds,
                                                "online": 1})
    return Explored(clean, pre.before, exploration, Trained(model, mse, seconds))


async def explore_stage(out: Path, seed: int, bps: int | None, serial_speed: float | None,
                        max_bps: int = 400, command_delay_s: float = 0.0
                        ) -> tuple[EfsmDataset, dict[str, Any], ElmanNet]:
    """Exploration of the efsm arena with on-line training and the default policy, until the
    stopping rule says stop (`bps` None, at most `max_bps`) or `bps` BPs, in process or
    (`serial_speed`) through the emulator (training then in a worker process); the dataset,
    how well the control loop kept time (and the on-line training's rounds), and the model.
    `command_delay_s`: in process, the simulated robot's (`SimRobot`; bench/latency.py)."""
    from controller.efsm.data.symbols import SymbolScheme
    from controller.efsm.explore.online import (
        DEFAULT_POLICY,
        Learner,
        OnlineConfig,
        explore_online,
        rule_for,
    )
    from controller.efsm.explore.policies import make_policy
    from controller.efsm.explore.run import dataset_meta
    from controller.experiments.demo import ARENA, StepCount, serial_agent, serial_emulator
    from controller.experiments.efsm import sim_truth

    t_explore = time.perf_counter()
    steps = StepCount()
    labeller = None
    with contextlib.ExitStack() as stack:
        if serial_speed is None:
            # The true states and poses let the evaluation say what the run covered.
            truth = sim_truth(ARENA, seed, command_delay_s=command_delay_s)
            agent, source, labeller = truth.agent, f"sim:{ARENA}", truth.label
        else:
            emu = stack.enter_context(serial_emulator(seed, serial_speed))
            agent, source = serial_agent(emu, serial_speed), "serial"
        agent.observers = [steps]
        meta = dataset_meta(agent, source, seed)
        async with agent:
            result = await explore_online(
                agent, make_policy(DEFAULT_POLICY, seed, SymbolScheme.from_meta(meta)), meta,
                rule_for(bps, max_bps),
                Learner(OnlineConfig(seed=seed), background=serial_speed is not None),
                out=out, labeller=labeller)
        agent.observers = []
    data = result.data
    return data, {"seconds": round(time.perf_counter() - t_explore, 1), **steps.as_dict(),
                  "speed": serial_speed, "policy": DEFAULT_POLICY,
                  "stopped_by": data.meta.stopped_by, "branching_points": len(data),
                  "training_seconds": round(sum(r.seconds for r in result.rounds), 1),
                  "training_rounds": len(result.rounds)}, result.model


def explore_in_worker(out: Path, seed: int, bps: int | None, max_bps: int) -> Explored:
    """`explore_clean` in simulation, in a worker process."""
    with compute_threads(1):
        return asyncio.run(explore_clean(out, seed, bps, max_bps, None))


def rl_in_worker(folder: Path, arena: str, steps: int, seed: int, eval_seeds: int
                 ) -> dict[str, Any]:
    """The demo's RL stage (`experiments.rl.rl_report`) in a worker process."""
    from controller.experiments.rl import rl_report
    with compute_threads(1):
        return asyncio.run(rl_report(folder, arena, steps, seed, eval_seeds=eval_seeds))


def baselines_in_worker(clean: EfsmDataset, gru_iterations: int) -> Baselines:
    """The evaluation's baselines (`report.fit_baselines`, its default seed), silent."""
    from controller.efsm.evaluation.report import fit_baselines
    with compute_threads(1):
        return fit_baselines(clean, gru_iterations=gru_iterations)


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
