"""The scaling pipeline of `bench/scale.py` (issue 15): one generated arena end to end.

Generate a validated arena of N landmarks in K colours, explore it with the stopping rule,
train the Elman network, evaluate it and the baselines (lookup table, GRU, CSCG) against the
simulator's truth to the horizon, and measure planning quality from start BPs of the held-out
run to every goal symbol, executed in the simulator with re-planning. Each stage is the
existing function (`arenas.generate_validated`, `efsm.explore_run`, `efsm.train_run`,
`heldout.test_runs` + `scored`, `quality.planning_quality`); this module only chains them,
times them and condenses their reports into one JSON-able line per arena.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller.efsm.models.heads import HeadName, check_head

if TYPE_CHECKING:
    from controller.efsm.data.dataset import EfsmDataset
    from controller.efsm.evaluation.heldout import TestRuns
    from controller.experiments.arenas import ArenaCheck
    from sim_backend.arena import Arena

#: the issue's bars for N = 10, K = 3: Elman symbol accuracy ≥ 0.90 at h1–h5 and ≥ 0.80 at
#: h10 (first bar), ≥ 0.95 at every horizon (aim); planning ≥ 95 % success, median executed /
#: optimal distance ≤ 1.05
BAR_H1_H5, BAR_H10, AIM, BAR_SUCCESS, BAR_RATIO = 0.90, 0.80, 0.95, 0.95, 1.05
MODELS = ("elman", "lookup", "gru", "cscg")


@dataclass(frozen=True)
class ScaleSize:
    """The budgets of one arena's pipeline; the defaults are the issue's full size."""

    max_bps: int = 600  # the stopping rule's ceiling
    bps: int | None = None  # a fixed exploration budget instead of the rule (tests)
    iterations: int = 5000  # Elman training (`train_run`'s default)
    members: int = 8
    #: Elman hidden units, of the on-line learner and of the model trained after it. Not the
    #: chapter's 8 (`train_run`'s default): the same datasets trained with 8 / 32 gave at
    #: h1 / h5 / h10 N = 10 0.84 / 0.43 / 0.33 against 0.92 / 0.75 / 0.65, N = 5 0.91 / 0.88 /
    #: 0.84 against 0.99 / 0.94 / 0.87, N = 3 0.96 / 0.95 / 0.92 against 0.97 / 0.93 / 0.88;
    #: 64 units were no better at N = 10 (bench/RESULTS.md, issue 15, round 6)
    hidden: int = 32
    #: the model's output layer (`controller.efsm.models.heads`; the on-line learner's stays
    #: the sigmoid one). On five N = 10, K = 3 layouts the symbol head was ahead at h1 on all,
    #: at h5 by −0.008 / +0.112 / +0.123 / +0.017 / +0.042 (seeds 1, 7, 8, 21, 22); at N = 3, 5
    #: within 0.01; at K = 10 0.007 lower at h5 (bench/RESULTS.md, issue 15, round 10)
    head: HeadName = "symbols"
    gru_iterations: int = 2000  # the GRU baseline (`fit_baselines`' default; its size: `hidden`'s)
    test_bps: int = 60  # the held-out run
    horizon: int = 10  # evaluation
    goals: int = 60  # planning cases asked for: starts × goal symbols
    plan_horizon: int = 5  # `planning_quality`'s defaults
    plan_budget: int = 8
    warmup: int = 3

    def __post_init__(self) -> None:
        check_head(self.head)  # a sweep or a script may build one from text


def accuracy(horizons: dict[str, dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Symbol accuracy and its 95 % bootstrap interval over starts, per horizon."""
    return {h: {"mean": float(m["symbol_accuracy"]), "lo": float(m["symbol_accuracy_95"][0]),
                "hi": float(m["symbol_accuracy_95"][1])} for h, m in horizons.items()}


