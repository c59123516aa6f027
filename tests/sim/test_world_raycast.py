"""The vectorised ray cast agrees with pymunk's own segment queries (the benchmark baseline,
and the caster for very large arenas)."""

from __future__ import annotations

import math

import numpy as np

from sim_backend.arena import load_arena, parse_arena
from sim_backend.raycast_pymunk import VECTOR_LIMIT
from sim_backend.world import World


def test_numpy_and_pymunk_casts_agree_across_poses() -> None:
    for name in ("default", "efsm", "e2"):
        world = World(load_arena(name), seed=0)
        rng = np.random.default_rng(1)
        xmin, ymin, xmax, ymax = world.arena.bounds()
        for _ in range(25):
            x, y = rng.uniform(xmin + 40, xmax - 40), rng.uniform(ymin + 40, ymax - 40)
            rays = world._all_rays.in_world(x, y, rng.uniform(-math.pi, math.pi))
            a, b = world.geometry.cast(*rays), world.pymunk_caster(*rays)
            assert np.allclose(a.t, b.t, rtol=1e-6, atol=1e-6)
            assert np.array_equal(a.hits_object, b.hits_object)
            obj = a.hits_object
            assert np.array_equal(a.object_index[obj], b.object_index[obj])
            wall = ~obj
            assert np.array_equal(a.wall_index[wall], b.wall_index[wall])
            cam = world._camera_part  # the camera also needs the wall behind an object
            assert np.allclose(a.wall_t[cam], b.wall_t[cam], rtol=1e-6, atol=1e-6)


def test_large_arenas_use_the_spatial_index_with_the_same_readings() -> None:
    small = World(load_arena("efsm"))
    assert small.caster == small.geometry.cast
    rng = np.random.default_rng(0)
    spots = rng.uniform(200, 1800, (VECTOR_LIMIT, 2))
    posts = [{"id": i, "x": float(x), "y": float(y), "radius": 15.0, "height": 60.0,
              "colour": "red"} for i, (x, y) in enumerate(spots)]
    big = World(parse_arena({"version": 1, "name": "big", "robot": "khepera2",
                             "walls": [{"x1": 0, "y1": 0, "x2": 2000, "y2": 0},
                                       {"x1": 2000, "y1": 0, "x2": 2000, "y2": 2000},
                                       {"x1": 2000, "y1": 2000, "x2": 0, "y2": 2000},
                                       {"x1": 0, "y1": 2000, "x2": 0, "y2": 0}],
                             "objects": posts, "start": {"x": 100, "y": 100}}))
    assert big.caster == big.pymunk_caster
    big.set_pose(spots[0][0] - 70.0, spots[0][1], 0.0)  # facing post 0, 20 mm from it
    via_index = (big.ir_noise_free(), big.colour_range())
    big.caster = big.geometry.cast
    big._hits = None
    assert np.allclose(via_index[0], big.ir_noise_free())
    assert np.allclose(via_index[1], big.colour_range())
    assert via_index[0].max() > 200 and via_index[1].sum() > 0.1  # it does see things
