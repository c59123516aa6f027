"""Hypothesis over the protocol stack and the emulator's command handler (issue 8).

Arbitrary input never raises anything but a typed `protocol.ProtocolError` (the sessions and the
firmware raise nothing at all: bad lines become events or error replies), and afterwards the
firmware still answers `B` with `b,5.02,5.01`. Inputs mix random bytes with near-valid command
and reply lines, which reach deeper than noise. `bench/fuzz.py` runs 100,000+ per target.
"""

from __future__ import annotations

import contextlib
from functools import cache

from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import (
    COMMANDS,
    MAX_LINE,
    Command,
    HostSession,
    LineFramer,
    ProtocolError,
    RobotSession,
    decode_command,
    decode_reply,
    encode_command,
    encode_reply,
)
from protocol.framing import Line
from sim_backend.arena import load_arena
from sim_backend.firmware import Firmware, firmware_rng
from sim_backend.world import World

EXAMPLES = settings(max_examples=300, deadline=None)
VERSION_REPLY = b"b,5.02,5.01\r\n"

letters = st.sampled_from([*sorted(COMMANDS), "Q", "Z", "n", "b", "z", ""])
numbers = st.one_of(st.integers(-300, 300), st.integers(-2**40, 2**40),
                    st.sampled_from([2**23 - 2, 2**23 - 1, -(2**23), 2**31, 1023, 1024, 127, 128]))
fields = st.one_of(numbers.map(str), st.text(",-+ 0123456789x._", max_size=6),
                   st.text(max_size=4))


@st.composite
def near_lines(draw: st.DrawFn) -> bytes:
    """`L,field,...` with a random terminator, or none; letters and fields often valid."""
    parts = [draw(letters), *draw(st.lists(fields, max_size=9))]
    text = ",".join(parts).encode("utf-8", errors="replace")
    return text + draw(st.sampled_from([b"\r", b"\n", b"\r\n", b"", b"\x00\r"]))


chunks = st.lists(st.one_of(st.binary(max_size=120), near_lines()), max_size=12)


@cache
def firmware() -> Firmware:
    """One firmware for all examples: building a world per example would be the whole cost.
    Sharing it is the point, too: state left by one input must not break the next."""
    return Firmware(World(load_arena("default"), seed=0), rng=firmware_rng(0))


@EXAMPLES
@given(chunks)
def test_framer_yields_clean_short_lines(data: list[bytes]) -> None:
    framer = LineFramer()
    for chunk in data:
        for event in framer.feed(chunk):
            if isinstance(event, Line):
                assert event.data and len(event.data) <= MAX_LINE
                assert all(0x20 <= b < 0x7F for b in event.data)
    assert b"\r" not in framer.pending and b"\n" not in framer.pending


@EXAMPLES
@given(st.one_of(st.binary(max_size=100), near_lines()), st.sampled_from(sorted(COMMANDS)))
def test_decoders_raise_only_protocol_errors(line: bytes, letter: str) -> None:
    line = line.rstrip(b"\r\n")
    for decode in (decode_command, lambda raw: decode_reply(letter, raw)):
        with contextlib.suppress(ProtocolError):
            decode(line)


values = st.one_of(numbers, st.text(max_size=6), st.booleans())


@EXAMPLES
@given(letters, st.lists(values, max_size=9))
def test_encoders_raise_only_protocol_errors_and_round_trip(letter: str,
                                                            args: list[int | str]) -> None:
    try:
        encoded = encode_command(letter, *args)
    except ProtocolError:
        pass
    else:  # what the host may send, the robot decodes to the same command
        decoded = decode_command(encoded.rstrip(b"\r"))
        assert encode_command(decoded.letter, *decoded.args) == encoded
    if letter in COMMANDS:
        try:
            reply = encode_reply(letter, *args)
        except ProtocolError:
            pass
        else:
            decode_reply(letter, reply.rstrip(b"\r\n"))


pending = st.lists(st.sampled_from([Command("N"), Command("H"), Command("D", (1, 2)),
                                    Command("B"), Command("K")]), max_size=4)


@EXAMPLES
@given(pending, chunks)
def test_host_session_turns_any_input_into_events(commands: list[Command],
                                                  data: list[bytes]) -> None:
    session = HostSession()
    for command in commands:
        session.send(command.letter, *command.args)
    resolved = 0
    for chunk in data:
        for event in session.receive(chunk):
            resolved += not hasattr(event, "line")  # everything but Stray resolves a command
    assert resolved + len(session.pending) == len(commands)


@EXAMPLES
@given(chunks)
def test_robot_session_and_firmware_survive_any_input(data: list[bytes]) -> None:
    session = RobotSession()
    for chunk in data:
        session.receive(chunk)
    fw = firmware()
    for chunk in data:
        fw.receive(chunk)
        fw.advance(0.01)
    fw.receive(b"\r\n")  # ends any half line (its reply, whatever it was, is not ours)
    assert fw.receive(b"B\r") == VERSION_REPLY
