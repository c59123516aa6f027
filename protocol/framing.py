"""Incremental line framer: bytes in any chunking, lines out.

CR, LF and CRLF each end one line (a CR followed by LF is one terminator even when the two
arrive in separate chunks). Empty lines are skipped. A line longer than `max_len` characters is
discarded and reported as a `LineTooLong` event, and framing resumes at the next terminator, so
garbage never spills past the line it is on. Bytes that are never part of the protocol (NUL and
other control characters, non-ASCII) are dropped from the line: one known client sends a NUL
after its terminator, which would otherwise be glued to the next command.
"""

from __future__ import annotations

from dataclasses import dataclass

from protocol.errors import LineTooLong

MAX_LINE = 80
_KEEP = bytes(range(0x20, 0x7F))
_DELETE = bytes(b for b in range(256) if b not in _KEEP and b not in (0x0D, 0x0A))


@dataclass(frozen=True)
class Line:
    data: bytes


@dataclass(frozen=True)
class Overlong:
    error: LineTooLong


Event = Line | Overlong


class LineFramer:
    def __init__(self, max_len: int = MAX_LINE) -> None:
        self.max_len = max_len
        self._buf = bytearray()
        self._discarding = False  # inside an over-long line, waiting for its terminator
        self._discarded = 0
        self._head = b""
        self._after_cr = False

    def feed(self, data: bytes) -> list[Event]:
        events: list[Event] = []
        clean = data.translate(None, _DELETE)
        start = 0
        n = len(clean)
        while start < n:
            if self._after_cr:
                self._after_cr = False
                if clean[start] == 0x0A:
                    start += 1
                    continue
            cr = clean.find(b"\r", start)
            lf = clean.find(b"\n", start)
            ends = [i for i in (cr, lf) if i >= 0]
            end = min(ends) if ends else -1
            chunk = clean[start:] if end < 0 else clean[start:end]
            self._take(chunk)
            if end < 0:
                break
            self._finish(events)
            self._after_cr = clean[end] == 0x0D
            start = end + 1
        return events

    def _take(self, chunk: bytes) -> None:
        if self._discarding:
            self._discarded += len(chunk)
            return
        self._buf += chunk
        if len(self._buf) > self.max_len:
            self._discarding = True
            self._head = bytes(self._buf[:32])
            self._discarded = len(self._buf)
            self._buf.clear()

    def _finish(self, events: list[Event]) -> None:
        if self._discarding:
            events.append(Overlong(LineTooLong(
                f"line of {self._discarded} characters over the limit of {self.max_len} "
                "discarded", self._head)))
            self._discarding = False
            self._discarded = 0
        elif self._buf:
            events.append(Line(bytes(self._buf)))
            self._buf.clear()

    @property
    def pending(self) -> bytes:
        """Bytes of the unterminated line held so far."""
        return bytes(self._buf)
