"""Robot-side session: the bytes a robot receives in, decoded commands or errors out."""

from __future__ import annotations

from dataclasses import dataclass

from protocol.codec import DEFAULT_ERROR_FORMS, Command, ErrorForms, decode_command, encode_error
from protocol.errors import LineTooLong, ProtocolError, UnknownCommand
from protocol.framing import MAX_LINE, Line, LineFramer


@dataclass(frozen=True)
class BadLine:
    """A line the robot cannot execute; `reply` is what it answers."""

    error: ProtocolError
    reply: bytes


RobotEvent = Command | BadLine


class RobotSession:
    def __init__(self, forms: ErrorForms = DEFAULT_ERROR_FORMS, max_line: int = MAX_LINE) -> None:
        self.forms = forms
        self._framer = LineFramer(max_line)

    def receive(self, data: bytes) -> list[RobotEvent]:
        events: list[RobotEvent] = []
        for frame in self._framer.feed(data):
            if isinstance(frame, Line):
                try:
                    events.append(decode_command(frame.data))
                except ProtocolError as exc:
                    events.append(BadLine(exc, self.error_reply(exc)))
            else:
                events.append(BadLine(frame.error, self.error_reply(frame.error)))
        return events

    def error_reply(self, error: ProtocolError) -> bytes:
        if isinstance(error, UnknownCommand):
            return encode_error(self.forms.unknown_command)
        assert isinstance(error, ProtocolError | LineTooLong)
        return encode_error(self.forms.protocol_error)
