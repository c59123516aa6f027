"""Stepping a Robot + Camera at the control period, the same on every driver.

One step: command the wheels, wait for the next slot on the robot's clock (in simulation that
runs the world; on hardware it is real time), then read proximity + encoders (pipelined) and a
camera frame; cs from the frame, or in the chapter's mode from the simulator's colour range
rays (`RLConfig.cs_source`). The timing is the control loop's own (`controller.loop.Pacer`):
a late step skips to the next slot of the period grid, no burst of catch-up steps. The caller
must stop the motors on every exit path (`stopped` does it).
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.features import Observation, Odometry, Pose
from controller.loop import Pacer
from controller.rl.config import RLConfig
from controller.rl.sensing import ColourSectors, colour_sectors
from drivers.base import Camera, Frame, Robot
from protocol.errors import KheperaError


class ColourSourceError(KheperaError, ValueError):
    """cs from the colour range rays asked of a robot that has none (not a simulated one)."""


@dataclass(frozen=True)
class Sensed:
    """What one step read: the observation (with its colour sectors) for policy and behaviours."""

    obs: Observation
    frame: Frame
    pose: Pose  # odometry
    forward_mm: float  # signed distance travelled during the last step (odometry)


class Stepper:
    def __init__(self, robot: Robot, camera: Camera, config: RLConfig) -> None:
        # the chapter's colour "range sensors" exist only in the simulated world
        self._range = getattr(robot, "world", None) if config.cs_source == "range" else None
        if config.cs_source == "range" and not callable(getattr(self._range, "colour_range",
                                                                 None)):
            raise ColourSourceError(f"cs_source 'range' (the chapter's colour range rays) "
                                    f"needs a simulated robot, got a {type(robot).__name__}")
        self.robot = robot
        self.camera = camera
        self.config = config
        self.period = robot.model.control_period_s
        self.pacer = Pacer(robot.clock, self.period)
        self.odometry = Odometry(robot.model)
        self.steps = 0
        self._start = 0.0
        self._sectors: ColourSectors | None = None

    @property
    def missed(self) -> int:
        """Steps that ended after the next one's slot (each skipped to the next slot)."""
        return self.pacer.missed

    def cs(self, frame: Frame) -> npt.NDArray[np.float64]:
        cfg = self.config
        if self._range is not None:
            return np.asarray(self._range.colour_range(), dtype=np.float64)
        if self._sectors is None or self._sectors.width != frame.shape[1]:
            fov = self.robot.model.camera.fov_deg
            self._sectors = ColourSectors(frame.shape[1], fov, cfg.colour_arc_deg)
        return colour_sectors(frame, self._sectors, cfg.red_min, cfg.red_ratio, cfg.cs_per_pixel)

    async def start(self) -> Sensed:
        self._start = self.pacer.start()
        return await self._sense()

    async def step(self, left: int, right: int) -> Sensed:
        await self.robot.set_speed(left, right)
        await self.pacer.wait()
        self.steps += 1
        return await self._sense()

    async def _sense(self) -> Sensed:
        sensing = await self.robot.sense()
        frame = await self.camera.grab()
        before = self.odometry.distance_mm
        old = self.odometry.pose
        pose = self.odometry.update(sensing.encoders)
        travelled = self.odometry.distance_mm - before
        heading = np.array([np.cos(old.theta), np.sin(old.theta)])
        sign = 1.0 if float(np.dot([pose.x - old.x, pose.y - old.y], heading)) >= 0 else -1.0
        obs = Observation(
            step=self.steps, time=self.robot.clock.now() - self._start,
            proximity=tuple(sensing.proximity),
            encoders=sensing.encoders, pose=pose, distance_mm=self.odometry.distance_mm,
            camera=None, frame=frame, cs=self.cs(frame))
        return Sensed(obs, frame, pose, sign * travelled)


@asynccontextmanager
async def stopped(robot: Robot) -> AsyncIterator[Robot]:
    """Open the robot and stop its motors on every way out (normal, exception, cancellation)."""
    async with robot:
        try:
            yield robot
        finally:
            await robot.stop()
