"""Exploration with random decisions at branching points, recorded as an EFSM dataset.

The dataset is written (atomically) after every branching point, so an interrupted run keeps
everything recorded up to that moment.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn

from controller.efsm.data.dataset import BranchingPoint, DatasetMeta, EfsmDataset, save_dataset
from controller.efsm.explore.agent import BPEvent, BranchingAgent
from controller.efsm.explore.detector import OBSERVED_LEVEL, REACHED_LEVEL
from controller.progress import Progress

#: Decides at a BP: (the event, its index) → 0 or 1.
Decider = Callable[[BPEvent, int], int]
#: Simulation only: the true state name and the pose (x mm, y mm, rad) at a BP.
Labeller = Callable[[BPEvent], tuple[str, tuple[float, float, float]]]


def random_decider(rng: np.random.Generator) -> Decider:
    return lambda event, i: int(rng.integers(0, 2))


def dataset_meta(agent: BranchingAgent, source: str, seed: int | None,
                 **notes: Any) -> DatasetMeta:
    det = agent.config.detector
    return DatasetMeta(
        source=source, seed=seed, d_max_mm=agent.config.d_max_mm,
        channels=agent.config.features.colours,
        observed_level=OBSERVED_LEVEL, reached_level=REACHED_LEVEL, symbol_tolerance=0.2,
        notes={"observed_px": det.observed_px, "reached_px": det.reached_px,
               "release_px": det.release_px, **notes})


async def explore(agent: BranchingAgent, n: int, decide: Decider, meta: DatasetMeta,
                  out: Path | None = None, labeller: Labeller | None = None,
                  on_point: Callable[[int, BPEvent], None] | None = None,
                  miss: float = 0.0, miss_rng: np.random.Generator | None = None,
                  progress: bool = False) -> EfsmDataset:
    """n branching points from where the agent stands (its drivers open). `on_point(i, event)`
    runs at each recorded BP before the decision is executed (e.g. to save a simulated world).

    miss: probability that an *observed* BP (after the first) is overlooked — the robot keeps
    following the wall and records nothing, so the next point's d includes that stretch (the
    chapter's "overlooked blue"); drawn from `miss_rng`.
    """
    if n < 1:
        raise ValueError(f"exploration needs at least 1 branching point, got {n}")
    if not 0.0 <= miss < 1.0 or (miss > 0 and miss_rng is None):
        raise ValueError(f"miss={miss} must be in [0, 1) and needs miss_rng when > 0")
    points: list[BranchingPoint] = []
    data = EfsmDataset(meta=meta, points=())
    decision: int | None = None
    with Progress(TextColumn("exploring"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("{task.fields[last]}"), disable=not progress,
                  transient=True) as bar:
        task = bar.add_task("explore", total=n, last="")
        carry = 0.0
        while len(points) < n:
            i = len(points)
            event = await agent.next_bp(decision)
            if points and miss and event.kind == "observed" and \
                    miss_rng is not None and miss_rng.random() < miss:
                carry += event.distance_mm
                decision = 0
                continue
            if carry:
                dist = event.distance_mm + carry
                event = replace(event, distance_mm=dist, d=min(1.0, dist / agent.config.d_max_mm))
                carry = 0.0
            if on_point is not None:
                on_point(i, event)
            decision = 1 if decide(event, i) else 0
            state, pose = labeller(event) if labeller is not None else (None, None)
            points.append(BranchingPoint(s=event.s, d=event.d, a=decision,
                                         state=state, pose=pose))
            data = EfsmDataset(meta=meta, points=tuple(points))
            if out is not None:
                save_dataset(data, out)
            bar.update(task, completed=i + 1, last=f"{event.colour} {event.kind} → {decision}")
    data = EfsmDataset(meta=meta.model_copy(update={"stopped_by": "budget",
                                                    "branching_points": n}),
                       points=data.points)
    if out is not None:
        save_dataset(data, out)
    return data
