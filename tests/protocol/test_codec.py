"""Codec: every command round-trips both directions, and bad input raises the typed errors."""

from __future__ import annotations

import contextlib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol import (
    COMMANDS,
    Command,
    ErrorReply,
    Kind,
    MalformedCommand,
    MalformedReply,
    OutOfRange,
    ProtocolError,
    Reply,
    UnknownCommand,
    WrongArity,
    decode_command,
    decode_reply,
    encode_command,
    encode_reply,
)
from protocol.commands import CommandSpec, Field

_TEXT = st.text(alphabet="0123456789.ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz",
                min_size=1, max_size=6)


def _values(fields: tuple[Field, ...]) -> st.SearchStrategy[tuple[int | str, ...]]:
    parts = [_TEXT if f.kind is Kind.TEXT else st.integers(f.lo, f.hi) for f in fields]
    return st.tuples(*parts)


@st.composite
def _command(draw: st.DrawFn) -> tuple[CommandSpec, tuple[int | str, ...]]:
    spec = draw(st.sampled_from(list(COMMANDS.values())))
    return spec, draw(_values(spec.args))


@st.composite
def _reply(draw: st.DrawFn) -> tuple[CommandSpec, tuple[int | str, ...]]:
    spec = draw(st.sampled_from(list(COMMANDS.values())))
    return spec, draw(_values(spec.reply))


@given(_command())
def test_command_round_trip(case: tuple[CommandSpec, tuple[int | str, ...]]) -> None:
    spec, args = case
    wire = encode_command(spec.letter, *args)
    assert wire.endswith(b"\r") and wire[:1] == spec.letter.encode()
    assert decode_command(wire[:-1]) == Command(spec.letter, args)


@given(_reply())
def test_reply_round_trip(case: tuple[CommandSpec, tuple[int | str, ...]]) -> None:
    spec, values = case
    wire = encode_reply(spec.letter, *values)
    assert wire.endswith(b"\r\n") and wire[:1] == spec.letter.lower().encode()
    assert decode_reply(spec.letter, wire[:-2]) == Reply(spec.letter, values)


def test_every_protocol_md_command_is_in_the_table() -> None:
    assert sorted(COMMANDS) == sorted("ABCDEFGHIJKLNOPRWT")
    assert len(COMMANDS["N"].reply) == 8 and len(COMMANDS["K"].reply) == 6
    assert (COMMANDS["D"].args[0].lo, COMMANDS["D"].args[0].hi) == (-127, 127)
    assert COMMANDS["C"].args[0].hi == 2**23 - 2


def test_wire_examples_from_protocol_md() -> None:
    assert encode_command("D", 10, -10) == b"D,10,-10\r"
    assert encode_reply("B", "5.02", "5.01") == b"b,5.02,5.01\r\n"
    assert decode_reply("H", b"h,-5,2147483647") == Reply("H", (-5, 2**31 - 1))
    assert decode_reply("D", b"d") == Reply("D", ())


@pytest.mark.parametrize(
    ("line", "error", "named"),
    [
        (b"X,1", UnknownCommand, "'X'"),
        (b"D,1", WrongArity, "takes 2"),
        (b"D,1,2,3", WrongArity, "takes 2"),
        (b"D,200,0", OutOfRange, "speed_l=200"),
        (b"I,6", OutOfRange, "channel=6"),
        (b"D,a,0", MalformedCommand, "speed_l"),
        (b"D, 1,0", MalformedCommand, "speed_l"),
        (b"d,1,0", MalformedCommand, "upper-case"),
        (b"DD", MalformedCommand, "upper-case"),
        (b"\xff", MalformedCommand, "ASCII"),
    ],
)
def test_bad_commands_raise_typed_errors(line: bytes, error: type[ProtocolError],
                                         named: str) -> None:
    with pytest.raises(error) as caught:
        decode_command(line)
    assert named in str(caught.value)
    assert repr(line) in str(caught.value)  # the message names the offending bytes


@pytest.mark.parametrize(
    ("letter", "line", "named"),
    [
        ("N", b"n,1,2,3", "takes 8"),
        ("N", b"n,1,2,3,4,5,6,7,2000", "prox7=2000"),
        ("H", b"x,1,2", "must start with 'h'"),
        ("H", b"h,1,two", "pos_r"),
    ],
)
def test_bad_replies_raise_malformed_reply(letter: str, line: bytes, named: str) -> None:
    with pytest.raises(MalformedReply) as caught:
        decode_reply(letter, line)
    assert named in str(caught.value)


def test_error_replies_are_recognised() -> None:
    assert decode_reply("N", b"Command not found") == ErrorReply("Command not found")
    assert decode_reply("D", b"z,Protocol error") == ErrorReply("z,Protocol error")


def test_encoder_refuses_what_the_robot_would_refuse() -> None:
    with pytest.raises(OutOfRange):
        encode_command("D", 128, 0)
    with pytest.raises(WrongArity):
        encode_command("N", 1)
    with pytest.raises(UnknownCommand):
        encode_command("Q")
    with pytest.raises(MalformedCommand):
        encode_command("D", 1.5, 0)  # type: ignore[arg-type]


@given(st.binary(max_size=100))
def test_arbitrary_lines_raise_only_typed_errors(line: bytes) -> None:
    with contextlib.suppress(ProtocolError):
        decode_command(line)
    for letter in COMMANDS:
        with contextlib.suppress(ProtocolError):
            decode_reply(letter, line)
