"""Wheels, encoders and contacts."""

from __future__ import annotations

import math

import pytest

from sim_backend.arena import load_arena
from sim_backend.world import World
from tests.sim.helpers import arena, open_room


def test_ninety_degree_turn_in_place_matches_wheel_base_pulses() -> None:
    """Khepera II: a 90° turn moves each wheel π/2 · 26.5 mm / 0.08 mm ≈ 520 pulses."""
    world = World(open_room(), seed=3)
    target = world.model.turn_pulses(math.pi / 2)
    assert target == pytest.approx(520.3, abs=0.1)
    world.set_wheel_speeds(-10, 10)
    while world.encoders()[1] < target:
        world.step(0.01)
    left, right = world.encoders()
    heading = math.degrees(world.pose[2])
    pulses = (right - left) / 2
    # the heading the encoders imply equals the heading the body reached (no slip in free space)
    assert heading == pytest.approx(pulses / target * 90.0, abs=0.5)
    assert heading == pytest.approx(90.0, abs=3.0)
    x, y, _ = world.pose
    assert math.hypot(x, y) < 1.0  # in place


def test_straight_line_encoders_and_measured_speed() -> None:
    """D,50,50 for 1 s: 50 pulses per 10 ms → 5000 pulses, 400 mm, within the ±5 % noise."""
    world = World(open_room(), seed=4)
    world.set_wheel_speeds(50, 50)
    world.step(1.0)
    left, right = world.encoders()
    assert left == pytest.approx(5000, rel=0.02) and right == pytest.approx(5000, rel=0.02)
    assert world.pose[0] == pytest.approx((left + right) / 2 * 0.08, rel=0.01)
    sl, sr = world.measured_speed()
    assert 45 <= sl <= 55 and 45 <= sr <= 55
    assert world.time == pytest.approx(1.0)


def test_wheel_speed_noise_is_uniform_five_percent() -> None:
    """Per physics step the speed factor is uniform in [0.95, 1.05]: one 10 ms step at 100
    units moves a wheel 95..105 pulses, spread like a uniform (std 0.05/√3 · 100 ≈ 2.9)."""
    world = World(open_room(6000.0), seed=5)
    world.set_pose(-2500.0, 0.0, 0.0)
    world.set_wheel_speeds(100, 100)
    world.step(0.01)  # the first step only accelerates the body
    deltas = []
    for _ in range(500):
        before = world._encoder
        world.step(0.01)
        deltas += [world._encoder[0] - before[0], world._encoder[1] - before[1]]
    mean = sum(deltas) / len(deltas)
    std = (sum((d - mean) ** 2 for d in deltas) / len(deltas)) ** 0.5
    assert mean == pytest.approx(100, abs=0.3)
    assert std == pytest.approx(5 / 3**0.5, rel=0.15)
    assert min(deltas) > 94.5 and max(deltas) < 105.5


def test_speed_is_clipped_and_encoders_wrap_like_int32() -> None:
    world = World(open_room(), seed=0)
    world.set_wheel_speeds(500, -500)
    assert world._target == (127.0, -127.0)
    world.set_encoders(2**31 - 5, -(2**31) + 5)
    world.set_wheel_speeds(10, -10)
    world.step(0.02)
    left, right = world.encoders()
    assert left < 0 < right  # wrapped around
    with pytest.raises(ValueError, match="dt"):
        world.step(-0.01)


@pytest.mark.parametrize("speed", [50, 127])
def test_driving_into_a_wall_stops_at_it(speed: int) -> None:
    """At up to 127 units (≈1 m/s) the robot never passes a wall, penetrates it by less than
    one physics step of travel (10 mm), one collision is counted, and the wheels stall."""
    room = open_room(1000.0)
    world = World(room, seed=1)
    assert world.physics_dt == pytest.approx(0.01)
    world.set_pose(300.0, 0.0, 0.0)
    world.set_wheel_speeds(speed, speed)
    limit = 500.0 - world.model.body_radius_mm
    deepest = 0.0
    for _ in range(200):
        world.step(0.01)
        deepest = max(deepest, world.pose[0])
    assert deepest - limit < 10.0
    assert world.pose[0] == pytest.approx(limit, abs=2.0)  # pushed back out
    assert world.in_contact and world.collisions == 1
    before = world.encoders()
    world.step(0.5)
    after = world.encoders()
    rolled = (after[0] - before[0] + after[1] - before[1]) / 2
    assert abs(rolled) < 0.02 * speed * 50  # stalled: < 2 % of the free 0.5 s travel
    world.set_wheel_speeds(-speed, -speed)
    world.step(0.3)
    assert not world.in_contact and world.collisions == 1


def test_oblique_wall_contact_slides_not_tunnels() -> None:
    world = World(open_room(1000.0), seed=2)
    world.set_pose(0.0, 0.0, math.radians(30))
    world.set_wheel_speeds(127, 127)
    for _ in range(300):
        world.step(0.01)
        x, y, _ = world.pose
        assert abs(x) < 500 - 30 and abs(y) < 500 - 30


def test_chapter_rl_small_robot_does_not_tunnel() -> None:
    """chapter-rl: radius 10 units at up to 127·0.2·100 units/s; finer physics steps keep the
    travel per step within 30 % of the radius."""
    world = World(load_arena("e1"), seed=0)
    assert world.physics_dt * world.model.speed_to_mm_s(127) <= 0.3 * 10 + 1e-9
    world.set_pose(150.0, 200.0, math.pi / 2)
    world.set_wheel_speeds(127, 127)
    world.step(0.5)
    assert world.pose[1] < 250 - 10 + 3
    assert world.collisions == 1


def test_contact_with_an_object() -> None:
    """Driving at a post: contact begins when the body reaches it (centres 55 mm apart), the
    body never sinks more than 5 mm into it, and it is counted once (frictionless contacts
    let the robot slide round the post afterwards, as a round robot does)."""
    obj = {"id": 1, "x": 200.0, "y": 0.0, "radius": 20.0, "height": 60.0, "colour": "red"}
    world = World(arena([(-900, -900, 900, -900), (900, -900, 900, 900), (900, 900, -900, 900),
                         (-900, 900, -900, -900)], [obj]), seed=0)
    world.set_wheel_speeds(60, 60)
    closest, first_contact = math.inf, None
    for _ in range(60):
        world.step(0.01)
        x, y, _ = world.pose
        gap = math.hypot(200 - x, y)
        closest = min(closest, gap)
        if world.in_contact and first_contact is None:
            first_contact = gap
    assert first_contact is not None and first_contact == pytest.approx(55.0, abs=5.0)
    assert closest > 55.0 - 5.0
    assert world.collisions == 1


def test_turning_in_place_while_touching_a_wall() -> None:
    """A robot pressed against a wall still turns in place (contacts are frictionless)."""
    world = World(open_room(1000.0), seed=6)
    world.set_pose(500.0 - 35.0 - 1.0, 0.0, 0.0)
    world.set_wheel_speeds(30, 30)
    world.step(0.3)
    assert world.in_contact
    a0 = world.pose[2]
    world.set_wheel_speeds(-20, 20)  # ω = (160 + 160) mm/s / 53 mm ≈ 6.0 rad/s
    world.step(0.2)
    turned = world.pose[2] - a0
    assert turned == pytest.approx(2 * 20 * 8.0 / 53.0 * 0.2, rel=0.1)