def goals_met(acc: dict[str, dict[str, float]], planning: dict[str, Any]) -> dict[str, bool]:
    """The issue's bars against the Elman network's accuracy and the planning numbers (the
    horizon-10 bars only when the evaluation reached horizon 10)."""
    means = {int(h): v["mean"] for h, v in acc.items()}
    met = {"elman_h1_h5_ge_0.90": all(means[h] >= BAR_H1_H5 for h in range(1, 6) if h in means),
           "elman_all_ge_0.95": all(v >= AIM for v in means.values())}
    if 10 in means:
        met["elman_h10_ge_0.80"] = means[10] >= BAR_H10
    ratio = planning["median_ratio"]
    met["planning_success_ge_0.95"] = planning["success_rate"] >= BAR_SUCCESS
    met["median_ratio_le_1.05"] = ratio is not None and ratio <= BAR_RATIO
    return met


class Clock:
    """Wall seconds per stage, in the order run."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.seconds[name] = round(now - self._t, 1)
        self._t = now


async def generated_arena(landmarks: int, colours: int, seed: int, out: Path,
                          on_stage: Callable[[str], None]
                          ) -> tuple[Path, Arena, ArenaCheck, list[dict[str, Any]]]:
    """Generate and validate the arena of (`landmarks`, `colours`, `seed`), write it into
    `out` and load it back (the file as written: what a rerun would load). Returns its path,
    the arena, the validation check and the layouts tried."""
    from controller.experiments.arenas import generate_validated, write_arena
    from sim_backend.arena import load_arena

    on_stage(f"n{landmarks}-k{colours}-s{seed}: generating and validating the arena")
    spec, check, tried = await generate_validated(landmarks, colours, seed=seed)
    arena_path = out / f"arena-n{landmarks}-k{colours}-s{seed}.json"
    write_arena(spec, arena_path)
    return arena_path, load_arena(arena_path), check, tried


async def explore_or_stuck(data_path: Path, arena_path: Path, seed: int, size: ScaleSize,
                           on_stage: Callable[[str], None]) -> tuple[EfsmDataset, str | None]:
    """`explore_run` in the generated arena (`size.bps` or the rule up to `size.max_bps`).
    A robot that got stuck (a generated arena's check walks each decision once, not for
    hundreds of BPs) leaves the BPs it saved: carry on with them, and say why (second
    value; None when it did not get stuck)."""
    from controller.efsm.data.dataset import load_dataset
    from controller.efsm.explore.agent import BranchingTimeout
    from controller.experiments.efsm import explore_run

    try:
        return await explore_run(data_path, size.bps, seed, arena=str(arena_path),
                                 max_branching_points=size.max_bps, hidden=size.hidden), None
    except BranchingTimeout as exc:
        data = load_dataset(data_path)
        on_stage(f"{data_path.stem}: stuck after {len(data)} BPs ({exc}); going on with them")
        return data, str(exc)


async def held_out_runs(arena: Arena, arena_path: Path, seed: int, size: ScaleSize
                        ) -> TestRuns:
    """The held-out run (seed + 1: the same world noise with other decisions would not be
    held out), its true graph and the robustness runs; the main rig's drivers stay open."""
    from controller.efsm.evaluation.heldout import test_runs
    from controller.experiments.efsm import sim_truth

    return await test_runs(lambda sd, noise: sim_truth(arena, sd, noise), f"sim:{arena_path}",
                           seed + 1, size.horizon, size.test_bps, warmup=size.warmup)


