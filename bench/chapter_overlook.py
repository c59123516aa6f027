"""Does the chapter arena's camera overlook blue? Where "find another" from red reached ends.

The chapter's camera overlooked blue (found green) once in four. Here: chapter-regime
exploration of the `chapter` arena (random decisions, 101 BPs, refractory off) at camera noise
σ (None: the preset's), and the symbols that followed decision 1 ("find another") at red
reached, with where the robot stood at red (x, y, heading: distance to blue in mm), per outcome:
the overlook depends on it.
A run the detector can no longer follow ends in BranchingTimeout; the BPs before it are counted
and the timeout printed.

Run: .venv/bin/python bench/chapter_overlook.py [--seeds 0 1 2] [--noise 0 24]
(0: the preset's noise). One JSON line per seed and noise, then the pooled counts per noise
with the overlook share (green among all ends of find-another from red reached).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import tempfile
from collections import Counter, defaultdict
from pathlib import Path

import _bench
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
    after: Counter[str] = Counter()
    where: dict[str, list[str]] = defaultdict(list)
    blue = next(m for m in truth.landmarks if m.colour == "blue")
    for t in range(len(syms) - 1):
        pose = data.points[t].pose
        if syms[t] == "R" and data.points[t].a == 1:
            after[syms[t + 1]] += 1
            if pose is not None:
                where[syms[t + 1]].append(
                    f"{pose[0]:.0f},{pose[1]:.0f},{math.degrees(pose[2]) % 360:.0f}:"
                    f"{math.hypot(pose[0] - blue.x, pose[1] - blue.y):.0f}")
    return {"seed": seed, "camera_noise": noise, "bps": len(data), "stopped": stopped,
            "after_red_reached_find_another": dict(after),
            "pose_at_red_and_mm_to_blue_by_end": {k: sorted(v) for k, v in sorted(where.items())}}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--noise", type=float, nargs="+", default=[0.0])
    args = ap.parse_args()
    print(f"machine: {_bench.machine()}")
    with tempfile.TemporaryDirectory() as tmp:
        for noise in args.noise:
            pooled: Counter[str] = Counter()
            for seed in args.seeds:
                row = asyncio.run(one(seed, noise or None, Path(tmp)))
                pooled.update(row["after_red_reached_find_another"])  # type: ignore[arg-type]
                print(json.dumps(row), flush=True)
            total = sum(pooled.values())
            print(json.dumps({"camera_noise": noise or None, "seeds": args.seeds,
                              "pooled": dict(pooled), "events": total,
                              "overlook_share": round(pooled["G"] / total, 3) if total else None}),
                  flush=True)


if __name__ == "__main__":
    main()
