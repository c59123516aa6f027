"""Proximity-only behaviours: Braitenberg obstacle avoidance and right-wall following."""

from __future__ import annotations

import math
from collections.abc import Sequence

from controller.behaviours.base import Behaviour, WheelCommand
from controller.behaviours.ir import IRGeometry
from controller.features import Observation
from protocol.robot_model import RobotModel

# Gains per sensor (0 left … 5 right, 6/7 rear) on the normalised readings. FORWARD, in multiples
# of the cruise speed, slows both wheels for obstacles ahead; TURN, in multiples of `turn_rad_s`,
# is a turn rate (> 0 turns right) away from the nearer side. TURN's front pair is unequal on
# purpose: a wall met head-on (equal front readings) turns the robot left — a symmetric vehicle
# would stall in front of it — which leaves the wall on its right, where find-wall wants it.
BRAITENBERG_FORWARD: tuple[float, ...] = (-0.4, -1.2, -1.5, -1.5, -1.2, -0.4, 0.0, 0.0)
BRAITENBERG_TURN: tuple[float, ...] = (1.0, 3.0, 2.0, -6.0, -3.0, -1.0, 0.0, 0.0)


def cruise_speed_mm_s(model: RobotModel) -> float:
    """A default forward speed: about one body radius per second, at least 3 speed units."""
    return max(model.body_radius_mm * 1.2, 3 * model.speed_unit_mm_s)


class Braitenberg(Behaviour):
    """Wheel speeds linear in the normalised proximity values n plus an offset (the cruise
    speed v): forward = v·(1 + Σ F·n), turn rate ω = turn_rad_s·Σ T·n, wheels = forward ± ω·b/2
    (b the wheel base). Turn gains are rates, not speeds, so small and large robots agree."""

    name = "braitenberg"

    def __init__(self, model: RobotModel, cruise_mm_s: float | None = None,
                 turn_rad_s: float = 1.6, forward: Sequence[float] = BRAITENBERG_FORWARD,
                 turn: Sequence[float] = BRAITENBERG_TURN) -> None:
        super().__init__(model)
        if len(forward) != 8 or len(turn) != 8:
            raise ValueError(f"braitenberg needs 8 gains each, got {len(forward)}, {len(turn)}")
        self.cruise = cruise_mm_s if cruise_mm_s is not None else cruise_speed_mm_s(model)
        self.turn_rad_s = turn_rad_s
        self.forward, self.turn = tuple(forward), tuple(turn)

    def step(self, obs: Observation) -> WheelCommand:
        n = obs.proximity_norm
        speed = self.cruise * (1.0 + sum(g * v for g, v in zip(self.forward, n, strict=True)))
        rate = self.turn_rad_s * sum(g * v for g, v in zip(self.turn, n, strict=True))
        half = rate * self.model.wheel_base_mm / 2.0
        # Never reverse (the rear is not watched). Where forward motion stalls, turn left on
        # the spot, always left: a sign that follows the readings can dither in a narrow place.
        unit = self.model.speed_unit_mm_s
        if speed < unit:
            speed, half = 0.0, -max(unit, abs(half))
        return WheelCommand.from_mm_s(self.model, speed + half, speed - half)


class WallFollow(Behaviour):
    """Keep a wall on the right at `gap_mm` from the body: a PD controller on the right-side
    clearance, a left turn that grows as the front closes in, and an arc to the right to find
    the wall again after an outside corner. With no wall seen for longer than a corner takes it
    drives straight on until it meets one."""

    name = "wall-follow"

    def __init__(self, model: RobotModel, cruise_mm_s: float | None = None,
                 gap_mm: float | None = None, kp: float = 0.12, kd: float = 0.01,
                 max_turn_rad_s: float = 2.5, arc_rad_s: float | None = None) -> None:
        super().__init__(model)
        self.ir = IRGeometry(model)
        self.cruise = cruise_mm_s if cruise_mm_s is not None else cruise_speed_mm_s(model)
        sensor_reach = model.ir.range_mm
        self.gap = gap_mm if gap_mm is not None else 0.35 * sensor_reach
        self.front_slow = 0.6 * sensor_reach  # start turning away from a wall ahead
        self.front_stop = 0.3 * sensor_reach  # turn in place
        self.kp, self.kd = kp, kd
        self.max_turn = max_turn_rad_s
        # Around an outside corner: an arc that keeps the body about `gap` off the corner.
        self.arc = arc_rad_s if arc_rad_s is not None else \
            self.cruise / (model.body_radius_mm + self.gap)
        # Arc length of a quarter turn around an outside corner, with margin.
        self.corner_mm = 1.5 * math.pi / 2 * (model.body_radius_mm + self.gap)
        self.reset()

    def reset(self) -> None:
        self._last_gap: float | None = None
        self._last_time: float | None = None
        self._seen_at_mm: float | None = None  # odometer reading when a wall was last seen
        self._phase = "search"

    @property
    def phase(self) -> str:
        return self._phase

    def step(self, obs: Observation) -> WheelCommand:
        gap = self.ir.right_clearance(obs.proximity)
        front = self.ir.front_clearance(obs.proximity)
        dt = self.model.control_period_s
        if self._last_time is not None and obs.time > self._last_time:
            dt = obs.time - self._last_time
        self._last_time = obs.time
        speed = self.cruise
        if front is not None and front < self.front_stop:
            self._phase, turn, speed = "corner", -self.max_turn, 0.0
        elif gap is None:
            lost = self._seen_at_mm is not None and \
                obs.distance_mm - self._seen_at_mm < self.corner_mm
            self._phase, turn = ("corner-out", self.arc) if lost else ("search", 0.0)
        else:
            self._seen_at_mm = obs.distance_mm
            self._phase = "follow"
            rate = 0.0 if self._last_gap is None else (gap - self._last_gap) / dt
            turn = self.kp * (gap - self.gap) + self.kd * rate
        if front is not None and front >= self.front_stop and front < self.front_slow:
            share = (self.front_slow - front) / (self.front_slow - self.front_stop)
            turn -= share * self.max_turn
            speed *= 1.0 - 0.5 * share
        self._last_gap = gap
        turn = max(-self.max_turn, min(self.max_turn, turn))
        # turn > 0 is clockwise (towards the right wall): left wheel faster.
        half = turn * self.model.wheel_base_mm / 2.0
        return WheelCommand.from_mm_s(self.model, speed + half, speed - half)
