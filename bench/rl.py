"""Seconds for the chapter's 5,500 exploration steps (simulator included) and Gaussians allocated.

    .venv/bin/python bench/rl.py [--steps 5500] [--arena e2] [--seed 0]

Goal (issue 5): at most 20 s on this machine. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import sys
import time
from pathlib import Path

# bench/serial.py would shadow pyserial when this file runs as a script
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from controller.cli.rl import sim_session  # noqa: E402
from controller.rl.train import train  # noqa: E402
from sim_backend.arena import load_arena  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5500)
    parser.add_argument("--arena", default="e2")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    robot, camera, _ = sim_session(load_arena(args.arena), args.seed, random_start=False)

    async def run() -> tuple[float, int, int]:
        async with robot, camera:
            t0 = time.perf_counter()
            result = await train(robot, camera, args.steps, np.random.default_rng(args.seed))
            return time.perf_counter() - t0, result.policy.net_c.size, result.policy.net_a.size

    seconds, g_c, g_a = asyncio.run(run())
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"Python {platform.python_version()}")
    print(f"{args.steps} exploration steps in {args.arena}: {seconds:.2f} s "
          f"({args.steps / seconds:.0f} steps/s), Gaussians: C {g_c}, A {g_a}")
    print(json.dumps({"steps": args.steps, "arena": args.arena, "seconds": round(seconds, 3),
                      "gaussians_c": g_c, "gaussians_a": g_a}))


if __name__ == "__main__":
    main()
