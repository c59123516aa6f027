"""`World.step(dt, times)` is `times` calls of `step(dt)`, bit for bit (the firmware's ticks)."""

from __future__ import annotations

import pytest

from sim_backend.arena import load_arena
from sim_backend.world import World


def _state(world: World) -> tuple[object, ...]:
    return (world.pose, world.time, world._pending, world.encoders(), world.measured_speed(),
            world.collisions, world.in_contact, world.rng.random())


@pytest.mark.parametrize(("dt", "times"), [(0.01, 5), (0.01, 1), (0.003, 7), (0.025, 4),
                                           (0.0, 3), (0.01, 0)])
def test_one_call_is_the_same_as_many(dt: float, times: int) -> None:
    arena = load_arena("efsm")
    one, many = World(arena, seed=4), World(arena, seed=4)
    assert one.model.wheel_speed_noise > 0  # the noise draws are part of what must agree
    # a curve, then a run into a wall (contacts), then a spin: speeds change between calls
    for left, right in [(40, 25), (127, 127), (-60, 60)] * 8:
        for world in (one, many):
            world.set_wheel_speeds(left, right)
        one.step(dt, times)
        for _ in range(times):
            many.step(dt)
        assert _state(one) == _state(many)
    assert one.time > 0 or dt * times == 0


def test_a_negative_dt_is_refused() -> None:
    with pytest.raises(ValueError, match="dt"):
        World(load_arena("efsm"), seed=0).step(-0.01, 3)
