"""The robot's microcontroller, sans-I/O: protocol commands in, reply lines out.

`Firmware` answers every command of `protocol.COMMANDS` from the state of a simulated world and
runs the motion controller in 10 ms ticks (`advance`). It does no I/O and knows no clock: the
serial emulator drives it from wall time, `drivers.sim.SimRobot` from simulated time, so both
behave alike.

Units: speeds in pulses per 10 ms, positions in pulses, accelerations (`J`) in 1/256 pulse per
10 ms per 10 ms (the Khepera II manual's unit: the default 64 reaches speed 20 in 0.8 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from protocol import (
    COMMANDS,
    DEFAULT_ERROR_FORMS,
    BadLine,
    Command,
    ErrorForms,
    ErrorReply,
    Reply,
    RobotModel,
    RobotSession,
    encode_error,
    encode_reply,
    make_reply,
)
from protocol.codec import TURRET_UNSUPPORTED_REPLY

TICK_S = 0.01  # the controller period; also the protocol's speed time base
SENSOR_REFRESH_S = 0.02  # the robot refreshes its proximity and ambient values every 20 ms
BUS_SIZE = 64
BIOS_VERSION = "5.02"
PROTOCOL_VERSION = "5.01"
ACC_UNIT = 1.0 / 256.0  # pulses per tick per tick for one `J` acceleration unit
ON_TARGET_PULSES = 1  # |position error| at or below this counts as on target
RESUME_PULSES = 3  # a held wheel pushed further than this off target moves again
SPEED_TOLERANCE = 1  # speed mode: |target - measured| at or below this is "on target"
#: A/D channels 0..5 (10 bit): battery, temperature, reference, and three free inputs. The
#: values are plausible constants; each read adds noise of ±AD_NOISE counts.
AD_CHANNELS = (812, 425, 1002, 512, 512, 512)
AD_NOISE = 2
INT32 = 2**32


class WorldLike(Protocol):
    """The part of `sim_backend.world.World` the firmware uses."""

    model: RobotModel

    @property
    def time(self) -> float: ...

    def set_wheel_speeds(self, left: float, right: float) -> None: ...

    def step(self, dt: float, times: int = 1) -> None: ...

    def proximity(self) -> npt.NDArray[np.integer[Any]]: ...

    def ambient(self) -> npt.NDArray[np.integer[Any]]: ...

    def encoders(self) -> tuple[int, int]: ...

    def set_encoders(self, left: int, right: int) -> None: ...

    def measured_speed(self) -> tuple[int, int]: ...

    def camera(self) -> npt.NDArray[np.uint8]: ...


def firmware_rng(seed: int) -> np.random.Generator:
    """The firmware's own noise stream for a run seed (independent of the world's stream)."""
    return np.random.default_rng([seed, 0xF1])


def wrap_int32(value: int) -> int:
    return (value + 2**31) % INT32 - 2**31


@dataclass(frozen=True)
class Profile:
    """`J`: position-mode maximum speed (pulses/10 ms) and acceleration (1/256 pulse/10 ms²)."""

    vmax: int = 20
    acc: int = 64


@dataclass
class FirmwareState:
    """Everything the firmware remembers; restoring it (with the world) gives the same future.

    The firmware updates its own state in place (a control step changes it twice, and a new
    frozen copy each time was a measurable share of the step); `Firmware.snapshot` hands out
    a copy and `restore` takes one, so a saved state never changes."""

    speed_mode: bool = True
    speed_target: tuple[float, float] = (0.0, 0.0)
    position_target: tuple[int, int] = (0, 0)
    command_speed: tuple[float, float] = (0.0, 0.0)  # what the position controller commands now
    held: tuple[bool, bool] = (True, True)  # position mode: wheel on target and holding
    profile: tuple[Profile, Profile] = (Profile(), Profile())
    speed_gains: tuple[int, int, int] = (3800, 800, 100)
    position_gains: tuple[int, int, int] = (3000, 20, 4000)
    leds: tuple[bool, bool] = (False, False)
    bus: bytes = bytes(BUS_SIZE)
    residual_s: float = 0.0  # simulated time not yet run as a whole tick
    sensor_cache: dict[str, tuple[int, tuple[int, ...]]] = field(default_factory=dict)
    rng_state: dict[str, Any] = field(default_factory=dict)


class Firmware:
    """A Khepera's microcontroller on a simulated world.

    `handle(cmd)` answers one decoded command with its reply line; `respond(cmd)` with the
    reply that line decodes to (the handlers build it, `handle` encodes it); `receive(data)`
    takes raw bytes as a stream (framing and error replies by `protocol.RobotSession`) and
    returns the reply bytes.
    `advance(dt)` runs the controller and the world for dt seconds, in whole 10 ms ticks (the
    remainder is carried to the next call, so many short advances sum exactly).
    """

    def __init__(self, world: WorldLike, *, forms: ErrorForms = DEFAULT_ERROR_FORMS,
                 rng: np.random.Generator | None = None) -> None:
        self.world = world
        self.forms = forms
        self.session = RobotSession(forms)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.state = FirmwareState()
        self._handlers = {
            "A": self._a, "B": self._b, "C": self._c, "D": self._d, "E": self._e, "F": self._f,
            "G": self._g, "H": self._h, "I": self._i, "J": self._j, "K": self._k, "L": self._l,
            "N": self._n, "O": self._o, "P": self._p, "R": self._r, "W": self._w, "T": self._t,
        }
        assert set(self._handlers) == set(COMMANDS), "every command needs a handler"
        world.set_wheel_speeds(0.0, 0.0)

    @property
    def model(self) -> RobotModel:
        return self.world.model

    @property
    def time(self) -> float:
        """Simulated seconds: the world's time plus what is not yet run as a tick."""
        return self.world.time + self.state.residual_s

    # --- streams and commands ---------------------------------------------------------

    def receive(self, data: bytes) -> bytes:
        """Feed raw bytes (any chunking); the replies to every complete line, in order."""
        return b"".join(self.answer(event) for event in self.session.receive(data))

    def answer(self, event: Command | BadLine) -> bytes:
        return event.reply if isinstance(event, BadLine) else self.handle(event)

    def handle(self, cmd: Command) -> bytes:
        """The reply line to one valid command (arguments already range-checked)."""
        reply = self._handlers[cmd.letter](cmd.args)
        if isinstance(reply, ErrorReply):
            return encode_error(reply.text)
        return encode_reply(cmd.letter, *reply.values)

    def respond(self, cmd: Command) -> Reply | ErrorReply:
        """The reply to one valid command as the host decodes `handle`'s line, without the
        line (an in-process host: `drivers.sim.SimRobot`)."""
        return self._handlers[cmd.letter](cmd.args)

    def _a(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        self.state.speed_gains = (args[0], args[1], args[2])
        return make_reply("A")

    def _b(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        return make_reply("B", BIOS_VERSION, PROTOCOL_VERSION)

    def _c(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        start = self.state.command_speed if not self.state.speed_mode else tuple(
            float(v) for v in self.world.measured_speed())
        st = self.state
        st.speed_mode, st.position_target = False, (args[0], args[1])
        st.command_speed, st.held = (start[0], start[1]), (False, False)
        return make_reply("C")

    def _d(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        self._speed_mode(float(args[0]), float(args[1]))
        return make_reply("D")

    def _e(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        return make_reply("E", *self.world.measured_speed())

    def _f(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        self.state.position_gains = (args[0], args[1], args[2])
        return make_reply("F")

    def _g(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        self.world.set_encoders(wrap_int32(args[0]), wrap_int32(args[1]))
        return make_reply("G")

    def _h(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        return make_reply("H", *self.world.encoders())

    def _i(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        noise = int(self.rng.integers(-AD_NOISE, AD_NOISE + 1))
        return make_reply("I", min(1023, max(0, AD_CHANNELS[args[0]] + noise)))

    def _j(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        profile = (Profile(args[0], args[1]), Profile(args[2], args[3]))
        self.state.profile = profile
        return make_reply("J")

    def _k(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        fields: list[int] = []
        if self.state.speed_mode:
            measured = self.world.measured_speed()
            for target, speed in zip(self.state.speed_target, measured, strict=True):
                error = round(target - speed)
                fields += [int(abs(error) <= SPEED_TOLERANCE), 1, error]
        else:
            encoders = self.world.encoders()
            for target, position, held in zip(self.state.position_target, encoders,
                                              self.state.held, strict=True):
                fields += [int(held), 0, wrap_int32(target - position)]
        return make_reply("K", *fields)

    def _l(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        led, action = args
        leds = list(self.state.leds)
        leds[led] = not leds[led] if action == 2 else bool(action)
        self.state.leds = (leds[0], leds[1])
        return make_reply("L")

    def _n(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        return make_reply("N", *self._sensor("N", self.world.proximity))

    def _o(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        return make_reply("O", *self._sensor("O", self.world.ambient))

    def _p(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        # No PWM model: full duty cycle runs the motor at the preset's maximum speed.
        scale = self.model.max_speed / 255.0
        self._speed_mode(args[0] * scale, args[1] * scale)
        return make_reply("P")

    def _r(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        return make_reply("R", self.state.bus[args[0]])

    def _w(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        data, address = args
        bus = bytearray(self.state.bus)
        bus[address] = data
        self.state.bus = bytes(bus)
        return make_reply("W")

    def _t(self, args: tuple[Any, ...]) -> Reply | ErrorReply:
        return ErrorReply(TURRET_UNSUPPORTED_REPLY)

    def _speed_mode(self, left: float, right: float) -> None:
        st = self.state
        st.speed_mode, st.speed_target, st.command_speed = True, (left, right), (left, right)
        self.world.set_wheel_speeds(left, right)

    def _sensor(self, key: str, read: Any) -> tuple[int, ...]:
        """The value of the current 20 ms refresh slot; reads within one slot agree."""
        slot = math.floor(self.time / SENSOR_REFRESH_S + 1e-9)
        cached = self.state.sensor_cache.get(key)
        if cached is not None and cached[0] == slot:
            return cached[1]
        raw = read()
        # An integer array's tolist() gives the Python ints int(v) would, in one call.
        values = tuple(raw.tolist()) if isinstance(raw, np.ndarray) and raw.dtype.kind in "iu" \
            else tuple(int(v) for v in raw)
        self.state.sensor_cache[key] = (slot, values)
        return values

    # --- time ---------------------------------------------------------------------------

    def advance(self, dt: float) -> int:
        """Run dt seconds of simulated time; returns the number of whole ticks run."""
        if dt < 0:
            raise ValueError(f"cannot advance by a negative time {dt} s")
        pending = self.state.residual_s + dt
        ticks = math.floor(pending / TICK_S + 1e-9)
        if self.state.speed_mode:
            # Nothing to do between ticks: the world runs them in one call, the same numbers.
            if ticks:
                self.world.step(TICK_S, ticks)
        else:
            for _ in range(ticks):
                self._tick()
        self.state.residual_s = max(0.0, pending - ticks * TICK_S)
        return ticks

    def _tick(self) -> None:
        if not self.state.speed_mode:
            self._position_control()
        self.world.step(TICK_S)

    def _position_control(self) -> None:
        """Trapezoidal profile per wheel: accelerate at acc up to vmax, brake to stop on target."""
        encoders = self.world.encoders()
        speeds: list[float] = []
        held: list[bool] = []
        for i in range(2):
            profile = self.state.profile[i]
            acc = max(profile.acc, 1) * ACC_UNIT
            error = wrap_int32(self.state.position_target[i] - encoders[i])
            speed = self.state.command_speed[i]
            was_held = self.state.held[i]
            if (was_held and abs(error) <= RESUME_PULSES) or (
                    abs(error) <= ON_TARGET_PULSES and abs(speed) <= 2 * acc):
                speeds.append(0.0)
                held.append(True)
                continue
            # Motors answer a speed change one tick late, so plan from where the wheel will be
            # after the tick in flight. Fastest speed v that still stops at the target: this
            # tick covers v, braking at acc per tick v²/2acc − v/2 more: v²/2acc + v/2 ≤ left.
            left = error - speed
            braking = acc * (math.sqrt(0.25 + 2.0 * abs(left) / acc) - 0.5)
            desired = math.copysign(min(float(profile.vmax), braking), left)
            speed += min(acc, max(-acc, desired - speed))
            speeds.append(speed)
            held.append(False)
        self.state.command_speed, self.state.held = (speeds[0], speeds[1]), (held[0], held[1])
        self.world.set_wheel_speeds(speeds[0], speeds[1])

    # --- save and restore ----------------------------------------------------------------

    def snapshot(self) -> FirmwareState:
        return replace(self.state, sensor_cache=dict(self.state.sensor_cache),
                       rng_state=dict(self.rng.bit_generator.state))

    def restore(self, state: FirmwareState) -> None:
        self.rng.bit_generator.state = state.rng_state
        self.state = replace(state, sensor_cache=dict(state.sensor_cache))
        speeds = state.speed_target if state.speed_mode else state.command_speed
        self.world.set_wheel_speeds(*speeds)
