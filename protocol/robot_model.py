"""What converts protocol units to the world: one pydantic model, presets as JSON files.

World units are millimetres, seconds and radians. The chapter's RL robot (`chapter-rl`) lives in
abstract "units"; they are treated as millimetres so one code path serves every preset.
Speeds are in protocol units: 1 unit = 1 pulse per 10 ms.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from protocol.datafiles import read_named_json, validation_message
from protocol.errors import KheperaError

PULSE_SLOTS_PER_S = 100.0  # the speed unit is pulses per 10 ms


class SensorPose(BaseModel):
    """A sensor on the body: position (x forward, y left, mm) and facing (deg, CCW)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    x_mm: float
    y_mm: float
    angle_deg: float


class IRResponse(BaseModel):
    """Reading as a function of the distance from the sensor to a white surface."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    #: (distance mm, reading) points, distance increasing, reading non-increasing.
    table: list[tuple[float, float]]
    #: "linear": piecewise linear through the points (the chapter's ps(d)); "fit": a smooth
    #: curve fitted to the points (the Khepera manual's white-paper table).
    interpolation: Literal["linear", "fit"] = "fit"
    range_mm: float = Field(gt=0, description="beyond this the sensor sees nothing")
    noise_sigma: float = Field(default=0.0, ge=0, description="Gaussian noise, reading units")
    rays: int = Field(default=3, ge=1, description="rays cast per sensor")
    spread_deg: float = Field(default=15.0, ge=0, description="half-angle of the ray fan")

    @model_validator(mode="after")
    def _monotone(self) -> IRResponse:
        if len(self.table) < 2:
            raise ValueError("ir table needs at least two points")
        distances = [d for d, _ in self.table]
        readings = [r for _, r in self.table]
        if distances != sorted(distances) or len(set(distances)) != len(distances):
            raise ValueError("ir table distances must increase")
        if any(b > a for a, b in itertools.pairwise(readings)):
            raise ValueError("ir table readings must not increase with distance")
        return self


class CameraModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    width: int = Field(default=80, gt=0)
    height: int = Field(default=60, gt=0)
    fov_deg: float = Field(default=60.0, gt=0, lt=180)
    mount_height_mm: float = Field(default=30.0, gt=0)
    noise_sigma: float = Field(default=4.0, ge=0, description="Gaussian noise per channel, 0..255")


class AmbientModel(BaseModel):
    """Ambient light readings: `dark` with no lamp near, lower facing a lamp (docs/protocol.md)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    dark: float = Field(default=500.0, ge=0, le=1023)
    noise_sigma: float = Field(default=5.0, ge=0, description="Gaussian noise, reading units")


class ColourRangeModel(BaseModel):
    """The chapter's colour "range sensors": rays over an arc, grouped into `groups` values
    cs = scale · Σ 1/d over each group of adjacent rays (d from the robot centre)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    rays: int = Field(default=24, gt=0)
    arc_deg: float = Field(default=160.0, gt=0, le=360)
    groups: int = Field(default=8, gt=0)
    scale: float = Field(default=25.0 / 3.0, gt=0)

    @model_validator(mode="after")
    def _divisible(self) -> ColourRangeModel:
        if self.rays % self.groups:
            raise ValueError("colour_range.rays must be a multiple of colour_range.groups")
        return self


class RobotModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str
    body_radius_mm: float = Field(gt=0)
    wheel_base_mm: float = Field(gt=0)
    mm_per_pulse: float = Field(gt=0)
    max_speed: int = Field(default=127, gt=0, le=127)
    control_period_s: float = Field(default=0.05, gt=0)
    ir_sensors: list[SensorPose] = Field(min_length=8, max_length=8)
    ir: IRResponse
    wheel_speed_noise: float = Field(default=0.05, ge=0, lt=1,
                                     description="uniform ±fraction applied to wheel speeds")
    camera: CameraModel = CameraModel()
    ambient: AmbientModel = AmbientModel()
    colour_range: ColourRangeModel = ColourRangeModel()

    @property
    def speed_unit_mm_s(self) -> float:
        """mm/s for one protocol speed unit (8 mm/s on a Khepera II)."""
        return self.mm_per_pulse * PULSE_SLOTS_PER_S

    def speed_to_mm_s(self, units: float) -> float:
        return units * self.speed_unit_mm_s

    def mm_s_to_speed(self, mm_s: float) -> int:
        # Comparisons, not max/min, and the unit's product here: a behaviour converts two
        # speeds every control step (the same numbers: the same product and rounding).
        units = round(mm_s / (self.mm_per_pulse * PULSE_SLOTS_PER_S))
        limit = self.max_speed
        return -limit if units < -limit else (limit if units > limit else units)

    def pulses_to_mm(self, pulses: float) -> float:
        return pulses * self.mm_per_pulse

    def turn_pulses(self, angle_rad: float) -> float:
        """Pulses each wheel travels (in opposite senses) for a turn in place by angle_rad."""
        return angle_rad * self.wheel_base_mm / 2.0 / self.mm_per_pulse

    def odometry_delta(self, d_left: float, d_right: float) -> tuple[float, float]:
        """(distance mm, heading change rad) from encoder deltas in pulses."""
        left = self.pulses_to_mm(d_left)
        right = self.pulses_to_mm(d_right)
        return (left + right) / 2.0, (right - left) / self.wheel_base_mm


PRESETS = ("khepera2", "khepera1", "chapter-rl")


class RobotModelError(KheperaError, ValueError):
    """A preset name that does not exist or a preset file that does not validate."""


def load_robot_model(name_or_path: str | Path) -> RobotModel:
    """A shipped preset by name, or a JSON file a user wrote."""
    data, source = read_named_json(name_or_path, package="protocol", folder="presets",
                                   shipped=PRESETS, what="robot preset", error=RobotModelError)
    try:
        return RobotModel.model_validate(data)
    except ValidationError as exc:
        raise RobotModelError(validation_message(exc, source)) from None

