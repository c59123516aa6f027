"""The chapter's planning example in the `chapter` arena: explore, train, plan from the start
to "green reached" and execute, for several exploration seeds (issue 14).

Run: .venv/bin/python bench/chapter.py [--regime chapter|default] [--seeds 0 1 2]
     [--keep DIR [--reuse]]
Prints per seed: N → M branching points after preprocessing, the training MSE, the planned
program with the model's prediction after each of its decisions (symbol, d), and the executed
distance against the optimum of the arena's true EFSM graph.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import tempfile
import time
from pathlib import Path

import _bench

from controller.experiments.chapter import chapter_explore_run
from controller.experiments.efsm import explore_run, train_run
from controller.experiments.plan import plan


async def one(seed: int, regime: str, folder: Path, reuse: bool = False) -> dict[str, object]:
    t0 = time.perf_counter()
    data, model = folder / f"data_{regime}_{seed}.json", folder / f"model_{regime}_{seed}.pt"
    if reuse and data.exists():
        pass  # the exploration of an earlier run with the same --keep folder
    elif regime == "chapter":
        await chapter_explore_run(data, seed, "chapter")
    else:
        await explore_run(data, 101, seed, arena="chapter")
    trained = train_run(data, model, seed=seed, regime=regime)
    out = await plan(model, "green-reached", sim="chapter", run=True, from_start=True)
    pre = trained.preprocessing
    return {"seed": seed, "regime": regime, "before": pre.before, "after": pre.after,
            "train_mse": round(trained.fit.mse, 4), "program": out["program"],
            "predicted": [f"{y['symbol']} d={y['d']}" for y in out["predicted"]],
            "executed": [s["decision"] for s in out["executed"]],
            "replans": out["replans"], "mispredictions": out["mispredictions"],
            "goal_reached": out["goal_reached"], "distance": round(out["distance"], 4),
            "optimal_distance": round(out["optimal_distance"], 4),
            "start_state": out["start_state"], "seconds": round(time.perf_counter() - t0, 1)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--regime", choices=("chapter", "default"), default="chapter")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--keep", type=Path, help="keep datasets and models in this folder")
    ap.add_argument("--reuse", action="store_true",
                    help="train on the datasets already in --keep (skip exploring)")
    args = ap.parse_args()
    print(f"machine: {_bench.machine()}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for seed in args.seeds:
            row = asyncio.run(one(seed, args.regime, folder, bool(args.reuse and args.keep)))
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
