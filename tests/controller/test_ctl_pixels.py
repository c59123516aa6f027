"""The compiled camera features (`controller.pixels`) equal the numpy classifier's bit for
bit: random frames, frames near the thresholds, simulated camera frames, several rules; the
dominance pass for red, green and blue, the hue pass for the ten-colour palette. Both kernels
also against a plain numpy count at every threshold edge and on 1080p frames (their
accumulators are uint8, uint16 and int32: an overflow would show there)."""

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
from controller.pixels import colour_sums, hue_sums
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


# The hue kernel against numpy: a rule is (min_level, margin, hue, half_width).
HueRule = tuple[int, int, int, int]

_PALETTE_RULES: list[HueRule] = [
    (r.min_level, r.margin, r.hue, r.half_width)
    for r in (PALETTE_CONFIG.thresholds[c] for c in PALETTE_CONFIG.colours)
    if isinstance(r, HueThreshold)]
_HUE_RULES: list[list[HueRule]] = [
    _PALETTE_RULES,
    [(90, 80, 0, 12)],
    # windows round the circle's every seam: hue 0 (±90 reaches past −60 = 300), 359, a
    # window ending exactly at 300 (270 ± 30) and one starting there (330 ± 30), the
    # sector edges 60 and 180 at the narrowest width, the widest and the extreme levels
    [(0, 1, 0, 90), (255, 255, 359, 90), (10, 5, 270, 30), (10, 5, 330, 30), (0, 1, 300, 1),
     (0, 1, 60, 1), (0, 1, 180, 1), (200, 150, 27, 90), (30, 20, 124, 1)],
    # overlapping windows; groups of one level and margin that are not adjacent, and rules
    # that share only the level or only the margin with another
    [(90, 80, 20, 40), (10, 5, 0, 12), (90, 80, 40, 40), (10, 5, 200, 60), (0, 1, 231, 12),
     (90, 80, 320, 12), (150, 80, 60, 40), (90, 5, 100, 30)],
]


def _hue_arrays(rules: list[HueRule]) -> tuple[np.ndarray, ...]:
    return tuple(np.array([rule[i] for rule in rules], dtype=np.int64) for i in range(4))


def _numpy_hue_masks(frame: np.ndarray, rules: list[HueRule]) -> list[np.ndarray]:
    """Each rule's pixels the plain way, from `HueThreshold`'s definition: int64 channels, the
    numerator N by the largest channel (red, then green, on a tie), N − hue·C brought within
    ±180·C."""
    px = frame.astype(np.int64)
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    top = np.maximum(np.maximum(r, g), b)
    chroma = top - np.minimum(np.minimum(r, g), b)
    num = np.where(top == r, 60 * (g - b),
                   np.where(top == g, 60 * (b - r) + 120 * chroma, 60 * (r - g) + 240 * chroma))
    masks = []
    for level, margin, hue, half_width in rules:
        d = num - hue * chroma
        d = np.where(d > 180 * chroma, d - 360 * chroma, d)
        d = np.where(d < -180 * chroma, d + 360 * chroma, d)
        masks.append((top >= level) & (chroma >= margin) & (np.abs(d) <= half_width * chroma))
    return masks


def _numpy_hue_sums(frame: np.ndarray, rules: list[HueRule]) -> np.ndarray:
    """`hue_sums` the plain way: a mask per rule (`_numpy_hue_masks`), its coordinates summed."""
    ys, xs = np.indices(frame.shape[:2])
    sums = [(mask.sum(), xs[mask].sum(), ys[mask].sum())
            for mask in _numpy_hue_masks(frame, rules)]
    return np.array(sums, dtype=np.int64).reshape(len(rules), 3)


def _hue_kernel_sums(frame: np.ndarray, rules: list[HueRule]) -> np.ndarray:
    out = np.full((len(rules), 3), -1, dtype=np.int64)
    hue_sums(frame, *_hue_arrays(rules), out)
    return out


def _hue_edge_pixels(rules: list[HueRule]) -> np.ndarray:
    """Every pixel of a max channel about each rule's level (level − 1, level, level + 1) and
    255, and a chroma about each margin (margin − 1, margin, margin + 1), 1, 255 and the
    multiples of 60 (at which every whole hue is a pixel's exactly, so each window's edges and
    one step either side are here); every middle channel, in all six channel orders (the
    hue's every sector and every tie), and greys."""
    tops, chromas = {0, 1, 254, 255}, {1, 2, 60, 120, 180, 240, 254, 255}
    for level, margin, _, _ in rules:
        tops |= {level - 1, level, level + 1}
        chromas |= {margin - 1, margin, margin + 1}
    pixels = []
    for top in sorted(t for t in tops if 0 <= t <= 255):
        pixels.append((top, top, top))
        for chroma in sorted(c for c in chromas if 1 <= c <= top):
            low = top - chroma
            for mid in range(low, top + 1):
                for order in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
                    pixels.append(tuple((top, mid, low)[i] for i in order))
    return np.unique(np.array(pixels, dtype=np.uint8), axis=0)


