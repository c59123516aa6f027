"""On-line exploration: the map is trained while the robot explores, and says when to stop.

A training round (`models.train.train_round`) starts at fixed BP counts — the first after
`first_at` BPs, then every `every` BPs — on every BP recorded so far, warm-started from the
previous round's members, so a model exists from the first round on. At every BP the current
model predicts every program ahead (`prequential.Prequential`), the policy decides, and the
stopping rule looks at the prequential curve. At the stop, one last round on the whole run
gives the model that is returned.

`Learner` runs the rounds. Lock-step (simulation, `background=False`): the round runs to the
end at its BP before the robot moves on, so the same seed gives the same run. Real time
(`background=True`, a robot on a serial link): the round runs in a worker process and the
control loop keeps its deadlines; the robot explores with the last model meanwhile and the
new one is taken up at the first BP after it is ready (rounds due while one is running are
skipped: with a slow machine the model is merely older).
"""

from __future__ import annotations

import asyncio
import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from controller.efsm.data.dataset import BranchingPoint, DatasetMeta, EfsmDataset, save_dataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.explore.agent import BPEvent
from controller.efsm.explore.policies import Policy, Situation, situation_tries
from controller.efsm.explore.prequential import Prequential, RuleTest, StoppingRule, StopReason
from controller.efsm.explore.run import Labeller
from controller.efsm.models.elman import ElmanNet
from controller.efsm.models.ensemble import member_rollouts
from controller.efsm.models.forecaster import all_programs
from controller.efsm.models.train import Ensemble, TrainConfig, train_round


class Explorer(Protocol):
    """What explores BP by BP: a `BranchingAgent`, or `synthetic.GraphAgent` on a known graph."""

    async def next_bp(self, decision: int | None = None) -> BPEvent: ...


@dataclass(frozen=True)
class OnlineConfig:
    """When to train and how much. Rounds are full-batch on every BP so far (see
    `TrainConfig`); a warm round needs far fewer iterations than a cold one."""

    first_at: int = 20
    every: int = 10
    first_iterations: int = 2000
    round_iterations: int = 400
    final_iterations: int = 1500
    hidden: int = 8
    seed: int = 0
    train: TrainConfig = field(default_factory=TrainConfig)

    def __post_init__(self) -> None:
        if self.first_at < 8 or self.every < 1 or min(
                self.first_iterations, self.round_iterations, self.final_iterations) < 1:
            raise ValueError(f"bad on-line training schedule: {self}")

    def due(self, n: int) -> bool:
        """Is a round due with n BPs recorded?"""
        return n >= self.first_at and (n - self.first_at) % self.every == 0

    def round_config(self, first: bool, final: bool = False) -> TrainConfig:
        it = self.final_iterations if final else \
            self.first_iterations if first else self.round_iterations
        return replace(self.train, iterations=it, seed=self.seed)


def _round(prev: Ensemble | None, data: EfsmDataset, config: TrainConfig, hidden: int
           ) -> tuple[Ensemble, float]:
    """A round in whichever process runs it, with its duration."""
    t0 = time.perf_counter()
    out = train_round(prev, data, config, hidden)
    return out, time.perf_counter() - t0


@dataclass
class RoundLog:
    started_at: int  # BPs recorded when it started
    adopted_at: int  # BPs recorded when its model was taken up
    seconds: float


class Learner:
    """The on-line training rounds; `ensemble` is the latest model (None before the first)."""

    def __init__(self, config: OnlineConfig, background: bool = False,
                 executor: Executor | None = None) -> None:
        self.config, self.background = config, background
        self.ensemble: Ensemble | None = None
        self.rounds: list[RoundLog] = []
        self._executor = executor
        self._own = False
        self._pending: tuple[int, asyncio.Future[tuple[Ensemble, float]]] | None = None

    @property
    def busy(self) -> bool:
        """A round is running in the background."""
        return self._pending is not None and not self._pending[1].done()

    def _pool(self) -> Executor:
        if self._executor is None:
            # spawn: a fresh interpreter, no copy of the event loop or of torch's threads
            self._executor = ProcessPoolExecutor(1, multiprocessing.get_context("spawn"))
            self._own = True
        return self._executor

    def close(self) -> None:
        if self._own and self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor, self._own = None, False

    def submit(self, data: EfsmDataset, final: bool = False) -> asyncio.Future[
            tuple[Ensemble, float]]:
        """Start a round in the worker (real time); the caller awaits or polls it."""
        cfg = self.config.round_config(self.ensemble is None, final)
        loop = asyncio.get_running_loop()
        return loop.run_in_executor(self._pool(), _round, self.ensemble, data, cfg,
                                    self.config.hidden)

    async def at_bp(self, data: EfsmDataset) -> None:
        """Called with every BP recorded so far, before the next decision."""
        n = len(data)
        if self._pending is not None and self._pending[1].done():
            started, fut = self._pending
            self._pending = None
            self._adopt(fut.result(), started, n)
        if not self.config.due(n):
            return
        if not self.background:
            cfg = self.config.round_config(self.ensemble is None)
            self._adopt(_round(self.ensemble, data, cfg, self.config.hidden), n, n)
        elif self._pending is None:
            self._pending = (n, self.submit(data))

    async def finish(self, data: EfsmDataset) -> Ensemble:
        """The last round on the whole run (after any round still running)."""
        if self._pending is not None:
            started, fut = self._pending
            self._pending = None
            self._adopt(await fut, started, len(data))
        cfg = self.config.round_config(self.ensemble is None, final=True)
        if self.background:
            result = await self.submit(data, final=True)
        else:
            result = _round(self.ensemble, data, cfg, self.config.hidden)
        self._adopt(result, len(data), len(data))
        assert self.ensemble is not None
        return self.ensemble

    def _adopt(self, result: tuple[Ensemble, float], started: int, now: int) -> None:
        self.ensemble = result[0]
        self.rounds.append(RoundLog(started, now, result[1]))


