"""Encode and decode single lines, both directions, from the table in `commands`.

Host side: `encode_command` and `decode_reply`. Robot side: `decode_command` and `encode_reply`.
Lines passed in here carry no terminator (the framer strips it); encoders add one.

Each function first tries a fast path, derived from the same table (`_INT_FIELDS`): a line or
arguments of plain in-range integers, the whole of a control step's traffic. It accepts only
what the general path accepts and gives the same values; anything else (text fields, a wrong
count, a space, an out-of-range value) goes through the general path, which says what is
wrong. `tests/protocol/test_codec_fast.py` checks the two agree.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from functools import cached_property

from protocol.commands import COMMANDS, CommandSpec, Field, Kind
from protocol.errors import (
    MalformedCommand,
    MalformedReply,
    OutOfRange,
    ProtocolError,
    UnknownCommand,
    WrongArity,
)

Value = int | str

REPLY_END = b"\r\n"
#: The documented error replies (docs/protocol.md, "Error replies"). Real robots differ; both the
#: emulator and the conformance suite take the forms from `ErrorForms`.
UNKNOWN_COMMAND_REPLY = "Command not found"
PROTOCOL_ERROR_REPLY = "z,Protocol error"
TURRET_UNSUPPORTED_REPLY = "z,Turret order not supported"


@dataclass(frozen=True)
class Command:
    letter: str
    args: tuple[Value, ...] = ()

    @property
    def spec(self) -> CommandSpec:
        return COMMANDS[self.letter]


@dataclass(frozen=True, slots=True)
class Reply:
    letter: str  # the command letter this answers (upper case)
    values: tuple[Value, ...] = ()

    def ints(self) -> tuple[int, ...]:
        return tuple(map(int, self.values))


@dataclass(frozen=True)
class ErrorReply:
    """The device said no: an unknown command, a protocol error, or an unsupported turret."""

    text: str


@dataclass(frozen=True)
class ErrorForms:
    """Which error lines a robot sends (configurable, docs/protocol.md, "Error replies")."""

    unknown_command: str = UNKNOWN_COMMAND_REPLY
    protocol_error: str = PROTOCOL_ERROR_REPLY
    extra: tuple[str, ...] = field(default=(TURRET_UNSUPPORTED_REPLY,))

    @cached_property
    def lines(self) -> frozenset[str]:
        """Every configured error line."""
        return frozenset((self.unknown_command, self.protocol_error, *self.extra))

    def is_error(self, line: str) -> bool:
        return line in self.lines or line.startswith("z,")


DEFAULT_ERROR_FORMS = ErrorForms()


class _Ints:
    """A field list of integers only, with nothing allowed after it: the fast paths' table."""

    __slots__ = ("bounds", "uniform")

    def __init__(self, fields: tuple[Field, ...]) -> None:
        self.bounds = tuple((f.lo, f.hi) for f in fields)
        #: the (lo, hi) all fields share (N, O, H, E, D: a control step's lines), else None
        self.uniform = self.bounds[0] if len(set(self.bounds)) == 1 else None

    def in_range(self, values: tuple[int, ...]) -> bool:
        """As many ints as fields, each within its field's range."""
        if len(values) != len(self.bounds):
            return False
        if self.uniform is not None:
            lo, hi = self.uniform
            return lo <= min(values) and max(values) <= hi
        return all(lo <= v <= hi for v, (lo, hi) in zip(values, self.bounds, strict=True))

    def holds(self, values: tuple[object, ...]) -> bool:
        """Plain ints (not bools, not numpy integers), in range."""
        return set(map(type, values)) <= _INT_TYPE and self.in_range(values)  # type: ignore[arg-type]

    def parse(self, parts: list[str], text: str) -> tuple[int, ...] | None:
        """The fields as `_parse_fields` would give them when all are plain in-range decimal
        integers; None for anything else (the general path then names the fault)."""
        if len(parts) != len(self.bounds) or " " in text or "_" in text:
            return None  # int() would accept padding and underscores; the protocol does not
        try:
            values = tuple(map(int, parts))
        except ValueError:
            return None
        return values if self.in_range(values) else None