def _hue_edge_frames(rules: list[HueRule]) -> list[np.ndarray]:
    """The edge pixels as frames of several shapes: rows that are not a multiple of the
    kernel's 32-pixel steps, rows longer than its 320-pixel pass, one column, one row."""
    pixels = _hue_edge_pixels(rules)
    frames = []
    for width in (83, 700, 1):
        height = -(-len(pixels) // width)
        padded = np.zeros((height * width, 3), dtype=np.uint8)  # black: a grey
        padded[:len(pixels)] = pixels
        frames.append(padded.reshape(height, width, 3))
    frames.append(pixels.reshape(1, -1, 3))
    return frames


@pytest.mark.parametrize("rules", _HUE_RULES, ids=["palette", "red", "seams", "overlapping"])
def test_the_hue_kernel_equals_numpy_at_every_edge(rules: list[HueRule]) -> None:
    """Pixels at each rule's level, margin and window edges and one step either side, at the
    seams of the hue circle, greys and ties; random frames, one of few values about the
    palette's level and margin (every pass of the kernel computes, none skips); camera frames
    of a ten-colour arena."""
    frames = _hue_edge_frames(rules)
    rng = np.random.default_rng(13)
    frames += [rng.integers(0, 256, shape, dtype=np.uint8)
               for shape in ((60, 80, 3), (1, 1, 3), (4, 80, 3), (3, 321, 3), (61, 83, 3),
                             (500, 7, 3))]
    frames.append(rng.choice(np.array([0, 9, 10, 11, 79, 80, 81, 89, 90, 91, 170, 255],
                                      dtype=np.uint8), size=(64, 96, 3)))
    world = World(generate_arena(10, 10, seed=3), seed=1)
    for obj in world.arena.objects[:4]:
        world.set_pose(obj.x - 150.0, obj.y, 0.0)
        frames.append(world.camera())
    taken = 0
    for frame in frames:
        ref = _numpy_hue_sums(frame, rules)
        assert np.array_equal(_hue_kernel_sums(frame, rules), ref)
        taken += int(ref[:, 0].sum())
    assert taken > 1000  # pixels were taken, not only refused


@pytest.mark.parametrize("rules", _HUE_RULES, ids=["palette", "red", "seams", "overlapping"])
def test_the_hue_kernel_takes_a_lone_pixel_at_the_edges(rules: list[HueRule]) -> None:
    """Each edge pixel whose max channel is the least level or whose chroma is the least margin
    of the rules, alone on grey (the kernel skips the grey around it by a test of those
    two): taken by the rules that take it, where it is."""
    pixels = _hue_edge_pixels(rules)
    least_level, least_margin = min(r[0] for r in rules), min(r[1] for r in rules)
    top = pixels.max(axis=1).astype(np.int64)
    chroma = top - pixels.min(axis=1)
    taken = np.any(_numpy_hue_masks(pixels[None], rules), axis=0)[0]
    edge = pixels[((top == least_level) | (chroma == least_margin)) & taken]
    assert len(edge) > 10
    frame = np.full((60, 80, 3), 120, dtype=np.uint8)
    for i, pixel in enumerate(edge):
        y, x = (7 * i) % 60, (13 * i) % 80
        frame[y, x] = pixel
        expect = _numpy_hue_sums(frame, rules)
        assert expect[:, 0].sum() > 0
        assert np.array_equal(_hue_kernel_sums(frame, rules), expect)
        frame[y, x] = 120


def test_the_hue_kernel_does_not_overflow_on_a_1080p_frame() -> None:
    """A 1920 × 1080 frame of noise with large blobs of palette colours across hundreds of rows
    (each pass computes; tallies fold several times), and frames one colour fills, so that
    every count and coordinate sum is at its largest (300 × 4500: Σx > 2**31) and each pixel
    is taken by two overlapping rules: a narrower accumulator that wraps fails here."""
    rng = np.random.default_rng(14)
    frame = rng.integers(0, 256, (1080, 1920, 3), dtype=np.uint8)
    frame[100:1000, 200:900] = (220, 30, 30)  # red
    frame[300:1080, 1000:1900] = (30, 150, 210)  # azure
    frame[::7, ::5] = (130, 230, 30)  # lime, on every seventh row
    for rules in _HUE_RULES[:2]:
        assert np.array_equal(_hue_kernel_sums(frame, rules), _numpy_hue_sums(frame, rules))
    cfg = PALETTE_CONFIG
    assert extract_features(frame, cfg) == extract_features_reference(frame, cfg)
    both = [(90, 80, 0, 12), (0, 1, 10, 30)]
    for h, w in ((1080, 1920), (300, 4500), (4500, 300)):
        red = np.zeros((h, w, 3), dtype=np.uint8)
        red[...] = (220, 30, 30)
        every = [h * w, h * w * (w - 1) // 2, w * h * (h - 1) // 2]
        assert _hue_kernel_sums(red, both).tolist() == [every, every]


def test_the_hue_kernel_takes_any_layout_and_refuses_bad_rules() -> None:
    rng = np.random.default_rng(15)
    frame = rng.integers(0, 256, (64, 90, 3), dtype=np.uint8)
    rules = _HUE_RULES[3]
    for view in (frame[:, ::2], frame[::-1], frame[:, :, ::-1], np.asfortranarray(frame)):
        assert np.array_equal(_hue_kernel_sums(view, rules), _numpy_hue_sums(view, rules))
    assert _hue_kernel_sums(frame[:0], rules).tolist() == [[0, 0, 0]] * len(rules)
    assert _hue_kernel_sums(frame, []).shape == (0, 3)
    for bad in ((256, 80, 0, 12), (-1, 80, 0, 12), (90, 0, 0, 12), (90, 256, 0, 12),
                (90, 80, 360, 12), (90, 80, -1, 12), (90, 80, 0, 0), (90, 80, 0, 91)):
        with pytest.raises(ValueError, match="HueThreshold's ranges"):
            _hue_kernel_sums(frame, [(90, 80, 0, 12), bad])
    level, margin, hue, half_width = _hue_arrays(rules)
    with pytest.raises(ValueError, match="one min_level"):
        hue_sums(frame, level, margin[:-1], hue, half_width, np.empty((len(rules), 3), np.int64))
    with pytest.raises(ValueError, match="one min_level"):
        hue_sums(frame, level, margin, hue, half_width, np.empty((1, 3), np.int64))
