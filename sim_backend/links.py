"""How the serial emulator's connections carry bytes: pacing, back-pressure, the pty and TCP.

Each connection is a `Channel` (its own `RobotSession` and wires) on a link — the pty
(`PtyLink`) or one TCP client (`TcpClient`) — and runs its lines through the `Host` that
serves them (`sim_backend.emulator.Emulator`).

Pacing (`baud`): one character costs 11 bit times in each direction (start + 8 data + 2 stop).
A command is executed when its last character would have arrived, and a reply is written when
its last character would have left, with back-to-back characters on each wire.

Back-pressure: no client can make the emulator do unbounded work at once or hold unbounded
bytes, so a flooding client never delays the pty or the other clients. Each connection runs at
most `TURN_LINES` lines per turn of the event loop (the rest waits for a later turn, so the
connections interleave) and holds at most `INPUT_HIGH` bytes of input it has not run yet;
beyond that its link stops reading (the sender's writes then block in its kernel, as on any
flow-controlled socket). A TCP client whose unread replies fill its transport's buffer
(`OUTPUT_HIGH`) is paused: none of its input is read or run until it has read them down to
`OUTPUT_LOW`. The pty keeps a real robot's behaviour instead: a host that does not read loses
the oldest bytes beyond `MAX_BACKLOG` (a robot's bytes are lost on the wire). Each of these is
logged at most once per `LOG_EVERY_S` per connection, with the count since the last line.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import math
import os
import socket
import time
import tty
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

from protocol import BadLine, Command, ErrorForms, RobotSession
from sim_backend.faults import FaultInjector

log = logging.getLogger("sim_backend.emulator")  # one logger for the emulator and its links

BITS_PER_CHAR = 11
MAX_BACKLOG = 64 * 1024  # pty: unread reply bytes kept; older ones are dropped
OUTPUT_HIGH = 64 * 1024  # TCP: unread reply bytes at which the client is paused
OUTPUT_LOW = 16 * 1024  # TCP: ... and below which it resumes
OUTPUT_CAP = 4 * OUTPUT_HIGH  # TCP: replies past this are dropped (only stragglers get here)
INPUT_HIGH = 16 * 1024  # input bytes held, not yet run, at which a link stops reading
TURN_LINES = 64  # lines one connection runs per turn of the event loop
SLICE = 128  # input bytes framed at a time (at most 64 lines)
LOG_EVERY_S = 5.0  # one warning per connection and condition per this many seconds


class Host(Protocol):
    """What a connection needs of the emulator that serves it."""

    baud: int | None
    forms: ErrorForms
    faults: FaultInjector | None
    clients: set[TcpClient]

    def execute(self, event: Command | BadLine) -> bytes:
        """The reply to one line (a command or a line the session could not parse)."""
        ...


class Wire:
    """One direction of a paced serial line: when does a burst of characters finish?"""

    def __init__(self, baud: int | None) -> None:
        self.char_s = BITS_PER_CHAR / baud if baud else 0.0
        self._busy_until = 0.0

    def done_at(self, now: float, chars: int) -> float:
        self._busy_until = max(now, self._busy_until) + chars * self.char_s
        return self._busy_until


class Throttle:
    """Lets a repeating warning through at most once per `every` seconds (wall time), with the
    number of occurrences it stands for; `total` counts them all."""

    def __init__(self, every: float = LOG_EVERY_S) -> None:
        self.every = every
        self.total = 0
        self._since = 0
        self._next = -math.inf

    def hit(self, n: int = 1) -> int:
        """Count `n` occurrences; when a report is due, how many since the last one, else 0."""
        self.total += n
        self._since += n
        now = time.monotonic()
        if now < self._next:
            return 0
        self._next = now + self.every
        since, self._since = self._since, 0
        return since


class Channel:
    """One client connection: stream in, replies out, each direction paced by its own Wire.

    `sink` writes reply bytes to the client; `set_reading(on)` starts or stops reading its
    input. The link tells the channel when the client's output is full (`output_paused`)."""

    def __init__(self, emulator: Host, sink: Callable[[bytes], None], name: str,
                 set_reading: Callable[[bool], None]) -> None:
        self.emulator = emulator
        self.sink = emulator.faults.wrap(sink) if emulator.faults is not None else sink
        self.name = name
        self.session = RobotSession(emulator.forms)
        self.reading = True
        self.output_full = False
        self._set_reading = set_reading
        self._loop = asyncio.get_running_loop()
        self._in = Wire(emulator.baud)
        self._out = Wire(emulator.baud)
        self._paced = emulator.baud is not None
        self._held = 0  # input bytes read and not yet run
        self._chunks: deque[bytes] = deque()  # unpaced: input as read, not yet framed
        self._current = b""  # unpaced: the chunk being framed, after input faults
        self._offset = 0
        self._turn: asyncio.Handle | None = None
        self._writable = asyncio.Event()
        self._writable.set()
        self._inbox: asyncio.Queue[tuple[float, bytes]] = asyncio.Queue()
        self._outbox: asyncio.Queue[tuple[float, bytes]] = asyncio.Queue()
        self._tasks: list[asyncio.Task[None]] = []
        if self._paced:
            self._tasks = [self._loop.create_task(self._pump_in()),
                           self._loop.create_task(self._pump_out())]

    @property
    def held(self) -> int:
        """Bytes of input read from the client and not yet run."""
        return self._held

    def feed(self, data: bytes) -> None:
        self._held += len(data)
        if self._paced:
            self._schedule(data)
        else:
            self._chunks.append(data)
            self._work()
        self._flow()

    def output_paused(self, full: bool) -> None:
        """The client's unread output went above (True) or back below (False) its limit."""
        self.output_full = full
        if full:
            self._writable.clear()
        else:
            self._writable.set()
            self._work()
        self._flow()

    def _flow(self) -> None:
        reading = not self.output_full and self._held < INPUT_HIGH
        if reading != self.reading:
            self.reading = reading
            self._set_reading(reading)

    def _work(self) -> None:
        """Unpaced: run up to TURN_LINES lines of the held input; the rest on a later turn."""
        lines = 0
        while lines < TURN_LINES and not self.output_full:
            if self._offset >= len(self._current):
                if not self._chunks:
                    break
                raw = self._chunks.popleft()
                # Input faults per chunk as read, drawn when that chunk starts to run: the same
                # order of draws (with the replies') as if every chunk ran the moment it came.
                faults = self.emulator.faults
                self._current = faults.receive(raw) if faults is not None else raw
                self._offset = 0
            piece = self._current[self._offset:self._offset + SLICE]
            self._offset += len(piece)
            self._held -= len(piece)
            lines += self._execute(piece)
        more = bool(self._chunks) or self._offset < len(self._current)
        if more and not self.output_full and self._turn is None:
            self._turn = self._loop.call_soon(self._next_turn)
        self._flow()

    def _next_turn(self) -> None:
        self._turn = None
        self._work()

    def _schedule(self, data: bytes) -> None:
        """Paced: each line runs when its own last character has arrived."""
        if self.emulator.faults is not None:
            data = self.emulator.faults.receive(data)
        now = self._loop.time()
        start = 0
        for i, byte in enumerate(data):
            if byte in (0x0A, 0x0D) or i == len(data) - 1:
                self._inbox.put_nowait((self._in.done_at(now, i + 1 - start), data[start:i + 1]))
                start = i + 1

    def _execute(self, data: bytes, due: float | None = None) -> int:
        """Run the lines completed by `data`; returns how many."""
        events = self.session.receive(data)
        for event in events:
            reply = self.emulator.execute(event)
            if not self._paced:
                self.sink(reply)
            else:
                # Schedule from when the command was due, not from when the event loop got
                # round to it: timer lateness would otherwise pile up reply after reply.
                start = due if due is not None else self._loop.time()
                self._outbox.put_nowait((self._out.done_at(start, len(reply)), reply))
        return len(events)

    async def _pump_in(self) -> None:
        while True:
            when, data = await self._inbox.get()
            await asyncio.sleep(max(0.0, when - self._loop.time()))
            await self._writable.wait()
            self._held -= len(data)
            self._execute(data, when)
            self._flow()

    async def _pump_out(self) -> None:
        while True:
            when, data = await self._outbox.get()
            await asyncio.sleep(max(0.0, when - self._loop.time()))
            self.sink(data)

    def close(self) -> None:
        if self._turn is not None:
            self._turn.cancel()
            self._turn = None
        for task in self._tasks:
            task.cancel()


