"""The codec's fast paths give what the general path gives: the same values, or the same error.

The reference is the same function with the fast paths switched off (`codec._INT_FIELDS`
emptied of bounds), so every line and argument list below goes through both.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol import COMMANDS, ProtocolError, codec
from protocol.codec import Value

_LETTERS = sorted(COMMANDS)
_INT_LETTERS = [k for k, (args, reply) in codec._INT_FIELDS.items() if args or reply]
#: numbers near the table's bounds, and the spellings int() takes but the protocol does not
_NUMBER = st.one_of(st.integers(-300, 1100), st.sampled_from(
    [-(2**31) - 1, -(2**31), 2**31 - 1, 2**31, 2**23 - 2, 2**23 - 1, 65535, 65536]))
_FIELD = st.one_of(_NUMBER.map(str), st.sampled_from(
    ["", " 1", "1 ", "1_0", "+3", "-0", "007", "x", "5.02", "1e3", "0x1f", "-"]))


@contextmanager
def _general_path() -> Iterator[None]:
    saved = dict(codec._INT_FIELDS)
    codec._INT_FIELDS.update({k: (None, None) for k in saved})
    try:
        yield
    finally:
        codec._INT_FIELDS.update(saved)


def _outcome(call: Callable[[], object]) -> object:
    try:
        return call()
    except ProtocolError as exc:
        return type(exc), str(exc)


def _both(call: Callable[[], object]) -> tuple[object, object]:
    fast = _outcome(call)
    with _general_path():
        return fast, _outcome(call)


def test_the_fast_paths_cover_a_control_steps_traffic() -> None:
    # N, H and D are a control step; if they fell off the fast path the speed-up would be gone.
    assert {"N", "H", "D"} <= set(_INT_LETTERS)
    assert codec._INT_FIELDS["T"] == (None, None)  # variadic text: the general path only


@given(st.sampled_from(_LETTERS), st.lists(_FIELD, max_size=9), st.booleans())
def test_decoding_agrees(letter: str, fields: list[str], as_reply: bool) -> None:
    head = COMMANDS[letter].reply_letter if as_reply else letter
    line = ",".join([head, *fields]).encode()
    if as_reply:
        fast, general = _both(lambda: codec.decode_reply(letter, line))
    else:
        fast, general = _both(lambda: codec.decode_command(line))
    assert fast == general


@given(st.sampled_from(_LETTERS),
       st.lists(st.one_of(_NUMBER, st.booleans(), st.sampled_from(["7", "a"])), max_size=9),
       st.booleans())
def test_encoding_agrees(letter: str, values: list[Value], as_reply: bool) -> None:
    encode = codec.encode_reply if as_reply else codec.encode_command
    fast, general = _both(lambda: encode(letter, *values))
    assert fast == general


@pytest.mark.parametrize(("letter", "values"), [
    ("D", (True, 0)), ("D", (0, 1.0)), ("D", (127, 128)), ("D", (0,)), ("D", (0, 0, 0)),
    ("N", (1, 2, 3, 4, 5, 6, 7, 1024)), ("H", (2**31 - 1, -(2**31))), ("H", (2**31, 0)),
    ("I", (5,)), ("I", (6,)), ("B", ("5.02", "5.01")), ("T", (1, "x")), ("X", ()),
])
def test_encoding_agrees_at_the_edges(letter: str, values: tuple[Value, ...]) -> None:
    for encode in (codec.encode_reply, codec.encode_command):
        if letter == "X" and encode is codec.encode_reply:
            continue  # a reply to no command is a KeyError, not a protocol error
        fast, general = _both(lambda: encode(letter, *values))  # noqa: B023 (called at once)
        assert fast == general


@pytest.mark.parametrize("line", [
    b"n,1,2,3,4,5,6,7,8", b"n,1,2,3,4,5,6,7", b"n,1,2,3,4,5,6,7,1024", b"n, 1,2,3,4,5,6,7,8",
    b"n,1_0,2,3,4,5,6,7,8", b"h,+5,-0", b"h,2147483648,0", b"h,1,", b"e,0x1,2", b"k,1,1,0,1,1,-3",
    b"i,1023", b"b,5.02,5.01",
])
def test_decoding_agrees_at_the_edges(line: bytes) -> None:
    letter = chr(line[0]).upper()
    fast, general = _both(lambda: codec.decode_reply(letter, line))
    assert fast == general
    command = letter.encode() + line[1:]
    fast, general = _both(lambda: codec.decode_command(command))
    assert fast == general


def test_the_reference_really_is_the_general_path() -> None:
    # Without this, a broken switch would compare the fast path with itself.
    calls: list[int] = []
    original = codec._parse_fields

    def counting(*args: Any) -> tuple[Value, ...]:
        calls.append(1)
        return original(*args)

    codec._parse_fields = counting  # type: ignore[assignment]
    try:
        codec.decode_reply("N", b"n,1,2,3,4,5,6,7,8")
        assert calls == []
        with _general_path():
            codec.decode_reply("N", b"n,1,2,3,4,5,6,7,8")
        assert calls == [1]
    finally:
        codec._parse_fields = original
