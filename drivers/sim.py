"""In-process drivers on a simulated world: lock-step, as fast as the CPU allows.

`SimRobot` speaks the serial protocol to the same `sim_backend.firmware.Firmware` that the
serial emulator serves: each call is validated as a command line against the command table
(a line already sent once is not encoded again, as it would come out the same), answered by
the firmware, and its reply validated against the table as `decode_reply` would check its
line, so a behaviour sees the same replies in process and over a pty. The reply's text itself
is left out by default: formatting and parsing it cost a quarter of an in-process control
step, and `protocol.make_reply` gives the values its line decodes to
(`tests/drivers/test_sim_wire.py` runs the same explorations both ways). `wire=True` keeps
the text: every reply is encoded as its line and decoded again (only the port and the framer
are left out). Time is a `SimClock`: waiting until
a deadline runs the world for exactly that long, so a control loop is reproducible from the
world's seed.
"""

from __future__ import annotations

import asyncio
import functools
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.base import (
    Camera,
    Frame,
    MotionStatus,
    Robot,
    RobotArgumentError,
    RobotProtocolError,
    Sensing,
    Version,
    check_counters,
    check_positions,
    check_speeds,
)
from protocol import (
    COMMANDS,
    DEFAULT_ERROR_FORMS,
    Command,
    ErrorForms,
    ErrorReply,
    ProtocolError,
    Reply,
    Value,
    decode_command,
    decode_reply,
    encode_command,
)
from sim_backend.firmware import Firmware, FirmwareState, firmware_rng
from sim_backend.world import World


@functools.lru_cache(maxsize=4096, typed=True)
def _command(letter: str, *args: Value) -> Command:
    """The command as the firmware decodes the line the host encodes: the bytes a serial link
    would carry, minus the framer. Encoding and decoding are pure functions of the arguments
    (with their types: `typed`, so True is not taken for 1), so a command sent again — a
    control step sends the same few — is the same line and decodes the same; invalid ones
    raise every time (exceptions are not cached)."""
    return decode_command(encode_command(letter, *args).removesuffix(b"\r"))


def _reads_as_reply(forms: ErrorForms) -> bool:
    """Whether an error line of `forms` starts as some command's reply does."""
    letters = {spec.reply_letter for spec in COMMANDS.values()}
    return any(line.split(",")[0] in letters for line in forms.lines)


#: wall seconds between a lone `SimClock`'s yields to the event loop
YIELD_EVERY_S = 0.001
#: wall seconds between its looks for other tasks on the loop
LOOK_EVERY_S = 0.02


class SimClock:
    """Simulated seconds. `sleep_until` runs the world up to the deadline, then yields to the
    event loop: every time while other tasks run on it (telemetry, the live page), else once
    a millisecond of wall time (`YIELD_EVERY_S`). It looks for other tasks every 20 ms.

    Why not always: a lock-step control step takes a fifth of a millisecond, and a round trip
    through the event loop was a twentieth of it; with no other task it serves only signal
    handlers, cancellation and executor results, which a millisecond does not delay. Why not
    look every time: `asyncio.all_tasks()` costs more than the round trip. The simulated run
    itself does not depend on when the loop yields."""

    def __init__(self, firmware: Firmware) -> None:
        self.firmware = firmware
        self._yield_at = self._look_at = 0.0  # perf_counter() of the next yield, next look
        self._alone = False

    def now(self) -> float:
        return self.firmware.time

    async def sleep_until(self, deadline: float) -> None:
        delay = deadline - self.firmware.time
        if delay > 0:
            self.firmware.advance(delay)
        wall = time.perf_counter()
        if wall >= self._look_at:
            self._look_at = wall + LOOK_EVERY_S
            self._alone = len(asyncio.all_tasks()) <= 1
        if wall >= self._yield_at or not self._alone:
            self._yield_at = wall + YIELD_EVERY_S
            await asyncio.sleep(0)


@dataclass(frozen=True)
class SimState:
    """A world and its firmware at one instant (for "what if" rollouts)."""

    world: Any  # sim_backend.world.WorldState
    firmware: FirmwareState


