"""`khepera reproduce`: the chapter's experiments, each claim beside ours, in one folder.

EFSM (the `chapter` arena), in both regimes of `controller.experiments.chapter`:
- chapter mode: random decisions at 101 BPs with the refractory off, the chapter's
  preprocessing, one Elman network trained by plain batch gradient descent;
- default mode: the project's exploration (balanced policy, on-line training, refractory on)
  at the same fixed budget, then its ensemble training.
Each trained network is scored with the chapter's measures (`efsm.chapter_measures`) on its
training run and on a held-out run of another seed, predicts all 32 programs from the start,
plans from the start to "green reached" and executes the plan.
RL (E1, E2), in both regimes of `RLConfig.for_regime`: chapter mode (`RLConfig.chapter()`:
cs from the simulator's 24 colour range rays, unscaled inputs, act_A = Σcs, plain greedy, no
mirrored transitions) and the project's default; each trains on the arena's start pose and is
compared with random actions and Braitenberg from the same start poses.

The two EFSM modes and the two RL modes run in up to `Budget.workers` processes (the machine has
2 cores); each announces its stages on stderr. Writes DIR/reproduce.json and DIR/index.md.
"""

from __future__ import annotations

import asyncio
import json
import math
import multiprocessing
import sys
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn

from controller.experiments.chapter import chapter_agent, chapter_explore_run
from controller.experiments.efsm import explore_run, sim_truth
from controller.experiments.reproduce_rows import efsm_rows, index_markdown, rl_rows
from controller.progress import Progress
from protocol.files import check_output_path

ARENA = "chapter"
GOAL = "G"


@dataclass(frozen=True)
class Budget:
    bps: int = 101  # exploration BPs of the training run (the chapter's 101)
    test_bps: int = 60  # the held-out run
    iterations: int = 5000
    horizon: int = 5
    rl_steps: int = 5500  # the chapter's learning period
    rl_eval_steps: int = 500  # the chapter's test period
    rl_seeds: int = 3
    workers: int = 2


FULL = Budget()
QUICK = Budget(bps=30, test_bps=20, iterations=300, rl_steps=600, rl_eval_steps=120,
               rl_seeds=1)


def _say(prefix: str) -> Callable[[str], None]:
    def say(text: str) -> None:
        print(f"» [{prefix}] {text}", file=sys.stderr, flush=True)
    return say


