"""The internal map against sensing-to-actuation latency (`SimRobot(command_delay_s=…)`).

Over a serial link a wheel command takes effect some time after the sensing that chose it;
in process (lock-step) it takes effect at once. `khepera sim --speed S` multiplies the link's
wall-clock latency by S in robot time, so this is what `khepera demo --via-serial` changes.
Each cell explores the demo's arena in process as the demo does (on-line training, the
default policy and stopping rule, seed S) with every wheel command delayed by L ms, and
evaluates the on-line model on the held-out run of seed S + 1 against the simulator's truth,
the held-out run without delay (as the demo's) and, with `--matched`, with the same delay.

    python bench/latency.py --delays 0 8 16 32 --seeds 0 1 2 [--matched] [--workers 2]

Prints one line per cell and, last, one JSON line with every cell.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import _bench


async def _cell(seed: int, delay_ms: float, matched: bool) -> dict[str, Any]:
    from controller.experiments.demo_learn import explore_clean
    from controller.experiments.efsm import evaluate_run

    delay = delay_ms / 1000
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        explored = await explore_clean(Path(tmp), seed, None, 400, None, delay)
        info = explored.exploration
        row: dict[str, Any] = {"seed": seed, "delay_ms": delay_ms, "bps": explored.before,
                               "stopped_by": info["stopped_by"], "explore_s": info["seconds"],
                               "latency_ms": info["latency_ms"]}
        for name, held_delay in (("heldout_0", 0.0), *((("heldout_matched", delay),)
                                                       if matched else ())):
            report = await evaluate_run(Path(tmp) / "model.pt", arena="efsm", seed=seed + 1,
                                        command_delay_s=held_delay)
            row[name] = {
                "elman": [round(h["symbol_accuracy"], 3) for h in report["horizons"].values()],
                "lookup": [round(h["symbol_accuracy"], 3)
                           for h in report["baselines"]["lookup"]["horizons"].values()],
                "covered_fraction": round(report["coverage"]["covered_fraction"], 3)}
    row["seconds"] = round(time.perf_counter() - t0, 1)
    return row


def cell(seed: int, delay_ms: float, matched: bool) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    return asyncio.run(_cell(seed, delay_ms, matched))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--delays", type=float, nargs="+", default=[0, 8, 16, 32],
                        help="command delays, ms of robot time")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--matched", action="store_true",
                        help="also evaluate on a held-out run with the same delay")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    print(_bench.machine())
    jobs = [(s, d) for s in args.seeds for d in args.delays]
    rows = []
    with ProcessPoolExecutor(args.workers) as pool:
        futures = [pool.submit(cell, s, d, args.matched) for s, d in jobs]
        for fut in futures:
            row = fut.result()
            rows.append(row)
            held = row["heldout_0"]["elman"]
            matched = row.get("heldout_matched", {}).get("elman")
            print(f"seed {row['seed']} delay {row['delay_ms']:g} ms: {row['bps']} BPs "
                  f"({row['stopped_by']}), h1-h5 {' '.join(f'{a:.3f}' for a in held)}"
                  + (f"; matched held-out {' '.join(f'{a:.3f}' for a in matched)}"
                     if matched else "") + f"  [{row['seconds']:.0f} s]", flush=True)
    print(json.dumps({"cells": rows}))


if __name__ == "__main__":
    main()
