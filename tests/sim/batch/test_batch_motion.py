"""The batched physics: free motion as the single World's, contacts without penetration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_backend.arena import load_arena
from sim_backend.batch import BatchWorld
from sim_backend.world import World
from tests.sim.helpers import arena, open_room


def test_free_motion_poses_equal_the_single_world_with_wheel_noise() -> None:
    """Khepera II (±5 % wheel noise per physics step), world i seeded as World(seed i): the
    same noise draws and the same integration, so the same poses after 60 random commands."""
    room = open_room(6000.0)
    batch = BatchWorld(room, 3, seeds=[7, 8, 9])
    worlds = [World(room, seed=s) for s in (7, 8, 9)]
    rng = np.random.default_rng(0)
    for _ in range(60):
        speeds = rng.integers(-40, 41, size=(3, 2))
        batch.set_wheel_speeds(speeds)
        batch.step_ticks(5)
        for w, (left, right) in zip(worlds, speeds.tolist(), strict=True):
            w.set_wheel_speeds(left, right)
            w.step(0.01, 5)
    assert not batch.touching.any() and batch.collisions.sum() == 0
    expected = np.array([w.pose for w in worlds])
    assert expected[:, :2].std() > 10.0  # they went somewhere
    np.testing.assert_allclose(batch.poses, expected, rtol=0, atol=1e-9)


def test_one_forward_step_by_hand() -> None:
    """chapter-rl: 5 units = 5 · 0.2 mm / 10 ms = 100 mm/s. A 50 ms step is 5 ticks of 9
    physics steps; the body starts at rest and the motors act one physics step late, so the
    first step moves 44/45 · 5 mm, the next a full 5 mm."""
    room = open_room(2000.0, robot="chapter-rl")
    batch = BatchWorld(room, 2)
    batch.set_pose(0, 0.0, 0.0, 0.0)
    batch.set_pose(1, 0.0, 0.0, math.pi / 2)
    batch.set_wheel_speeds([[5, 5], [5, 5]])
    batch.step_ticks(5)
    assert batch.poses[0] == pytest.approx([5.0 * 44 / 45, 0.0, 0.0], abs=1e-12)
    assert batch.poses[1] == pytest.approx([0.0, 5.0 * 44 / 45, math.pi / 2], abs=1e-12)
    batch.step_ticks(5)
    assert batch.poses[0][0] == pytest.approx(5.0 * 89 / 45, abs=1e-12)


def test_turn_in_place_by_hand() -> None:
    """(−5, 5) on a 20 mm wheel base: (100 + 100) / 20 = 10 rad/s; 44 of 45 physics steps of
    1/900 s turn, the centre stays."""
    batch = BatchWorld(open_room(2000.0, robot="chapter-rl"), 1)
    batch.set_pose(0, 0.0, 0.0, 0.0)
    batch.set_wheel_speeds([[-5, 5]])
    batch.step_ticks(5)
    assert batch.poses[0] == pytest.approx([0.0, 0.0, 10.0 * 44 / 900], abs=1e-12)


def test_driving_into_a_wall_stops_at_contact_and_counts_one_collision() -> None:
    """Full speed (127 units = 2.54 m/s) at a wall 100 mm ahead: the centre stops exactly one
    radius (10) from it and stays, one onset, touching from then on."""
    room = arena([(100.0, -500.0, 100.0, 500.0), (-500.0, -500.0, -500.0, 500.0)],
                 robot="chapter-rl")
    batch = BatchWorld(room, 1)
    batch.set_pose(0, 0.0, 0.0, 0.0)
    batch.set_wheel_speeds([[127, 127]])
    xs = []
    for _ in range(20):
        batch.step_ticks(1)
        xs.append(batch.poses[0][0])
    assert max(xs) <= 90.0 + 1e-9
    assert xs[-1] == pytest.approx(90.0, abs=1e-9)
    assert batch.touching[0] and batch.collisions[0] == 1


def test_driving_at_a_wall_slides_along_it() -> None:
    """At 45° into a wall (no friction): the motion into the wall is cancelled, the motion along
    it (v · sin 45°) remains, and the heading is unchanged."""
    room = arena([(100.0, -5000.0, 100.0, 5000.0)], robot="chapter-rl")
    batch = BatchWorld(room, 1)
    batch.set_pose(0, 85.0, 0.0, math.pi / 4)
    batch.set_wheel_speeds([[50, 50]])
    batch.step_ticks(10)  # reaches the wall within a few ticks
    before = batch.poses[0]
    batch.step_ticks(10)  # 0.1 s at 1 m/s
    after = batch.poses[0]
    assert after[0] == pytest.approx(90.0, abs=1e-9) and before[0] == pytest.approx(90.0)
    assert after[1] - before[1] == pytest.approx(1000.0 * 0.1 * math.sin(math.pi / 4), rel=1e-9)
    assert after[2] == pytest.approx(math.pi / 4, abs=1e-12)


def test_objects_and_corners_are_never_entered() -> None:
    """Random full-speed driving in e2 (walls, corners, cylinders) for 64 robots: every robot
    centre stays at least one radius from every wall and object surface after every tick."""
    e2 = load_arena("e2")
    batch = BatchWorld(e2, 64)
    rng = np.random.default_rng(1)
    radius = batch.model.body_radius_mm
    a = batch.sensors.geometry.seg_a
    e = batch.sensors.geometry.seg_e
    circles = batch.sensors.geometry.circ_c
    circle_r = batch.sensors.geometry.circ_r
    for _ in range(100):
        batch.set_wheel_speeds(rng.integers(-127, 128, size=(64, 2)))
        batch.step_ticks(1)
        p = batch.poses[:, None, :2]
        t = np.clip(((p - a) * e).sum(-1) / (e * e).sum(-1), 0.0, 1.0)
        wall_d = np.linalg.norm(p - a - t[..., None] * e, axis=-1)
        obj_d = np.linalg.norm(p - circles, axis=-1) - circle_r
        assert wall_d.min() >= radius - 1e-9 and obj_d.min() >= radius - 1e-9
    assert batch.collisions.sum() > 20  # the test drove into things


def test_inactive_worlds_neither_move_nor_draw_noise() -> None:
    batch = BatchWorld(open_room(6000.0), 2, seeds=[1, 1])
    batch.set_wheel_speeds([[30, 30], [30, 30]])
    batch.step_ticks(5, active=np.array([True, False]))
    assert batch.poses[1] == pytest.approx([0.0, 0.0, 0.0])
    assert batch.rngs[1].random() == np.random.default_rng(1).random()