_INT_TYPE = {int}


def _ints(fields: tuple[Field, ...], variadic: bool) -> _Ints | None:
    if variadic or any(f.kind is not Kind.INT for f in fields):
        return None
    return _Ints(fields)


#: letter → (its arguments, its reply) where a fast path can decide, else None
_INT_FIELDS: dict[str, tuple[_Ints | None, _Ints | None]] = {
    letter: (_ints(spec.args, spec.variadic), _ints(spec.reply, spec.variadic))
    for letter, spec in COMMANDS.items()
}


def _check(spec_field: Field, value: Value, raw: bytes, error: type[ProtocolError]) -> Value:
    if spec_field.kind is Kind.TEXT:
        text = str(value)
        if not text or "," in text or not text.isprintable():
            raise error(f"field {spec_field.name!r} must be non-empty printable text", raw)
        return text
    if isinstance(value, bool) or not isinstance(value, int):
        raise error(f"field {spec_field.name!r} must be an integer, got {value!r}", raw)
    if not spec_field.lo <= value <= spec_field.hi:
        # Out of range in a reply is one more way for a reply to be malformed.
        range_error = MalformedReply if error is MalformedReply else OutOfRange
        raise range_error(
            f"field {spec_field.name}={value} outside {spec_field.lo}..{spec_field.hi}", raw
        )
    return value


def _parse_fields(parts: list[str], fields: tuple[Field, ...], variadic: bool, raw: bytes,
                  error: type[ProtocolError], what: str) -> tuple[Value, ...]:
    if len(parts) < len(fields) or (len(parts) > len(fields) and not variadic):
        arity_error = WrongArity if error is MalformedCommand else error
        raise arity_error(f"{what} takes {len(fields)} fields, got {len(parts)}", raw)
    values: list[Value] = []
    for i, part in enumerate(parts):
        spec_field = fields[i] if i < len(fields) else Field(f"extra{i}", kind=Kind.TEXT)
        if spec_field.kind is Kind.INT:
            try:
                number = int(part, 10)
            except ValueError:
                raise error(f"{what} field {spec_field.name!r} is not a decimal integer",
                            raw) from None
            if part.strip() != part or "_" in part:
                raise error(f"{what} field {spec_field.name!r} is not a decimal integer", raw)
            values.append(_check(spec_field, number, raw, error))
        else:
            values.append(_check(spec_field, part, raw, error))
    return tuple(values)


def _text_of(line: bytes, error: type[ProtocolError]) -> str:
    try:
        text = line.decode("ascii")
    except UnicodeDecodeError:
        raise error("line is not ASCII", line) from None
    if not text.isprintable():
        raise error("line holds control characters", line)
    return text


# --- host side --------------------------------------------------------------------------


def encode_command(letter: str, *args: Value) -> bytes:
    """Validate against the table and encode, ending with CR (what the robot expects)."""
    fast = _INT_FIELDS.get(letter)
    if fast is not None and fast[0] is not None and fast[0].holds(args):
        return ",".join([letter, *map(str, args)]).encode("ascii") + b"\r"
    spec = COMMANDS.get(letter)
    if spec is None:
        raise UnknownCommand(f"unknown command letter {letter!r}", letter.encode(errors="replace"))
    raw = ",".join([letter, *map(str, args)]).encode("ascii", errors="replace")
    if len(args) < len(spec.args) or (len(args) > len(spec.args) and not spec.variadic):
        raise WrongArity(f"command {letter} takes {len(spec.args)} arguments, got {len(args)}",
                         raw)
    for i, value in enumerate(args):
        spec_field = spec.args[i] if i < len(spec.args) else Field(f"extra{i}", kind=Kind.TEXT)
        _check(spec_field, value, raw, MalformedCommand)
    return raw + b"\r"


