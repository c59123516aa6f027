"""Where `khepera demo`'s time goes: the whole demo under cProfile.

Run: .venv/bin/python bench/profile_demo.py [--out /tmp/report] [--seed 0] [--top 30]
[--stats demo.prof] [--one-process] [--no-profile]

Prints the wall time of each stage (as the demo announces them), then the functions with the
most cumulative time and the most own time, and last one JSON line: the demo's own clock of
each piece ("stage_seconds"; pieces run at once overlap) and the total. The load average is
printed first and last: on a shared machine the seconds scale with it.

cProfile sees this process only: the demo's worker process (exploration with its on-line
training, RL, the baselines) is profiled with `--one-process`, which runs everything here, one
piece after the other, as the demo did before it used two cores. `--no-profile` times the
demo as `khepera demo` runs it (the profiler costs ~10 % here).
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import json
import os
import pstats
import time
from pathlib import Path
from typing import Any


def main() -> None:
    # Imported here, not at the top: the demo's spawned worker runs this file again as
    # `__mp_main__`, and there `_bench` (whose folder it took off sys.path) is not found.
    import _bench

    from controller.experiments.demo import FULL, run_demo
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=Path("/tmp/khepera-demo-profile"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--stats", type=Path, default=None, help="also save the raw profile here")
    ap.add_argument("--one-process", action="store_true",
                    help="no worker process: every piece here, one after the other")
    ap.add_argument("--no-profile", action="store_true", help="time only")
    args = ap.parse_args()
    print(f"# machine: {_bench.machine()}, load average {os.getloadavg()}")
    stages: list[tuple[float, str]] = []
    t0 = time.perf_counter()

    def on_stage(text: str) -> None:
        stages.append((time.perf_counter() - t0, text))

    prof = cProfile.Profile()
    if not args.no_profile:
        prof.enable()
    numbers: dict[str, Any] | None = None
    try:
        numbers = asyncio.run(run_demo(args.out, args.seed, on_stage=on_stage, size=FULL,
                                       parallel=not args.one_process))
    finally:  # Ctrl-C: still say where the time went so far
        prof.disable()
        total = time.perf_counter() - t0
        report(stages, total, numbers, None if args.no_profile else prof, args.top,
               args.stats)
    assert numbers is not None, "run_demo returned"
    print(json.dumps({"demo_seconds": numbers["seconds"], "wall_seconds": round(total, 1),
                      "seed": args.seed, "parallel": numbers["parallel"],
                      "profiled": not args.no_profile,
                      "stage_seconds": numbers["stage_seconds"],
                      "branching_points": numbers["exploration"]["branching_points"],
                      "load_average": [round(v, 2) for v in os.getloadavg()]}))


def report(stages: list[tuple[float, str]], total: float, numbers: dict[str, Any] | None,
           prof: cProfile.Profile | None, top: int, stats: Path | None) -> None:
    ends = [t for t, _ in stages[1:]] + [total]
    for (start, text), end in zip(stages, ends, strict=True):
        print(f"{end - start:8.1f} s  {text}")
    done = "interrupted" if numbers is None else \
        f"{numbers['exploration']['branching_points']} BPs, h1-h5 " \
        f"{[round(m['symbol_accuracy'], 3) for m in numbers['horizons'].values()]}"
    print(f"{total:8.1f} s  total ({'' if prof else 'not '}profiled; {done})")
    if prof is not None:
        if stats is not None:
            prof.dump_stats(str(stats))
        for key in ("cumulative", "tottime"):
            pstats.Stats(prof).sort_stats(key).print_stats(top)
    print(f"# load average at the end {os.getloadavg()}")


if __name__ == "__main__":
    main()
