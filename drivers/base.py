"""The hardware abstraction: small async interfaces, nothing robot-specific above them.

This module is the contract every `Robot` and `Camera` implementation keeps (`SerialRobot`,
`SimRobot`, `ReplayRobot`, `OpenCVCamera`, `SimCamera`, `ReplayCamera` and the test fakes);
`tests/contract/` checks each rule on each of them. The protocol itself is `docs/protocol.md`.

Units are protocol units throughout: speeds in pulses per 10 ms (−127..127 on the wire, at
most ±`model.max_speed`), positions in encoder pulses (signed 32-bit on the wire), proximity
and ambient readings 0..1023 (proximity: higher = closer; ambient: higher = darker). Index
order of the 8 sensors is the robot's (0 left … 5 right, 6–7 rear). `Robot.model` converts
to mm, s and rad.

What a failure raises (every one is a `RobotError`, so a `protocol.errors.KheperaError`):

* `RobotArgumentError` (also a `ValueError`): the caller passed a value the contract does not
  allow (a speed beyond ±max_speed, a position beyond the command table's range, a non-integer).
  Raised before anything is sent, so the robot's state is unchanged.
* `RobotProtocolError`: the device answered, but refused the command (an error reply) or with a
  reply that cannot be decoded, after the driver's own retries.
* `RobotTimeout`: no valid reply within the driver's timeout after every retry.
* `RobotDisconnected`: the connection is gone (device unplugged, emulator killed, socket closed,
  a port that cannot be opened, or a call on a robot that is not open). The only one a caller
  may answer by closing, reopening and carrying on (`ControlLoop(reconnect_s=...)`).
* `RobotUnsupported`: this implementation cannot do that at all (a replayed robot has no
  position mode). Not a `RobotDisconnected`: retrying or reconnecting cannot help.

A `RobotTimeout` or `RobotProtocolError` leaves the robot usable: the next call may succeed.
"""

from __future__ import annotations

import asyncio
import math
import operator
import time
from abc import ABC, abstractmethod
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Protocol, Self

import numpy as np
import numpy.typing as npt

from protocol.commands import INT32_MAX, INT32_MIN, POSITION_LIMIT
from protocol.errors import KheperaError
from protocol.robot_model import RobotModel

Frame = npt.NDArray[np.uint8]  # H×W×3 RGB


class RobotError(KheperaError):
    """Base of every failure a Robot driver reports."""


class RobotArgumentError(RobotError, ValueError):
    """An argument outside what the contract allows; nothing was sent to the robot."""


class RobotTimeout(RobotError):
    """No (valid) reply within the timeout after every retry."""


class RobotProtocolError(RobotError):
    """The robot answered with an error reply or a reply that cannot be decoded."""


class RobotDisconnected(RobotError):
    """The port went away (device unplugged, emulator killed, socket closed), could not be
    opened, or the robot is not open. Reconnecting may help."""


class RobotUnsupported(RobotError):
    """This implementation cannot do what was asked (not a fault of the link: do not retry)."""


class CameraError(KheperaError):
    """The camera could not be opened or stopped delivering frames."""


class CameraArgumentError(CameraError, ValueError):
    """A camera setting outside what the contract allows (a size that is not positive)."""


def check_pair(what: str, left: object, right: object, lo: int, hi: int) -> tuple[int, int]:
    """Both wheel values as ints within lo..hi, else `RobotArgumentError` naming the wheel.

    Any integer type (a numpy integer too) is accepted; bool, float and str are not.
    """
    if type(left) is int and type(right) is int and lo <= left <= hi and lo <= right <= hi:
        return left, right  # every control step's case, in a few comparisons
    out: list[int] = []
    for name, value in (("left", left), ("right", right)):
        if isinstance(value, bool) or not hasattr(value, "__index__"):
            raise RobotArgumentError(f"{name} wheel {what} must be an integer, got {value!r}")
        number = operator.index(value)
        if not lo <= number <= hi:
            raise RobotArgumentError(f"{name} wheel {what} {number} outside {lo}..{hi}")
        out.append(number)
    return out[0], out[1]


