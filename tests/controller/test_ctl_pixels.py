"""The compiled camera features (`controller.pixels`) equal the numpy classifier's bit for
bit: random frames, frames near the thresholds, simulated camera frames, several rules; the
dominance pass for red, green and blue, the hue pass for the ten-colour palette. The dominance
kernel also against a plain numpy count at every threshold edge and on a 1080p frame (its
accumulators are uint8 and int32: an overflow would show there)."""

from __future__ import annotations

import numpy as np
import pytest

from controller.features import (
    PALETTE_CONFIG,
    ColourThreshold,
    FeatureConfig,
    HueThreshold,
    extract_features,
    extract_features_reference,
)
from controller.pixels import colour_sums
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


def _numpy_sums(frame: np.ndarray, min_level: np.ndarray, margin: np.ndarray) -> np.ndarray:
    """`colour_sums` the plain way: int64 channels, a mask per colour, its coordinates summed."""
    px = frame.astype(np.int64)
    ys, xs = np.indices(frame.shape[:2])
    sums = []
    for c in range(3):
        own = px[..., c]
        others = np.maximum(px[..., (c + 1) % 3], px[..., (c + 2) % 3])
        mask = (own >= min_level[c]) & (own - others >= margin[c])
        sums.append((mask.sum(), xs[mask].sum(), ys[mask].sum()))
    return np.array(sums, dtype=np.int64)


def _kernel_sums(frame: np.ndarray, min_level: np.ndarray, margin: np.ndarray) -> np.ndarray:
    out = np.full((3, 3), -1, dtype=np.int64)
    colour_sums(frame, min_level, margin, out)
    return out


_RULES = [((90, 90, 90), (50, 50, 50)), ((60, 120, 0), (10, 0, 80)), ((0, 0, 0), (0, 0, 0)),
          ((255, 255, 255), (255, 255, 255)), ((0, 0, 0), (255, 255, 255)),
          ((255, 255, 255), (0, 0, 0)), ((50, 40, 1), (90, 41, 1)), ((91, 89, 254), (49, 1, 0))]


@pytest.mark.parametrize(("min_level", "margin"), _RULES)
def test_the_dominance_kernel_equals_numpy_at_the_thresholds(
        min_level: tuple[int, ...], margin: tuple[int, ...]) -> None:
    """Every (r, g, b) of channel values on either side of each level and margin (c >= level,
    c − other >= margin, the uint8 difference c − margin and its wrap), random frames, and
    shapes of one pixel, one row, rows longer than the kernel's pass, several rows a pass."""
    lv, mg = np.array(min_level, dtype=np.int64), np.array(margin, dtype=np.int64)
    edges = {0, 1, 2, 127, 128, 253, 254, 255}
    for t in (*min_level, *margin, *(lv - mg), *(255 - mg), *(lv + mg)):
        edges |= {int(t) - 1, int(t), int(t) + 1}
    values = np.array(sorted(v for v in edges if 0 <= v <= 255), dtype=np.uint8)
    grid = np.stack(np.meshgrid(values, values, values, indexing="ij"), axis=-1)
    rng = np.random.default_rng(10)
    frames = [grid.reshape(len(values), -1, 3), grid.reshape(1, -1, 3), grid.reshape(-1, 1, 3),
              np.ascontiguousarray(grid.reshape(len(values), -1, 3)[:, ::-1])]
    frames += [rng.integers(0, 256, shape, dtype=np.uint8)
               for shape in ((60, 80, 3), (1, 1, 3), (3, 224, 3), (2, 225, 3), (7, 450, 3),
                             (600, 20, 3), (300, 224, 3), (2, 5000, 3))]
    frames.append(rng.choice(values, size=(61, 83, 3)))
    for frame in frames:
        assert np.array_equal(_kernel_sums(frame, lv, mg), _numpy_sums(frame, lv, mg))


def test_the_dominance_kernel_does_not_overflow_on_a_1080p_frame() -> None:
    """A 1920 × 1080 frame: noise about the default thresholds, and grey ones that every
    colour takes at level 0 and margin 0 (every count and coordinate sum at its largest: a
    narrower accumulator that wraps fails here)."""
    rng = np.random.default_rng(11)
    frame = rng.integers(30, 180, (1080, 1920, 3), dtype=np.uint8)
    frame[200:900, 300:1500] = (220, 40, 60)  # a large red blob over hundreds of rows
    for rule in _RULES[:3]:
        lv, mg = (np.array(v, dtype=np.int64) for v in rule)
        assert np.array_equal(_kernel_sums(frame, lv, mg), _numpy_sums(frame, lv, mg))
    zero = np.zeros(3, dtype=np.int64)
    for h, w in ((1080, 1920), (300, 4500)):  # 255 · (0 + … + 4499) > 2**31, too
        grey = np.full((h, w, 3), 77, dtype=np.uint8)
        every = [h * w, h * w * (w - 1) // 2, w * h * (h - 1) // 2]
        assert _kernel_sums(grey, zero, zero).tolist() == [every] * 3
    cfg = FeatureConfig()
    assert extract_features(frame, cfg) == extract_features_reference(frame, cfg)


def test_the_dominance_kernel_takes_any_layout_and_refuses_bad_thresholds() -> None:
    rng = np.random.default_rng(12)
    frame = rng.integers(0, 256, (64, 90, 3), dtype=np.uint8)
    lv, mg = np.array([90, 60, 0], dtype=np.int64), np.array([50, 0, 80], dtype=np.int64)
    for view in (frame[:, ::2], frame[::-1], frame[:, :, ::-1], np.asfortranarray(frame)):
        assert np.array_equal(_kernel_sums(view, lv, mg), _numpy_sums(view, lv, mg))
    assert _kernel_sums(frame[:0], lv, mg).tolist() == [[0, 0, 0]] * 3
    for bad in ([90, 90, 256], [-1, 90, 90]):
        with pytest.raises(ValueError, match=r"within 0\.\.255"):
            _kernel_sums(frame, np.array(bad, dtype=np.int64), mg)
        with pytest.raises(ValueError, match=r"within 0\.\.255"):
            _kernel_sums(frame, lv, np.array(bad, dtype=np.int64))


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
