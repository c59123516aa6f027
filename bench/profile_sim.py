"""Where a lock-step control step's time goes: `bench/sim.py`'s loop under cProfile.

    .venv/bin/python bench/profile_sim.py [--steps 3000] [--arena efsm] [--top 25]

Prints the functions with the most own time, then the most cumulative time; the load average
first (on a shared machine the seconds scale with it).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats

import _bench

from sim_backend.arena import load_arena
from sim_backend.world import World


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--arena", default="efsm")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--no-camera", action="store_true")
    args = ap.parse_args()
    print(f"# machine: {_bench.machine()}, load average {os.getloadavg()}")
    world = World(load_arena(args.arena), seed=0)
    _bench.wander(world, 50, not args.no_camera)  # warm-up: caches, compiled kernels
    prof = cProfile.Profile()
    prof.enable()
    _bench.wander(world, args.steps, not args.no_camera)
    prof.disable()
    stats = pstats.Stats(prof)
    for key in ("tottime", "cumulative"):
        print(f"\n# by {key}, microseconds per control step = seconds × {1e6 / args.steps:.0f}")
        stats.sort_stats(key).print_stats(args.top)


if __name__ == "__main__":
    main()
