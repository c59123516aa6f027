"""Host-side session: matches reply lines to the commands sent, in order, with resync.

The robot answers commands in order. A client may pipeline several commands; `HostSession`
keeps them in a queue and pairs each incoming line with the oldest pending command. When a
line does not start with that command's reply letter the stream is resynchronised:

* a line that is an error form answers the oldest pending command;
* a line whose letter is that of a *later* pending command means the replies before it were
  lost: those commands are reported `Lost`, and the line answers the later one;
* a line that answers nothing pending (a late reply after a timeout, garbage) is reported
  `Stray` and dropped.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from protocol.codec import (
    DEFAULT_ERROR_FORMS,
    Command,
    ErrorForms,
    ErrorReply,
    Reply,
    Value,
    decode_reply,
    encode_command,
)
from protocol.errors import LineTooLong, MalformedReply, ProtocolError
from protocol.framing import MAX_LINE, Line, LineFramer


@dataclass(frozen=True)
class Answered:
    command: Command
    reply: Reply


@dataclass(frozen=True)
class Refused:
    command: Command
    error: ErrorReply


@dataclass(frozen=True)
class Corrupt:
    """A line that carried the right letter but failed to decode (corrupted or truncated)."""

    command: Command
    error: MalformedReply


@dataclass(frozen=True)
class Lost:
    command: Command


@dataclass(frozen=True)
class Stray:
    line: bytes
    error: ProtocolError


HostEvent = Answered | Refused | Corrupt | Lost | Stray


class HostSession:
    def __init__(self, forms: ErrorForms = DEFAULT_ERROR_FORMS, max_line: int = MAX_LINE) -> None:
        self.forms = forms
        self._framer = LineFramer(max_line)
        self._pending: deque[Command] = deque()

    @property
    def pending(self) -> tuple[Command, ...]:
        return tuple(self._pending)

    def send(self, letter: str, *args: Value) -> bytes:
        """Queue a command and return the bytes to write."""
        data = encode_command(letter, *args)
        self._pending.append(Command(letter, tuple(args)))
        return data

    def abandon(self) -> tuple[Command, ...]:
        """Forget every pending command (after a timeout); late replies will be `Stray`."""
        dropped = tuple(self._pending)
        self._pending.clear()
        return dropped

    def receive(self, data: bytes) -> list[HostEvent]:
        events: list[HostEvent] = []
        for frame in self._framer.feed(data):
            if isinstance(frame, Line):
                events.extend(self._line(frame.data))
            elif self._pending:
                # An over-long line can only be a damaged reply to the oldest command.
                events.append(Corrupt(self._pending.popleft(),
                                      MalformedReply(str(frame.error), frame.error.offending)))
            else:
                events.append(Stray(frame.error.offending, frame.error))
        return events

    def _line(self, line: bytes) -> list[HostEvent]:
        text = line.decode("ascii", errors="replace")
        if self._pending and self.forms.is_error(text):
            return [Refused(self._pending.popleft(), ErrorReply(text))]
        letter = text[:1]
        for index, command in enumerate(self._pending):
            if command.spec.reply_letter != letter or (len(text) > 1 and text[1] != ","):
                continue
            lost = [Lost(self._pending.popleft()) for _ in range(index)]
            command = self._pending.popleft()
            try:
                reply = decode_reply(command.letter, line, self.forms)
            except MalformedReply as exc:
                return [*lost, Corrupt(command, exc)]
            assert isinstance(reply, Reply)
            return [*lost, Answered(command, reply)]
        reason = "no pending command" if not self._pending else (
            f"expected a reply to {self._pending[0].letter}")
        return [Stray(line, LineTooLong(reason, line) if len(line) > MAX_LINE
                      else MalformedReply(f"unexpected line: {reason}", line))]
