"""Framer and sessions: any chunking, all terminators, garbage confined to its own line."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from protocol import (
    Answered,
    BadLine,
    Command,
    Corrupt,
    HostSession,
    LineFramer,
    Lost,
    Refused,
    RobotSession,
    Stray,
    encode_reply,
)
from protocol.framing import Line, Overlong


def _feed_chunks(framer: LineFramer, data: bytes, cuts: list[int]) -> list[object]:
    events: list[object] = []
    last = 0
    for cut in sorted(set(c % (len(data) + 1) for c in cuts)):
        events += framer.feed(data[last:cut])
        last = cut
    events += framer.feed(data[last:])
    return events


@given(st.lists(st.sampled_from([b"\r", b"\n", b"\r\n"]), min_size=3, max_size=3),
       st.lists(st.integers(0, 100)))
def test_cr_lf_crlf_each_end_one_line_in_any_chunking(terms: list[bytes], cuts: list[int]) -> None:
    data = b"B" + terms[0] + b"N" + terms[1] + terms[1] + b"H" + terms[2]
    events = _feed_chunks(LineFramer(), data, cuts)
    assert events == [Line(b"B"), Line(b"N"), Line(b"H")]


def test_cr_then_lf_in_separate_chunks_is_one_terminator() -> None:
    framer = LineFramer()
    assert framer.feed(b"B\r") == [Line(b"B")]
    assert framer.feed(b"\nN\r") == [Line(b"N")]


def test_overlong_line_is_dropped_with_an_event_and_the_next_line_survives() -> None:
    framer = LineFramer(max_len=80)
    events = framer.feed(b"N" * 81) + framer.feed(b"N" * 500 + b"\r\nB\r\n")
    assert len(events) == 2 and isinstance(events[0], Overlong)
    assert "581 characters" in str(events[0].error) and b"NNN" in events[0].error.offending
    assert events[1] == Line(b"B")
    assert LineFramer(max_len=80).feed(b"N" * 80 + b"\n") == [Line(b"N" * 80)]


def test_nul_after_a_terminator_does_not_glue_to_the_next_command() -> None:
    assert LineFramer().feed(b"B\r\x00N\r\n") == [Line(b"B"), Line(b"N")]


@given(st.binary(max_size=300), st.lists(st.integers(0, 400)))
def test_garbage_never_desynchronises_past_its_line(garbage: bytes, cuts: list[int]) -> None:
    session = RobotSession()
    stream = garbage + b"\r" + b"B\r\n"
    events = []
    last = 0
    for cut in sorted(set(c % (len(stream) + 1) for c in cuts)):
        events += session.receive(stream[last:cut])
        last = cut
    events += session.receive(stream[last:])
    assert events[-1] == Command("B", ())
    for event in events[:-1]:
        assert isinstance(event, BadLine | Command)


def test_robot_session_answers_errors_in_the_configured_forms() -> None:
    events = RobotSession().receive(b"X\rD,1\r" + b"A" * 90 + b"\r")
    assert [e.reply for e in events if isinstance(e, BadLine)] == [
        b"Command not found\r\n", b"z,Protocol error\r\n", b"z,Protocol error\r\n"]


def test_host_session_pairs_pipelined_replies_in_order() -> None:
    host = HostSession()
    wire = host.send("N") + host.send("H") + host.send("D", 5, 5)
    assert wire == b"N\rH\rD,5,5\r"
    reply = encode_reply("N", *[7] * 8) + encode_reply("H", 1, 2) + encode_reply("D")
    events = [e for i in range(len(reply)) for e in host.receive(reply[i:i + 1])]
    assert [type(e) for e in events] == [Answered, Answered, Answered]
    assert [e.reply.values for e in events if isinstance(e, Answered)] == [
        (7,) * 8, (1, 2), ()]
    assert host.pending == ()


def test_host_session_resynchronises_on_lost_stray_corrupt_and_refused() -> None:
    host = HostSession()
    host.send("N")
    host.send("H")
    host.send("E")
    host.send("B")
    events = host.receive(b"junk\r\nh,1,2\r\ne,1\r\nz,Protocol error\r\n")
    kinds = [type(e) for e in events]
    assert kinds == [Stray, Lost, Answered, Corrupt, Refused]
    assert isinstance(events[1], Lost) and events[1].command.letter == "N"
    assert isinstance(events[3], Corrupt) and b"e,1" in events[3].error.offending
    assert host.pending == ()
    assert isinstance(host.receive(b"n,1,1,1,1,1,1,1,1\r\n")[0], Stray)  # late: nothing pending


@given(st.binary(max_size=400))
def test_host_session_never_raises_on_arbitrary_bytes(data: bytes) -> None:
    host = HostSession()
    for letter in "NHEBDK":
        host.send(letter, *((0, 0) if letter == "D" else ()))
    host.receive(data)
    assert len(host.pending) <= 6
