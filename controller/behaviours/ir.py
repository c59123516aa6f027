"""Proximity readings turned into distances (mm) through the `RobotModel`'s IR table.

Behaviours reason in millimetres of clearance so one parameter set serves every preset; the
inversion uses the table's points (piecewise linear), which is what the manual publishes.
"""

from __future__ import annotations

import bisect
import math

from protocol.robot_model import RobotModel

RIGHT_SENSORS = (4, 5)  # −45°, −90°
LEFT_SENSORS = (0, 1)  # +90°, +45°
FRONT_SENSORS = (2, 3)  # ±10°


class IRGeometry:
    def __init__(self, model: RobotModel) -> None:
        self.model = model
        table = sorted(model.ir.table, key=lambda p: p[1])  # by reading, increasing
        # Python floats, not numpy arrays: a behaviour asks a few times per control step, and
        # numpy's per-call and per-scalar costs were most of each answer (the same float64
        # arithmetic either way).
        self._readings = [float(r) for _, r in table]
        self._dists = [float(d) for d, _ in table]
        self._min_reading = self._readings[0]
        self._poses = model.ir_sensors
        #: per sensor (x, y, cos, sin) of its mounting, the body frame's mm
        self._mounts = [(p.x_mm, p.y_mm, math.cos(math.radians(p.angle_deg)),
                         math.sin(math.radians(p.angle_deg))) for p in self._poses]

    def distance(self, reading: int) -> float | None:
        """mm from the sensor to a white surface; None when the reading shows nothing."""
        if reading <= self._min_reading:
            return None
        # Flat parts of the table (equal readings) resolve to their farthest distance.
        idx = bisect.bisect_left(self._readings, reading)
        if idx >= len(self._readings):
            return self._dists[-1]
        r0, r1 = self._readings[idx - 1], self._readings[idx]
        d0, d1 = self._dists[idx - 1], self._dists[idx]
        if r1 == r0:
            return max(d0, d1)
        return float(d0 + (reading - r0) / (r1 - r0) * (d1 - d0))  # a float for numpy ints too

    def _reach(self, i: int, reading: int) -> tuple[float, float] | None:
        """Where sensor i's hit point lies in the body frame (x forward, y left), mm."""
        d = self.distance(reading)
        if d is None:
            return None
        x, y, cos_a, sin_a = self._mounts[i]
        return x + d * cos_a, y + d * sin_a

    def right_clearance(self, proximity: tuple[int, ...]) -> float | None:
        """Gap between the body's right side and a wall parallel to the heading, mm."""
        gaps = [-p[1] - self.model.body_radius_mm
                for i in RIGHT_SENSORS if (p := self._reach(i, proximity[i])) is not None]
        return min(gaps) if gaps else None

    def front_clearance(self, proximity: tuple[int, ...]) -> float | None:
        """Gap between the body's front and an obstacle ahead, mm."""
        gaps = [p[0] - self.model.body_radius_mm
                for i in FRONT_SENSORS if (p := self._reach(i, proximity[i])) is not None]
        return min(gaps) if gaps else None

    def nearest_ahead(self, proximity: tuple[int, ...]) -> float | None:
        """Shortest distance any forward-facing sensor (±45°, ±10°) reports, mm."""
        seen = [d for i in (1, 2, 3, 4) if (d := self.distance(proximity[i])) is not None]
        return min(seen) if seen else None

    def nearest_side(self, proximity: tuple[int, ...]) -> float | None:
        """Shortest distance the side sensors (±90°) report, mm."""
        seen = [d for i in (0, 5) if (d := self.distance(proximity[i])) is not None]
        return min(seen) if seen else None