async def efsm_mode(regime: str, seed: int, budget: Budget, folder: Path) -> dict[str, Any]:
    """Explore, train, measure, plan and execute in one regime; figures into `folder`."""
    from controller.efsm.chapter_measures import programs_from, recorded_mse
    from controller.efsm.data.dataset import load_dataset, save_dataset
    from controller.efsm.data.preprocess import drop_reobservations
    from controller.efsm.data.symbols import SymbolScheme
    from controller.efsm.evaluation.evaluate import situatedness
    from controller.efsm.evaluation.quality import optimal
    from controller.efsm.explore.agent import BranchingTimeout
    from controller.efsm.explore.run import dataset_meta, explore, random_decider
    from controller.efsm.figures import draw_graph, draw_tree
    from controller.efsm.models.modelfile import save_model
    from controller.efsm.models.train import TrainConfig, chapter_config, make_model, train
    from controller.efsm.planning.execute import execute
    from controller.efsm.planning.planner import plan_pruned
    from sim_backend.arena import load_arena

    say = _say(f"efsm {regime}")
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    say(f"exploring {ARENA}: {budget.bps} branching points")
    explore_stopped = None
    try:
        if regime == "chapter":
            data = await chapter_explore_run(folder / "dataset.json", seed, ARENA,
                                             branching_points=budget.bps)
        else:
            data = await explore_run(folder / "dataset.json", budget.bps, seed, arena=ARENA)
    except BranchingTimeout as exc:  # train on the BPs recorded before it
        explore_stopped = str(exc)
        say(f"exploration stopped: {exc}")
        data = load_dataset(folder / "dataset.json")
    clean, pre = drop_reobservations(data)
    save_dataset(clean, folder / "dataset_clean.json")
    say(f"preprocessing {pre.before} → {pre.after}; training ({budget.iterations} iterations)")
    config = chapter_config(seed, budget.iterations) if regime == "chapter" else \
        TrainConfig(iterations=budget.iterations, seed=seed)
    model = make_model("elman", clean.n_s, 8, seed)
    fit = train(model, clean, config)
    save_model(model, folder / "model.pt", clean, {"train_mse": fit.mse,
                                                   "iterations": budget.iterations})
    scheme = SymbolScheme.from_meta(clean.meta)
    goal = scheme.goal(GOAL)
    say("true EFSM graph, 32 programs, plan from the start")
    # The arena's true graph as `khepera plan` builds it (the agent's default refractory): with
    # the refractory off its re-observation states multiply, and the graph is the same map.
    truth = sim_truth(ARENA, seed + 100)
    async with truth.agent:
        first = await truth.agent.next_bp(None)
        at_first = truth.save()
        start = truth.label(first)[0]
        await truth.explore_from_here()
        graph = truth.graph()
        blank = np.empty((0, clean.n_s + 2))
        current = np.array([*first.s, first.d])
        tree = programs_from(model, blank, current, graph, start, budget.horizon)
        drawn = draw_tree(model, blank, current, scheme, folder / "fig13.png",
                          title=f"Figure 13, {regime} mode: programs of length 5 beginning "
                          "with 1 from the start (arc: command, distance; E = unclear)")
        draw_graph(graph, truth.positions, folder / "fig12.png", load_arena(ARENA))
        plan = plan_pruned(model, blank, current, goal, budget.horizon)
        truth.load(at_first)
        run = await execute(truth.agent, model, blank, first, goal, budget.horizon)
        best = optimal(graph, start, GOAL)
    say(f"held-out run: {budget.test_bps} branching points")
    held = sim_truth(ARENA, seed + 100)
    if regime == "chapter":
        chapter_agent(held.agent)
    stopped = None
    try:
        async with held.agent:
            test = await explore(held.agent, budget.test_bps,
                                 random_decider(np.random.default_rng(seed + 100)),
                                 dataset_meta(held.agent, f"sim:{ARENA}", seed + 100),
                                 out=folder / "test.json", labeller=held.label)
    except BranchingTimeout as exc:  # keep the BPs recorded before it
        stopped = str(exc)
        say(f"held-out run stopped: {exc}")
        test = load_dataset(folder / "test.json")
    test_clean, test_pre = drop_reobservations(test)
    horizon = min(budget.horizon, len(test_clean) - 2)
    situated = situatedness(model, test_clean, max_window=min(8, len(test_clean) - 2))
    say(f"done in {time.perf_counter() - t0:.0f} s")
    return {
        "regime": regime, "seed": seed, "seconds": round(time.perf_counter() - t0, 1),
        "preprocessing": {"before": pre.before, "after": pre.after},
        "test_preprocessing": {"before": test_pre.before, "after": test_pre.after},
        "test_stopped": stopped, "explore_stopped": explore_stopped,
        "train_one_step_mse": fit.mse, "optimiser": fit.optimiser,
        "train": asdict(recorded_mse(model, clean, horizon)),
        "test": asdict(recorded_mse(model, test_clean, horizon)),
        "programs": {**asdict(tree), "start_state": start,
                     "e_in_figure13": sum(n.symbol == "E" for n in drawn)},
        "plan": {"program": list(plan.program) if plan else [],
                 "executed": [s["decision"] for s in run.executed],
                 "goal_reached": run.goal_reached, "distance": run.distance,
                 "optimal_distance": best[0] if best else None,
                 "optimal_program": best[1] if best else None},
        "situatedness": situated["resituated_after"],
        "graph_states": len(graph.outputs),
        "figures": [str(folder / "fig12.png"), str(folder / "fig13.png")],
    }


