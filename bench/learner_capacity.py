"""Is the map's error the learner's or the data's? Offline training variants on one exploration.

Run: .venv/bin/python bench/learner_capacity.py --seed 1003 --bps 600 --policy directed
[--variants h8 h12 h16 ...] [--save DIR]

Explores the efsm arena in process for a fixed number of BPs with a policy that needs no model
(random, balanced or directed; no on-line training, so the data costs only the simulator),
then trains each variant offline on all of it (`train_round` from cold, the project's default
regime with its 8-member selection) and scores every one on a held-out random run of seed
`seed + 1` against the simulator's true graph: symbol accuracy and MSE at horizons 1–5 and the
coverage block (pairs the run visited, the ceiling oracle, covered / uncovered split). The
learner's share of the error is ceiling − covered accuracy. One JSON line per variant.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import pickle
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import _bench
import numpy as np
import torch

from controller.efsm.data.dataset import EfsmDataset, load_dataset, save_dataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.evaluation.coverage import by_place, coverage, coverage_block
from controller.efsm.evaluation.evaluate import program_errors
from controller.efsm.evaluation.heldout import (
    complete_graph,
    graph_truth,
    held_out_run,
    known_starts,
)
from controller.efsm.evaluation.world import outcome_counts, world_scores
from controller.efsm.explore.agent import BPEvent
from controller.efsm.explore.policies import POLICIES, Situation, make_policy
from controller.efsm.explore.run import dataset_meta, explore
from controller.efsm.models.cscg import Cscg, CscgConfig
from controller.efsm.models.forecaster import Forecaster
from controller.efsm.models.lookup import LookupTable
from controller.efsm.models.train import TrainConfig, train_round
from controller.experiments.efsm import sim_truth

ARENA = "efsm"

#: name → (hidden units, training configuration changes)
VARIANTS: dict[str, tuple[int, dict[str, Any]]] = {
    "h8": (8, {}),
    "h8_it15k": (8, {"iterations": 15000}),
    "h12": (12, {}),
    "h16": (16, {}),
    "h16_w16": (16, {"window": 16}),
    "h24": (24, {}),
    "h8_w16": (8, {"window": 16}),
    "h8_w24": (8, {"window": 24}),
}
#: the evaluation's other models on the same data, for comparison
OTHERS = ("lookup2", "lookup4", "cscg")


def fit(name: str, data: EfsmDataset, seed: int) -> tuple[Forecaster, dict[str, Any]]:
    scheme = SymbolScheme.from_meta(data.meta)
    if name.startswith("lookup"):
        return LookupTable(scheme, int(name[6:])).fit(data), {}
    if name == "cscg":
        return Cscg(scheme, CscgConfig(seed=seed)).fit(data), {}
    hidden, changes = VARIANTS[name]
    cfg = replace(TrainConfig(seed=seed), **changes)
    return train_round(None, data, cfg, hidden).net(), {"hidden": hidden, **changes}


async def exploration(seed: int, n: int, policy: str) -> EfsmDataset:
    truth = sim_truth(ARENA, seed)
    decide = make_policy(policy, seed, SymbolScheme())
    rows: list[list[float]] = []

    def decider(event: BPEvent, i: int) -> int:
        x = np.array(rows) if rows else np.zeros((0, len(event.s) + 2))
        a = decide.decide(Situation(x, np.array([*event.s, event.d])))
        rows.append([*event.s, event.d, a])
        return a

    async with truth.agent:
        meta = dataset_meta(truth.agent, f"sim:{ARENA}", seed, policy=policy)
        return await explore(truth.agent, n, decider, meta, labeller=truth.label)


async def main_async(args: argparse.Namespace) -> None:
    t0 = time.perf_counter()
    cached = args.save / f"{args.policy}_{args.seed}_{args.bps}.json" if args.save else None
    if cached is not None and cached.exists():
        data = load_dataset(cached)
    else:
        data = await exploration(args.seed, args.bps, args.policy)
        if cached is not None:
            args.save.mkdir(parents=True, exist_ok=True)
            save_dataset(data, cached)
    explore_s = time.perf_counter() - t0
    held_seed = args.seed + 1
    kept = args.save / f"heldout_{held_seed}.pkl" if args.save else None
    if kept is not None and kept.exists():
        with kept.open("rb") as f:
            test, graph, namer = pickle.load(f)
    else:
        truth = sim_truth(ARENA, held_seed)
        async with truth.agent:
            held = await held_out_run(truth, 60, held_seed, f"sim:{ARENA}")
            graph = await complete_graph(held)
        test, namer = held.data, truth.namer
        if kept is not None:
            with kept.open("wb") as f:
                pickle.dump((test, graph, namer), f)
    starts = known_starts(graph, test, 5, 3)
    scheme = SymbolScheme()
    locate = by_place(namer, scheme)
    cov = coverage(graph, data, test, starts, 5, scheme, locate)
    outcomes = outcome_counts(graph, [(data, locate), (test, lambda p: p.state)])
    print(
        f"# explored {len(data)} BPs in {explore_s:.0f} s; held-out {held_seed}: "
        f"{len(graph.outputs)} states, {len(starts)} starts",
        flush=True,
    )
    for name in args.variants:
        t1 = time.perf_counter()
        net, changes = fit(name, data, args.train_seed)
        train_s = time.perf_counter() - t1
        errors = program_errors(net, test, graph_truth(graph, test), 5, starts, scheme)
        block = coverage_block(cov, errors)
        m = errors.metrics()
        world = world_scores(net, graph, test, starts, 5, scheme, outcomes).block()
        print(
            json.dumps(
                {
                    "seed": args.seed,
                    "policy": args.policy,
                    "bps": len(data),
                    "variant": name,
                    **changes,
                    "train_seed": args.train_seed,
                    "train_s": round(train_s, 1),
                    "accuracy": [round(m[h]["symbol_accuracy"], 3) for h in m],
                    "mse": [round(m[h]["mse"], 4) for h in m],
                    "ceiling": [round(v, 3) for v in block["ceiling"].values()],
                    "covered_fraction": round(block["covered_fraction"], 3),
                    "pairs": [block["pairs_seen"], block["pairs_total"]],
                    "covered_accuracy": [
                        None if v["symbol_accuracy"] is None else round(v["symbol_accuracy"], 3)
                        for v in block["covered"].values()
                    ],
                    "world_ceiling": [round(v, 3) for v in world["ceiling"].values()],
                    "expected_accuracy": [
                        round(v["symbol_accuracy"], 3) for v in world["expected"].values()
                    ],
                    "expected_mse": [round(v["mse"], 4) for v in world["expected"].values()],
                    "stochastic_pairs": world["stochastic_pairs"],
                }
            ),
            flush=True,
        )
        if args.detail:
            by_state: dict[str, list[float]] = {}
            rows = len(errors.hits) // len(starts)
            for i, t in enumerate(starts):
                hits = errors.hits[i * rows : (i + 1) * rows]
                by_state.setdefault(test.points[t].state or "?", []).append(
                    float(hits[:, -1].mean())
                )
            print(
                "#   h5 accuracy by start state: "
                + ", ".join(
                    f"{q} {np.mean(v):.2f} (n={len(v)})" for q, v in sorted(by_state.items())
                )
            )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=1003)
    ap.add_argument("--bps", type=int, default=600)
    ap.add_argument(
        "--policy", default="directed", choices=[p for p in POLICIES if p != "uncertain"]
    )
    ap.add_argument(
        "--variants", nargs="+", default=["h8", "h12", "h16"], choices=[*VARIANTS, *OTHERS]
    )
    ap.add_argument("--train-seed", type=int, default=0)
    ap.add_argument("--detail", action="store_true", help="h5 accuracy per start state")
    ap.add_argument("--save", type=Path, default=None, help="folder: keep the exploration")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"# machine: {_bench.machine()}")
    asyncio.run(main_async(args))


if __name__ == "__main__":
    main()
