"""Determinism: the same seed gives the same run; snapshot/restore gives the same future."""

from __future__ import annotations

import numpy as np

from sim_backend.arena import load_arena
from sim_backend.world import World


def run(world: World, steps: int) -> list[tuple[object, ...]]:
    """A wandering, wall-bumping run reading every sensor each step."""
    out: list[tuple[object, ...]] = []
    for i in range(steps):
        world.set_wheel_speeds(80 + 40 * np.sin(i / 7), 80 - 40 * np.cos(i / 5))
        world.step(0.05)
        out.append((world.pose, world.encoders(), world.measured_speed(),
                    tuple(world.proximity()), tuple(world.ambient()),
                    tuple(world.colour_range()), world.camera().tobytes(), world.collisions,
                    world.in_contact))
    return out


def test_same_seed_same_run_different_seed_differs() -> None:
    a = run(World(load_arena("default"), seed=11), 150)
    b = run(World(load_arena("default"), seed=11), 150)
    c = run(World(load_arena("default"), seed=12), 150)
    assert a == b
    assert a != c
    assert a[-1][-2] != 0  # the run did touch something, contacts included


def test_restore_gives_the_same_future_including_contacts() -> None:
    world = World(load_arena("default"), seed=5)
    run(world, 60)
    state = world.snapshot()
    first = run(world, 120)
    world.restore(state)
    second = run(world, 120)
    assert first == second
    assert any(step[-1] for step in first)  # in contact after the snapshot


def test_restore_into_a_world_that_went_elsewhere() -> None:
    world = World(load_arena("efsm"), seed=2)
    state = world.snapshot()
    reference = run(World(load_arena("efsm"), seed=2), 40)
    run(world, 200)
    world.set_encoders(123, 456)
    world.restore(state)
    assert run(world, 40) == reference
