"""The compiled kernels (`sim_backend.kernels`) give the numpy reference implementations'
numbers bit for bit: two worlds of the same seed, one on each path, driven alike for
thousands of steps, read the same proximity, ambient, colour range, camera frames, encoders
and poses at every step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_backend.arena import load_arena
from sim_backend.world import World

STEPS = 1500


def _drive(world: World, rng: np.random.Generator, step: int, speeds: list[float]) -> None:
    """New random wheel speeds (either sign, up to the maximum) every 25 steps."""
    if step % 25 == 0:
        top = float(world.model.max_speed)
        speeds[:] = [float(v) for v in rng.uniform(-0.3 * top, top, 2)]
    world.set_wheel_speeds(*speeds)


def _readings(world: World) -> list[np.ndarray]:
    return [world.ir_noise_free(), world.proximity(), world.ambient(), world.colour_range(),
            world.camera(), np.array(world.pose), np.array(world.encoders()),
            np.array(world.measured_speed())]


@pytest.mark.parametrize(("name", "seed"), [("efsm", 0), ("efsm", 3), ("default", 1),
                                            ("e1", 2), ("e2", 0)])
def test_kernels_read_what_the_reference_reads_step_for_step(name: str, seed: int) -> None:
    worlds = [World(load_arena(name), seed=seed) for _ in range(2)]
    worlds[1].reference = True
    rngs = [np.random.default_rng(seed + 100) for _ in worlds]
    speeds: list[list[float]] = [[0.0, 0.0], [0.0, 0.0]]
    seen_object = near_wall = red = 0
    for step in range(STEPS):
        out = []
        for world, rng, sp in zip(worlds, rngs, speeds, strict=True):
            _drive(world, rng, step, sp)
            world.step(0.05)
            out.append(_readings(world))
        fast, ref = out
        for i, (a, b) in enumerate(zip(fast, ref, strict=True)):
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), \
                f"step {step}: reading {i} differs"
        # (no further reads: they would draw noise from one world's generator only)
        seen_object += bool(worlds[0]._cast().hits_object[worlds[0]._camera_part].any())
        near_wall += bool(fast[1].max() > 200)
        red += bool(fast[3].any())
    # the comparison covered objects in view, walls close by, red in the colour range
    assert seen_object > STEPS // 20 and near_wall > STEPS // 50
    assert red > 0 or name in ("e1", "e2")


def test_world_frame_cast_kernel_equals_reference() -> None:
    """Arbitrary rays (not the robot's fan), from inside and outside objects and the room."""
    geometry = World(load_arena("default"), seed=0).geometry
    rng = np.random.default_rng(4)
    n = 400
    angle = rng.uniform(-math.pi, math.pi, n)
    rays = (rng.uniform(-200, 2200, n), rng.uniform(-200, 2200, n), np.cos(angle),
            np.sin(angle))
    fast = geometry.cast(*rays)
    geometry.reference = True
    ref = geometry.cast(*rays)
    for a, b in zip(fast, ref, strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes()
    assert np.isinf(fast.wall_t).any() and fast.hits_object.any()  # misses and objects too
