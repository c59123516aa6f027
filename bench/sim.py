"""Simulator lock-step benchmark: control steps per second on one core.

One control step = `World.step(0.05)` (the 50 ms control period) then every sensor read:
proximity, ambient, encoders, measured speed, colour range and (unless said otherwise) the 80×60
camera. Printed, with the machine it ran on:
  * steps/s with the camera and without it, rays cast vectorised (numpy, all rays at once);
  * the baseline in the same run: the same world with one pymunk `segment_query_first` per ray
    (plus, for camera columns whose first hit is an object, one more for the wall behind it);
  * the cost as the arena grows: 10, 100 and 1,000 wall segments + objects, both casters;
  * the rays alone by arena size, both casters: where they cross sets `VECTOR_LIMIT`.
Rates are per CPU second of this process (`time.process_time`), the best of `--repeat` runs:
the machine is shared, and CPU time is what "on one core" means there; the JSON also carries
the wall-clock rates. The four headline runs take turns within each repeat, so that the
vectorised rates and the baseline they are compared with see the same machine load.
With `--reference`, the vectorised runs (and the camera-on baseline) are also timed on the
numpy reference path (`World.reference`: the code before the compiled kernels of
`sim_backend.kernels`), taking turns with the others: before and after in the same run.
The last line is one JSON object.

    .venv/bin/python bench/sim.py [--steps 2000] [--repeat 3] [--reference]
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import time
from collections.abc import Callable

import _bench
import numpy as np

from sim_backend.arena import Arena, load_arena, parse_arena
from sim_backend.raycast_pymunk import VECTOR_LIMIT
from sim_backend.world import World


def control_steps(world: World, steps: int, camera: bool) -> tuple[float, float]:
    """Lock-step control steps per CPU second and per wall-clock second: a wandering drive,
    every sensor read each step."""
    start, cpu = time.perf_counter(), time.process_time()
    _bench.wander(world, steps, camera)
    return steps / (time.process_time() - cpu), steps / (time.perf_counter() - start)


def best(make: Callable[[], World], steps: int, camera: bool, repeat: int,
         baseline: bool = False) -> float:
    """Best steps per CPU second over `repeat` runs (and remember the best wall-clock rate)."""
    rates = []
    for _ in range(repeat):
        world = make()
        world.caster = world.pymunk_caster if baseline else world.geometry.cast
        rates.append(control_steps(world, steps, camera))
    WALL_CLOCK.append(max(r[1] for r in rates))
    return max(r[0] for r in rates)


WALL_CLOCK: list[float] = []  # best wall-clock rate of each `best` call, in call order


def headline(make: Callable[[], World], steps: int, repeat: int, reference: bool = False
             ) -> dict[str, tuple[float, float]]:
    """Best (CPU, wall-clock) steps/s of camera on/off, vectorised/baseline, taking turns;
    with `reference`, also the vectorised runs on the numpy reference path (`World.reference`:
    the code before the compiled kernels)."""
    runs = {"cam": (steps, True, False, False), "no_cam": (steps, False, False, False),
            "base_cam": (steps // 4, True, True, False),
            "base_no_cam": (steps // 4, False, True, False)}
    if reference:
        runs |= {"ref_cam": (steps, True, False, True), "ref_no_cam": (steps, False, False, True),
                 "ref_base_cam": (steps // 4, True, True, True)}
    out = dict.fromkeys(runs, (0.0, 0.0))
    for _ in range(repeat):
        for name, (n, camera, baseline, ref) in runs.items():
            world = make()
            world.reference = ref
            world.caster = world.pymunk_caster if baseline else world.geometry.cast
            cpu, wall = control_steps(world, n, camera)
            out[name] = (max(out[name][0], cpu), max(out[name][1], wall))
    return out


def rays_only(world: World, calls: int = 2000) -> tuple[float, float]:
    """CPU microseconds to cast one step's rays from the robot's pose, each as the World does
    it: the numpy batch in the body frame (`FanCaster`), or the rays put in the world frame
    and one pymunk query per ray."""
    pose = world.pose

    def pymunk_cast() -> object:
        return world.pymunk_caster(*world._all_rays.in_world(*pose))

    out = []
    for cast, n in ((lambda: world._fan_cast(*pose), calls), (pymunk_cast, calls // 10)):
        cpu = time.process_time()
        for _ in range(n):
            cast()
        out.append((time.process_time() - cpu) / n * 1e6)
    return out[0], out[1]


def cluttered(n_items: int, seed: int = 0) -> Arena:
    """A 4 m room whose 4 walls plus random short walls and cylinders make n_items in all."""
    rng = np.random.default_rng(seed)
    size = 4000.0
    walls = [(0, 0, size, 0), (size, 0, size, size), (size, size, 0, size), (0, size, 0, 0)]
    extra = n_items - 4
    n_segments, n_objects = extra // 2, extra - extra // 2
    for _ in range(n_segments):
        x, y = rng.uniform(300, size - 300, 2)
        a = rng.uniform(0, math.pi)
        walls.append((x, y, x + 80 * math.cos(a), y + 80 * math.sin(a)))
    objects = []
    for i in range(n_objects):
        x, y = rng.uniform(300, size - 300, 2)
        objects.append({"id": i, "x": x, "y": y, "radius": 15.0, "height": 60.0,
                        "colour": ["red", "green", "blue", "grey"][i % 4]})
    return parse_arena({
        "version": 1, "name": f"clutter{n_items}", "robot": "khepera2",
        "walls": [{"x1": a, "y1": b, "x2": c, "y2": d} for a, b, c, d in walls],
        "objects": objects, "start": {"x": 150.0, "y": 150.0, "theta_deg": 45.0},
    })




def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--arena", default="efsm")
    parser.add_argument("--reference", action="store_true",
                        help="also time the numpy reference path (before the compiled kernels)")
    args = parser.parse_args()
    print(f"machine: {_bench.machine()}")
    arena = load_arena(args.arena)

    make = functools.partial(World, arena, seed=0)

    print(f"arena {arena.name!r}: {len(arena.walls)} walls, {len(arena.objects)} objects; "
          f"physics dt {make().physics_dt * 1000:.1f} ms; {args.steps} steps of 50 ms")
    print("steps per CPU second of this process:")
    make().camera()  # compile (or load) the kernels before anything is timed
    rates = headline(make, args.steps, args.repeat, args.reference)
    cam, no_cam, base_cam, base_no_cam = (rates[k][0] for k in ("cam", "no_cam", "base_cam",
                                                                 "base_no_cam"))
    wall_cam, wall_no_cam, wall_base = (rates[k][1] for k in ("cam", "no_cam", "base_cam"))
    print(f"  vectorised, camera on : {cam:8.0f} steps/s ({cam * 0.05:6.0f}x real time)")
    print(f"  vectorised, camera off: {no_cam:8.0f} steps/s")
    print(f"  baseline,   camera on : {base_cam:8.0f} steps/s (one segment_query_first per ray)")
    print(f"  baseline,   camera off: {base_no_cam:8.0f} steps/s")
    print(f"  speed-up with camera  : {cam / base_cam:8.1f}x")
    print(f"  (wall clock: {wall_cam:.0f} / {wall_no_cam:.0f} / {wall_base:.0f} steps/s)")
    before: dict[str, float] = {}
    if args.reference:
        before = {k: round(rates[f"ref_{k}"][0], 1) for k in ("cam", "no_cam", "base_cam")}
        print(f"  numpy reference path (before the kernels): camera on {before['cam']:.0f}, "
              f"off {before['no_cam']:.0f}, baseline {before['base_cam']:.0f} steps/s, "
              f"speed-up {before['cam'] / before['base_cam']:.1f}x")
    rays_vec, rays_pm = rays_only(make())
    print(f"  rays only, all {len(make()._all_rays)} rays of a step: vectorised {rays_vec:.0f} us, "
          f"pymunk {rays_pm:.0f} us ({rays_pm / rays_vec:.1f}x)")
    scaling: dict[str, dict[str, float]] = {}
    print("cost as the arena grows (camera on), microseconds per control step:")
    for n in (10, 100, 1000):
        clutter = cluttered(n)
        steps = max(50, args.steps // (4 if n < 1000 else 20))
        build = functools.partial(World, clutter, seed=0)
        v = best(build, steps, True, args.repeat)
        b = best(build, steps, True, args.repeat, baseline=True)
        scaling[str(n)] = {"vectorised_us": 1e6 / v, "baseline_us": 1e6 / b}
        print(f"  {n:5d} segments+objects: vectorised {1e6 / v:8.0f} us, "
              f"baseline {1e6 / b:8.0f} us")
    crossover: dict[str, dict[str, float]] = {}
    print("rays only by arena size (the World switches to pymunk above "
          f"{VECTOR_LIMIT} items), microseconds per step's cast:")
    for n in (100, 300, 500, 700, 1000):
        vec, pm = rays_only(World(cluttered(n), seed=0), calls=200)
        crossover[str(n)] = {"vectorised_us": round(vec, 1), "pymunk_us": round(pm, 1)}
        print(f"  {n:5d} segments+objects: vectorised {vec:8.0f} us, pymunk {pm:8.0f} us")
    print(json.dumps({
        "arena": arena.name, "steps": args.steps,
        "steps_per_s_camera": round(cam, 1), "steps_per_s_no_camera": round(no_cam, 1),
        "baseline_steps_per_s": round(base_cam, 1),
        "baseline_steps_per_s_no_camera": round(base_no_cam, 1),
        "speedup_camera": round(cam / base_cam, 2),
        "rays_only_us": {"vectorised": round(rays_vec, 1), "pymunk": round(rays_pm, 1)},
        "wall_clock_steps_per_s_camera": round(wall_cam, 1),
        "wall_clock_steps_per_s_no_camera": round(wall_no_cam, 1),
        "wall_clock_baseline_steps_per_s": round(wall_base, 1),
        "scaling_us_per_step": {k: {kk: round(vv, 1) for kk, vv in d.items()}
                                for k, d in scaling.items()},
        "rays_only_us_by_items": crossover,
        "reference_steps_per_s": before,
        "machine": _bench.machine(),
    }))


if __name__ == "__main__":
    main()
