"""One digest per (arena, seed) of everything the simulator outputs over a drive, to hold a
change to the outputs of the code before it, bit for bit.

Each run: `World(arena, seed)` driven by random wheel speeds (new every 25 steps, from the
seed), `--steps` steps of 50 ms, every sensor read each step (IR before noise, proximity,
ambient, colour range, camera, pose, encoders, measured speed); the SHA-256 of all their bytes.
Run it on both trees and compare the lines, e.g. for the tree at commit C:

    git archive C | tar -x -C /tmp/ref && PYTHONPATH=/tmp/ref .venv/bin/python bench/sim_digest.py
    .venv/bin/python bench/sim_digest.py [--steps 3000]

The last line is one JSON object {"arena/seed": digest}.
"""

from __future__ import annotations

import argparse
import hashlib
import json

import _bench  # noqa: F401
import numpy as np

import sim_backend
from sim_backend.arena import load_arena
from sim_backend.world import World

RUNS = [("efsm", 0), ("efsm", 1), ("default", 0), ("chapter", 2), ("e1", 0), ("e2", 1)]


def digest(name: str, seed: int, steps: int) -> str:
    world = World(load_arena(name), seed=seed)
    rng = np.random.default_rng(seed + 100)
    top = float(world.model.max_speed)
    h = hashlib.sha256()
    for step in range(steps):
        if step % 25 == 0:
            left, right = (float(v) for v in rng.uniform(-0.3 * top, top, 2))
            world.set_wheel_speeds(left, right)
        world.step(0.05)
        for out in (world.ir_noise_free(), world.proximity(), world.ambient(),
                    world.colour_range(), world.camera(), np.array(world.pose),
                    np.array(world.encoders()), np.array(world.measured_speed())):
            h.update(out.tobytes())
    return h.hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    args = ap.parse_args()
    print(f"simulator from {sim_backend.__file__}")
    out = {}
    for name, seed in RUNS:
        out[f"{name}/{seed}"] = digest(name, seed, args.steps)
        print(f"{name:8s} seed {seed}: {out[f'{name}/{seed}']}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
