"""The simulator side of the page: its controls, a watched in-process run's clock, and the
snapshots of `khepera sim` (which has no control loop of its own).

- `PacedClock` wraps an in-process simulator's clock (`drivers.sim.SimClock`, as fast as the
  CPU allows) so that a watched run goes at `speed` × real time, and can be paused and stepped
  one control period at a time. The loop's deadlines stay on simulated time, so pausing costs
  no missed deadline.
- `LoopControls` (in process) and `EmulatorControls` (`khepera sim`) apply the page's pause,
  step, speed factor and placing of the robot.
- `emulator_snapshots` publishes what the serial emulator's world is doing, from what it
  already computed: the last IR readings the firmware reported (never a fresh reading, which
  would draw noise and change the run), encoders, wheel speeds, the last camera frame.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from controller.view.hub import Hub
from controller.view.server import ControlRejected, Pause, Place, Speed
from controller.view.state import Json, frame_json
from drivers.base import Clock

if TYPE_CHECKING:
    from sim_backend.emulator import Emulator
    from sim_backend.world import World

SNAPSHOT_HZ = 25.0  # `khepera sim`: snapshots per wall second
MAX_LAG_S = 0.5  # a paced run this far behind real time (a slow machine) re-anchors
RELEASE_POLL_S = 0.1  # a paused run looks this often whether it is to stop


class PacedClock:
    """`inner` (simulated seconds) paced to `speed` × wall time; `speed` 0 is unpaced."""

    def __init__(self, inner: Clock, speed: float = 1.0) -> None:
        self.inner, self.speed = inner, speed
        self.paused = False
        self.muted = False  # "what if" rollouts (planning) run unpaced and unpaused
        self._steps = 0  # periods granted while paused
        self._wake = asyncio.Event()
        self._anchor: tuple[float, float] | None = None  # (simulated, wall) time
        #: True when the run is to end: a paused run then goes on to its stop (Ctrl-C)
        self.released: Callable[[], bool] = lambda: False

    def now(self) -> float:
        return self.inner.now()

    async def sleep_until(self, deadline: float) -> None:
        if not self.muted:
            await self._pace(deadline)
        await self.inner.sleep_until(deadline)

    async def _pace(self, deadline: float) -> None:
        while self.paused and self._steps == 0 and not self.released():
            self._wake.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), RELEASE_POLL_S)
        if self.released():
            return
        if self.paused:
            self._steps -= 1
            self._anchor = None
            return
        if self.speed <= 0:
            return
        wall = time.monotonic()
        if self._anchor is None:
            self._anchor = (self.inner.now(), wall)
        sim0, wall0 = self._anchor
        due = wall0 + (deadline - sim0) / self.speed
        if wall - due > MAX_LAG_S:
            self._anchor = (self.inner.now(), wall)
            due = wall + (deadline - self.inner.now()) / self.speed
        await asyncio.sleep(max(0.0, due - wall))

    def pause(self) -> None:
        self.paused = True

    def resume(self) -> None:
        self.paused, self._steps, self._anchor = False, 0, None
        self._wake.set()

    def step(self) -> None:
        """While paused: let the loop run exactly one more step (one period of its clock)."""
        self._steps += 1
        self._wake.set()

    def set_speed(self, speed: float) -> None:
        self.speed, self._anchor = speed, None

    def state(self) -> Json:
        return {"paused": self.paused, "speed": self.speed, "time": self.inner.now(),
                "mode": "in process"}


def place(world: World, control: Place) -> None:
    """Put the simulated robot at (x, y[, theta]) if its body fits there."""
    from sim_backend.arena import start_problem

    arena = world.arena
    theta = world.pose[2] if control.theta is None else control.theta
    spot = arena.model_copy(update={"start": arena.start.model_copy(
        update={"x": control.x, "y": control.y})})
    problem = start_problem(spot, world.model.body_radius_mm)
    if problem is not None:
        raise ControlRejected("cannot place the robot: " + problem.removeprefix("start: "))
    world.set_pose(control.x, control.y, theta)


class LoopControls:
    """The page's controls on an in-process run: its `PacedClock` and its world."""

    def __init__(self, clock: PacedClock, world: World) -> None:
        self.clock, self.world = clock, world

    def apply(self, control: Pause | Speed | Place) -> None:
        if isinstance(control, Place):
            place(self.world, control)
        elif isinstance(control, Speed):
            self.clock.set_speed(control.factor)
        elif control.cmd == "pause":
            self.clock.pause()
        elif control.cmd == "resume":
            self.clock.resume()
        else:
            if not self.clock.paused:
                raise ControlRejected("step only while paused")
            self.clock.step()


class EmulatorControls:
    """The page's controls on `khepera sim`: pause, step one control period, speed, place."""

    def __init__(self, emulator: Emulator, on_change: Any = None) -> None:
        self.emulator = emulator
        self.on_change = on_change

    def apply(self, control: Pause | Speed | Place) -> None:
        em = self.emulator
        try:
            if isinstance(control, Place):
                place(em.firmware.world, control)  # type: ignore[arg-type]
            elif isinstance(control, Speed):
                if control.factor <= 0:
                    raise ValueError("the serial emulator runs in real time: speed must be > 0")
                em.set_speed(control.factor)
            elif control.cmd == "pause":
                em.pause()
            elif control.cmd == "resume":
                em.resume()
            else:
                em.step(em.firmware.model.control_period_s)
        except ValueError as exc:
            raise ControlRejected(str(exc)) from None
        if self.on_change is not None:
            self.on_change()

    def state(self) -> Json:
        em = self.emulator
        return {"paused": em.paused, "speed": em.speed, "time": em.firmware.time,
                "mode": "lock-step" if em.lockstep else "real time"}


def emulator_snapshot(emulator: Emulator, seq: int) -> Json:
    """What the emulator's world is doing now, in the shape of `state.step_json`."""
    fw = emulator.firmware
    world: Any = fw.world
    cached = fw.state.sensor_cache.get("N")
    out: Json = {
        "type": "step", "t": fw.time, "step": seq, "pose": list(world.pose),
        "pose_kind": "true", "ir": list(cached[1]) if cached else None,
        "encoders": list(world.encoders()), "command": [round(v) for v in
                                                        fw.state.command_speed],
        "behaviour": "served over serial", "phase": "", "collisions": world.collisions,
    }
    camera = emulator.camera
    if camera is not None and camera.frame is not None:
        out["frame"] = frame_json(camera.frame)
    return out


async def emulator_snapshots(emulator: Emulator, hub: Hub, hz: float = SNAPSHOT_HZ) -> None:
    """Publish `emulator_snapshot` at `hz` while pages watch (none watching: nothing done)."""
    seq = 0
    last: tuple[float, tuple[float, float, float]] | None = None
    while True:
        await asyncio.sleep(1.0 / hz)
        if hub.clients == 0 and hub.version:
            continue
        now = (emulator.firmware.time, emulator.firmware.world.pose)  # type: ignore[attr-defined]
        if now == last:
            continue  # paused and not moved: the page keeps what it has
        last = now
        seq += 1
        snapshot = emulator_snapshot(emulator, seq)
        hub.publish(lambda s=snapshot: s)  # type: ignore[misc]
