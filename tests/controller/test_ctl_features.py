"""Features on synthetic frames and encoder streams, with values worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from controller.features import (
    PALETTE_CONFIG,
    ColourThreshold,
    FeatureConfig,
    HueThreshold,
    Observation,
    Odometry,
    colour_mask,
    encoder_delta,
    extract_features,
    normalise_proximity,
)
from protocol.palette import PALETTE_NAMES, hue_of
from protocol.robot_model import load_robot_model


def grey_frame(h: int = 60, w: int = 80) -> np.ndarray:
    return np.full((h, w, 3), 120, dtype=np.uint8)


def test_a_red_rectangle_gives_its_count_fraction_and_centroid() -> None:
    frame = grey_frame()
    frame[10:20, 60:80] = (220, 30, 30)  # 10 rows × 20 columns, right edge
    f = extract_features(frame)
    red = f.blobs["red"]
    assert red.count == 200
    assert red.fraction == pytest.approx(200 / 4800)
    # Columns 60..79: pixel centres 60.5..79.5, mean 70 → 70/80·2 − 1 = 0.75.
    assert red.cx == pytest.approx(0.75)
    # Rows 10..19: centres 10.5..19.5, mean 15 → 15/60·2 − 1 = −0.5.
    assert red.cy == pytest.approx(-0.5)
    assert f.blobs["green"].count == 0 and f.blobs["blue"].count == 0
    assert f.intensities() == pytest.approx((200 / 4800, 0.0, 0.0))
    assert f.dominant() == "red" and f.dominant(frozenset({"red"})) is None


def test_thresholds_reject_dull_and_unsaturated_pixels() -> None:
    frame = grey_frame()
    frame[0:5, 0:5] = (80, 10, 10)  # red but below min_level 90
    frame[5:10, 0:5] = (200, 170, 160)  # light, margin 30 < 50
    frame[10:12, 0:10] = (20, 30, 200)  # blue: 20 pixels
    frame[12:15, 0:10] = (40, 210, 60)  # green: 30 pixels
    f = extract_features(frame)
    assert [f.blobs[c].count for c in ("red", "green", "blue")] == [0, 30, 20]
    loose = FeatureConfig(thresholds={"red": ColourThreshold(min_level=70, margin=20),
                                      "green": ColourThreshold(), "blue": ColourThreshold()})
    assert extract_features(frame, loose).blobs["red"].count == 25 + 25


def test_bad_frames_are_named() -> None:
    with pytest.raises(ValueError, match="H×W×3 uint8"):
        extract_features(np.zeros((60, 80), dtype=np.uint8))
    with pytest.raises(ValueError, match="float"):
        extract_features(np.zeros((60, 80, 3), dtype=float))


def test_normalised_proximity_with_a_noise_floor() -> None:
    assert normalise_proximity((0, 1023, 511)) == pytest.approx((0.0, 1.0, 511 / 1023))
    assert normalise_proximity((50, 100, 1023), floor=100) == pytest.approx((0.0, 0.0, 1.0))
    assert normalise_proximity((612,), floor=100)[0] == pytest.approx(512 / 923)
    # no floor: exactly reading / 1023, the RL policy's input (bit for bit)
    raw = np.arange(1024)
    assert np.array_equal(normalise_proximity(raw), raw / 1023.0)


@pytest.mark.parametrize("floor", [0, 1, 100, 511, 1022])
def test_a_drivers_readings_normalise_as_an_array_of_them_does(floor: int) -> None:
    # a tuple of ints takes the Python path, an array numpy's: the same float64s, bit for bit
    readings = np.arange(1024)
    for chunk in np.array_split(readings, 128):
        as_tuple = normalise_proximity(tuple(chunk.tolist()), floor)
        as_array = normalise_proximity(chunk, floor)
        assert as_tuple.dtype == as_array.dtype == np.float64
        assert as_tuple.tobytes() == as_array.tobytes()


@pytest.mark.parametrize("bad", [-1, 1024, 2000, float("nan")])
def test_a_proximity_reading_out_of_range_is_a_bug_not_clamped(bad: float) -> None:
    with pytest.raises(ValueError, match=r"within 0\.\.1023"):
        normalise_proximity((0, 0, 0, bad, 0, 0, 0, 0))


def test_normalised_proximity_is_read_only_and_floor_checked() -> None:
    norm = normalise_proximity((0, 512))
    with pytest.raises(ValueError, match="read-only"):
        norm[0] = 1.0
    with pytest.raises(ValueError, match="floor"):
        normalise_proximity((0, 512), floor=1023)


def test_the_ratio_rule_is_r_above_k_times_g_and_k_times_b() -> None:
    """RL's red pixel: R >= 100, R > 1.6 G, R > 1.6 B (float32), here from random pixels and
    the boundary cases where R is exactly 1.6 times a channel."""
    rng = np.random.default_rng(0)
    pixels = rng.integers(0, 256, size=(100_000, 3)).astype(np.uint8)
    edges = np.array([[160, 100, 0], [160, 0, 100], [80, 50, 50], [100, 62, 62], [100, 63, 0],
                      [99, 0, 0], [100, 0, 0], [255, 159, 159], [255, 160, 0]], dtype=np.uint8)
    frame = np.concatenate([pixels, edges])[None, :, :]
    r, g, b = (frame[..., i].astype(np.float32) for i in range(3))
    expected = (r >= 100) & (r > np.float32(1.6) * g) & (r > np.float32(1.6) * b)
    rule = ColourThreshold(min_level=100, margin=0, ratio=1.6)
    assert np.array_equal(colour_mask(frame, "red", rule), expected)
    assert colour_mask(edges[None], "red", rule)[0].tolist() == [
        False, False, False, True, False, False, True, True, False]


def test_the_margin_rule_for_each_colour() -> None:
    frame = np.array([[[200, 150, 149], [200, 151, 0], [40, 160, 90], [20, 30, 89]]],
                     dtype=np.uint8)
    rule = ColourThreshold()  # level 90, margin 50
    assert colour_mask(frame, "red", rule)[0].tolist() == [True, False, False, False]
    assert colour_mask(frame, "green", rule)[0].tolist() == [False, False, True, False]
    assert not colour_mask(frame, "blue", rule).any()  # 89 < 90
    with pytest.raises(ValueError, match="colour must be one of"):
        colour_mask(frame, "yellow", rule)


def test_one_observation_carries_raw_normalised_and_colour_sectors() -> None:
    obs = Observation.synthetic([0.0, 0.5, 1.0], [0.25, 0.5])
    assert obs.proximity == (0, 512, 1023)
    assert obs.sum_cs == pytest.approx(0.75)
    without = Observation.synthetic([0.0, 0.5, 1.0])
    with pytest.raises(ValueError, match="no colour sectors"):
        without.colour_sectors()


def test_odometry_straight_turn_and_wrap() -> None:
    model = load_robot_model("khepera2")  # 0.08 mm/pulse, 53 mm wheel base
    odo = Odometry(model)
    odo.update((0, 0))
    pose = odo.update((1250, 1250))  # 1250 · 0.08 = 100 mm straight ahead
    assert (pose.x, pose.y, pose.theta) == pytest.approx((100.0, 0.0, 0.0))
    quarter = model.turn_pulses(math.pi / 2)  # 26.5·π/2/0.08 ≈ 520.3 pulses
    pose = odo.update((1250 - round(quarter), 1250 + round(quarter)))
    assert pose.theta == pytest.approx(math.pi / 2, abs=2e-3)
    assert (pose.x, pose.y) == pytest.approx((100.0, 0.0), abs=1e-6)
    assert odo.distance_mm == pytest.approx(100.0)
    # Counters are int32 on the robot: crossing 2^31 must read as a small forward step.
    assert encoder_delta(-(2**31) + 5, 2**31 - 5) == 10
    odo2 = Odometry(model)
    odo2.update((2**31 - 100, 2**31 - 100))
    pose = odo2.update((-(2**31) + 150, -(2**31) + 150))  # +250 pulses = 20 mm
    assert pose.x == pytest.approx(20.0)


def test_odometry_rejects_a_corrupted_reading_and_reanchors_after_a_reset() -> None:
    model = load_robot_model("khepera2")  # max 127 pulses per 10 ms
    odo = Odometry(model)
    odo.update((0, 0), now=0.0)
    odo.update((500, 500), now=0.05)  # 100 pulses/10 ms: possible
    assert odo.distance_mm == pytest.approx(40.0) and odo.rejected == 0
    # A bit flip turns 1000 into 9000: no wheel travels 8,500 pulses in 50 ms.
    odo.update((9000, 1000), now=0.10)
    assert odo.rejected == 1 and odo.distance_mm == pytest.approx(40.0)
    pose = odo.update((1500, 1500), now=0.15)  # integrated from the last good reading
    assert odo.distance_mm == pytest.approx(120.0) and pose.x == pytest.approx(120.0)
    odo.update((60000, 60000), now=10.0)  # 9.85 s later: a long straight run
    travelled = odo.distance_mm
    # A `G,0,0` reset shows as a jump on every later reading: re-anchor, add no motion.
    for i, t in enumerate((10.05, 10.10, 10.15)):
        odo.update((10 * i, 10 * i), now=t)
    assert odo.rejected == 4 and odo.distance_mm == pytest.approx(travelled)
    odo.update((420, 420), now=10.20)
    assert odo.distance_mm == pytest.approx(travelled + 400 * 0.08)


def test_the_hue_rule_is_the_hue_of_each_pixel_within_the_window() -> None:
    """The integer hue test against `hue_of` in floats, for every pixel of a grid through the
    RGB cube whose hue is not within 1e-6° of a window's edge."""
    levels = np.arange(0, 256, 5)
    px = np.stack(np.meshgrid(levels, levels, levels, indexing="ij"), axis=-1).reshape(-1, 3)
    frame = np.ascontiguousarray(px.reshape(len(levels) ** 2, len(levels), 3).astype(np.uint8))
    hues = np.array([hue_of((int(r), int(g), int(b))) for r, g, b in px])
    top, chroma = px.max(axis=1), px.max(axis=1) - px.min(axis=1)
    for rule in (HueThreshold(hue=0), HueThreshold(hue=231, half_width=30, margin=1),
                 HueThreshold(hue=350, half_width=20, min_level=0, margin=40)):
        dev = np.abs((hues - rule.hue + 180.0) % 360.0 - 180.0)
        want = (top >= rule.min_level) & (chroma >= rule.margin) & (dev <= rule.half_width)
        got = colour_mask(frame, "red", rule).reshape(-1)
        clear = np.abs(dev - rule.half_width) > 1e-6
        assert np.array_equal(got[clear], want[clear])
        assert got.sum() > 100


