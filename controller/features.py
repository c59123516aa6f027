"""What the controller computes from raw sensor data — the same code on hardware and in simulation.

- proximity normalised to [0, 1] (0 = nothing seen, 1 = touching), `normalise_proximity`;
- odometry from the wheel encoders through the `RobotModel` (mm, rad), robust to int32 wrap;
- the one pixel classifier (`colour_mask`, rules in `ColourThreshold` and `HueThreshold`),
  used by the camera features below, by the RL colour sectors (`controller/rl/sensing.py`) and
  by the simulator's camera calibration tests (`tests/sim/test_world_camera.py`);
- camera features: per configured colour (`FeatureConfig.colours`; by default red, green,
  blue) the pixel count after thresholding, its fraction of the frame (the chapter's colour
  "intensity", in [0, 1]) and its centroid;
- `Observation`, the one record of a control step that behaviours, the loop and RL all use.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from drivers.base import Frame
from protocol.palette import PALETTE_NAMES, landmark_colour
from protocol.robot_model import RobotModel

#: the default configuration's colours, each told apart by channel dominance
COLOURS: tuple[str, ...] = ("red", "green", "blue")
_CHANNEL = {"red": 0, "green": 1, "blue": 2}
MAX_READING = 1023  # proximity, docs/protocol.md
FloatArray = npt.NDArray[np.float64]


class ColourThreshold(BaseModel):
    """The channel-dominance rule (red, green and blue only): a pixel is of colour c when its
    channel c

    - is at least `min_level`,
    - exceeds each of the two other channels by at least `margin` (integer difference), and
    - when `ratio` > 0, exceeds `ratio` times each of them (strictly, in float32: the RL
      colour sectors' rule, `RLConfig.red_min` / `red_ratio`).

    The defaults are the controller's (camera features, EFSM branching points); RL uses
    `min_level=100, margin=0, ratio=1.6`. Red by this rule also takes orange, and green lime:
    a configuration of more colours than these three uses `HueThreshold` for all of them.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)
    min_level: int = Field(default=90, ge=0, le=255)
    margin: int = Field(default=50, ge=0, le=255)
    ratio: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)


