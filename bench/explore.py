"""Exploration through the whole controller against the bare simulator, in the same run.

`control_steps_per_s`: random-decision exploration of the efsm arena in process, as
`khepera efsm explore --arena efsm` drives it (`BranchingAgent` on `SimRobot` + `SimCamera`:
the firmware's ASCII protocol, the control loop on asyncio, camera features, the segment
behaviours and the branching-point detector), without on-line training; control steps per
CPU second of this process. `sim_steps_per_s`: `bench/sim.py`'s lock-step loop (every sensor
and the camera read each step) on the same arena and seed. Their ratio says what the
controller costs: 0.5 means it takes as long per step as the simulator. Both are the best of
`--repeat` runs, taking turns; CPU time, as the machine is shared (the JSON also carries the
wall-clock rates). With `--profile N` the N functions with the most own time, then the most
cumulative time, in one exploration under cProfile are printed first. With `--reference`,
one more exploration runs on the numpy reference paths (`World.reference`,
`features.extract_features_reference`: the code before the compiled kernels), which must
take the same number of steps.

    .venv/bin/python bench/explore.py [--bps 40] [--repeat 3] [--seed 0] [--profile 25]
        [--reference]

The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import json
import os
import pstats
import time
from unittest import mock

import _bench
import numpy as np

from controller import features, loop
from controller.efsm.explore.run import dataset_meta, explore, random_decider
from controller.experiments.efsm import sim_truth
from sim_backend.arena import load_arena
from sim_backend.world import World

ARENA = "efsm"


class _Count:
    """Counts the control loop's steps (a `StepObserver`)."""

    def __init__(self) -> None:
        self.steps = 0

    def on_step(self, record: object) -> None:
        self.steps += 1

    def on_end(self, summary: object) -> None:
        return None


async def _explore(seed: int, bps: int, reference: bool) -> int:
    truth = sim_truth(ARENA, seed)
    agent, count = truth.agent, _Count()
    agent.observers.append(count)
    agent.robot.world.reference = reference  # type: ignore[attr-defined]  # a SimRobot
    async with agent:
        await explore(agent, bps, random_decider(np.random.default_rng(seed)),
                      dataset_meta(agent, f"sim:{ARENA}", seed))
    return count.steps


def exploration(seed: int, bps: int, reference: bool = False) -> tuple[int, float, float]:
    """(control steps, CPU s, wall s) of `bps` branching points of random exploration; with
    `reference`, on the numpy reference paths of the simulator and of the camera features."""
    start, cpu = time.perf_counter(), time.process_time()
    # The loop binds the name at import, so that is where the paths are switched.
    extract = features.extract_features_reference if reference else features.extract_features
    with mock.patch.object(loop, "extract_features", extract):
        steps = asyncio.run(_explore(seed, bps, reference))
    return steps, time.process_time() - cpu, time.perf_counter() - start


def bare_simulator(seed: int, steps: int) -> tuple[float, float]:
    """`bench/sim.py`'s control steps per CPU second and per wall-clock second."""
    world = World(load_arena(ARENA), seed=seed)
    start, cpu = time.perf_counter(), time.process_time()
    _bench.wander(world, steps)
    return steps / (time.process_time() - cpu), steps / (time.perf_counter() - start)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bps", type=int, default=40, help="branching points per exploration")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sim-steps", type=int, default=3000)
    ap.add_argument("--profile", type=int, default=0, metavar="N")
    ap.add_argument("--reference", action="store_true",
                    help="also one exploration on the numpy reference paths (before the kernels)")
    args = ap.parse_args()
    print(f"machine: {_bench.machine()}, load average {os.getloadavg()}")
    bare_simulator(args.seed, 50)  # compile (or load) the simulator's kernels first
    if args.profile:
        prof = cProfile.Profile()
        prof.enable()
        exploration(args.seed, args.bps)
        prof.disable()
        for key in ("tottime", "cumulative"):
            pstats.Stats(prof).sort_stats(key).print_stats(args.profile)
    control = wall_control = sim = wall_sim = 0.0
    steps = 0
    for _ in range(args.repeat):
        steps, cpu, wall = exploration(args.seed, args.bps)
        control, wall_control = max(control, steps / cpu), max(wall_control, steps / wall)
        cpu_rate, wall_rate = bare_simulator(args.seed, args.sim_steps)
        sim, wall_sim = max(sim, cpu_rate), max(wall_sim, wall_rate)
    print(f"exploration, {args.bps} BPs ({steps} control steps): {control:8.0f} steps/s")
    print(f"bare simulator, every sensor + camera:  {sim:8.0f} steps/s")
    print(f"ratio: {control / sim:.2f} (wall clock {wall_control:.0f} / {wall_sim:.0f})")
    before: dict[str, float] = {}
    if args.reference:
        ref_steps, cpu, _ = exploration(args.seed, args.bps, reference=True)
        before = {"control_steps_per_s": round(ref_steps / cpu, 1)}
        print(f"numpy reference paths (before the kernels): {ref_steps / cpu:8.0f} steps/s"
              f"{'' if ref_steps == steps else f' ({ref_steps} steps: NOT the same run)'}")
    print(json.dumps({
        "arena": ARENA, "seed": args.seed, "branching_points": args.bps,
        "control_steps": steps, "control_steps_per_s": round(control, 1),
        "sim_steps_per_s": round(sim, 1), "ratio": round(control / sim, 3),
        "wall_clock_control_steps_per_s": round(wall_control, 1),
        "wall_clock_sim_steps_per_s": round(wall_sim, 1),
        "reference": before, "load_average": os.getloadavg(), "machine": _bench.machine(),
    }))


if __name__ == "__main__":
    main()
