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
    numbers = asyncio.run(run_demo(args.out, args.seed, on_stage=on_stage, size=FULL))
    prof.disable()
    total = time.perf_counter() - t0
    ends = [t for t, _ in stages[1:]] + [total]
    for (start, text), end in zip(stages, ends, strict=True):
        print(f"{end - start:8.1f} s  {text}")
    print(f"{total:8.1f} s  total (profiled; {numbers['exploration']['branching_points']} BPs, "
          f"h1-h5 {[round(m['symbol_accuracy'], 3) for m in numbers['horizons'].values()]})")
    if args.stats is not None:
        prof.dump_stats(str(args.stats))
    for key in ("cumulative", "tottime"):
        pstats.Stats(prof).sort_stats(key).print_stats(args.top)
    print(f"# load average at the end {os.getloadavg()}")


if __name__ == "__main__":
    main()