def test_configurations_of_palette_colours() -> None:
    assert FeatureConfig().colours == ("red", "green", "blue")
    assert FeatureConfig().thresholds == {c: ColourThreshold() for c in ("red", "green", "blue")}
    # a subset of red, green, blue keeps the dominance rule; any other colour: hue for all
    assert FeatureConfig(colours=("blue", "red")).thresholds == {
        "blue": ColourThreshold(), "red": ColourThreshold()}
    four = FeatureConfig.for_colours({"blue", "orange", "red", "green"})
    assert four.colours == ("red", "orange", "green", "blue")  # hue order
    assert four.thresholds["red"] == HueThreshold(hue=0)
    assert four.thresholds["blue"] == HueThreshold(hue=231)
    assert PALETTE_CONFIG.colours == PALETTE_NAMES
    frame = grey_frame()
    frame[0:10, 0:10] = (230, 120, 30)  # orange: red by dominance, orange by hue
    f = extract_features(frame, four)
    assert f.colours == four.colours and len(f.intensities()) == 4
    assert f.dominant() == "orange" and f.blobs["red"].count == 0
    assert extract_features(frame).dominant() == "red"
    # a rule given as data (a config file)
    cfg = FeatureConfig.model_validate({"colours": ["cyan", "magenta"],
                                        "thresholds": {"cyan": {"hue": 175, "half_width": 20}}})
    assert cfg.thresholds["cyan"] == HueThreshold(hue=175, half_width=20)
    assert cfg.thresholds["magenta"] == HueThreshold(hue=320)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"colours": ("red", "teal")}, "unknown colour 'teal'; known: red, orange"),
    ({"colours": ("red", "red")}, "names a colour twice"),
    ({"colours": ()}, "at least 1"),
    ({"thresholds": {"orange": ColourThreshold()}}, r"\['orange'\] not among colours"),
    ({"colours": ("red", "orange"), "thresholds": {"orange": ColourThreshold()}},
     "dominance rule is for red, green, blue only"),
    ({"colours": ("cyan",), "thresholds": {"cyan": {"hue": 400}}}, "hue"),
    ({"colours": ("cyan",), "thresholds": {"cyan": {"hue": 10, "margin": 0}}}, "margin"),
])
def test_bad_configurations_are_named(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        FeatureConfig.model_validate(kwargs)


def test_unknown_colours_are_named() -> None:
    with pytest.raises(ValueError, match="unknown landmark colour 'teal'"):
        FeatureConfig.for_colours(["red", "teal"])
    with pytest.raises(ValueError, match="unknown landmark colour 'teal'"):
        colour_mask(grey_frame(), "teal", HueThreshold(hue=180))
