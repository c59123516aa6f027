"""Batched simulator benchmark: robot-steps per second at N worlds, against N single simulators.

One robot-step is one control step of the RL task in `e2` (chapter-rl, 50 ms): a random action's
wheel command, 5 ticks of physics, the 8 IR readings and the colour sectors cs — from the camera
frame (`with camera`: the 80×60 frame drawn, its red pixels counted per sector) or from the
24 colour range rays (`without camera`, the chapter's `cs_source="range"`). Per N, in one run:
  * batched sim: `BatchWorld` doing exactly that for N worlds at once;
  * batched env: `ArenaVectorEnv.step` (the same, plus observations, rewards, truncation);
  * N worlds: N single `World`s doing the same work one after the other in a loop;
  * N envs: `gymnasium.vector.SyncVectorEnv` over N single `ArenaEnv`s (the whole driver
    stack: firmware, protocol codec, asyncio), for N ≤ `--envs-max`.
Rates are robot-steps per CPU second of this process (`time.process_time`; the machine is
shared), the best of `--repeat` rounds in which the variants take turns. The load average is
printed before and after. The last line is one JSON object.

    nice -n 10 .venv/bin/python bench/batch_sim.py [--sizes 1,16,64,256] [--robot-steps 6000]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from typing import Any

import _bench
import gymnasium as gym
import numpy as np

import controller.rl  # noqa: F401  (registers the ids)
from controller.experiments.rigs import free_pose
from controller.experiments.rl_gym import ArenaEnv
from controller.experiments.rl_vector import ArenaVectorEnv
from controller.rl.actions import wheel_commands
from controller.rl.batch import colour_sectors_batch
from controller.rl.config import RLConfig
from controller.rl.sensing import ColourSectors, colour_sectors
from sim_backend.arena import load_arena
from sim_backend.batch import BatchWorld
from sim_backend.world import World

ARENA = "e2"
Run = Callable[[int], None]  # runs k control steps of all N robots


def setups(n: int, camera: bool, envs_max: int) -> dict[str, tuple[Run, Callable[[], None]]]:
    """Each variant's step runner (k steps of N robots) and its clean-up."""
    arena = load_arena(ARENA)
    cfg = RLConfig() if camera else RLConfig(cs_source="range")
    rng = np.random.default_rng(0)
    model = World(arena).model
    commands = np.array(wheel_commands(model, cfg.forward_mm, cfg.turn_rad), dtype=np.float64)
    sectors = ColourSectors(model.camera.width, model.camera.fov_deg, cfg.colour_arc_deg)
    cs_args = (sectors, cfg.red_min, cfg.red_ratio, cfg.cs_per_pixel)
    poses = [free_pose(arena, model.body_radius_mm, rng) for _ in range(n)]

    batch = BatchWorld(arena, n, camera=camera)
    for i, pose in enumerate(poses):
        batch.set_pose(i, *pose)

    def batched(k: int) -> None:
        for a in rng.integers(0, 3, (k, n)):
            batch.set_wheel_speeds(commands[a])
            batch.step_ticks(5)
            batch.proximity()
            if camera:
                colour_sectors_batch(batch.camera(), *cs_args)
            else:
                batch.colour_range()

    worlds = [World(arena, seed=i) for i in range(n)]
    for w, pose in zip(worlds, poses, strict=True):
        w.set_pose(*pose)

    def separate(k: int) -> None:
        for a in rng.integers(0, 3, (k, n)).tolist():
            for w, action in zip(worlds, a, strict=True):
                w.set_wheel_speeds(*commands[action])
                w.step(0.01, 5)
                w.proximity()
                if camera:
                    colour_sectors(w.camera(), *cs_args)
                else:
                    w.colour_range()

    venv = ArenaVectorEnv(n, arena=ARENA, config=cfg.model_dump())
    venv.reset(seed=0)

    def vector_env(k: int) -> None:
        for a in rng.integers(0, 3, (k, n)):
            venv.step(a)

    out: dict[str, tuple[Run, Callable[[], None]]] = {
        "batched sim": (batched, lambda: None), "batched env": (vector_env, venv.close),
        "N worlds": (separate, lambda: None)}
    if n <= envs_max:
        sync = gym.vector.SyncVectorEnv(
            [lambda: ArenaEnv(arena=ARENA, config=cfg.model_dump())] * n)
        sync.reset(seed=0)

        def single_envs(k: int) -> None:
            for a in rng.integers(0, 3, (k, n)):
                sync.step(a)

        out["N envs"] = (single_envs, sync.close)
    return out


def rate(run: Run, n: int, robot_steps: int) -> float:
    k = max(2, robot_steps // n)
    run(1)  # first calls: caches, kernels
    cpu = time.process_time()
    run(k)
    return k * n / (time.process_time() - cpu)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1,16,64,256")
    parser.add_argument("--robot-steps", type=int, default=6000,
                        help="robot-steps per timed run (split over the N worlds)")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--envs-max", type=int, default=64,
                        help="largest N for the SyncVectorEnv of single envs (slow)")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    load_before = os.getloadavg()
    print(_bench.machine())
    print(f"load average before: {load_before[0]:.2f} {load_before[1]:.2f} "
          f"{load_before[2]:.2f}")
    results: list[dict[str, Any]] = []
    for camera in (False, True):
        for n in sizes:
            variants = setups(n, camera, args.envs_max)
            best: dict[str, float] = {}
            for _ in range(args.repeat):
                for name, (run, _close) in variants.items():
                    best[name] = max(best.get(name, 0.0), rate(run, n, args.robot_steps))
            for _run, close in variants.values():
                close()
            row = {"camera": camera, "n": n, **{k: round(v) for k, v in best.items()}}
            results.append(row)
            print(row, flush=True)
    load_after = os.getloadavg()
    names = ["batched sim", "batched env", "N worlds", "N envs"]
    print("\nrobot-steps per CPU second (best of", args.repeat, "), e2, chapter-rl")
    print("| cs from | N | " + " | ".join(names) + " | batched env / N worlds |")
    print("|---|---|" + "---|" * (len(names) + 1))
    for row in results:
        cells = [f"{row[k]:,}" if k in row else "–" for k in names]
        ratio = row["batched env"] / row["N worlds"]
        print(f"| {'camera' if row['camera'] else 'colour rays'} | {row['n']} | "
              + " | ".join(cells) + f" | {ratio:.1f}× |")
    print(f"load average after: {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}")
    print(json.dumps({"machine": _bench.machine(), "load_before": load_before,
                      "load_after": load_after, "repeat": args.repeat,
                      "robot_steps": args.robot_steps, "results": results}))


if __name__ == "__main__":
    main()
