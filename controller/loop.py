"""The control loop: sense → behaviour → act → wait, at a fixed period, through the `Clock`.

Timing (`Pacer`, which the RL stepper uses too): step k is due at t0 + k·period. A step that
overruns its period is counted as a missed deadline and the next step starts at the next slot of
the period grid (no burst of catch-up steps).

Faults: a step whose exchange with the robot fails after the driver's own retries
(`RobotTimeout`, `RobotProtocolError`) is counted in `LoopSummary.failed_steps` and skipped: no
observation, no new command, and the next step starts at the next slot. Meanwhile the wheels
keep the last command for at most one period: when a step fails and the last command is
older than one period, the loop sends `D,0,0` at once, and the next step that succeeds
commands the wheels afresh. `max_failed_steps` consecutive failed steps end the run
(`StepsFailed`, reason "failed steps"); a lost port (`RobotDisconnected`) ends it at once, or
waits for the port with `reconnect_s`.

Every exit path — normal end, exception, a signal, Ctrl-C, cancellation — commands the motors to
stop, tells the observers (so a recording is closed intact) and closes the drivers the loop
opened.

The garbage collector: while a loop runs, every object that existed before it is frozen
(`gc.freeze`), so a full collection scans only what the run made. In a process that has
built up a large heap (torch, the simulator, a test session) a full collection of everything
stops the loop for long enough to miss deadlines: at the 4× serial test's start in a pytest
session of 321 tests (374,134 objects; both cores busy with a bench) a full collection took
179–243 ms, fourteen to nineteen of that test's 12.5 ms steps; with the heap frozen, 1.1 ms.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Protocol

from controller.behaviours.base import Behaviour, WheelCommand
from controller.features import (
    FeatureConfig,
    Observation,
    Odometry,
    extract_features,
)
from drivers.base import (
    Camera,
    Clock,
    Robot,
    RobotDisconnected,
    RobotError,
    RobotProtocolError,
    RobotTimeout,
)

log = logging.getLogger(__name__)

STOP_TIMEOUT_S = 1.0  # a dead port must not hold the exit path for longer than this
RECONNECT_POLL_S = 0.5
MAX_FAILED_STEPS = 5  # default K: consecutive failed steps that end a run
EPSILON_S = 1e-9  # clock arithmetic slack: a step ending exactly on a slot is on time


class StepsFailed(RobotError):
    """`max_failed_steps` consecutive steps failed: the link is not transiently bad."""


class Pacer:
    """The timing rule on a `Clock`: deadlines on the grid t0 + k·period, no catch-up bursts.

    `start()` fixes t0 (the first step is due at once); each `wait()` sleeps until the next
    step's slot. If the step just done ended after that slot, it counts as missed and the wait
    is until the first slot still ahead.
    """

    def __init__(self, clock: Clock, period: float) -> None:
        if not period > 0:
            raise ValueError(f"control period must be positive, got {period}")
        self.clock = clock
        self.period = period
        self.t0 = 0.0
        self.deadline = 0.0  # when the next step is due
        self.missed = 0

    def start(self) -> float:
        self.t0 = self.deadline = self.clock.now()
        self.missed = 0
        return self.t0

    def next_slot(self) -> float:
        """The step just done is over: move `deadline` to the next step's slot."""
        now = self.clock.now()
        self.deadline += self.period
        if now > self.deadline + EPSILON_S:
            self.missed += 1
            slots = math.floor((now - self.t0) / self.period) + 1
            self.deadline = self.t0 + slots * self.period
        return self.deadline

    async def wait(self) -> None:
        """`next_slot()`, then sleep until it."""
        await self.clock.sleep_until(self.next_slot())


@dataclass(frozen=True, slots=True)
class StepRecord:
    """What observers see after each step (the command has already been sent)."""

    obs: Observation
    command: WheelCommand
    behaviour: str
    phase: str
    missed: int  # missed deadlines so far
    failed: int = 0  # failed (skipped) steps so far
    #: on the loop's clock, from the start of sensing to the wheel command's acknowledgement:
    #: a bound on how late the world felt the command (0 in lock-step simulation; over a link
    #: at `ScaledClock(S)`, S times the link's wall-clock round trips)
    latency_s: float = 0.0


@dataclass
class LoopSummary:
    steps: int = 0
    elapsed_s: float = 0.0  # on the loop's clock
    missed_deadlines: int = 0
    distance_mm: float = 0.0  # path length from the encoders
    # "duration", "steps", "stopped" (request_stop; or the signal's name, e.g. "SIGTERM"),
    # "failed steps", "error", "cancelled"
    reason: str = "not started"
    stopped_cleanly: bool = False  # the final stop command was acknowledged
    reconnects: int = 0  # times the port vanished and came back (with `reconnect_s`)
    failed_steps: int = 0  # steps skipped because the exchange failed after the driver's retries


