"""What the controller computes from raw sensor data — the same code on hardware and in simulation.

- proximity normalised to [0, 1] (0 = nothing seen, 1 = touching), `normalise_proximity`;
- odometry from the wheel encoders through the `RobotModel` (mm, rad), robust to int32 wrap;
- the one pixel classifier (`colour_mask`, rule in `ColourThreshold`), used by the camera
  features below, by the RL colour sectors (`controller/rl/sensing.py`) and by the simulator's
  camera calibration test (`tests/sim/test_world_camera.py`);
- camera features: per colour (red, green, blue) the pixel count after thresholding, its
  fraction of the frame (the chapter's colour "intensity", in [0, 1]) and its centroid;
- `Observation`, the one record of a control step that behaviours, the loop and RL all use.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from drivers.base import Frame
from protocol.robot_model import RobotModel

COLOURS: tuple[str, ...] = ("red", "green", "blue")
_CHANNEL = {"red": 0, "green": 1, "blue": 2}
MAX_READING = 1023  # proximity, docs/protocol.md
FloatArray = npt.NDArray[np.float64]


class ColourThreshold(BaseModel):
    """The pixel classifier's rule: a pixel is of colour c when its channel c

    - is at least `min_level`,
    - exceeds each of the two other channels by at least `margin` (integer difference), and
    - when `ratio` > 0, exceeds `ratio` times each of them (strictly, in float32: the RL
      colour sectors' rule, `RLConfig.red_min` / `red_ratio`).

    The defaults are the controller's (camera features, EFSM branching points); RL uses
    `min_level=100, margin=0, ratio=1.6`.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)
    min_level: int = Field(default=90, ge=0, le=255)
    margin: int = Field(default=50, ge=0, le=255)
    ratio: float = Field(default=0.0, ge=0.0, allow_inf_nan=False)


class FeatureConfig(BaseModel):
    """Parameters of feature extraction; tune them for a real camera and lighting."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    thresholds: dict[str, ColourThreshold] = Field(
        default_factory=lambda: {c: ColourThreshold() for c in COLOURS})
    #: readings at or below this count as nothing seen (the IR noise floor).
    proximity_floor: int = Field(default=0, ge=0, lt=MAX_READING)


@dataclass(frozen=True)
class ColourBlob:
    """Thresholded pixels of one colour. Centroid in [-1, 1]: x −1 left edge, +1 right edge;
    y −1 top, +1 bottom; both 0 when no pixel passed."""

    count: int
    fraction: float
    cx: float
    cy: float


@dataclass(frozen=True)
class CameraFeatures:
    blobs: dict[str, ColourBlob]
    width: int
    height: int

    def intensities(self) -> tuple[float, float, float]:
        """(red, green, blue) fractions of the frame, each in [0, 1]."""
        return tuple(self.blobs[c].fraction for c in COLOURS)  # type: ignore[return-value]

    def dominant(self, exclude: frozenset[str] = frozenset()) -> str | None:
        """The colour with most pixels (ignoring `exclude`), None when none has any."""
        best = max((c for c in COLOURS if c not in exclude),
                   key=lambda c: self.blobs[c].count, default=None)
        return best if best is not None and self.blobs[best].count > 0 else None


def check_frame(frame: Frame) -> None:
    """A camera frame is an H×W×3 uint8 RGB array (drivers guarantee it: anything else is a bug)."""
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"camera frame must be an H×W×3 uint8 RGB array, got shape "
                         f"{frame.shape} dtype {frame.dtype}")


def colour_mask(frame: Frame, colour: str, threshold: ColourThreshold) -> npt.NDArray[np.bool_]:
    """The pixels of `frame` (H×W×3 uint8 RGB) that `threshold` classifies as `colour`
    (red, green or blue): the project's one pixel classifier."""
    check_frame(frame)
    if colour not in _CHANNEL:
        raise ValueError(f"colour must be one of {', '.join(COLOURS)}, got {colour!r}")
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


def extract_features(frame: Frame, config: FeatureConfig | None = None) -> CameraFeatures:
    """Classify an H×W×3 uint8 RGB frame's pixels (`colour_mask`) into per-colour blobs, in
    one compiled pass (`controller.pixels`) when every colour's rule is the integer one."""
    check_frame(frame)
    cfg = config or FeatureConfig()
    rules = _integer_rules(cfg)
    if rules is None:
        return extract_features_reference(frame, cfg)
    from controller.pixels import colour_sums  # numba loads on first use, not on import

    sums = np.empty((3, 3), dtype=np.int64)
    colour_sums(np.ascontiguousarray(frame), rules[0], rules[1], sums)
    height, width = frame.shape[:2]
    blobs: dict[str, ColourBlob] = {}
    for colour, (count, sum_x, sum_y) in zip(COLOURS, sums.tolist(), strict=True):
        if count == 0:
            blobs[colour] = ColourBlob(0, 0.0, 0.0, 0.0)
            continue
        # as `_blob`: pixel centres mapped so the image spans exactly [-1, 1]
        cx = (sum_x / count + 0.5) / width * 2.0 - 1.0
        cy = (sum_y / count + 0.5) / height * 2.0 - 1.0
        blobs[colour] = ColourBlob(count, count / (width * height), cx, cy)
    return CameraFeatures(blobs, width, height)