async def rl_mode(arena_name: str, seed: int, budget: Budget, folder: Path,
                  regime: str = "default") -> dict[str, Any]:
    """The RL learner of `regime` in `arena_name`: train, compare learned / random /
    Braitenberg, the Q facts of the chapter's Figs. 3–5 and the figures."""
    from controller.behaviours import Braitenberg
    from controller.experiments.rl import sim_session
    from controller.rl.config import RLConfig
    from controller.rl.evaluate import compare
    from controller.rl.figures import write_figures
    from controller.rl.train import train
    from sim_backend.arena import load_arena

    say = _say(f"rl {regime} {arena_name}")
    t0 = time.perf_counter()
    say(f"training ({budget.rl_steps} random exploration steps)")
    arena = load_arena(arena_name)
    robot, camera, _ = sim_session(arena, seed, random_start=False)
    async with robot, camera:
        result = await train(robot, camera, budget.rl_steps, np.random.default_rng(seed),
                             RLConfig.for_regime(regime))
    say(f"evaluating ({budget.rl_seeds} start poses × {budget.rl_eval_steps} steps)")
    comparison = await compare(result.policy, lambda s: sim_session(arena, s),
                               list(range(budget.rl_seeds)), budget.rl_eval_steps,
                               lambda r: Braitenberg(r.model))
    figures = write_figures(folder / arena_name, arena, comparison,
                            {"gaussians_c": result.gaussians_c,
                             "gaussians_a": result.gaussians_a})
    trace = comparison.traces["learned"][0]
    steps = [(d, p) for d, p in zip(trace.decisions, trace.max_proximity, strict=False)
             if d is not None][:200]
    q_c = np.array([d.q_c for d, _ in steps])
    q_a = np.array([d.q_a for d, _ in steps])
    near = np.array([p >= 0.5 for _, p in steps])
    forward_near = float(q_c[near, 1].mean()) if near.any() else None
    forward_open = float(q_c[~near, 1].mean()) if (~near).any() else None
    say(f"done in {time.perf_counter() - t0:.0f} s")
    policies: dict[str, dict[str, Any]] = dict(comparison.report["policies"])  # type: ignore[call-overload]
    return {
        "arena": arena_name, "regime": regime, "seconds": round(time.perf_counter() - t0, 1),
        "policies": {name: {k: v["mean"] for k, v in m.items() if isinstance(v, dict)}
                     for name, m in policies.items()},
        "q": {"turn_min": float(q_c[:, [0, 2]].min()),
              "turn_median": float(np.median(q_c[:, [0, 2]])),
              "forward_near": forward_near, "forward_open": forward_open,
              "qa_min": float(q_a.min()), "qa_max": float(q_a.max()), "steps": len(steps)},
        "figures": figures,
    }


def _efsm_job(regime: str, seed: int, budget: Budget, folder: str) -> dict[str, Any]:
    return asyncio.run(efsm_mode(regime, seed, budget, Path(folder)))


def _rl_job(regime: str, arenas: tuple[str, ...], seed: int, budget: Budget, folder: str
            ) -> dict[str, Any]:
    async def both() -> dict[str, Any]:
        return {a: await rl_mode(a, seed, budget, Path(folder), regime) for a in arenas}
    return asyncio.run(both())


def reproduce(out: Path, budget: Budget = FULL, seed: int = 0,
              on_stage: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run everything, write `out/reproduce.json` and `out/index.md`; returns the JSON."""
    on_stage = on_stage or _say("reproduce")
    from protocol.files import write_json_atomic, write_text_atomic

    check_output_path(out / "reproduce.json")
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    on_stage(f"EFSM and RL (E1/E2) in both modes, {budget.workers} worker process(es)")
    # spawn: a forked child of a process with threads (torch's, a test runner's) can inherit a
    # held lock and wait on it for ever
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=max(1, budget.workers), mp_context=context) as pool, \
            Progress(TextColumn("reproduce"), BarColumn(), MofNCompleteColumn(),
                     TextColumn("{task.fields[last]}"), TimeElapsedColumn()) as bar:
        jobs: dict[Future[dict[str, Any]], str] = {
            pool.submit(_efsm_job, regime, seed, budget, str(out / regime)): regime
            for regime in ("chapter", "default")}
        for regime in ("chapter", "default"):  # default figures stay in rl/<arena>
            folder = out / "rl" / ("chapter" if regime == "chapter" else "")
            jobs[pool.submit(_rl_job, regime, ("e2", "e1"), seed, budget, str(folder))] = \
                f"rl {regime}"
        task = bar.add_task("reproduce", total=len(jobs), last="")
        done: dict[str, dict[str, Any]] = {}
        for job in as_completed(jobs):
            done[jobs[job]] = job.result()
            bar.update(task, advance=1, last=f"{jobs[job]} done")
    efsm = {regime: done[regime] for regime in ("chapter", "default")}
    rl = {regime: done[f"rl {regime}"] for regime in ("chapter", "default")}
    rows = efsm_rows(efsm["chapter"], efsm["default"]) + rl_rows(rl["default"], rl["chapter"])
    seconds = round(time.perf_counter() - t0, 1)
    report = {"rows": rows, "efsm": efsm, "rl": rl, "seconds": seconds,
              "budget": asdict(budget), "seed": seed}
    write_json_atomic(out / "reproduce.json", _finite(report))
    write_text_atomic(out / "index.md", index_markdown(rows, efsm, rl, out, seconds))
    on_stage(f"wrote {out / 'reproduce.json'} and {out / 'index.md'} in {seconds:.0f} s")
    return report


def _finite(obj: Any) -> Any:
    """JSON without NaN: a missing number is null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


def dumps(report: dict[str, Any]) -> str:
    return json.dumps(_finite(report), indent=1)