@dataclass
class OnlineResult:
    data: EfsmDataset  # meta with stopped_by, branching_points, the prequential curve
    model: ElmanNet
    ensemble: Ensemble
    stopped_by: StopReason
    curve: Prequential
    rounds: list[RoundLog]


#: Called at every BP after the decision: (BPs recorded, the learner) — e.g. to keep a copy of
#: the model at checkpoints.
OnBP = Callable[[int, Learner], None]


async def explore_online(agent: Explorer, policy: Policy, meta: DatasetMeta,
                         rule: StoppingRule, learner: Learner, out: Path | None = None,
                         labeller: Labeller | None = None, on_bp: OnBP | None = None
                         ) -> OnlineResult:
    """Explore from where the agent stands (drivers open) until `rule` says stop."""
    scheme = SymbolScheme.from_meta(meta)
    curve = Prequential(scheme, rule.horizon)
    programs = all_programs(rule.horizon)
    points: list[BranchingPoint] = []
    data = EfsmDataset(meta=meta, points=())
    decision: int | None = None
    stop: StopReason | None = None
    t_start = time.perf_counter()
    try:
        while stop is None:
            t = len(points)
            event = await agent.next_bp(decision)
            y = np.array([*event.s, event.d])
            curve.observe(t, y, [p.a for p in points])
            await learner.at_bp(data)
            x = data.inputs() if points else np.zeros((0, len(event.s) + 2))
            members = None
            ens = learner.ensemble
            if ens is not None:
                members = member_rollouts(ens.stack, x, y, programs)
                curve.predict(t, members[ens.chosen])
            else:
                curve.predict(t, None)
            decision = policy.decide(Situation(x, y, members))
            state, pose = labeller(event) if labeller is not None else (None, None)
            points.append(BranchingPoint(s=event.s, d=event.d, a=decision, state=state,
                                         pose=pose))
            data = EfsmDataset(meta=meta, points=tuple(points))
            if out is not None:
                save_dataset(data, out)
            if on_bp is not None:
                on_bp(len(points), learner)
            tried = situation_tries(scheme, data.inputs(), COVER_MEMORY) \
                if rule.cover_tries else None
            stop = rule.check(curve, tried)
        ensemble = await learner.finish(data)
    finally:
        learner.close()
    final_meta = meta.model_copy(update={
        "stopped_by": stop, "branching_points": len(points),
        "exploration": _summary(policy, rule, learner, curve, time.perf_counter() - t_start)})
    data = EfsmDataset(meta=final_meta, points=tuple(points))
    if out is not None:
        save_dataset(data, out)
    return OnlineResult(data, ensemble.net(), ensemble, stop, curve, learner.rounds)


def _summary(policy: Policy, rule: StoppingRule, learner: Learner, curve: Prequential,
             seconds: float) -> dict[str, Any]:
    cfg = learner.config
    return {"policy": policy.name, "rule": rule.as_dict(), "seconds": round(seconds, 2),
            "training": {"first_at": cfg.first_at, "every": cfg.every,
                         "first_iterations": cfg.first_iterations,
                         "round_iterations": cfg.round_iterations,
                         "final_iterations": cfg.final_iterations, "hidden": cfg.hidden,
                         "background": learner.background,
                         "rounds": [[r.started_at, r.adopted_at, round(r.seconds, 2)]
                                    for r in learner.rounds]},
            "prequential": curve.as_dict()}


#: symbols of memory of the situations the coverage condition counts (as the policies')
COVER_MEMORY = 2

#: The policy `khepera efsm explore` and the demo use unless told otherwise (bench/RESULTS.md).
DEFAULT_POLICY = "balanced"


#: The stopping test `khepera efsm explore` and the demo use unless told otherwise: the clean
#: window alone went to the 600-BP ceiling on 3 of 5 fresh seeds of the efsm arena, whose
#: "find another" has several outcomes (bench/RESULTS.md, issue 13, round 4).
DEFAULT_STOP_TEST: RuleTest = "plateau"


def rule_for(branching_points: int | None, max_branching_points: int = 600,
             test: RuleTest = DEFAULT_STOP_TEST) -> StoppingRule:
    """The default stopping rule (with `test`) and its ceiling, or the chapter's fixed budget
    of `branching_points` (the rule then never fires: stopped_by is "budget")."""
    if branching_points is None:
        return StoppingRule(max_bps=max_branching_points, test=test)
    if branching_points < 1:
        raise ValueError(f"branching_points must be at least 1, got {branching_points}")
    return StoppingRule(window=branching_points + 1, max_bps=branching_points)