_RULES: dict[int, tuple[FeatureConfig, tuple[npt.NDArray[np.int64], ...] | None]] = {}


def _integer_rules(cfg: FeatureConfig) -> tuple[npt.NDArray[np.int64], ...] | None:
    """(min levels, margins) of red, green, blue for the compiled pass, None if a rule has a
    ratio; remembered per config object (the loop passes the same one every step)."""
    known = _RULES.get(id(cfg))
    if known is not None and known[0] is cfg:
        return known[1]
    rules = [cfg.thresholds.get(colour, ColourThreshold()) for colour in COLOURS]
    arrays = None if any(r.ratio > 0 for r in rules) else (
        np.array([r.min_level for r in rules], dtype=np.int64),
        np.array([r.margin for r in rules], dtype=np.int64))
    if len(_RULES) > 64:  # configs made per call (e.g. the default) must not pile up
        _RULES.clear()
    _RULES[id(cfg)] = (cfg, arrays)
    return arrays


def extract_features_reference(frame: Frame, config: FeatureConfig | None = None
                               ) -> CameraFeatures:
    """`extract_features` by `colour_mask` in numpy: the reference the compiled pass is held
    to, bit for bit, and the path of float32 ratio rules."""
    check_frame(frame)
    cfg = config or FeatureConfig()
    height, width = frame.shape[:2]
    ys, xs = np.mgrid[0:height, 0:width]
    blobs: dict[str, ColourBlob] = {}
    for colour in COLOURS:
        mask = colour_mask(frame, colour, cfg.thresholds.get(colour, ColourThreshold()))
        blobs[colour] = _blob(mask, xs, ys, width, height)
    return CameraFeatures(blobs, width, height)


def _blob(mask: npt.NDArray[np.bool_], xs: npt.NDArray[np.int_], ys: npt.NDArray[np.int_],
          width: int, height: int) -> ColourBlob:
    count = int(mask.sum())
    if count == 0:
        return ColourBlob(0, 0.0, 0.0, 0.0)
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
        # A driver's readings, checked in Python: numpy's checks cost more than the division.
        # Without a floor, max(r − 0, 0) is r itself, so r / 1023 is the same number.
        values = np.array(raw, dtype=np.float64)
        norm = values / MAX_READING if floor == 0 else \
            np.maximum(values - floor, 0.0) / (MAX_READING - floor)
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


@dataclass(frozen=True)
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
        limit = (self.model.max_speed * 100.0 * max(elapsed_s, 0.0) * self.MARGIN
                 + self.SLACK_PULSES)
        return abs(d_left) <= limit and abs(d_right) <= limit


@dataclass(frozen=True, eq=False)
class Observation:
    """Everything a behaviour, the control loop's observers and the RL policy see in one step.

    `cs` (the 8 colour sectors of the RL policy, `controller/rl/sensing.py`) is filled by
    whoever computes them (the RL stepper, `RLBehaviour`); `colour_sectors()` insists on them.
    """

    step: int
    time: float  # s since the loop started, on the loop's clock
    proximity: tuple[int, ...]  # raw, 0..1023
    proximity_norm: FloatArray  # `normalise_proximity(proximity, floor)`, [0, 1]
    encoders: tuple[int, int]  # pulses
    pose: Pose
    distance_mm: float  # path length since the loop started
    camera: CameraFeatures | None = None
    frame: Frame | None = None
    cs: FloatArray | None = None  # colour sectors, the chapter's units, left to right

    @classmethod
    def synthetic(cls, proximity_norm: npt.ArrayLike, cs: npt.ArrayLike | None = None,
                  ) -> Observation:
        """An observation of given normalised readings only (tests, mirrored transitions):
        step 0 at time 0, the raw readings are `proximity_norm` × 1023 rounded."""
        norm = np.array(proximity_norm, dtype=np.float64)
        norm.setflags(write=False)
        raw = tuple(round(v * MAX_READING) for v in norm.tolist())
        return cls(step=0, time=0.0, proximity=raw, proximity_norm=norm, encoders=(0, 0),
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