class SimRobot(Robot):
    """A `Robot` on an in-process world. `seed` drives the firmware's own noise (A/D).

    `command_delay_s`: simulated seconds the world runs on with the old wheel speeds before a
    new speed command takes effect — the sensing-to-actuation latency of a robot behind a link
    (0: the command acts at the instant of the sensing that chose it).

    `wire`: encode every reply as its ASCII line and decode it again (the module docstring);
    taken whenever one of `forms`' error lines could also read as a reply, as then only the
    line says which of the two the host takes it for.

    Keeps the `drivers.base.Robot` contract; it never times out or disconnects, and answers
    even when not open (a test may read a closed robot's state).
    """

    in_process = True

    def __init__(self, world: World, *, seed: int = 0,
                 forms: ErrorForms = DEFAULT_ERROR_FORMS, command_delay_s: float = 0.0,
                 wire: bool = False) -> None:
        if not (math.isfinite(command_delay_s) and command_delay_s >= 0):
            raise RobotArgumentError(
                f"command delay must be a non-negative number of seconds, got {command_delay_s}")
        self.command_delay_s = command_delay_s
        self.wire = wire or _reads_as_reply(forms)
        self.world = world
        self.model = world.model
        self.firmware = Firmware(world, forms=forms, rng=firmware_rng(seed))
        self.clock = SimClock(self.firmware)
        self._open = False

    async def open(self) -> None:
        self._open = True

    async def close(self) -> None:
        if self._open:
            self._open = False
            self._call("D", 0, 0)

    def _call(self, letter: str, *args: Value) -> Reply:
        try:
            command = _command(letter, *args)
        except ProtocolError as exc:
            raise RobotArgumentError(f"invalid command {letter}{args}: {exc}") from exc
        try:
            if self.wire:
                line = self.firmware.handle(command).removesuffix(b"\r\n")
                reply = decode_reply(letter, line, self.firmware.forms)
            else:
                reply = self.firmware.respond(command)
        except ProtocolError as exc:
            raise RobotProtocolError(f"{letter}{args}: {exc}") from exc
        if isinstance(reply, ErrorReply):
            raise RobotProtocolError(f"{letter}{args} refused: {reply.text}")
        return reply

    def _ints(self, letter: str) -> tuple[int, ...]:
        """The values of a reply of integer fields only, which are plain ints already (both
        `make_reply` and `decode_reply` give ints for the table's integer fields)."""
        return self._call(letter).values  # type: ignore[return-value]

    def _pair(self, letter: str) -> tuple[int, int]:
        values = self._ints(letter)
        return values[0], values[1]

    async def set_speed(self, left: int, right: int) -> None:
        speeds = check_speeds(self, left, right)
        if self.command_delay_s:
            self.firmware.advance(self.command_delay_s)
        self._call("D", *speeds)

    async def read_proximity(self) -> tuple[int, ...]:
        return self._ints("N")

    async def sense(self) -> Sensing:
        # The base class's two reads, in its order, without a coroutine for each.
        return Sensing(self._ints("N"), self._pair("H"))

    async def read_ambient(self) -> tuple[int, ...]:
        return self._ints("O")

    async def read_encoders(self) -> tuple[int, int]:
        return self._pair("H")

    async def set_encoders(self, left: int, right: int) -> None:
        self._call("G", *check_counters(left, right))

    async def read_speed(self) -> tuple[int, int]:
        return self._pair("E")

    async def move_to(self, left: int, right: int) -> None:
        self._call("C", *check_positions(left, right))

    async def status(self) -> MotionStatus:
        t_l, m_l, e_l, t_r, m_r, e_r = self._ints("K")
        return MotionStatus((bool(t_l), bool(t_r)), (bool(m_l), bool(m_r)), (e_l, e_r))

    async def version(self) -> Version:
        bios, protocol = self._call("B").values
        return Version(str(bios), str(protocol))

    def snapshot(self) -> SimState:
        return SimState(self.world.snapshot(), self.firmware.snapshot())

    def restore(self, state: SimState) -> None:
        self.world.restore(state.world)
        self.firmware.restore(state.firmware)


class SimCamera(Camera):
    """Renders the world from the robot's current pose on every `grab()`."""

    in_process = True

    def __init__(self, world: World) -> None:
        self.world = world
        self.width = world.model.camera.width
        self.height = world.model.camera.height

    async def grab(self) -> Frame:
        return np.asarray(self.world.camera(), dtype=np.uint8)