def check_speeds(robot: Robot, left: object, right: object) -> tuple[int, int]:
    """`set_speed`'s arguments checked against ±`robot.model.max_speed`."""
    limit = robot.model.max_speed
    return check_pair("speed", left, right, -limit, limit)


def check_positions(left: object, right: object) -> tuple[int, int]:
    """`move_to`'s arguments checked against the command table's position range."""
    return check_pair("position", left, right, -POSITION_LIMIT, POSITION_LIMIT)


def check_counters(left: object, right: object) -> tuple[int, int]:
    """`set_encoders`' arguments: signed 32-bit."""
    return check_pair("encoder count", left, right, INT32_MIN, INT32_MAX)


@dataclass(frozen=True)
class MotionStatus:
    """Reply of `K`: per wheel, on target, speed mode (else position mode), controller error."""

    on_target: tuple[bool, bool]
    speed_mode: tuple[bool, bool]
    error: tuple[int, int]


@dataclass(frozen=True)
class Version:
    bios: str
    protocol: str


@dataclass(frozen=True, slots=True)
class Sensing:
    """What one control step reads, issued together so a serial driver can pipeline it."""

    proximity: tuple[int, ...]  # 8 values, 0..1023, higher = closer
    encoders: tuple[int, int]  # pulses


class Clock(Protocol):
    """Time as the control loop sees it (seconds)."""

    def now(self) -> float: ...

    async def sleep_until(self, deadline: float) -> None: ...


class WallClock:
    """Real time, for hardware and the serial emulator."""

    def now(self) -> float:
        return time.monotonic()

    async def sleep_until(self, deadline: float) -> None:
        delay = deadline - time.monotonic()
        await asyncio.sleep(max(0.0, delay))


class ScaledClock:
    """Robot time running `speed` times faster than wall time: the partner of `khepera sim
    --speed`, whose world advances `speed` simulated seconds per wall second.

    `now()` is simulated seconds since this clock was created (only differences matter to the
    control loop, so the emulator's own origin need not match); `sleep_until` waits the wall
    time that corresponds to the remaining simulated time.
    """

    def __init__(self, speed: float = 1.0, *, monotonic: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], Awaitable[None]] = asyncio.sleep) -> None:
        # `monotonic` and `sleep` are the wall clock; tests inject a fake one
        if not math.isfinite(speed) or speed <= 0:
            raise RobotArgumentError(f"clock speed factor must be a positive number, got {speed}")
        self.speed = speed
        self._monotonic, self._sleep = monotonic, sleep
        self._origin = monotonic()

    def now(self) -> float:
        return (self._monotonic() - self._origin) * self.speed

    async def sleep_until(self, deadline: float) -> None:
        await self._sleep(max(0.0, (deadline - self.now()) / self.speed))


