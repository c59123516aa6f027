"""What the controller computes from raw sensor data — the same code on hardware and in simulation.

- proximity normalised to [0, 1] (0 = nothing seen, 1 = touching);
- odometry from the wheel encoders through the `RobotModel` (mm, rad), robust to int32 wrap;
- camera features: per colour (red, green, blue) the pixel count after thresholding, its
  fraction of the frame (the chapter's colour "intensity", in [0, 1]) and its centroid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from drivers.base import Frame
from protocol.robot_model import RobotModel

COLOURS: tuple[str, ...] = ("red", "green", "blue")
_CHANNEL = {"red": 0, "green": 1, "blue": 2}
MAX_READING = 1023


class ColourThreshold(BaseModel):
    """A pixel is of colour c when channel c >= `min_level` and exceeds both others by `margin`."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    min_level: int = Field(default=90, ge=0, le=255)
    margin: int = Field(default=50, ge=0, le=255)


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


def extract_features(frame: Frame, config: FeatureConfig | None = None) -> CameraFeatures:
    """Threshold an H×W×3 uint8 RGB frame into per-colour blobs."""
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"camera frame must be H×W×3 uint8, got shape {frame.shape} "
                         f"dtype {frame.dtype}")
    cfg = config or FeatureConfig()
    height, width = frame.shape[:2]
    pixels = frame.astype(np.int16)
    ys, xs = np.mgrid[0:height, 0:width]
    blobs: dict[str, ColourBlob] = {}
    for colour in COLOURS:
        th = cfg.thresholds.get(colour, ColourThreshold())
        ch = _CHANNEL[colour]
        others = np.maximum(pixels[..., (ch + 1) % 3], pixels[..., (ch + 2) % 3])
        mask = (pixels[..., ch] >= th.min_level) & (pixels[..., ch] - others >= th.margin)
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


def normalise_proximity(raw: tuple[int, ...], floor: int = 0) -> tuple[float, ...]:
    """Readings 0..1023 to [0, 1], readings <= floor to 0."""
    span = MAX_READING - floor
    return tuple(min(1.0, max(0.0, (r - floor) / span)) for r in raw)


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


@dataclass(frozen=True)
class Observation:
    """Everything a behaviour sees in one control step."""

    step: int
    time: float  # s since the loop started, on the loop's clock
    proximity: tuple[int, ...]  # raw, 0..1023
    proximity_norm: tuple[float, ...]  # [0, 1]
    encoders: tuple[int, int]  # pulses
    pose: Pose
    distance_mm: float  # path length since the loop started
    camera: CameraFeatures | None = None
    frame: Frame | None = None
