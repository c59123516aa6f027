"""The camera: geometry, colours, growth with approach, and the documented EFSM thresholds.

Pixels of a colour are counted by the controller's classifier (`controller.features`), the one
the EFSM branching-point detector and the RL colour sectors use: this is the calibration that
ties the simulator's camera to the controller's thresholds."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from controller.features import (
    COLOURS,
    PALETTE_CONFIG,
    FeatureConfig,
    colour_mask,
    extract_features,
)
from protocol.palette import BY_NAME, PALETTE_NAMES
from sim_backend.arena import load_arena
from sim_backend.camera import OBSERVED_DISTANCE_MM, REACHED_DISTANCE_MM
from sim_backend.world import World
from tests.sim.helpers import arena, open_room

RED = {"id": 1, "x": 0.0, "y": 0.0, "radius": 20.0, "height": 60.0, "colour": "red"}


def colour_pixels(frame: np.ndarray, colour: str) -> int:
    """Pixels of `colour` by the controller's default thresholds."""
    return int(colour_mask(frame, colour, FeatureConfig().thresholds[colour]).sum())


def red_columns(frame: np.ndarray) -> np.ndarray:
    r, g, b = (frame[:, :, i].astype(int) for i in range(3))
    return np.flatnonzero(((r > 150) & (g < 90) & (b < 90)).any(axis=0))


def test_frame_shape_and_parts() -> None:
    world = World(open_room(), seed=0)
    frame = world.camera()
    assert frame.shape == (60, 80, 3) and frame.dtype == np.uint8
    arena = world.arena
    # floor at the bottom row, grey wall at the centre row, background at the top
    assert np.abs(frame[-1].astype(int) - arena.floor_colour).mean() < 6
    wall = frame[30].astype(int)
    assert np.all(np.abs(wall[:, 0] - wall[:, 1]) < 20)  # grey: channels alike
    assert 0.7 * 150 - 15 < wall.mean() < 150 + 15
    assert np.abs(frame[0].astype(int) - arena.background_colour).mean() < 6


def test_object_straight_ahead_is_centred_and_grows_when_approaching() -> None:
    world = World(open_room(objects=[RED]), seed=1)
    counts = []
    for d in (600.0, 400.0, 250.0, 150.0, 80.0):
        world.set_pose(-d, 0.0, 0.0)
        frame = world.camera()
        cols = red_columns(frame)
        assert len(cols) > 0
        centre = (cols[0] + cols[-1]) / 2
        assert centre == pytest.approx(39.5, abs=1.0)  # columns 0..79, symmetric
        counts.append(colour_pixels(frame, "red"))
    assert all(b > a for a, b in itertools.pairwise(counts))


def test_object_to_the_left_appears_left() -> None:
    world = World(open_room(objects=[RED]), seed=1)
    world.set_pose(-300.0, -80.0, 0.0)  # the object is at +15° (to the left)
    cols = red_columns(world.camera())
    assert cols.mean() < 40 - 10
    world.set_pose(-300.0, 0.0, np.radians(90))  # looking away from it
    assert len(red_columns(world.camera())) == 0


def test_object_behind_a_wall_is_hidden() -> None:
    obj = dict(RED, x=200.0)
    walls = [(100.0, -200.0, 100.0, 200.0)]
    world = World(arena(walls, [obj]), seed=0)
    world.set_pose(-100.0, 0.0, 0.0)
    assert colour_pixels(world.camera(), "red") == 0


def _count(world: World, obj_index: int, distance: float) -> int:
    obj = world.arena.objects[obj_index]
    world.set_pose(obj.x - distance, obj.y, 0.0)
    name = COLOURS[int(np.argmax(obj.colour))]  # the efsm landmarks are red, green and blue
    return colour_pixels(world.camera(), name)


@pytest.mark.parametrize("obj_index", [0, 1, 2])
def test_efsm_observed_and_reached_distances(obj_index: int) -> None:
    """Documented in sim_backend/camera.py: ~100 pixels at OBSERVED_DISTANCE_MM (centre to
    centre), ~600 at REACHED_DISTANCE_MM, for each of the three landmarks."""
    world = World(load_arena("efsm"), seed=2)
    assert 80 <= _count(world, obj_index, OBSERVED_DISTANCE_MM) <= 120
    assert 500 <= _count(world, obj_index, REACHED_DISTANCE_MM) <= 700
    # and the thresholds are crossed near those distances, not far from them
    assert _count(world, obj_index, OBSERVED_DISTANCE_MM + 80) < 100
    assert _count(world, obj_index, REACHED_DISTANCE_MM + 30) < 600 < _count(
        world, obj_index, REACHED_DISTANCE_MM - 15)


def test_noise_level() -> None:
    world = World(open_room(), seed=3)
    a, b = world.camera().astype(float), world.camera().astype(float)
    sigma = world.model.camera.noise_sigma
    # two frames of the same view differ by noise of std √2·σ per channel
    assert np.std(a - b) == pytest.approx(np.sqrt(2) * sigma, rel=0.1)
    assert not np.array_equal(a, b)


@pytest.mark.parametrize("colour", PALETTE_NAMES)
def test_every_palette_colour_is_classified_as_itself_and_nothing_else(colour: str) -> None:
    """Each of the ten landmark colours, ahead at distances from touching to beyond
    "observed", with the camera's noise on: the hue classifier (`PALETTE_CONFIG`) takes every
    pixel of the object (those the noiseless camera paints in its colour) as that colour and
    no pixel as any other colour, so the observed / reached distances are those of red, green
    and blue; for those three the default dominance rule counts the same pixels."""
    obj = dict(RED, x=300.0, colour=colour)
    noisy = World(open_room(objects=[obj]), seed=4)
    assert noisy.model.camera.noise_sigma > 0
    model = noisy.model.model_copy(update={"camera": noisy.model.camera.model_copy(
        update={"noise_sigma": 0.0})})
    clean = World(open_room(objects=[obj]), model=model, seed=4)
    for d, dy, theta in [(80.0, 0.0, 0.0), (145.0, 10.0, 0.05), (250.0, -20.0, 0.0),
                         (340.0, 30.0, 0.1), (500.0, 0.0, -0.1), (800.0, 0.0, 0.0)]:
        for world in (noisy, clean):
            world.set_pose(300.0 - d, dy, theta)
        frame = noisy.camera()
        truth = int(np.all(clean.camera() == BY_NAME[colour].rgb, axis=-1).sum())
        assert truth > 10
        counts = {c: b.count for c, b in extract_features(frame, PALETTE_CONFIG).blobs.items()}
        assert counts == {c: truth if c == colour else 0 for c in PALETTE_NAMES}, d
        if colour in COLOURS:
            assert colour_pixels(frame, colour) == truth
