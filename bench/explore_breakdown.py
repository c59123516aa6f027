"""Where a control step of `bench/explore.py`'s exploration spends its time, in µs per step.

Wraps the step's pieces (the simulated link, the firmware, the world, the camera features, the
behaviour, the loop) in wall-clock timers, runs one exploration and prints each piece's total
per control step. Nested pieces are indented under what calls them; each timer adds well under
a microsecond. Cheaper than cProfile's distortion of many small Python calls, coarser than it.

    .venv/bin/python bench/explore_breakdown.py [--bps 20] [--seed 0]
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import functools
import importlib.util
import os
import time
from pathlib import Path
from typing import Any

import _bench

from controller import features, loop, pixels
from controller.efsm.explore import agent
from drivers import sim
from sim_backend import firmware, world

# bench/explore.py by its path: `_bench` has taken this folder off sys.path
_SPEC = importlib.util.spec_from_file_location("explore", Path(__file__).with_name("explore.py"))
assert _SPEC is not None and _SPEC.loader is not None
explore = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(explore)

TOTALS: collections.defaultdict[str, float] = collections.defaultdict(float)

#: (owner, attribute, label): the label's indent says which piece it runs inside
PIECES: list[tuple[Any, str, str]] = [
    (loop.ControlLoop, "_one_step", "control step (sense, features, behaviour, act)"),
    (sim.SimRobot, "_call", "  simulated link: checks + firmware"),
    (firmware.Firmware, "respond", "    firmware command"),
    (world.World, "proximity", "      world: proximity rays and noise"),
    (sim.SimCamera, "grab", "  camera frame"),
    (features, "extract_features", "  camera features"),
    (pixels, "colour_sums", "    compiled pass"),
    (features, "normalise_proximity", "  proximity normalisation (when read)"),
    (features.Odometry, "update", "  odometry"),
    (agent.SegmentBehaviour, "step", "  behaviour and detector"),
    (sim.SimClock, "sleep_until", "wait for the next step (event loop)"),
    (firmware.Firmware, "advance", "  firmware ticks"),
    (world.World, "step", "    world: physics"),
]


def _timed(function: Any, label: str) -> Any:
    if asyncio.iscoroutinefunction(function):
        @functools.wraps(function)
        async def timed_async(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return await function(*args, **kwargs)
            finally:
                TOTALS[label] += time.perf_counter() - start
        return timed_async

    @functools.wraps(function)
    def timed(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            TOTALS[label] += time.perf_counter() - start
    return timed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bps", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"machine: {_bench.machine()}, load average {os.getloadavg()}")
    explore.bare_simulator(args.seed, 50)  # load the kernels first
    for owner, name, label in PIECES:
        setattr(owner, name, _timed(getattr(owner, name), label))
    steps, _, wall = explore.exploration(args.seed, args.bps)
    print(f"{steps} control steps, {1e6 * wall / steps:.0f} µs per step (wall clock)")
    for _, _, label in PIECES:
        print(f"{label:52s} {1e6 * TOTALS[label] / steps:7.1f} µs")


if __name__ == "__main__":
    main()
