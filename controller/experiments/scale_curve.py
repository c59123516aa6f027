"""How many BPs a generated arena needs: one exploration, models trained on its prefixes.

`bench/scale.py` explores until the stopping rule fires and scores the model of that moment,
so it cannot tell whether a map fell short for want of data or of learning. Here one
exploration of a fixed budget is cut at several lengths; an Elman network and the CSCG are
trained on each prefix (the same training as the pipeline's) and scored on one held-out run of
the simulator to the horizon. The curve of accuracy against BPs is what a stopping rule has to
read: where it is still rising, stopping there leaves accuracy behind.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller.experiments.scale import (
    ScaleSize,
    accuracy,
    explore_or_stuck,
    generated_arena,
    held_out_runs,
)

if TYPE_CHECKING:
    from controller.efsm.evaluation.heldout import TestRuns

FULL_SIZE = ScaleSize()


async def _explore_and_hold_out(landmarks: int, colours: int, seed: int, out: Path,
                                size: ScaleSize, on_stage: Callable[[str], None]
                                ) -> tuple[Path, TestRuns, dict[str, Any]]:
    stem = f"n{landmarks}-k{colours}-s{seed}"
    arena_path, arena, check, _ = await generated_arena(landmarks, colours, seed, out,
                                                        on_stage)
    data_path = out / f"dataset-{stem}-b{size.bps}.json"
    t0 = time.perf_counter()
    on_stage(f"{stem}: exploring {size.bps} BPs ({check.states} true states)")
    _, stuck = await explore_or_stuck(data_path, arena_path, seed, size, on_stage)
    explored = time.perf_counter() - t0
    on_stage(f"{stem}: held-out run and its true graph")
    runs = await held_out_runs(arena, arena_path, seed, size)
    # planning is not measured here: close the held-out rig's drivers now
    await runs.held.truth.agent.__aexit__(None, None, None)
    return data_path, runs, {"states": check.states, "explore_s": round(explored, 1),
                              "stuck": stuck}


def learning_curve(landmarks: int, colours: int, seed: int, bps: int,
                   prefixes: Sequence[int], out: Path, size: ScaleSize = FULL_SIZE,
                   on_stage: Callable[[str], None] = lambda text: None
                   ) -> Iterator[dict[str, Any]]:
    """Explore the arena of (`landmarks`, `colours`, `seed`) for `bps` BPs, then per prefix
    length of `prefixes` train and score the Elman network and the CSCG (GRU and lookup
    come with them). One JSON-able line per prefix, in the order given, each as it is scored.
    Bad prefix lengths raise ValueError here, before anything runs."""
    bad = [p for p in prefixes if not 2 <= p <= bps]
    if bad or not prefixes:
        raise ValueError(f"prefix lengths {list(prefixes)}: give at least one, each in "
                         f"2..{bps} (the budget)")
    return _curve(landmarks, colours, seed, bps, list(prefixes), out, replace(size, bps=bps),
                  on_stage)


def _curve(landmarks: int, colours: int, seed: int, bps: int, prefixes: list[int], out: Path,
           size: ScaleSize, on_stage: Callable[[str], None]) -> Iterator[dict[str, Any]]:
    from controller.efsm.data.dataset import load_dataset, save_dataset
    from controller.efsm.evaluation.heldout import scored
    from controller.efsm.evaluation.report import fit_baselines
    from controller.efsm.models.modelfile import load_model
    from controller.experiments.efsm import train_run
    from controller.threads import compute_threads

    out.mkdir(parents=True, exist_ok=True)
    with compute_threads(1):
        data_path, runs, info = asyncio.run(
            _explore_and_hold_out(landmarks, colours, seed, out, size, on_stage))
        data = load_dataset(data_path)
        for n in prefixes:
            t0 = time.perf_counter()
            on_stage(f"prefix {n} of {len(data)} BPs: training and scoring")
            prefix_path = out / f"{data_path.stem}-p{n}.json"
            save_dataset(data.with_points(list(data.points[:n]), prefix_of=str(data_path)),
                         prefix_path)
            model_path = prefix_path.with_suffix(".pt")
            trained = train_run(prefix_path, model_path, size.iterations, size.hidden,
                                seed=seed, members=size.members, head=size.head)
            model, train_data, _ = load_model(model_path)
            baselines = fit_baselines(train_data, size.hidden,
                                      gru_iterations=size.gru_iterations)
            report = scored(model, train_data, runs, size.horizon, size.warmup,
                            baselines=baselines).report
            acc = {"elman": accuracy(report["horizons"])}
            acc |= {name: accuracy(report["baselines"][name]["horizons"])
                    for name in ("cscg", "gru", "lookup")}
            yield {"N": landmarks, "K": colours, "seed": seed, "budget": bps, "bps": n,
                   "explored": len(data), **info, "train_mse": trained.fit.mse,
                   "test_graph_states": report["test"]["graph_states"], "accuracy": acc,
                   # the world's outcome counts include the training run's: per prefix
                   "ceiling": report.get("world", {}).get("ceiling"),
                   "seconds": round(time.perf_counter() - t0, 1)}
