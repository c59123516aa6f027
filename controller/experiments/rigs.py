"""The drivers a behaviour runs on, and random free poses in an arena.

The one place (with `rl.sim_session` and `efsm.sim_truth`) that decides between the in-process
simulator and a serial robot; the simulator is imported only on the branch that builds it.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from controller.experiments.errors import InputError

if TYPE_CHECKING:
    from controller.config import KheperaSettings
    from controller.features import FeatureConfig
    from drivers.base import Camera, Robot
    from sim_backend.arena import Arena

log = logging.getLogger(__name__)
#: how long closing one driver may take
CLOSE_TIMEOUT_S = 1.0  # as the control loop's own (a dead port must not hold the exit)


@dataclass
class Rig:
    """The drivers `run` built, and where they came from (for messages)."""

    robot: Robot
    camera: Camera | None
    source: str
    world: Any = None  # the simulated world, when there is one (it counts collisions)
    #: the camera's colours and rules: the arena's in simulation (`arena_features`), else None
    #: (the default, red, green and blue)
    features: FeatureConfig | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @contextlib.asynccontextmanager
    async def opened(self) -> AsyncIterator[Rig]:
        """The robot, then the camera, opened for the block and closed after it. A driver that
        does not open raises its own error before anything moved (nothing to stop); give the
        rig to a `ControlLoop(open_drivers=False)`, which stops the motors on every exit."""
        await self.robot.open()
        try:
            if self.camera is not None:
                await self.camera.open()
            try:
                yield self
            finally:
                if self.camera is not None:
                    await _close(self.camera)
        finally:
            await _close(self.robot)


async def _close(driver: Robot | Camera) -> None:
    # Closing runs on the way out of another error (or after the stop): it must not mask it.
    try:
        await asyncio.wait_for(driver.close(), CLOSE_TIMEOUT_S)
    except Exception as exc:
        log.warning("closing %s failed: %s", type(driver).__name__, exc)


def build_rig(sim: str | None, settings: KheperaSettings, robot_given: bool, seed: int,
              want_camera: bool) -> Rig:
    """`sim` (an arena) runs in process and wins over a port from the config file or the
    environment; otherwise the settings' port, with its camera, baud, timeout and retries.
    Nothing is opened yet."""
    if sim is None and settings.port is None:
        raise InputError("give exactly one of --sim ARENA or --port URL "
                         "(or `port` in the --config file)")
    user_features = camera_features(settings.colours) if settings.colours else None
    if sim is not None:
        from drivers.sim import SimCamera, SimRobot
        from protocol.robot_model import load_robot_model
        from sim_backend.arena import load_arena
        from sim_backend.world import World

        # The arena names the robot it was built for; a robot set by the user beats it.
        model = load_robot_model(settings.robot) if robot_given else None
        world = World(load_arena(sim), model=model, seed=seed)
        sim_robot = SimRobot(world, seed=seed)
        # As with the robot: colours set by the user beat the arena's.
        return Rig(sim_robot, SimCamera(world) if want_camera else None, f"sim:{sim}", world,
                   features=user_features or arena_features(world.arena))
    from drivers.camera import OpenCVCamera
    from drivers.serial import SerialRobot

    port = settings.port
    assert port is not None
    serial_robot = SerialRobot(port, model=settings.robot, baud=settings.baud,
                               timeout=settings.reply_timeout_s, retries=settings.retries)
    camera = OpenCVCamera(settings.camera) if settings.camera is not None else None
    return Rig(serial_robot, camera, port, features=user_features)


def camera_features(colours: Sequence[str] | str) -> FeatureConfig:
    """`FeatureConfig.named(colours)`, a bad name an `InputError` (a user's option)."""
    from controller.features import FeatureConfig

    try:
        return FeatureConfig.named(colours)
    except ValueError as exc:
        raise InputError(f"colours: {exc}") from None


def arena_features(arena: Arena) -> FeatureConfig:
    """The camera's colours in a simulated arena: the landmark palette's colours
    (`protocol.palette`) its objects are painted in, each object's colour classified by hue
    (`features.PALETTE_CONFIG`). When they are among red, green and blue (every shipped
    arena, every generated one of K <= 3), the default `FeatureConfig()` (red, green and
    blue by dominance: the runs of before the palette); otherwise those colours by hue."""
    from controller.experiments.efsm import landmarks
    from controller.features import COLOURS, PALETTE_CONFIG, FeatureConfig

    painted = {colour for _, colour in landmarks(arena, PALETTE_CONFIG)}
    if painted <= set(COLOURS):
        return FeatureConfig()
    return FeatureConfig.for_colours(painted)


def free_pose(arena: Arena, radius: float, rng: np.random.Generator,
              clearance: float = 5.0) -> tuple[float, float, float]:
    """A uniformly random pose whose body keeps `clearance` from every wall and object."""
    x0, y0, x1, y1 = arena.bounds()
    margin = radius + clearance
    for _ in range(10_000):
        x, y = rng.uniform(x0 + margin, x1 - margin), rng.uniform(y0 + margin, y1 - margin)
        if any(math.hypot(o.x - x, o.y - y) < o.radius + margin for o in arena.objects):
            continue
        if any(_segment_distance(x, y, w.x1, w.y1, w.x2, w.y2) < margin for w in arena.walls):
            continue
        return x, y, float(rng.uniform(-math.pi, math.pi))
    raise InputError(f"arena {arena.name!r} has no free space for a robot of radius {radius}")


def _segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    dx, dy = bx - ax, by - ay
    t = max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)))
    return math.hypot(px - ax - t * dx, py - ay - t * dy)
