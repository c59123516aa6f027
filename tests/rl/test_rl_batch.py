"""The vectorised perception and cost (controller.rl.batch) against the single functions."""

from __future__ import annotations

import numpy as np
import pytest

from controller.features import Observation, Pose, colour_mask, normalise_proximity
from controller.rl.batch import (
    colour_sectors_batch,
    colour_sectors_batch_reference,
    red_columns,
    red_table,
    step_costs,
)
from controller.rl.config import RLConfig
from controller.rl.env import KheperaRLEnv
from controller.rl.sensing import ColourSectors, colour_sectors, red_threshold
from sim_backend.arena import load_arena
from sim_backend.batch import BatchWorld


@pytest.mark.parametrize("red_ratio", [1.6, 1.0, 2.37])
def test_red_count_on_every_r_and_other_channel(red_ratio: float) -> None:
    """All 256 × 256 (R, G or B) pairs, the other channel of the two 0 or equal: the compiled
    count equals colour_mask's float32 ratio rule pixel for pixel (so the table is indexed
    by R and max(G, B), not the other way round or by G alone)."""
    r = np.arange(256, dtype=np.uint8)
    frames = np.zeros((256, 1, 256, 3), dtype=np.uint8)
    frames[:, 0, :, 0] = r[None, :]
    frames[1::2, 0, :, 1] = r[1::2, None]  # odd frames: G, B = 0
    frames[::2, 0, :, 2] = r[::2, None]  # even frames: B, G = 0
    frames[::4, 0, :, 1] = r[::4, None]  # every fourth: G = B
    counts = np.empty((256, 256), dtype=np.int64)
    red_columns(frames, red_table(100, red_ratio), counts)
    expected = colour_mask(frames.reshape(256, 256, 3), "red", red_threshold(100, red_ratio))
    np.testing.assert_array_equal(counts, expected.astype(np.int64))
    assert 0 < counts.sum() < counts.size


def test_colour_sectors_of_many_frames_equal_the_single_function() -> None:
    """Random frames and frames the simulator draws in E2: cs bit for bit as colour_sectors."""
    cfg = RLConfig()
    batch = BatchWorld(load_arena("e2"), 48)
    rng = np.random.default_rng(2)
    for i in range(48):
        batch.set_pose(i, *rng.uniform([20, 20, -3], [180, 180, 3]))
    frames = np.concatenate([batch.camera(), rng.integers(0, 256, (16, 60, 80, 3), np.uint8)])
    sectors = ColourSectors(80, batch.model.camera.fov_deg, cfg.colour_arc_deg)
    args = (sectors, cfg.red_min, cfg.red_ratio, cfg.cs_per_pixel)
    fast, reference = colour_sectors_batch(frames, *args), colour_sectors_batch_reference(
        frames, *args)
    single = np.stack([colour_sectors(f, *args) for f in frames])
    np.testing.assert_array_equal(fast, single)
    np.testing.assert_array_equal(reference, single)
    assert (single[:48].sum(1) > 0).sum() >= 5  # some drawn frames see red


def test_step_costs_equal_the_single_env_cost() -> None:
    cfg = RLConfig()
    env = KheperaRLEnv(lambda seed: (None, None), cfg)  # type: ignore[arg-type,return-value]
    rng = np.random.default_rng(3)
    n = 200
    readings = rng.integers(0, 1024, (n, 8))
    readings[::3] = rng.integers(900, 1024, (len(readings[::3]), 8))  # collisions too
    cs = rng.exponential(0.5, (n, 8)) * (rng.random((n, 8)) < 0.3)
    actions = rng.integers(0, 3, n)
    norm = readings / 1023
    costs = step_costs(actions, norm, cs, cfg)
    for i in range(n):
        obs = Observation(step=1, time=0.0, proximity=tuple(readings[i].tolist()),
                          norm=normalise_proximity(tuple(readings[i].tolist())),
                          encoders=(0, 0), pose=Pose(0, 0, 0), distance_mm=0.0, camera=None,
                          frame=None, cs=cs[i])
        assert costs[i] == env.cost(int(actions[i]), obs)
    assert len(set(np.round(costs, 6).tolist())) > 50
    env.close()
