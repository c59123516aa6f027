"""A scripted, misbehaving Khepera on a pty pair, for driver tests.

Its robot end is driven by `protocol.RobotSession` in a thread (so sync tests, such as the CLI's,
can use it as well as async ones). Faults are planned per command: `faults[("N", 2)]` applies
to the second `N` the device receives.
"""

from __future__ import annotations

import contextlib
import heapq
import os
import select
import threading
import time
import tty
from dataclasses import dataclass, field
from typing import Literal

from protocol import BadLine, Command, RobotSession, encode_reply

FaultKind = Literal["drop", "wrong_letter", "garbage_line", "garbage_glued", "error", "delay",
                    "truncate"]

PROXIMITY = (11, 22, 33, 44, 55, 66, 77, 88)


@dataclass(frozen=True)
class Fault:
    kind: FaultKind
    delay: float = 0.0  # seconds, for "delay"


@dataclass
class FakeKhepera:
    faults: dict[tuple[str, int], Fault] = field(default_factory=dict)
    silent: bool = False  # never answer anything
    received: list[Command] = field(default_factory=list)
    chunks: list[bytes] = field(default_factory=list)
    encoders: list[int] = field(default_factory=lambda: [1000, -2000])
    speeds: list[int] = field(default_factory=lambda: [0, 0])
    count_h: bool = False  # the k-th H answers (k, -k), so a stale reply shows

    def __post_init__(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._session = RobotSession()
        self._counts: dict[str, int] = {}
        self._outbox: list[tuple[float, int, bytes]] = []  # (due, seq, data), a heap
        self._seq = 0
        self._last_due = 0.0
        self._stop = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    # --- the test's handle ---------------------------------------------------------------

    def letters(self) -> str:
        return "".join(c.letter for c in self.received)

    def hang_up(self) -> None:
        """The device disappears: its end of the pty closes."""
        self._stop = True
        os.write(self._wake_w, b"x")
        self._thread.join(2)
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)

    def close(self) -> None:
        if not self._stop:
            self.hang_up()
        for fd in (self._wake_r, self._wake_w):
            os.close(fd)

    # --- the robot end ---------------------------------------------------------------------

    def _run(self) -> None:
        while not self._stop:
            timeout = max(0.0, self._outbox[0][0] - time.monotonic()) if self._outbox else None
            ready, _, _ = select.select([self._master, self._wake_r], [], [], timeout)
            if self._stop:
                return
            if self._master in ready:
                try:
                    data = os.read(self._master, 4096)
                except OSError:
                    return
                self.chunks.append(data)
                for event in self._session.receive(data):
                    self._handle(event)
            now = time.monotonic()
            while self._outbox and self._outbox[0][0] <= now:
                os.write(self._master, heapq.heappop(self._outbox)[2])

    def _send(self, data: bytes, delay: float = 0.0) -> None:
        # Replies leave in order even when one of them is delayed, as on the real robot.
        due = max(time.monotonic() + delay, self._last_due)
        self._last_due = due
        self._seq += 1
        heapq.heappush(self._outbox, (due, self._seq, data))

    def _handle(self, event: Command | BadLine) -> None:
        if isinstance(event, BadLine):
            self._send(event.reply)
            return
        self.received.append(event)
        if self.silent:
            return
        count = self._counts[event.letter] = self._counts.get(event.letter, 0) + 1
        reply = self._reply(event)
        fault = self.faults.get((event.letter, count))
        if fault is None:
            self._send(reply)
        elif fault.kind == "delay":
            self._send(reply, fault.delay)
        elif fault.kind == "wrong_letter":
            # The reply of a command that is not pending (as if the robot misheard).
            self._send(encode_reply("O", *(500,) * 8) if event.letter != "O"
                       else encode_reply("N", *PROXIMITY))
        elif fault.kind == "garbage_line":
            self._send(b"#?!garbage\r\n" + reply)
        elif fault.kind == "garbage_glued":
            self._send(b"@@" + reply)
        elif fault.kind == "error":
            self._send(b"z,Protocol error\r\n")
        elif fault.kind == "truncate":
            self._send(reply[: max(3, len(reply) // 2)] + b"\r\n")
        # "drop": nothing is sent

    def _reply(self, command: Command) -> bytes:
        letter, args = command.letter, command.args
        if letter == "B":
            return encode_reply("B", "5.02", "5.01")
        if letter == "N":
            return encode_reply("N", *PROXIMITY)
        if letter == "O":
            return encode_reply("O", *(500,) * 8)
        if letter == "H":
            if self.count_h:
                return encode_reply("H", self._counts["H"], -self._counts["H"])
            return encode_reply("H", *self.encoders)
        if letter == "E":
            return encode_reply("E", *self.speeds)
        if letter == "K":
            return encode_reply("K", 0, 1, 0, 0, 1, 0)
        if letter == "D":
            self.speeds = [int(a) for a in args]
        elif letter == "G":
            self.encoders = [int(a) for a in args]
        return encode_reply(letter)
