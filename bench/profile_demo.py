"""Where `khepera demo`'s time goes: the whole demo under cProfile.

Run: .venv/bin/python bench/profile_demo.py [--out /tmp/report] [--seed 0] [--top 30]
[--stats demo.prof]

Prints the wall time of each stage (as the demo announces them), then the functions with the
most cumulative time and the most own time. The load average is printed first and last: on a
shared machine the seconds scale with it.
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import os
import pstats
import time
from pathlib import Path
from typing import Any

import _bench

from controller.experiments.demo import FULL, run_demo


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("/tmp/khepera-demo-profile"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--stats", type=Path, default=None, help="also save the raw profile here")
    args = ap.parse_args()
    print(f"# machine: {_bench.machine()}, load average {os.getloadavg()}")
    stages: list[tuple[float, str]] = []
    t0 = time.perf_counter()

    def on_stage(text: str) -> None:
        stages.append((time.perf_counter() - t0, text))

    prof = cProfile.Profile()
    prof.enable()
    numbers: dict[str, Any] | None = None
    try:
        numbers = asyncio.run(run_demo(args.out, args.seed, on_stage=on_stage, size=FULL))
    finally:  # Ctrl-C: still say where the time went so far
        prof.disable()
        report(stages, time.perf_counter() - t0, numbers, prof, args.top, args.stats)


def report(stages: list[tuple[float, str]], total: float, numbers: dict[str, Any] | None,
           prof: cProfile.Profile, top: int, stats: Path | None) -> None:
    ends = [t for t, _ in stages[1:]] + [total]
    for (start, text), end in zip(stages, ends, strict=True):
        print(f"{end - start:8.1f} s  {text}")
    done = "interrupted" if numbers is None else \
        f"{numbers['exploration']['branching_points']} BPs, h1-h5 " \
        f"{[round(m['symbol_accuracy'], 3) for m in numbers['horizons'].values()]}"
    print(f"{total:8.1f} s  total (profiled; {done})")
    if stats is not None:
        prof.dump_stats(str(stats))
    for key in ("cumulative", "tottime"):
        pstats.Stats(prof).sort_stats(key).print_stats(top)
    print(f"# load average at the end {os.getloadavg()}")


if __name__ == "__main__":
    main()
