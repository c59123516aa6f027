"""The compiled camera features (`controller.pixels`) equal the numpy classifier's bit for
bit: random frames, frames near the thresholds, simulated camera frames, several rules; the
dominance pass for red, green and blue, the hue pass for the ten-colour palette."""

from __future__ import annotations

import numpy as np

from controller.features import (
    PALETTE_CONFIG,
    ColourThreshold,
    FeatureConfig,
    HueThreshold,
    extract_features,
    extract_features_reference,
)
from sim_backend.arena import load_arena
from sim_backend.generate import generate_arena
from sim_backend.world import World


def _frames() -> list[np.ndarray]:
    rng = np.random.default_rng(8)
    frames = [rng.integers(0, 256, (60, 80, 3), dtype=np.uint8) for _ in range(20)]
    # channels around the default rule's edges (level 90, margin 50): off-by-one shows here
    frames += [rng.integers(30, 150, (60, 80, 3), dtype=np.uint8) for _ in range(20)]
    frames.append(rng.integers(0, 256, (120, 160, 3), dtype=np.uint8))
    world = World(load_arena("efsm"), seed=1)
    for obj in world.arena.objects:
        for d in (120.0, 200.0, 340.0):
            world.set_pose(obj.x - d, obj.y, 0.0)
            frames.append(world.camera())
    return frames


def test_compiled_features_equal_the_numpy_classifier() -> None:
    configs = [FeatureConfig(), FeatureConfig(thresholds={
        "red": ColourThreshold(min_level=60, margin=10),
        "green": ColourThreshold(min_level=120, margin=0),
        "blue": ColourThreshold(min_level=0, margin=80)})]
    seen = 0
    for frame in _frames():
        for cfg in configs:
            fast, ref = extract_features(frame, cfg), extract_features_reference(frame, cfg)
            assert fast == ref
            seen += sum(blob.count > 0 for blob in fast.blobs.values())
    assert seen > 100  # blobs of every kind were compared, not only empty ones


def test_a_ratio_rule_takes_the_numpy_path() -> None:
    cfg = FeatureConfig(thresholds={c: ColourThreshold(min_level=100, margin=0, ratio=1.6)
                                    for c in ("red", "green", "blue")})
    frame = np.zeros((60, 80, 3), dtype=np.uint8)
    frame[:, :10] = (200, 124, 0)  # red by the ratio rule (200 > 1.6 · 124 = 198.4)
    frame[:, 10:20] = (200, 126, 0)  # not red: 1.6 · 126 = 201.6
    assert extract_features(frame, cfg).blobs["red"].count == 600
    assert extract_features(frame, cfg) == extract_features_reference(frame, cfg)


def _hue_frames() -> list[np.ndarray]:
    """Random frames, a grid through the whole RGB cube (every hue boundary and tie of two
    channels), and the simulated camera's frames of each object of a ten-colour arena."""
    rng = np.random.default_rng(9)
    frames = [rng.integers(0, 256, (60, 80, 3), dtype=np.uint8) for _ in range(10)]
    levels = np.arange(0, 256, 3, dtype=np.uint8)
    cube = np.stack(np.meshgrid(levels, levels, levels, indexing="ij"), axis=-1)
    frames.append(np.ascontiguousarray(cube.reshape(len(levels) ** 2, len(levels), 3)))
    world = World(generate_arena(10, 10, seed=3), seed=1)
    for obj in world.arena.objects:
        for d in (120.0, 250.0, 400.0):
            world.set_pose(obj.x - d, obj.y, 0.0)
            frames.append(world.camera())
    return frames


def test_compiled_hue_pass_equals_the_numpy_classifier() -> None:
    wide = FeatureConfig(colours=("red", "orange", "green", "violet"), thresholds={
        "red": HueThreshold(hue=0, half_width=40, min_level=0, margin=1),
        "orange": HueThreshold(hue=27, half_width=90, min_level=200, margin=150),
        "green": HueThreshold(hue=124, half_width=1, min_level=30, margin=20),
        "violet": HueThreshold(hue=359, half_width=30, min_level=120, margin=5)})
    configs = [PALETTE_CONFIG, wide, FeatureConfig.for_colours(("blue", "yellow", "cyan"))]
    seen: set[str] = set()
    for frame in _hue_frames():
        for cfg in configs:
            fast, ref = extract_features(frame, cfg), extract_features_reference(frame, cfg)
            assert fast == ref
            assert fast.colours == cfg.colours
            seen |= {c for c, blob in fast.blobs.items() if blob.count > 0}
    assert seen == set(PALETTE_CONFIG.colours)  # blobs of every colour were compared


def test_mixed_rules_take_the_numpy_path() -> None:
    cfg = FeatureConfig(thresholds={"red": HueThreshold(hue=0), "green": ColourThreshold(),
                                    "blue": ColourThreshold()})
    frame = np.zeros((60, 80, 3), dtype=np.uint8)
    frame[:, :10] = (230, 120, 30)  # orange: red by dominance, not by hue
    frame[:, 10:20] = (220, 30, 30)
    assert extract_features(frame, cfg).blobs["red"].count == 600
    assert extract_features(frame).blobs["red"].count == 1200
    assert extract_features(frame, cfg) == extract_features_reference(frame, cfg)