async def scale_arena(landmarks: int, colours: int, seed: int, out: Path,
                      size: ScaleSize = ScaleSize(),
                      on_stage: Callable[[str], None] = lambda text: None) -> dict[str, Any]:
    """The whole pipeline on the arena of `landmarks` objects in `colours` colours from `seed`;
    arena, dataset and model files go into `out`. Returns the arena's JSON line."""
    from controller.efsm.evaluation.heldout import scored
    from controller.efsm.evaluation.quality import goal_symbols, planning_quality
    from controller.efsm.evaluation.report import fit_baselines
    from controller.efsm.models.modelfile import load_model
    from controller.experiments.efsm import train_run
    from controller.files import write_text_atomic

    out.mkdir(parents=True, exist_ok=True)
    stem = f"n{landmarks}-k{colours}-s{seed}"
    clock = Clock()
    t0 = time.perf_counter()
    arena_path, arena, check, tried = await generated_arena(landmarks, colours, seed, out,
                                                            on_stage)
    clock.lap("generate")

    on_stage(f"{stem}: exploring ({check.states} true states; "
             + (f"{size.bps} BPs)" if size.bps else f"stopping rule, at most {size.max_bps})"))
    data_path = out / f"dataset-{stem}.json"
    data, stuck = await explore_or_stuck(data_path, arena_path, seed, size, on_stage)
    clock.lap("explore")

    on_stage(f"{stem}: training ({len(data)} BPs, {size.iterations} iterations)")
    model_path = out / f"model-{stem}.pt"
    trained = train_run(data_path, model_path, size.iterations, size.hidden, seed=seed,
                        members=size.members, head=size.head)
    model, train_data, _ = load_model(model_path)
    clock.lap("train")

    on_stage(f"{stem}: held-out run, true graph and robustness runs")
    runs = await held_out_runs(arena, arena_path, seed, size)
    clock.lap("test_runs")
    on_stage(f"{stem}: baselines (lookup, GRU {size.gru_iterations} iterations, CSCG)")
    baselines = fit_baselines(train_data, size.hidden, gru_iterations=size.gru_iterations)
    clock.lap("baselines")
    on_stage(f"{stem}: scoring to horizon {size.horizon}")
    ev = scored(model, train_data, runs, size.horizon, size.warmup, baselines=baselines)
    clock.lap("evaluate")

    goals = goal_symbols(runs.graph)
    n_starts = max(1, math.ceil(size.goals / max(1, len(goals))))
    starts = list(range(size.warmup, min(len(runs.held.data), size.warmup + n_starts)))
    on_stage(f"{stem}: planning {len(starts)} starts × {len(goals)} goals")
    try:
        quality = await planning_quality(runs.held.truth, model, runs.held.data,
                                         runs.held.saved, starts, goals, size.plan_horizon,
                                         size.plan_budget)
    finally:
        await runs.held.truth.agent.__aexit__(None, None, None)
    clock.lap("planning")

    report = ev.report
    write_text_atomic(out / f"evaluation-{stem}.json", json.dumps(report, indent=1))
    write_text_atomic(out / f"planning-{stem}.json", json.dumps(quality, indent=1))
    world = report.get("world", {})
    acc = {"elman": accuracy(report["horizons"])}
    acc |= {name: accuracy(report["baselines"][name]["horizons"]) for name in MODELS[1:]}
    planning = {"starts": len(starts), "goals": goals, "cases": quality["cases"],
                "success_rate": quality["success_rate"],
                "median_ratio": quality["median_ratio"],
                "mean_mispredictions": quality["mean_mispredictions"],
                "horizon": size.plan_horizon, "budget": size.plan_budget}
    return {
        "N": landmarks, "K": colours, "seed": seed, "arena": str(arena_path),
        "layout_seed": tried[-1]["layout_seed"],
        "true_graph": {"states": check.states, "arcs": check.transitions,
                       "complete": check.complete},
        "test_graph_states": report["test"]["graph_states"],
        "bps": len(data), "stopped_by": "stuck" if stuck else data.meta.stopped_by,
        "stopped_by_rule": stuck is None and data.meta.stopped_by == "rule",
        "stuck": stuck, "max_bps": size.max_bps,
        "train_mse": trained.fit.mse, "horizon": size.horizon, "sampled": report["sampled"],
        "accuracy": acc, "ceiling": world.get("ceiling"),
        "history_ceiling": world.get("history_ceiling"),
        "stochastic_pairs": len(world.get("stochastic_pairs", [])), "planning": planning,
        "goals_met": goals_met(acc["elman"], planning),
        "seconds": {**clock.seconds, "total": round(time.perf_counter() - t0, 1)},
        "size": asdict(size),
    }