class PtyLink:
    """A pty in raw mode with a symlink to its slave. We keep the slave open ourselves, so a
    client closing it never hangs up the master and the next client finds it working."""

    def __init__(self, emulator: Host, link: Path) -> None:
        self.link = link
        if link.exists() and not link.is_symlink():
            raise FileExistsError(f"--link {link} exists and is not a symlink; not replacing it")
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self.master, False)
        self.slave_name = os.ttyname(self._slave)
        tmp = link.with_name(link.name + ".tmp")
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        os.symlink(self.slave_name, tmp)
        os.replace(tmp, link)
        self._backlog = bytearray()
        self._closed = False
        self._dropped = Throttle()
        self._loop = asyncio.get_running_loop()
        self.channel = Channel(emulator, self._write, f"pty {self.slave_name}", self._reading)
        self._loop.add_reader(self.master, self._readable)

    def _reading(self, on: bool) -> None:
        if self._closed:
            return
        if on:
            self._loop.add_reader(self.master, self._readable)
        else:
            self._loop.remove_reader(self.master)

    def _readable(self) -> None:
        try:
            data = os.read(self.master, 4096)
        except BlockingIOError:
            return
        except OSError as exc:
            log.warning("pty read failed: %s", exc)
            return
        if data:
            self.channel.feed(data)

    def _write(self, data: bytes) -> None:
        if self._closed:  # a delayed reply released after an unplug goes nowhere
            return
        was_empty = not self._backlog
        self._backlog += data
        if len(self._backlog) > MAX_BACKLOG:
            excess = len(self._backlog) - MAX_BACKLOG
            del self._backlog[:excess]
            if since := self._dropped.hit(excess):
                log.warning("%s: the host is not reading; %d reply bytes dropped (%d in all)",
                            self.channel.name, since, self._dropped.total)
        if was_empty:
            self._flush()
            if self._backlog:
                self._loop.add_writer(self.master, self._flush)

    def _flush(self) -> None:
        try:
            sent = os.write(self.master, self._backlog)
        except BlockingIOError:
            sent = 0
        except OSError as exc:
            if exc.errno not in (errno.EIO, errno.EAGAIN):
                raise
            sent = 0
        del self._backlog[:sent]
        if not self._backlog:
            self._loop.remove_writer(self.master)

    def close(self) -> None:
        self._closed = True
        self.channel.close()
        self._loop.remove_reader(self.master)
        self._loop.remove_writer(self.master)
        # Remove the link only if it is still ours (another emulator may have taken the path).
        with contextlib.suppress(OSError):
            if os.readlink(self.link) == self.slave_name:
                self.link.unlink()
        os.close(self.master)
        os.close(self._slave)


