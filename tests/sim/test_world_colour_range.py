"""The chapter's colour range sensors: 24 rays over 160°, cs = 25/3 · Σ_{3 adjacent} 1/d."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_backend.arena import load_arena
from sim_backend.world import World
from tests.sim.helpers import open_room


def expected_cs(robot: tuple[float, float, float], objects: list[tuple[float, float, float, bool]]
                ) -> list[float]:
    """Scalar re-derivation: ray k at 80° − k·160°/23 (leftmost first) from the robot centre;
    the nearest circle it meets counts 1/d if red."""
    x, y, theta = robot
    inv = []
    for k in range(24):
        a = theta + math.radians(80 - k * 160 / 23)
        dx, dy = math.cos(a), math.sin(a)
        best, red = math.inf, False
        for cx, cy, r, is_red in objects:
            px, py = cx - x, cy - y
            b = px * dx + py * dy
            disc = b * b - (px * px + py * py - r * r)
            if disc >= 0 and b - math.sqrt(disc) >= 0 and b - math.sqrt(disc) < best:
                best, red = b - math.sqrt(disc), is_red
        inv.append(1 / best if red else 0.0)
    return [25 / 3 * sum(inv[3 * g:3 * g + 3]) for g in range(8)]


def obj(i: int, x: float, y: float, r: float, colour: str) -> dict[str, object]:
    return {"id": i, "x": x, "y": y, "radius": r, "height": 20.0, "colour": colour}


def test_red_object_ahead_matches_the_formula() -> None:
    world = World(open_room(600.0, robot="chapter-rl", objects=[obj(1, 60, 0, 10, "red")]))
    cs = world.colour_range()
    want = expected_cs((0, 0, 0), [(60, 0, 10, True)])
    assert cs == pytest.approx(want, rel=1e-9)
    # hand check: ray 11 is at +3.48°, ray 12 at −3.48°; both hit at ~50.1 units
    t = 60 * math.cos(math.radians(80 - 11 * 160 / 23)) - math.sqrt(
        100 - (60 * math.sin(math.radians(80 - 11 * 160 / 23))) ** 2)
    assert cs[3] == pytest.approx(25 / 3 / t) and cs[4] == pytest.approx(25 / 3 / t)
    assert cs[0] == cs[7] == 0.0


def test_several_objects_order_and_occlusion() -> None:
    objects = [obj(1, 30, 40, 8, "red"), obj(2, 40, -30, 8, "red"), obj(3, 25, -18, 5, "grey")]
    world = World(open_room(600.0, robot="chapter-rl", objects=objects))
    world.set_pose(0.0, 0.0, 0.0)
    cs = world.colour_range()
    want = expected_cs((0, 0, 0), [(30, 40, 8, True), (40, -30, 8, True), (25, -18, 5, False)])
    assert cs == pytest.approx(want, rel=1e-9)
    assert cs[:4].sum() > 0  # the object on the left lands in the left groups (first)
    world.set_pose(0.0, 0.0, math.radians(100))  # turn left: both red objects behind/right
    assert world.colour_range()[:4].sum() == 0.0


def test_only_red_counts_and_walls_do_not() -> None:
    world = World(open_room(600.0, robot="chapter-rl", objects=[obj(1, 40, 0, 10, "green")]))
    assert np.all(world.colour_range() == 0.0)


def test_e2_has_red_objects_seen_from_somewhere() -> None:
    """In E2 a robot turning on the spot at the start sees red (Σcs ≥ 0.1, the chapter's
    activation threshold of module A) in some heading and not in others."""
    world = World(load_arena("e2"), seed=0)
    x, y, _ = world.pose
    sums = []
    for k in range(36):
        world.set_pose(x, y, math.radians(10 * k))
        sums.append(float(world.colour_range().sum()))
    assert max(sums) >= 0.1 and min(sums) < 0.1
