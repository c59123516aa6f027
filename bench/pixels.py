"""The compiled camera passes (`controller/pixels.py`) per call: `colour_sums` (red, green, blue
by dominance, the controller's default) on the simulator camera's 80×60 frame and on a random
1920×1080 one, `hue_sums` (the ten-colour palette) on the same two (the camera frame mostly grey,
which the pass skips; the random one coloured everywhere, its worst case), and `extract_features`
around the first (planning, the result's blobs).

    .venv/bin/python bench/pixels.py [--calls 20000]

Best of 5 repeats, µs per call and ns per pixel; the last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import timeit
from collections.abc import Callable

import _bench
import numpy as np

from controller import features
from controller.pixels import colour_sums, hue_sums
from sim_backend.arena import load_arena
from sim_backend.world import World


def per_call_us(fn: Callable[[], object], calls: int) -> float:
    fn()  # compiled (or loaded from numba's cache) before the clock starts
    return min(timeit.repeat(fn, number=calls, repeat=5)) / calls * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=20000)
    args = ap.parse_args()
    world = World(load_arena("efsm"), seed=0)
    frame = np.asarray(world.camera(), dtype=np.uint8)
    big = np.random.default_rng(0).integers(0, 256, (1080, 1920, 3), dtype=np.uint8)
    dominance = features.FeatureConfig()
    plan, hue_plan = features._plan(dominance), features._plan(features.PALETTE_CONFIG)
    assert plan is not None and hue_plan is not None
    level, margin = plan[3]
    hue_level, hue_margin, hue, half_width = hue_plan[3]
    out = np.empty((3, 3), dtype=np.int64)
    hue_out = np.empty((len(hue), 3), dtype=np.int64)
    cases: list[tuple[str, Callable[[], object], int, int]] = [
        ("colour_sums 80x60", lambda: colour_sums(frame, level, margin, out),
         frame.shape[0] * frame.shape[1], args.calls),
        ("colour_sums 1920x1080", lambda: colour_sums(big, level, margin, out),
         big.shape[0] * big.shape[1], max(1, args.calls // 2000)),
        ("hue_sums 80x60 palette", lambda: hue_sums(frame, hue_level, hue_margin, hue, half_width,
                                                   hue_out),
         frame.shape[0] * frame.shape[1], args.calls),
        ("hue_sums 1920x1080 palette", lambda: hue_sums(big, hue_level, hue_margin, hue,
                                                       half_width, hue_out),
         big.shape[0] * big.shape[1], max(1, args.calls // 4000)),
        ("extract_features 80x60", lambda: features.extract_features(frame, dominance),
         frame.shape[0] * frame.shape[1], args.calls),
    ]
    result: dict[str, object] = {"machine": _bench.machine()}
    print(result["machine"])
    for name, fn, pixels, calls in cases:
        us = per_call_us(fn, calls)
        result[name] = round(us, 3)
        print(f"{name:26s} {us:10.2f} µs  {us * 1e3 / pixels:6.2f} ns/pixel")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