def run_scale(arenas: Sequence[tuple[int, int, int]], seed: int | Sequence[int], out: Path,
              size: ScaleSize = ScaleSize(),
              on_stage: Callable[[str], None] = lambda text: None, jobs: int = 1
              ) -> Iterator[dict[str, Any]]:
    """`scale_arena` for each (landmarks, colours, max_bps) of `arenas` and each seed (all
    arenas of the first seed, then of the next), on one torch thread each (a second thread
    only waits for a busy core), the lines in that order.

    `jobs` > 1 runs that many arenas at once, each in a spawned process of its own (one core
    each; the arenas share nothing but `out`, whose files are named per arena). The lines are
    the same as one after the other, seconds and load aside. The workers' stages go to
    stderr; `on_stage` hears only when each arena is handed out."""
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {jobs}")
    cases = [(arena, sd) for sd in ([seed] if isinstance(seed, int) else seed)
             for arena in arenas]
    if jobs == 1:
        for arena, sd in cases:
            yield _one_arena(arena, sd, out, size, on_stage)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(jobs, multiprocessing.get_context("spawn")) as pool:
        futures = []
        for arena, sd in cases:
            on_stage(f"n{arena[0]}-k{arena[1]}-s{sd}: queued for one of {jobs} workers")
            futures.append(pool.submit(_one_arena, arena, sd, out, size, _stage_to_stderr))
        for future in futures:
            yield future.result()


def _one_arena(arena: tuple[int, int, int], seed: int, out: Path, size: ScaleSize,
               on_stage: Callable[[str], None]) -> dict[str, Any]:
    from dataclasses import replace

    from controller.threads import compute_threads

    landmarks, colours, max_bps = arena
    with compute_threads(1):
        return asyncio.run(scale_arena(landmarks, colours, seed, out,
                                       replace(size, max_bps=max_bps), on_stage))


def _stage_to_stderr(text: str) -> None:
    import sys

    print(text, file=sys.stderr, flush=True)


def spread(values: Sequence[float | None]) -> dict[str, float | int] | None:
    """Mean, min and max of the values that are there (None: none is), and how many."""
    there = [float(v) for v in values if v is not None]
    if not there:
        return None
    return {"mean": sum(there) / len(there), "min": min(there), "max": max(there),
            "n": len(there)}


def across_seeds(lines: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (N, K), the seeds' lines side by side: each model's symbol accuracy per horizon,
    the ceiling, the BPs and the planning numbers as mean, min and max over the seeds (each
    seed is another layout as well as another run), in the order the (N, K) first appear."""
    groups: dict[tuple[int, int], list[dict[str, Any]]] = {}
    for line in lines:
        groups.setdefault((line["N"], line["K"]), []).append(line)
    out = []
    for (n, k), group in groups.items():
        horizons = sorted({h for line in group for h in line["accuracy"]["elman"]}, key=int)
        out.append({
            "N": n, "K": k, "seeds": [line["seed"] for line in group],
            "bps": spread([line["bps"] for line in group]),
            "accuracy": {name: {h: spread([line["accuracy"][name].get(h, {}).get("mean")
                                           for line in group]) for h in horizons}
                         for name in MODELS},
            "ceiling": {h: spread([(line.get("ceiling") or {}).get(h) for line in group])
                        for h in horizons},
            "planning_success": spread([line["planning"]["success_rate"] for line in group]),
            "median_ratio": spread([line["planning"]["median_ratio"] for line in group]),
        })
    return out


def summary(lines: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The last line: per arena the headline numbers, the total seconds and, when an arena
    ran with several seeds, `across_seeds`."""
    def row(line: dict[str, Any]) -> dict[str, Any]:
        el = line["accuracy"]["elman"]
        last = str(line["horizon"])
        return {"N": line["N"], "K": line["K"], "bps": line["bps"],
                "stopped_by_rule": line["stopped_by_rule"],
                "elman_h1": el["1"]["mean"], f"elman_h{last}": el[last]["mean"],
                "planning_success": line["planning"]["success_rate"],
                "median_ratio": line["planning"]["median_ratio"],
                "goals_met": line["goals_met"], "seconds": line["seconds"]["total"]}
    out: dict[str, Any] = {
        "summary": [row(line) for line in lines],
        "seconds": round(sum(line["seconds"]["total"] for line in lines), 1)}
    seeded = across_seeds(lines)
    if any(len(group["seeds"]) > 1 for group in seeded):
        out["across_seeds"] = seeded
    return out