class TcpClient(asyncio.Protocol):
    """One TCP connection. Its transport calls `pause_writing` when the unread replies pass
    OUTPUT_HIGH and `resume_writing` when they are back under OUTPUT_LOW."""

    def __init__(self, emulator: Host) -> None:
        self.emulator = emulator
        self.channel: Channel | None = None
        self.transport: asyncio.Transport | None = None
        self.pauses = Throttle()
        self.dropped = Throttle()

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport
        transport.set_write_buffer_limits(high=OUTPUT_HIGH, low=OUTPUT_LOW)
        sock = transport.get_extra_info("socket")
        if sock is not None:
            # The kernel's own send buffer grows to megabytes for a client that does not read
            # (autotuning); replies are small, so a fixed one makes the pause come early.
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, OUTPUT_HIGH)
        peer = transport.get_extra_info("peername")
        self.channel = Channel(self.emulator, self._write, f"tcp {peer}", self._reading)
        self.emulator.clients.add(self)

    def _reading(self, on: bool) -> None:
        assert self.transport is not None
        if self.transport.is_closing():
            return
        if on:
            self.transport.resume_reading()
        else:
            self.transport.pause_reading()

    def pause_writing(self) -> None:
        assert self.channel is not None
        if since := self.pauses.hit():
            log.warning("%s is not reading its replies; its input is paused until it does "
                        "(%d times since the last report, %d in all)", self.channel.name, since,
                        self.pauses.total)
        self.channel.output_paused(True)

    def resume_writing(self) -> None:
        assert self.channel is not None
        self.channel.output_paused(False)

    def _write(self, data: bytes) -> None:
        assert self.transport is not None and self.channel is not None
        if self.transport.is_closing():
            return
        # Only replies already on their way when the client was paused (a delayed fault being
        # released, the rest of one slice of input) can get here; past the cap they are lost.
        if self.transport.get_write_buffer_size() > OUTPUT_CAP:
            if since := self.dropped.hit():
                log.warning("%s is not reading its replies; %d dropped (%d in all)",
                            self.channel.name, since, self.dropped.total)
            return
        self.transport.write(data)

    def data_received(self, data: bytes) -> None:
        assert self.channel is not None
        self.channel.feed(data)

    def connection_lost(self, exc: Exception | None) -> None:
        self.emulator.clients.discard(self)
        if self.channel is not None:
            self.channel.close()
            if self.pauses.total or self.dropped.total:
                log.info("%s closed: paused %d times, %d replies dropped", self.channel.name,
                         self.pauses.total, self.dropped.total)

    def abort(self) -> None:
        if self.transport is not None:
            self.transport.abort()