class HueThreshold(BaseModel):
    """The hue rule: a pixel (r, g, b) is of the colour when

    - its value max(r, g, b) is at least `min_level`,
    - its chroma C = max − min is at least `margin` (≥ 1: a grey has no hue), and
    - its hue is within `half_width` degrees of `hue` (either side, round the circle).

    In integers, exactly: the hue is H = N / C degrees with N = 60·(g − b) when red is the
    largest channel, 60·(b − r) + 120·C when green is, 60·(r − g) + 240·C otherwise (at a tie
    either formula gives the same hue), so the test is |N − hue·C| ≤ half_width·C after
    adding or subtracting 360·C to bring the difference within ±180·C. No division, no
    rounding: numpy and the compiled pass agree bit for bit. `hue_rule` gives a palette
    colour's rule (`protocol.palette`: hues at least 27° apart, so ±12° windows never overlap).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)
    hue: int = Field(ge=0, le=359)
    half_width: int = Field(default=12, ge=1, le=90)
    min_level: int = Field(default=90, ge=0, le=255)
    margin: int = Field(default=80, ge=1, le=255)


Rule = ColourThreshold | HueThreshold


def hue_rule(colour: str) -> HueThreshold:
    """The default hue rule of a palette colour (`protocol.palette`); `ValueError` otherwise."""
    return HueThreshold(hue=landmark_colour(colour).hue)


def _default_rules(colours: Sequence[str]) -> dict[str, Rule]:
    """Dominance for a configuration of red, green and blue only (the controller's default);
    hue for every colour otherwise, so that no two classes overlap."""
    if set(colours) <= set(COLOURS):
        return {c: ColourThreshold() for c in colours}
    return {c: hue_rule(c) for c in colours if c in PALETTE_NAMES}


class FeatureConfig(BaseModel):
    """Parameters of feature extraction; tune them for a real camera and lighting.

    `colours` are the classes, in the order of `CameraFeatures.blobs` and of `intensities()`
    (an EFSM dataset's channels), each a palette colour (`protocol.palette`); `thresholds`
    their rules. A colour without a rule gets the default: dominance (`ColourThreshold()`)
    when the colours are among red, green and blue, else its palette hue (`hue_rule`).
    `FeatureConfig()` is red, green and blue by dominance; `for_colours` orders a set of
    palette colours by hue."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    colours: tuple[str, ...] = Field(default=COLOURS, min_length=1)
    thresholds: dict[str, Rule] = Field(default_factory=lambda: _default_rules(COLOURS))
    #: readings at or below this count as nothing seen (the IR noise floor).
    proximity_floor: int = Field(default=0, ge=0, lt=MAX_READING)

    @model_validator(mode="before")
    @classmethod
    def _fill_rules(cls, data: Any) -> Any:
        if not isinstance(data, dict) or not isinstance(data.get("colours", COLOURS),
                                                        (tuple, list)):
            return data
        given = data.get("thresholds", {})
        if not isinstance(given, dict):
            return data
        return {**data, "thresholds": {**_default_rules(data.get("colours", COLOURS)),
                                       **given}}

    @model_validator(mode="after")
    def _known_colours(self) -> FeatureConfig:
        for c in self.colours:
            if c not in PALETTE_NAMES:
                raise ValueError(f"colours: unknown colour {c!r}; known: "
                                 f"{', '.join(PALETTE_NAMES)}")
        if len(set(self.colours)) != len(self.colours):
            raise ValueError(f"colours: {list(self.colours)} names a colour twice")
        extra = [c for c in self.thresholds if c not in self.colours]
        if extra:
            raise ValueError(f"thresholds: {extra} not among colours {list(self.colours)}")
        for c, rule in self.thresholds.items():
            if isinstance(rule, ColourThreshold) and c not in _CHANNEL:
                raise ValueError(f"thresholds.{c}: the dominance rule is for "
                                 f"{', '.join(COLOURS)} only; give {c} a hue rule")
        return self

    @classmethod
    def named(cls, colours: str | Iterable[str]) -> FeatureConfig:
        """The camera's colours as a user names them: palette names in a list or separated by
        commas ("red,yellow,green,blue"), in that order (red, green and blue alone keep the
        dominance rule, any other set is classified by hue). `ValueError` names a bad entry."""
        names = tuple(c.strip() for c in colours.split(",")) if isinstance(colours, str) \
            else tuple(colours)
        if not names:
            raise ValueError("name at least one colour; leave them out for red, green, blue")
        try:
            return cls(colours=names)
        except ValidationError as exc:  # the message without pydantic's and the field's prefix
            message = str(exc.errors()[0]["msg"]).removeprefix("Value error, ")
            raise ValueError(message.removeprefix("colours: ")) from None

    @classmethod
    def for_colours(cls, colours: Iterable[str]) -> FeatureConfig:
        """The default rules for these palette colours, ordered by hue (palette order)."""
        wanted = set(colours)
        for c in wanted:
            landmark_colour(c)  # a clear error for an unknown name
        return cls(colours=tuple(c for c in PALETTE_NAMES if c in wanted))

    def rule(self, colour: str) -> Rule:
        return self.thresholds[colour]


#: every palette colour by its hue rule: what tells an arena's landmark colours apart
PALETTE_CONFIG = FeatureConfig.for_colours(PALETTE_NAMES)


@dataclass(frozen=True, slots=True)
class ColourBlob:
    """Thresholded pixels of one colour. Centroid in [-1, 1]: x −1 left edge, +1 right edge;
    y −1 top, +1 bottom; both 0 when no pixel passed."""

    count: int
    fraction: float
    cx: float
    cy: float


#: the blob of a colour no pixel passed (one object: a frame seldom shows every colour)
NO_BLOB = ColourBlob(0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class CameraFeatures:
    blobs: dict[str, ColourBlob]  # one per configured colour, in `FeatureConfig.colours` order
    width: int
    height: int

    @property
    def colours(self) -> tuple[str, ...]:
        """The configured colours, in order."""
        return tuple(self.blobs)

    def intensities(self) -> tuple[float, ...]:
        """Each colour's fraction of the frame, in [0, 1], in `colours` order."""
        return tuple(b.fraction for b in self.blobs.values())

    def dominant(self, exclude: frozenset[str] = frozenset()) -> str | None:
        """The colour with most pixels (ignoring `exclude`), None when none has any."""
        best = max((c for c in self.blobs if c not in exclude),
                   key=lambda c: self.blobs[c].count, default=None)
        return best if best is not None and self.blobs[best].count > 0 else None


def check_frame(frame: Frame) -> None:
    """A camera frame is an H×W×3 uint8 RGB array (drivers guarantee it: anything else is a bug)."""
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"camera frame must be an H×W×3 uint8 RGB array, got shape "
                         f"{frame.shape} dtype {frame.dtype}")


def colour_mask(frame: Frame, colour: str, threshold: Rule) -> npt.NDArray[np.bool_]:
    """The pixels of `frame` (H×W×3 uint8 RGB) that `threshold` classifies as `colour`: the
    project's one pixel classifier. A dominance rule needs red, green or blue; a hue rule
    carries its hue, and `colour` must be a palette colour."""
    check_frame(frame)
    if isinstance(threshold, HueThreshold):
        landmark_colour(colour)
        return _hue_mask(frame, threshold)
    if colour not in _CHANNEL:
        raise ValueError(f"colour must be one of {', '.join(COLOURS)} for the dominance rule, "
                         f"got {colour!r}")
    ch = _CHANNEL[colour]
    own = frame[..., ch]
    others = np.maximum(frame[..., (ch + 1) % 3], frame[..., (ch + 2) % 3])
    # int16, so the difference of two uint8 channels cannot wrap
    mask: npt.NDArray[np.bool_] = (own >= threshold.min_level) & (
        own.astype(np.int16) - others.astype(np.int16) >= threshold.margin)
    if threshold.ratio > 0:
        # k·max(g, b) = max(k·g, k·b) (rounding is monotonic), so this is "r > k·g and r > k·b"
        mask &= own.astype(np.float32) > threshold.ratio * others.astype(np.float32)
    return mask


def _hue_mask(frame: Frame, rule: HueThreshold) -> npt.NDArray[np.bool_]:
    """`HueThreshold`'s test in int32 numpy (|N| ≤ 420·255: no overflow)."""
    px = frame.astype(np.int32)
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    top, low = px.max(axis=-1), px.min(axis=-1)
    chroma = top - low
    num = np.where(top == r, 60 * (g - b),
                   np.where(top == g, 60 * (b - r) + 120 * chroma, 60 * (r - g) + 240 * chroma))
    d = num - rule.hue * chroma
    d = np.where(d > 180 * chroma, d - 360 * chroma, d)
    d = np.where(d < -180 * chroma, d + 360 * chroma, d)
    mask: npt.NDArray[np.bool_] = (top >= rule.min_level) & (chroma >= rule.margin) & (
        np.abs(d) <= rule.half_width * chroma)
    return mask


def extract_features(frame: Frame, config: FeatureConfig | None = None) -> CameraFeatures:
    """Classify an H×W×3 uint8 RGB frame's pixels (`colour_mask`) into per-colour blobs, in
    one compiled pass (`controller.pixels`) when every colour's rule is an integer dominance
    rule, or when every one is a hue rule."""
    check_frame(frame)
    cfg = config or FeatureConfig()
    plan = _plan(cfg)
    if plan is None:
        return extract_features_reference(frame, cfg)
    colours, rows, kernel, rules = plan
    sums = np.empty((len(rules[0]), 3), dtype=np.int64)
    kernel(np.ascontiguousarray(frame), *rules, sums)
    height, width = frame.shape[:2]
    table = sums.tolist()
    blobs: dict[str, ColourBlob] = {}
    for colour, row in zip(colours, rows, strict=True):
        count, sum_x, sum_y = table[row]
        if count == 0:
            blobs[colour] = NO_BLOB
            continue
        # as `_blob`: pixel centres mapped so the image spans exactly [-1, 1]
        cx = (sum_x / count + 0.5) / width * 2.0 - 1.0
        cy = (sum_y / count + 0.5) / height * 2.0 - 1.0
        blobs[colour] = ColourBlob(count, count / (width * height), cx, cy)
    return CameraFeatures(blobs, width, height)


#: colours, the row of each in the compiled pass's sums, the pass, its arrays before the sums
#: (dominance, `colour_sums`: min levels and margins of red, green, blue; hue, `hue_sums`: min
#: levels, margins, hues, half widths, one per colour)
_Plan = tuple[tuple[str, ...], tuple[int, ...], Callable[..., None],
              tuple[npt.NDArray[np.int64], ...]]
_PLANS: dict[int, tuple[FeatureConfig, _Plan | None]] = {}


def _plan(cfg: FeatureConfig) -> _Plan | None:
    """The compiled pass for `cfg`, None if it has none (a ratio rule, or dominance and hue
    rules mixed); remembered per config object (the loop passes the same one every step)."""
    known = _PLANS.get(id(cfg))
    if known is not None and known[0] is cfg:
        return known[1]
    from controller.pixels import colour_sums, hue_sums  # numba loads on first use

    rules = [cfg.thresholds[c] for c in cfg.colours]
    plan: _Plan | None = None
    if all(isinstance(r, HueThreshold) for r in rules):
        hues = [r for r in rules if isinstance(r, HueThreshold)]
        plan = (cfg.colours, tuple(range(len(rules))), hue_sums, tuple(
            np.array(v, dtype=np.int64) for v in (
                [r.min_level for r in hues], [r.margin for r in hues], [r.hue for r in hues],
                [r.half_width for r in hues])))
    elif all(isinstance(r, ColourThreshold) and r.ratio == 0 for r in rules):
        by_channel = [cfg.thresholds.get(c, ColourThreshold()) for c in COLOURS]
        plan = (cfg.colours, tuple(_CHANNEL[c] for c in cfg.colours), colour_sums, (
            np.array([r.min_level for r in by_channel], dtype=np.int64),
            np.array([r.margin for r in by_channel], dtype=np.int64)))
    if len(_PLANS) > 64:  # configs made per call (e.g. the default) must not pile up
        _PLANS.clear()
    _PLANS[id(cfg)] = (cfg, plan)
    return plan


def extract_features_reference(frame: Frame, config: FeatureConfig | None = None
                               ) -> CameraFeatures:
    """`extract_features` by `colour_mask` in numpy: the reference the compiled passes are
    held to, bit for bit, and the path of float32 ratio rules and of mixed rules."""
    check_frame(frame)
    cfg = config or FeatureConfig()
    height, width = frame.shape[:2]
    ys, xs = np.mgrid[0:height, 0:width]
    blobs: dict[str, ColourBlob] = {}
    for colour in cfg.colours:
        mask = colour_mask(frame, colour, cfg.thresholds[colour])
        blobs[colour] = _blob(mask, xs, ys, width, height)
    return CameraFeatures(blobs, width, height)


def _blob(mask: npt.NDArray[np.bool_], xs: npt.NDArray[np.int_], ys: npt.NDArray[np.int_],
          width: int, height: int) -> ColourBlob:
    count = int(mask.sum())
    if count == 0:
        return NO_BLOB
    # Pixel centres mapped so the image spans exactly [-1, 1].
    cx = float((xs[mask].mean() + 0.5) / width * 2.0 - 1.0)
    cy = float((ys[mask].mean() + 0.5) / height * 2.0 - 1.0)
    return ColourBlob(count, count / (width * height), cx, cy)


def normalise_proximity(raw: Sequence[int] | npt.ArrayLike, floor: int = 0) -> FloatArray:
    """Raw proximity readings (0..1023, `docs/protocol.md`) to [0, 1]: (r − floor) / (1023 −
    floor), readings at or below `floor` (the IR noise floor) give 0; 1023 gives 1.

    A reading outside 0..1023 raises `ValueError`: every driver already guarantees the range
    (the codec validates replies against the command table), so such a value is a bug upstream
    and clamping it would hide that bug. The result is a read-only float64 array, one entry per
    reading, in the protocol's sensor order.
    """
    if not 0 <= floor < MAX_READING:
        raise ValueError(f"proximity floor must be within 0..{MAX_READING - 1}, got {floor}")
    if isinstance(raw, tuple) and raw and all(type(v) is int for v in raw) and \
            min(raw) >= 0 and max(raw) <= MAX_READING:
        # A driver's readings, checked and divided in Python: numpy's checks and three
        # whole-array operations cost more than eight divisions. The same numbers: r − floor
        # and the span are exact integers, and both int / int and float64 division give the
        # correctly rounded quotient of the same two values.
        span = MAX_READING - floor
        norm = np.array([(r - floor if r > floor else 0) / span for r in raw])
        norm.setflags(write=False)
        return norm
    values = np.array(raw, dtype=np.float64)
    if values.ndim != 1:
        raise ValueError(f"expected a sequence of proximity readings, got shape {values.shape}")
    if not np.all((values >= 0) & (values <= MAX_READING)):
        raise ValueError(f"proximity readings must be within 0..{MAX_READING}, got "
                         f"{values.tolist()}")
    # floor 0 divides by 1023 exactly as r / 1023 (x − 0 is x), the RL policy's inputs
    norm = np.maximum(values - floor, 0.0) / (MAX_READING - floor)
    norm.setflags(write=False)
    return norm


@dataclass(frozen=True, slots=True)
class Pose:
    """Dead-reckoned pose relative to where odometry started: mm, mm, rad (CCW)."""

    x: float
    y: float
    theta: float


INT32_SPAN = 1 << 32


def encoder_delta(new: int, old: int) -> int:
    """Pulses travelled between two int32 counter readings, across a wrap-around."""
    return (new - old + INT32_SPAN // 2) % INT32_SPAN - INT32_SPAN // 2


class Odometry:
    """Integrates encoder readings into a pose and a path length (mm).

    The protocol has no checksum, so a bit flip in a digit of an `h` reply still parses. Given
    the reading's time, a jump no wheel could make (beyond `max_speed` plus a margin) is
    rejected and counted, and the next plausible reading is integrated from the last good one.
    After `REANCHOR_AFTER` rejections in a row the counters are taken to have been reset (a
    `G` command), and the new reading becomes the reference without adding motion.
    """

    REANCHOR_AFTER = 3
    MARGIN = 1.5  # on the fastest possible wheel travel
    SLACK_PULSES = 20  # sensor refresh and timing jitter

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        self.pose = Pose(0.0, 0.0, 0.0)
        self.distance_mm = 0.0  # path length, always increasing
        self.rejected = 0  # implausible readings skipped
        self._last: tuple[int, int] | None = None
        self._last_t: float | None = None
        self._rejected_in_row = 0
        self._pulses_per_s = model.max_speed * 100.0  # the fastest wheel (pulses per 10 ms)

    def update(self, encoders: tuple[int, int], now: float | None = None) -> Pose:
        if self._last is not None:
            d_left = encoder_delta(encoders[0], self._last[0])
            d_right = encoder_delta(encoders[1], self._last[1])
            if now is not None and self._last_t is not None and not self._plausible(
                    d_left, d_right, now - self._last_t):
                self.rejected += 1
                self._rejected_in_row += 1
                if self._rejected_in_row < self.REANCHOR_AFTER:
                    return self.pose
                d_left = d_right = 0  # counters were reset: re-anchor, add no motion
            ds, dtheta = self.model.odometry_delta(d_left, d_right)
            mid = self.pose.theta + dtheta / 2.0  # midpoint rule: exact for constant curvature
            self.pose = Pose(self.pose.x + ds * math.cos(mid), self.pose.y + ds * math.sin(mid),
                             self.pose.theta + dtheta)
            self.distance_mm += abs(ds)
        self._rejected_in_row = 0
        self._last = encoders
        self._last_t = now
        return self.pose

    def reanchor(self) -> None:
        """Take the next reading as the new reference (the robot may have been reset)."""
        self._last = None
        self._last_t = None
        self._rejected_in_row = 0

    def _plausible(self, d_left: int, d_right: int, elapsed_s: float) -> bool:
        limit = (self._pulses_per_s * max(elapsed_s, 0.0) * self.MARGIN + self.SLACK_PULSES)
        return abs(d_left) <= limit and abs(d_right) <= limit


@dataclass(frozen=True, eq=False, slots=True)
class Observation:
    """Everything a behaviour, the control loop's observers and the RL policy see in one step.

    `cs` (the 8 colour sectors of the RL policy, `controller/rl/sensing.py`) is filled by
    whoever computes them (the RL stepper, `RLBehaviour`); `colour_sectors()` insists on them.
    """

    step: int
    time: float  # s since the loop started, on the loop's clock
    proximity: tuple[int, ...]  # raw, 0..1023
    encoders: tuple[int, int]  # pulses
    pose: Pose
    distance_mm: float  # path length since the loop started
    camera: CameraFeatures | None = None
    frame: Frame | None = None
    cs: FloatArray | None = None  # colour sectors, the chapter's units, left to right
    #: `proximity_norm` as given (a mirrored transition's, a test's); None: computed from
    #: `proximity` and `proximity_floor` on first use
    norm: FloatArray | None = None
    proximity_floor: int = 0  # the IR noise floor of `normalise_proximity`

    @property
    def proximity_norm(self) -> FloatArray:
        """`normalise_proximity(proximity, proximity_floor)`, [0, 1], unless given (`norm`).

        Why on first use: the EFSM agent's behaviours read the raw readings, and normalising
        them every control step was a twentieth of an in-process step."""
        norm = self.norm
        if norm is None:
            norm = normalise_proximity(self.proximity, self.proximity_floor)
            object.__setattr__(self, "norm", norm)  # a cache: the value is fixed by the fields
        return norm

    @classmethod
    def synthetic(cls, proximity_norm: npt.ArrayLike, cs: npt.ArrayLike | None = None,
                  ) -> Observation:
        """An observation of given normalised readings only (tests, mirrored transitions):
        step 0 at time 0, the raw readings are `proximity_norm` × 1023 rounded."""
        norm = np.array(proximity_norm, dtype=np.float64)
        norm.setflags(write=False)
        raw = tuple(round(v * MAX_READING) for v in norm.tolist())
        return cls(step=0, time=0.0, proximity=raw, norm=norm, encoders=(0, 0),
                   pose=Pose(0.0, 0.0, 0.0), distance_mm=0.0,
                   cs=None if cs is None else np.asarray(cs, dtype=np.float64))

    def colour_sectors(self) -> FloatArray:
        """`cs`, which the RL policy needs; an observation without them is a bug upstream."""
        if self.cs is None:
            raise ValueError(f"observation of step {self.step} has no colour sectors (cs): "
                             "compute them from the frame first")
        return self.cs

    @property
    def sum_cs(self) -> float:
        return float(self.colour_sectors().sum())
