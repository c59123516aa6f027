"""Does the chapter arena's camera overlook blue? Where "find another" from red ends, by noise.

The chapter's camera overlooked blue (found green) once in four. Here: chapter-regime
exploration of the `chapter` arena (random decisions, 101 BPs, refractory off) at camera noise
σ (None: the preset's), and the symbols that followed decision 1 ("find another") at red
reached. A run the detector can no longer follow ends in BranchingTimeout; the BPs before it
are counted and the timeout printed.

Run: .venv/bin/python bench/chapter_overlook.py [--seeds 0 1] [--noise 0 24 32]
(0: the preset's noise). One JSON line per seed and noise.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

from controller.efsm.data.dataset import load_dataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.explore.agent import BranchingTimeout
from controller.efsm.explore.run import dataset_meta, explore, random_decider
from controller.experiments.chapter import chapter_agent
from controller.experiments.efsm import sim_truth


async def one(seed: int, noise: float | None, folder: Path) -> dict[str, object]:
    truth = sim_truth("chapter", seed, noise)
    chapter_agent(truth.agent)
    out = folder / f"overlook_{seed}_{noise}.json"
    stopped = None
    try:
        async with truth.agent:
            data = await explore(truth.agent, 101, random_decider(np.random.default_rng(seed)),
                                 dataset_meta(truth.agent, "sim:chapter", seed),
                                 labeller=truth.label, out=out)
    except BranchingTimeout as exc:
        stopped = str(exc)
        data = load_dataset(out)
    scheme = SymbolScheme()
    syms = [scheme.symbol(p.s) for p in data.points]
    after = Counter(syms[t + 1] for t in range(len(syms) - 1)
                    if syms[t] == "R" and data.points[t].a == 1)
    return {"seed": seed, "camera_noise": noise, "bps": len(data), "stopped": stopped,
            "after_red_reached_find_another": dict(after)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--noise", type=float, nargs="+", default=[0.0, 24.0, 32.0])
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for noise in args.noise:
            for seed in args.seeds:
                row = asyncio.run(one(seed, noise or None, Path(tmp)))
                print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