class Robot(ABC):
    """A Khepera-like robot. Use as `async with robot:`; closing always stops the motors.

    What every method may assume: the robot is open (between `open()` and `close()`), and no
    other call on the same robot is in progress (the control loop awaits one call at a time;
    `SerialRobot` also serialises overlapping calls, the others need not). On a robot that is
    not open, a driver attached to a port raises `RobotDisconnected`; in-process ones (the
    simulator, a replay) may answer anyway, which callers must not rely on.

    Arguments are checked before anything is sent: a value outside the documented range, or one
    that is not an integer (bool, float, str), raises `RobotArgumentError` and changes nothing.
    Every result holds Python ints in the documented ranges. Failures: see the module docstring.
    Cancelling a call leaves the robot usable (`SerialRobot` also sends `D,0,0` at once).
    """

    model: RobotModel
    clock: Clock  #: the time base of this robot: simulated, scaled or wall time
    #: Every call completes without waiting on I/O (an in-process simulator): a caller gains
    #: nothing by running it alongside other work, as the control loop does otherwise.
    in_process: bool = False

    async def __aenter__(self) -> Self:
        await self.open()
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                        tb: TracebackType | None) -> None:
        await self.close()

    @abstractmethod
    async def open(self) -> None:
        """Connect. Opening an open robot does nothing; a closed robot may be opened again.

        Raises `RobotDisconnected` if the port cannot be opened (it names the port).
        """

    @abstractmethod
    async def close(self) -> None:
        """Stop the motors (best effort, bounded in time) and release the connection.

        Never raises a `RobotError`; closing a closed or never-opened robot does nothing.
        After `close()` the wheel speed setpoint is 0 (as far as the link allowed).
        """

    @abstractmethod
    async def set_speed(self, left: int, right: int) -> None:
        """Wheel speeds in pulses per 10 ms, each within ±`model.max_speed` (0 stops the
        wheel); switches both motors to speed mode (`D`). Out of range: `RobotArgumentError`.
        """

    @abstractmethod
    async def read_proximity(self) -> tuple[int, ...]:
        """The 8 proximity readings (`N`), each 0..1023, higher = closer."""

    @abstractmethod
    async def read_ambient(self) -> tuple[int, ...]:
        """The 8 ambient light readings (`O`), each 0..1023, higher = darker."""

    @abstractmethod
    async def read_encoders(self) -> tuple[int, int]:
        """Left and right wheel positions in encoder pulses (`H`), signed 32-bit."""

    @abstractmethod
    async def set_encoders(self, left: int, right: int) -> None:
        """Set both position counters (`G`), each a signed 32-bit integer; motion is unchanged.

        While the wheels stand still, `read_encoders()` then returns `(left, right)`.
        """

    @abstractmethod
    async def read_speed(self) -> tuple[int, int]:
        """The wheels' measured speeds in pulses per 10 ms (`E`), normally within ±max_speed.

        After `set_speed(l, r)` a real robot reaches (l, r) through its acceleration ramp.
        """

    @abstractmethod
    async def move_to(self, left: int, right: int) -> None:
        """Absolute wheel positions in pulses (position mode, the `J` profile; `C`), each within
        ±(2**23 − 2). Returns when the command is accepted, not when the wheels arrive
        (`status().on_target` says that). `RobotUnsupported` where there is no position mode.
        """

    @abstractmethod
    async def status(self) -> MotionStatus:
        """The motion controllers' state (`K`)."""

    @abstractmethod
    async def version(self) -> Version:
        """Firmware and protocol versions (`B`), non-empty text."""

    async def sense(self) -> Sensing:
        """Proximity and encoders of one control step, as `read_proximity()` then
        `read_encoders()` would give them. Serial drivers pipeline the two."""
        return Sensing(await self.read_proximity(), await self.read_encoders())

    async def stop(self) -> None:
        """`set_speed(0, 0)`: both wheels stop (the robot decelerates on its own ramp)."""
        await self.set_speed(0, 0)


class Camera(ABC):
    """A colour camera. Use as `async with camera:`.

    `width` × `height` are pixels, fixed for the camera's life. `open()` raises `CameraError`
    naming the source if the camera cannot be opened or delivers no first frame; opening an
    open camera does nothing; `close()` never raises and may be called twice. Each method may
    assume no other call on the same camera is in progress; `grab()` may assume the camera is
    open (a camera on a device raises `CameraError` otherwise).
    """

    width: int
    height: int
    #: `grab()` computes its frame without waiting on a device (`Robot.in_process`).
    in_process: bool = False

    async def __aenter__(self) -> Self:
        await self.open()
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                        tb: TracebackType | None) -> None:
        await self.close()

    async def open(self) -> None:
        return None

    async def close(self) -> None:
        return None

    @abstractmethod
    async def grab(self) -> Frame:
        """The latest frame: shape (height, width, 3), dtype uint8, RGB. `CameraError` if the
        camera stopped delivering frames (or, for a replay, has none for this step)."""
