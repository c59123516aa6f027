"""The batched sensors: the single World's readings, rays and frames for the same pose, bit
for bit, and ray lengths worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.experiments.rigs import free_pose
from sim_backend.arena import load_arena
from sim_backend.batch import BatchWorld
from sim_backend.world import World
from tests.sim.helpers import arena, open_room


@pytest.mark.parametrize("name", ["e2", "e1", "efsm"])
def test_same_pose_same_readings_colour_range_and_frames(name: str) -> None:
    """32 random free poses: every ray, IR value, colour range value and camera pixel equal."""
    the_arena = load_arena(name)
    world = World(the_arena, seed=0)
    world.renderer.noise = None  # the batch's camera bank is its own; compare noise-free
    batch = BatchWorld(the_arena, 32)
    batch.sensors.renderer.noise = None
    rng = np.random.default_rng(5)
    poses = [free_pose(the_arena, world.model.body_radius_mm, rng, clearance=0.0)
             for _ in range(32)]
    for i, pose in enumerate(poses):
        batch.set_pose(i, *pose)
    hits = batch.hits()
    frames = batch.camera()
    ir, cr = batch.ir_noise_free(), batch.colour_range()
    for i, pose in enumerate(poses):
        world.set_pose(*pose)
        single = world._cast()
        np.testing.assert_array_equal(hits.depth[i], single.depth)
        np.testing.assert_array_equal(hits.item_index[i], single.item_index)
        np.testing.assert_array_equal(hits.wall_incidence[i], single.wall_incidence)
        np.testing.assert_array_equal(ir[i], world.ir_noise_free())
        np.testing.assert_array_equal(cr[i], world.colour_range())
        np.testing.assert_array_equal(frames[i], world.camera())


def test_noisy_readings_equal_a_world_of_the_same_seed() -> None:
    """Khepera II (IR noise σ from its preset): world i draws its noise as World(seed i)."""
    room = open_room(400.0)
    batch = BatchWorld(room, 3, seeds=[4, 5, 6])
    worlds = [World(room, seed=s) for s in (4, 5, 6)]
    assert batch.model.ir.noise_sigma > 0
    for i, w in enumerate(worlds):
        pose = (-150.0 + 20.0 * i, 10.0, 2.0 + i)
        w.set_pose(*pose)
        batch.set_pose(i, *pose)
    for _ in range(3):
        np.testing.assert_array_equal(batch.proximity(), [w.proximity() for w in worlds])


def test_front_ray_length_and_reading_by_hand() -> None:
    """chapter-rl (sensors at the centre, one ray each, linear table (10, 1023)–(50, 0)):
    facing a wall 30 units away the front sensors' rays are 30 long and read
    1023 · (50 − 30) / 40 = 511.5 → 512 (half to even); at 20, 767.25 → 767; the rear
    sensors see the far wall 470 away, beyond range: 0."""
    room = arena([(30.0, -500.0, 30.0, 500.0), (-500.0, -500.0, -500.0, 500.0)],
                 robot="chapter-rl")
    batch = BatchWorld(room, 2)
    batch.set_pose(0, 0.0, 0.0, 0.0)
    batch.set_pose(1, 10.0, 0.0, 0.0)
    hits = batch.hits(camera=False)
    front = [i for i, s in enumerate(batch.model.ir_sensors) if s.angle_deg == 0]
    assert hits.depth[0, 0, front] == pytest.approx([30.0, 30.0], abs=1e-12)
    assert hits.depth[0, 0, 6] == pytest.approx(500.0, abs=1e-12)
    readings = batch.proximity()
    assert readings[0, front].tolist() == [512, 512]
    assert readings[1, front].tolist() == [767, 767]
    assert readings[:, 6:].tolist() == [[0, 0], [0, 0]]


def test_colour_range_of_a_red_cylinder_by_hand() -> None:
    """A red cylinder of radius 20 centred 100 ahead: a colour ray at angle φ meets it at
    t = 100 cos φ − √(20² − 100² sin² φ) when 100 |sin φ| < 20; cs_k = 25/3 · Σ 1/t over the
    k-th group of 3 of the 24 rays spread over ±80°."""
    room = arena([(-500.0, -500.0, 500.0, -500.0), (500.0, -500.0, 500.0, 500.0)],
                 objects=[{"id": 0, "x": 100.0, "y": 0.0, "radius": 20.0, "height": 20.0,
                           "colour": "red"}],
                 robot="chapter-rl")
    batch = BatchWorld(room, 1)
    batch.set_pose(0, 0.0, 0.0, 0.0)
    phi = np.radians(np.linspace(80.0, -80.0, 24))
    inside = np.abs(100.0 * np.sin(phi)) < 20.0
    t = 100.0 * np.cos(phi) - np.sqrt(np.where(inside, 400.0 - (100.0 * np.sin(phi)) ** 2, 0))
    expected = 25.0 / 3.0 * np.where(inside, 1.0 / t, 0.0).reshape(8, 3).sum(1)
    assert inside.sum() == 4  # the rays at ±3.5° and ±10.4° (spacing 160/23°): groups 3, 4
    np.testing.assert_allclose(batch.colour_range()[0], expected, rtol=1e-12)
    assert math.isclose(batch.colour_range()[0, 3], batch.colour_range()[0, 4], rel_tol=1e-12)
