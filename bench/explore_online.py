"""On-line exploration benchmark: BPs and seconds to the stopping rule, and the map's quality.

Run: .venv/bin/python bench/explore_online.py [--seeds 1001 1003 ...] [--policies random
balanced directed uncertain] [--checkpoints 50] [--figure bench/figures/efsm_online.png]
[--cover-tries 2 --cover-seen 2]; or `--cover-synthetic 20`: only the BPs each policy takes to
try every (state, decision) pair of the chapter-like machine (20 seeds, seconds).

Each run explores the efsm arena in process (lock-step, so the same seed gives the same run)
with on-line training and the default stopping rule (`StoppingRule()`, ceiling
--max-bps), then scores the returned model on a held-out random exploration of seed
`seed + 1` (60 BPs) against the simulator's true EFSM graph: symbol accuracy and MSE of all
32 programs at horizons 1–5 from every start the graph knows — `evaluation.heldout`'s
`held_out_run`, `complete_graph` and `horizon_metrics`, the core of `sim_evaluation` without
its baselines and robustness runs. With --checkpoints N the model of every Nth BP is scored
too (for the figure). One JSON line per run, a summary line last.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import pickle
import statistics
import time
from pathlib import Path
from typing import Any

import _bench
import numpy as np
import torch

from controller.efsm.data.dataset import EfsmDataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.evaluation.coverage import by_place
from controller.efsm.evaluation.evaluate import horizon_metrics
from controller.efsm.evaluation.heldout import (
    complete_graph,
    graph_truth,
    held_out_run,
    known_starts,
)
from controller.efsm.evaluation.world import outcome_counts, world_scores
from controller.efsm.explore.online import Learner, OnlineConfig, explore_online
from controller.efsm.explore.policies import POLICIES, Situation, make_policy
from controller.efsm.explore.prequential import RULE_TESTS, StoppingRule
from controller.efsm.explore.run import dataset_meta
from controller.efsm.explore.synthetic import GraphAgent
from controller.efsm.figures import draw_online
from controller.efsm.models.elman import ElmanNet
from controller.efsm.truth.graph import EfsmGraph, chapter_graph
from controller.efsm.truth.sim import SimGroundTruth
from controller.experiments.efsm import sim_truth

ARENA = "efsm"


class HeldOutSet:
    """A held-out exploration and its true graph, built once per seed."""

    def __init__(self) -> None:
        self.cache: dict[int, tuple[SimGroundTruth, Any, EfsmGraph, list[int]]] = {}

    async def get(self, seed: int) -> tuple[Any, EfsmGraph, list[int]]:
        if seed not in self.cache:
            truth = sim_truth(ARENA, seed)
            async with truth.agent:
                held = await held_out_run(truth, 60, seed, f"sim:{ARENA}")
                graph = await complete_graph(held)
            self.cache[seed] = (truth, held.data, graph, known_starts(graph, held.data, 5, 3))
        _, data, graph, starts = self.cache[seed]
        return data, graph, starts

    async def world(self, model: ElmanNet, train: EfsmDataset, seed: int) -> dict[str, Any]:
        """The `evaluation.world` block of the model on the held-out set of `seed`."""
        data, graph, starts = await self.get(seed)
        return world_block(model, train, data, graph, starts, self.cache[seed][0].namer)

    async def score(self, model: ElmanNet, seed: int) -> dict[str, dict[str, float]]:
        data, graph, starts = await self.get(seed)
        m = horizon_metrics(model, data, graph_truth(graph, data), 5, starts, SymbolScheme())
        return {h: {"symbol_accuracy": round(v["symbol_accuracy"], 4),
                    "mse": round(v["mse"], 5)} for h, v in m.items()}


def world_block(model: ElmanNet, train: EfsmDataset, test: EfsmDataset, graph: EfsmGraph,
                starts: list[int], namer: Any) -> dict[str, Any]:
    scheme = SymbolScheme()
    outcomes = outcome_counts(graph, [(train, by_place(namer, scheme)),
                                      (test, lambda p: p.state)])
    block = world_scores(model, graph, test, starts, 5, scheme, outcomes).block()
    return {"stochastic_pairs": block["stochastic_pairs"],
            "ceiling": {h: round(v, 4) for h, v in block["ceiling"].items()},
            "expected": {h: {k: round(x, 5) for k, x in v.items()}
                         for h, v in block["expected"].items()}}


def rescore(folder: Path) -> None:
    """The world block of every run `--save` kept in `folder` (its final model and held-out
    set), one JSON line each."""
    for final in sorted(folder.glob("*_final.pkl")):
        with final.open("rb") as f:
            kept = pickle.load(f)
        with final.with_name(final.name.replace("_final", "")).open("rb") as f:
            train = pickle.load(f)["data"]
        starts = known_starts(kept["graph"], kept["test"], 5, 3)
        world = world_block(kept["model"], train, kept["test"], kept["graph"], starts,
                            kept["namer"])
        print(json.dumps({"run": final.stem, "bps": len(train), **world}), flush=True)


async def one_run(seed: int, policy: str, held: HeldOutSet, rule: StoppingRule,
                  checkpoints: int, save: Path | None = None) -> dict[str, Any]:
    truth = sim_truth(ARENA, seed)
    kept: dict[int, ElmanNet] = {}
    rounds: dict[int, Any] = {}

    def on_bp(n: int, learner: Learner) -> None:
        if checkpoints and n % checkpoints == 0 and learner.ensemble is not None:
            kept[n] = learner.ensemble.net()
        if save is not None and learner.ensemble is not None:
            rounds.setdefault(learner.ensemble.rounds, (n, learner.ensemble))

    scheme = SymbolScheme()
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    async with truth.agent:
        meta = dataset_meta(truth.agent, f"sim:{ARENA}", seed)
        res = await explore_online(truth.agent, make_policy(policy, seed, scheme), meta, rule,
                                   Learner(OnlineConfig(seed=seed)), labeller=truth.label,
                                   on_bp=on_bp)
    seconds = time.perf_counter() - t0
    if save is not None:  # for tuning the rule afterwards: the data and every round's members
        with (save / f"{policy}_{seed}.pkl").open("wb") as f:
            pickle.dump({"data": res.data, "rounds": rounds}, f)
    horizons = await held.score(res.model, seed + 1)
    world = await held.world(res.model, res.data, seed + 1)
    if save is not None:  # the returned model and the held-out set, to score them again
        test, graph, _ = await held.get(seed + 1)
        with (save / f"{policy}_{seed}_final.pkl").open("wb") as f:
            pickle.dump({"model": res.model, "test": test, "graph": graph,
                         "namer": held.cache[seed + 1][0].namer}, f)
    pairs = {(p.state, p.a) for p in res.data.points}
    out: dict[str, Any] = {
        "seed": seed, "heldout_seed": seed + 1, "policy": policy, "bps": len(res.data),
        "seconds": round(seconds, 1),
        "load": [round(load, 1), round(os.getloadavg()[0], 1)],  # at the start and the end
        "train_seconds": round(sum(r.seconds for r in res.rounds), 1),
        "stopped_by": res.stopped_by, "pairs_visited": len(pairs),
        "min_accuracy": min(v["symbol_accuracy"] for v in horizons.values()),
        "max_mse": max(v["mse"] for v in horizons.values()), "horizons": horizons,
        "world": world,
        "prequential": res.curve.as_dict()["symbol_error"],
        # what the robot saw and the true states, to replay other rules afterwards
        "inputs": [[round(v, 4) for v in row] for row in res.data.inputs().tolist()],
        "states": [p.state for p in res.data.points],
        "checkpoints": {str(n): await held.score(m, seed + 1) for n, m in sorted(kept.items())}}
    return out


async def bps_to_cover(policy: str, seed: int, cap: int = 600) -> int:
    """BPs `policy` takes to try every (state, decision) pair of the chapter-like machine
    (`explore.synthetic`, no simulator, no training: the policies that need no model)."""
    g = chapter_graph()
    agent = GraphAgent(g, np.random.default_rng(seed), noise_s=0.03, noise_d=0.02)
    decide = make_policy(policy, seed, g.scheme)
    rows: list[list[float]] = []
    seen: set[tuple[str, int]] = set()
    decision: int | None = None
    for t in range(cap):
        event = await agent.next_bp(decision)
        x = np.array(rows) if rows else np.zeros((0, len(event.s) + 2))
        decision = decide.decide(Situation(x, np.array([*event.s, event.d])))
        seen.add((agent.state or "", decision))
        rows.append([*event.s, event.d, decision])
        if seen >= set(g.transitions):
            return t + 1
    return cap


def cover_synthetic(seeds: int) -> None:
    for policy in ("random", "balanced", "directed"):
        bps = [asyncio.run(bps_to_cover(policy, s)) for s in range(seeds)]
        print(json.dumps({"synthetic": "chapter", "policy": policy, "seeds": seeds,
                          "median_bps_to_cover": statistics.median(bps),
                          "max_bps_to_cover": max(bps), "bps": bps}))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1001, 1003, 1005, 1007, 1009])
    ap.add_argument("--policies", nargs="+", default=list(POLICIES), choices=POLICIES)
    ap.add_argument("--max-bps", type=int, default=StoppingRule().max_bps)
    ap.add_argument("--window", type=int, default=StoppingRule().window)
    ap.add_argument("--cover-tries", type=int, default=StoppingRule().cover_tries,
                    help="coverage condition: tries of each decision in every situation seen "
                    "--cover-seen times")
    ap.add_argument("--cover-seen", type=int, default=StoppingRule().cover_seen)
    ap.add_argument("--test", choices=RULE_TESTS, default=StoppingRule().test,
                    help="the rule's test: a clean window, or an error rate that stopped falling")
    ap.add_argument("--plateau-z", type=float, default=StoppingRule().plateau_z)
    ap.add_argument("--no-stop", action="store_true", help="explore to --max-bps (tuning)")
    ap.add_argument("--checkpoints", type=int, default=0, help="score the model every N BPs")
    ap.add_argument("--figure", type=Path, default=None)
    ap.add_argument("--save", type=Path, default=None, help="folder: pickle data and rounds")
    ap.add_argument("--jsonl", type=Path, default=None, help="also append the runs here")
    ap.add_argument("--rescore", type=Path, default=None, metavar="DIR",
                    help="only: the world block of the runs --save kept in DIR")
    ap.add_argument("--cover-synthetic", type=int, default=0, metavar="N",
                    help="only: BPs to cover the chapter-like machine, N seeds per policy")
    args = ap.parse_args()
    if args.rescore is not None:
        rescore(args.rescore)
        return
    if args.cover_synthetic:
        cover_synthetic(args.cover_synthetic)
        return
    torch.set_num_threads(1)
    print(f"# machine: {_bench.machine()} (shared: other jobs were running)")
    rule = StoppingRule(window=args.max_bps + 1 if args.no_stop else args.window,
                        max_bps=args.max_bps, cover_seen=args.cover_seen,
                        cover_tries=0 if args.no_stop else args.cover_tries, test=args.test,
                        plateau_z=args.plateau_z)
    print(f"# rule: {json.dumps(rule.as_dict())}, training: {OnlineConfig()}")
    if args.save is not None:
        args.save.mkdir(parents=True, exist_ok=True)  # before the runs, not after their minutes
    held = HeldOutSet()
    runs = []
    for policy in args.policies:
        for seed in args.seeds:
            run = asyncio.run(one_run(seed, policy, held, rule, args.checkpoints, args.save))
            runs.append(run)
            line = json.dumps({k: v for k, v in run.items()
                               if k not in ("prequential", "inputs", "states")})
            print(line, flush=True)
            if args.jsonl is not None:
                with args.jsonl.open("a") as f:
                    f.write(json.dumps(run) + "\n")
    summary: dict[str, Any] = {}
    for policy in args.policies:
        mine = [r for r in runs if r["policy"] == policy]
        summary[policy] = {
            "runs": len(mine), "median_bps": statistics.median(r["bps"] for r in mine),
            "median_seconds": statistics.median(r["seconds"] for r in mine),
            "stopped_by_rule": sum(r["stopped_by"] == "rule" for r in mine),
            "worst_accuracy": min(r["min_accuracy"] for r in mine),
            "worst_mse": max(r["max_mse"] for r in mine),
            "goal_met": sum(r["min_accuracy"] >= 0.97 and r["max_mse"] <= 0.02 for r in mine)}
    print(json.dumps({"summary": summary}), flush=True)
    if args.figure is not None:
        draw_online(runs, args.figure, title=f"On-line exploration of the efsm arena, seeds "
                    f"{' '.join(map(str, args.seeds))} (held-out seed + 1)")
        print(f"# figure: {args.figure}")


if __name__ == "__main__":
    main()