def decode_reply(letter: str, line: bytes,
                 forms: ErrorForms = DEFAULT_ERROR_FORMS) -> Reply | ErrorReply:
    """Decode one reply line (terminator stripped) to the command `letter`."""
    spec = COMMANDS[letter]
    text = _text_of(line, MalformedReply)
    if forms.is_error(text):
        return ErrorReply(text)
    parts = text.split(",")
    if parts[0] != spec.reply_letter:
        raise MalformedReply(f"reply to {letter} must start with {spec.reply_letter!r}", line)
    fast_reply = _INT_FIELDS[letter][1]
    if fast_reply is not None:
        ints = fast_reply.parse(parts[1:], text)
        if ints is not None:
            return Reply(letter, ints)
    values = _parse_fields(parts[1:], spec.reply, spec.variadic, line, MalformedReply,
                           f"reply {spec.reply_letter}")
    return Reply(letter, values)


# --- robot side -------------------------------------------------------------------------


def decode_command(line: bytes) -> Command:
    """Decode one command line (terminator stripped) as the robot does."""
    text = _text_of(line, MalformedCommand)
    parts = text.split(",")
    letter = parts[0]
    if len(letter) != 1 or not ("A" <= letter <= "Z"):
        raise MalformedCommand("a command starts with one upper-case letter", line)
    spec = COMMANDS.get(letter)
    if spec is None:
        raise UnknownCommand(f"unknown command letter {letter!r}", line)
    fast_args = _INT_FIELDS[letter][0]
    if fast_args is not None:
        ints = fast_args.parse(parts[1:], text)
        if ints is not None:
            return Command(letter, ints)
    args = _parse_fields(parts[1:], spec.args, spec.variadic, line, MalformedCommand,
                         f"command {letter}")
    return Command(letter, args)


def encode_reply(letter: str, *values: Value) -> bytes:
    """Encode the reply to command `letter`, validated against the table, ending CRLF."""
    spec = COMMANDS[letter]
    fast_reply = _INT_FIELDS[letter][1]
    if fast_reply is not None and fast_reply.holds(values):
        return ",".join([spec.reply_letter, *map(str, values)]).encode("ascii") + REPLY_END
    raw = ",".join([spec.reply_letter, *map(str, values)]).encode("ascii", errors="replace")
    if len(values) < len(spec.reply) or (len(values) > len(spec.reply) and not spec.variadic):
        raise WrongArity(f"reply {spec.reply_letter} has {len(spec.reply)} fields, "
                         f"got {len(values)}", raw)
    for i, value in enumerate(values):
        spec_field = spec.reply[i] if i < len(spec.reply) else Field(f"extra{i}", kind=Kind.TEXT)
        _check(spec_field, value, raw, MalformedReply)
    return raw + REPLY_END


def make_reply(letter: str, *values: Value) -> Reply:
    """The reply to command `letter` with these fields, validated as `encode_reply` validates
    them: the `Reply` that `decode_reply` gives for `encode_reply`'s line, without the line.
    An in-process robot answers with it (`drivers.sim.SimRobot`); plain in-range integers,
    a control step's whole traffic, take the table's fast path and no text at all."""
    if not values:
        return _bare_reply(letter)
    fast_reply = _INT_FIELDS[letter][1]
    if fast_reply is not None and fast_reply.holds(values):
        return Reply(letter, values)  # str() then int() of a plain int is that int
    return _reply_of_line(letter, values)


@functools.cache
def _bare_reply(letter: str) -> Reply:
    """A reply without fields (an acknowledgement: every control step's `d`), checked once."""
    return _reply_of_line(letter, ())


def _reply_of_line(letter: str, values: tuple[Value, ...]) -> Reply:
    line = encode_reply(letter, *values)
    reply = decode_reply(letter, line.removesuffix(REPLY_END))
    if isinstance(reply, ErrorReply):  # a text field may not make a reply read as an error
        raise MalformedReply(f"reply {COMMANDS[letter].reply_letter} reads as an error line",
                             line)
    return reply


def encode_error(text: str) -> bytes:
    return text.encode("ascii") + REPLY_END
