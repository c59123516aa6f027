"""The Khepera I/II command table (docs/protocol.md). Encoder and decoder both derive from it."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from functools import cached_property

INT32_MIN = -(2**31)
INT32_MAX = 2**31 - 1
POSITION_LIMIT = 2**23 - 2


class Kind(Enum):
    INT = "int"
    TEXT = "text"  # a version number such as 5.02, or a turret's free-form answer


@dataclass(frozen=True)
class Field:
    name: str
    lo: int = INT32_MIN
    hi: int = INT32_MAX
    kind: Kind = Kind.INT


@dataclass(frozen=True)
class CommandSpec:
    letter: str
    args: tuple[Field, ...]
    reply: tuple[Field, ...]
    doc: str
    variadic: bool = False  # extra text fields allowed after the fixed ones (turret T)

    @cached_property  # looked up on every reply
    def reply_letter(self) -> str:
        return self.letter.lower()


def _f(name: str, lo: int = INT32_MIN, hi: int = INT32_MAX) -> Field:
    return Field(name, lo, hi)


def _text(name: str) -> Field:
    return Field(name, kind=Kind.TEXT)


_GAIN = (0, 65535)
_SPEED = (-127, 127)
_PROX = (0, 1023)

COMMANDS: dict[str, CommandSpec] = {
    s.letter: s
    for s in (
        CommandSpec("A", (_f("kp", *_GAIN), _f("ki", *_GAIN), _f("kd", *_GAIN)), (),
                    "set the speed PID gains"),
        CommandSpec("B", (), (_text("bios"), _text("protocol")), "read the versions"),
        CommandSpec("C", (_f("pos_l", -POSITION_LIMIT, POSITION_LIMIT),
                          _f("pos_r", -POSITION_LIMIT, POSITION_LIMIT)), (),
                    "move to absolute positions (position mode)"),
        CommandSpec("D", (_f("speed_l", *_SPEED), _f("speed_r", *_SPEED)), (),
                    "set wheel speeds in pulses per 10 ms (speed mode)"),
        CommandSpec("E", (), (_f("speed_l"), _f("speed_r")), "read the measured wheel speeds"),
        CommandSpec("F", (_f("kp", *_GAIN), _f("ki", *_GAIN), _f("kd", *_GAIN)), (),
                    "set the position PID gains"),
        CommandSpec("G", (_f("pos_l"), _f("pos_r")), (), "set the position counters"),
        CommandSpec("H", (), (_f("pos_l"), _f("pos_r")), "read the position counters"),
        CommandSpec("I", (_f("channel", 0, 5),), (_f("value", 0, 1023),), "read an A/D channel"),
        CommandSpec("J", (_f("vmax_l", 0, 127), _f("acc_l", 0, 255),
                          _f("vmax_r", 0, 127), _f("acc_r", 0, 255)), (),
                    "set the position-mode speed profile"),
        CommandSpec("K", (), (_f("target_l", 0, 1), _f("mode_l", 0, 1), _f("error_l"),
                              _f("target_r", 0, 1), _f("mode_r", 0, 1), _f("error_r")),
                    "read the motion controller status"),
        CommandSpec("L", (_f("led", 0, 1), _f("action", 0, 2)), (), "switch an LED"),
        CommandSpec("N", (), tuple(_f(f"prox{i}", *_PROX) for i in range(8)),
                    "read the 8 proximity sensors"),
        CommandSpec("O", (), tuple(_f(f"amb{i}", *_PROX) for i in range(8)),
                    "read the 8 ambient light sensors"),
        CommandSpec("P", (_f("pwm_l", -255, 255), _f("pwm_r", -255, 255)), (),
                    "set the motor PWM"),
        CommandSpec("R", (_f("address", 0, 63),), (_f("byte", 0, 255),),
                    "read a byte on the extension bus"),
        CommandSpec("W", (_f("data", 0, 255), _f("address", 0, 63)), (),
                    "write a byte on the extension bus"),
        CommandSpec("T", (_f("turret_id", 0, 255), _text("turret_cmd")),
                    (_text("turret_id"), _text("turret_cmd")),
                    "turret pass-through", variadic=True),
    )
}