class StepObserver(Protocol):
    """Recording, telemetry, status line. Called in the loop: must return quickly."""

    def on_step(self, record: StepRecord) -> None: ...

    def on_end(self, summary: LoopSummary) -> None: ...


class ControlLoop:
    """Runs `behaviour` on `robot` (and `camera`) at `period` s on `clock` (the robot's own
    by default). `reconnect_s`: wait this long for a vanished port (None: end the run);
    `max_failed_steps`: consecutive failed steps that end the run (see the module docstring).
    """

    def __init__(self, robot: Robot, behaviour: Behaviour, camera: Camera | None = None,
                 period: float | None = None, clock: Clock | None = None,
                 observers: Sequence[StepObserver] = (), features: FeatureConfig | None = None,
                 open_drivers: bool = True, reconnect_s: float | None = None,
                 max_failed_steps: int = MAX_FAILED_STEPS) -> None:
        self.robot = robot
        self.behaviour = behaviour  # may be replaced while running (telemetry commands)
        self.camera = camera
        self.period = period if period is not None else robot.model.control_period_s
        if not self.period > 0:
            raise ValueError(f"control period must be positive, got {self.period}")
        if max_failed_steps < 1:
            raise ValueError(f"max_failed_steps must be at least 1, got {max_failed_steps}")
        self.clock: Clock = clock if clock is not None else robot.clock
        self.observers = list(observers)
        self.features = features or FeatureConfig()
        self.open_drivers = open_drivers
        self.reconnect_s = reconnect_s  # None: a vanished port ends the run
        self.max_failed_steps = max_failed_steps
        self.summary = LoopSummary()
        self._stop_reason: str | None = None
        self._last_command: WheelCommand | None = None
        self._commanded_at: float | None = None  # clock time of the last command sent

    def request_stop(self, reason: str = "stopped") -> None:
        """End the run after the current step (motors stopped as on every exit); `reason`
        becomes `LoopSummary.reason`. The first request wins."""
        if self._stop_reason is None:
            self._stop_reason = reason

    @property
    def stopping(self) -> bool:
        """A stop was requested: the run ends after the current step."""
        return self._stop_reason is not None

    @property
    def last_command(self) -> WheelCommand | None:
        return self._last_command

    async def run(self, duration: float | None = None, steps: int | None = None) -> LoopSummary:
        """Run until `duration` s on the loop's clock, `steps` steps, or `request_stop()`."""
        self.summary = summary = LoopSummary()
        self._commanded_at = None
        opened: list[Robot | Camera] = []
        try:
            if self.open_drivers:
                await self.robot.open()
                opened.append(self.robot)
                if self.camera is not None:
                    await self.camera.open()
                    opened.append(self.camera)
            with heap_frozen():
                summary.reason = await self._steps(summary, duration, steps)
        except StepsFailed:
            summary.reason = "failed steps"
            raise
        except asyncio.CancelledError:
            summary.reason = "cancelled"
            raise
        except BaseException:
            summary.reason = "error"
            raise
        finally:
            try:
                summary.stopped_cleanly = await self._safe_stop()
            finally:
                self._end_observers(summary)
                for driver in reversed(opened):
                    await _safe_close(driver)
        return summary

    async def _steps(self, summary: LoopSummary, duration: float | None,
                     steps: int | None) -> str:
        odometry = Odometry(self.robot.model)
        pacer = Pacer(self.clock, self.period)
        t0 = pacer.start()
        failed_in_row = 0
        while True:
            if self._stop_reason is not None:
                return self._stop_reason
            if steps is not None and summary.steps >= steps:
                return "steps"
            if duration is not None and pacer.deadline - t0 >= duration - EPSILON_S:
                return "duration"
            try:
                await self._one_step(summary, odometry, t0)
                failed_in_row = 0
            except (RobotTimeout, RobotProtocolError) as exc:
                summary.failed_steps += 1
                failed_in_row += 1
                if failed_in_row >= self.max_failed_steps:
                    raise StepsFailed(f"{failed_in_row} consecutive control steps failed "
                                      f"(the last: {exc})") from exc
                log.warning("control step failed, skipped (%d in a row): %s", failed_in_row, exc)
                await self._hold_at_most_one_period()
            except RobotDisconnected as exc:
                if self.reconnect_s is None:
                    raise
                await self._reconnect(exc)
                if self._stop_reason is None:
                    summary.reconnects += 1
                    odometry.reanchor()
            summary.elapsed_s = self.clock.now() - t0
            deadline = pacer.next_slot()
            summary.missed_deadlines = pacer.missed
            await self.clock.sleep_until(deadline)

    async def _hold_at_most_one_period(self) -> None:
        """After a failed step: stop the wheels if their command is older than one period."""
        if self._commanded_at is None:
            return
        if self.clock.now() - self._commanded_at <= self.period + EPSILON_S:
            return
        try:
            await asyncio.wait_for(self.robot.stop(), STOP_TIMEOUT_S)
        except (RobotError, TimeoutError) as exc:
            log.warning("could not stop the motors after a failed step: %s", exc)
            return  # the next failed step tries again
        self._commanded_at = None
        self._last_command = WheelCommand(0, 0)

    async def _reconnect(self, lost: RobotDisconnected) -> None:
        """Wait (wall time: the port is a thing in the world) for the port to come back."""
        assert self.reconnect_s is not None
        log.warning("%s; waiting up to %g s for the port to come back", lost, self.reconnect_s)
        give_up = time.monotonic() + self.reconnect_s
        # The port is gone: there is nothing to close cleanly, only our side to release.
        with contextlib.suppress(RobotError, OSError, TimeoutError):
            await asyncio.wait_for(self.robot.close(), STOP_TIMEOUT_S)
        while self._stop_reason is None:
            try:
                await self.robot.open()
                await self.robot.stop()  # the behaviour decides again from fresh readings
            except (RobotError, OSError) as exc:
                if time.monotonic() >= give_up:
                    raise lost from exc
                await asyncio.sleep(RECONNECT_POLL_S)
                continue
            log.warning("reconnected to the robot; carrying on")
            return

    async def _one_step(self, summary: LoopSummary, odometry: Odometry, t0: float) -> None:
        sensed_at = self.clock.now()
        if self.camera is not None:
            # (getattr: a duck-typed driver without the flag is one that may wait)
            if getattr(self.robot, "in_process", False) and \
                    getattr(self.camera, "in_process", False):
                # Nothing to overlap, so no two tasks and a future per step; in this order, the
                # order in which gather would run them, so the run is the same.
                sensing = await self.robot.sense()
                frame = await self.camera.grab()
            else:
                sensing, frame = await asyncio.gather(self.robot.sense(), self.camera.grab())
            camera = extract_features(frame, self.features)
        else:
            sensing, frame, camera = await self.robot.sense(), None, None
        pose = odometry.update(sensing.encoders, self.clock.now())
        obs = Observation(
            step=summary.steps, time=self.clock.now() - t0, proximity=sensing.proximity,
            proximity_floor=self.features.proximity_floor,
            encoders=sensing.encoders, pose=pose, distance_mm=odometry.distance_mm,
            camera=camera, frame=frame)
        behaviour = self.behaviour
        command = behaviour.step(obs)
        limit = self.robot.model.max_speed
        left, right = command.left, command.right
        if not (type(command) is WheelCommand and type(left) is int and type(right) is int
                and -limit <= left <= limit and -limit <= right <= limit):
            command = WheelCommand(max(-limit, min(limit, int(left))),
                                   max(-limit, min(limit, int(right))))
        await self.robot.set_speed(command.left, command.right)
        self._last_command = command
        self._commanded_at = self.clock.now()
        summary.steps += 1
        summary.distance_mm = odometry.distance_mm
        record = StepRecord(obs, command, behaviour.name, behaviour.phase,
                            summary.missed_deadlines, summary.failed_steps,
                            self._commanded_at - sensed_at)
        for observer in self.observers:
            observer.on_step(record)

    async def _safe_stop(self) -> bool:
        try:
            await asyncio.wait_for(self.robot.stop(), STOP_TIMEOUT_S)
        except asyncio.CancelledError:
            log.error("stop command interrupted by a second cancellation")
            raise
        except Exception as exc:  # the port may be gone; closing will try again
            log.warning("could not confirm the motors stopped: %s", exc)
            return False
        return True

    def _end_observers(self, summary: LoopSummary) -> None:
        for observer in self.observers:
            try:
                observer.on_end(summary)
            except Exception:
                log.exception("observer %r failed while closing", observer)


_frozen_by_loops = 0  # loops running on this process's heap frozen by `heap_frozen`


@contextlib.contextmanager
def heap_frozen() -> Iterator[None]:
    """Inside: every object from before is left out of garbage collections (module
    docstring). Loops may run at once (nested here): the first in freezes, the last out
    thaws. Where something else froze the heap first, it is left as it was."""
    global _frozen_by_loops
    if _frozen_by_loops == 0 and gc.get_freeze_count() > 0:
        yield  # someone else's freeze: thawing it at the end would undo theirs
        return
    if _frozen_by_loops == 0:
        gc.freeze()
    _frozen_by_loops += 1
    try:
        yield
    finally:
        _frozen_by_loops -= 1
        if _frozen_by_loops == 0:
            gc.unfreeze()


async def _safe_close(driver: Robot | Camera) -> None:
    try:
        await asyncio.wait_for(driver.close(), STOP_TIMEOUT_S)
    except Exception as exc:
        log.warning("closing %s failed: %s", type(driver).__name__, exc)
