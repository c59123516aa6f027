"""The serial emulator: one simulated robot served as a serial device (pty, TCP) and a camera.

Every connection (the pty, each TCP client) has its own `RobotSession`, so garbage on one never
desynchronises another; all share one `Firmware` and world. Input is parsed as a stream and
answered in order. The protocol it speaks is described in docs/protocol.md.

Time:
- real time (default): the world runs at wall time × `speed` in 10 ms ticks; before answering a
  command the world is brought up to the present, so a reply reflects the latest state.
- lock-step (`lockstep=True`): the world advances only on input, exactly one 10 ms tick after
  each answered line (valid or not). Two runs with the same seed and the same command lines
  give identical replies, whatever the timing of the client.

Faults (`faults`, see `sim_backend.faults`): every reply line of every connection passes
through one seeded `FaultInjector` on its way out (after pacing); `close_after_s` unplugs the
pty. The counts are logged when the emulator closes.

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

from protocol import DEFAULT_ERROR_FORMS, BadLine, Command, ErrorForms, RobotSession
from sim_backend.camera_stream import CameraStream
from sim_backend.faults import FaultInjector
from sim_backend.firmware import TICK_S, Firmware

log = logging.getLogger(__name__)

BITS_PER_CHAR = 11
MAX_BACKLOG = 64 * 1024  # pty: unread reply bytes kept; older ones are dropped
OUTPUT_HIGH = 64 * 1024  # TCP: unread reply bytes at which the client is paused
OUTPUT_LOW = 16 * 1024  # TCP: ... and below which it resumes
OUTPUT_CAP = 4 * OUTPUT_HIGH  # TCP: replies past this are dropped (only stragglers get here)
INPUT_HIGH = 16 * 1024  # input bytes held, not yet run, at which a link stops reading
TURN_LINES = 64  # lines one connection runs per turn of the event loop
SLICE = 128  # input bytes framed at a time (at most 64 lines)
LOG_EVERY_S = 5.0  # one warning per connection and condition per this many seconds
MAX_CATCH_UP_S = 0.5  # if the CPU falls behind by more, the world skips (and logs) the rest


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

    def __init__(self, emulator: Emulator, sink: Callable[[bytes], None], name: str,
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

    def __init__(self, emulator: Emulator, link: Path) -> None:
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

    def __init__(self, emulator: Emulator) -> None:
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


class Emulator:
    """Serves `firmware` (and its world) until `stop` is set. Call `start()` then `run()`."""

    def __init__(self, firmware: Firmware, *, link: Path, tcp: tuple[str, int] | None = None,
                 camera: tuple[str, int] | None = None, baud: int | None = None,
                 speed: float = 1.0, lockstep: bool = False,
                 forms: ErrorForms = DEFAULT_ERROR_FORMS,
                 faults: FaultInjector | None = None) -> None:
        if speed <= 0:
            raise ValueError(f"speed factor must be positive, got {speed}")
        if baud is not None and baud <= 0:
            raise ValueError(f"baud must be positive, got {baud}")
        self.firmware = firmware
        self.link = link
        self.tcp = tcp
        self.baud = baud
        self.speed = speed
        self.lockstep = lockstep
        self.forms = forms
        self.faults = faults
        self._unplug: asyncio.TimerHandle | None = None
        self.camera = CameraStream(*camera) if camera is not None else None
        self.pty: PtyLink | None = None
        self.tcp_port: int | None = None
        self._server: asyncio.Server | None = None
        self._t0 = 0.0
        self._frame_slot = -1
        self.clients: set[TcpClient] = set()
        self.paused = False  # real time only: the world stands still (see `pause`)

    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        self._t0 = loop.time() - self.firmware.time / self.speed
        self.pty = PtyLink(self, self.link)
        if self.faults is not None and self.faults.spec.close_after_s is not None:
            self._unplug = loop.call_later(self.faults.spec.close_after_s, self.unplug)
        if self.tcp is not None:
            self._server = await loop.create_server(lambda: TcpClient(self), *self.tcp)
            self.tcp_port = self._server.sockets[0].getsockname()[1]
        if self.camera is not None:
            await self.camera.start()
            self._publish_frame(force=True)

    async def run(self, stop: asyncio.Event) -> None:
        """Run the world in real time (unless lock-step) until `stop` is set."""
        try:
            while not stop.is_set():
                if not self.lockstep:
                    self.sync()
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(stop.wait(), TICK_S / self.speed)
        finally:
            await self.close()

    def unplug(self) -> None:
        """Close the pty and remove its link, as when a USB-serial adapter is pulled out."""
        if self.pty is None:
            return
        self.pty.close()
        self.pty = None
        if self.faults is not None:
            self.faults.counts.closed += 1
        # Wall-clock time, so a test in another process can time its reaction to the unplug.
        log.warning("fault: port %s unplugged at unix time %.3f", self.link, time.time())

    async def close(self) -> None:
        if self._unplug is not None:
            self._unplug.cancel()
            self._unplug = None
        if self.faults is not None:
            log.info("faults injected (%s): %s", self.faults.spec.describe(),
                     self.faults.counts.describe())
        if self.pty is not None:
            self.pty.close()
            self.pty = None
        if self._server is not None:
            self._server.close()
            self._server = None
        # Server.close() leaves accepted connections open: end them, or a paused client's
        # transport (and its buffered replies) would outlive the emulator.
        for client in list(self.clients):
            client.abort()
        if self.camera is not None:
            await self.camera.close()
        self.firmware.world.set_wheel_speeds(0.0, 0.0)

    def pause(self) -> None:
        """Real time: hold the world still (commands are still answered, from the held world)
        until `resume`; `step` advances it meanwhile."""
        if self.lockstep:
            raise ValueError("a lock-step emulator advances only on commands: no pause")
        self.sync()
        self.paused = True

    def resume(self) -> None:
        self.paused = False
        self._anchor()

    def step(self, dt: float) -> None:
        """While paused: advance the world by exactly `dt` simulated seconds."""
        if not self.paused:
            raise ValueError("step only while paused")
        self.firmware.advance(dt)
        self._publish_frame()

    def set_speed(self, speed: float) -> None:
        """A new speed factor from now on (the world's time carries on where it is)."""
        if not speed > 0:
            raise ValueError(f"speed factor must be positive, got {speed}")
        if not self.paused and not self.lockstep:
            self.sync()
        self.speed = speed
        self._anchor()

    def _anchor(self) -> None:
        self._t0 = asyncio.get_running_loop().time() - self.firmware.time / self.speed

    def sync(self) -> None:
        """Advance the world to the present (real-time mode)."""
        if self.paused:
            return
        target = (asyncio.get_running_loop().time() - self._t0) * self.speed
        behind = target - self.firmware.time
        if behind > MAX_CATCH_UP_S:
            log.warning("simulation %.2f s behind real time; skipping ahead", behind)
            self._t0 += (behind - MAX_CATCH_UP_S) / self.speed
            behind = MAX_CATCH_UP_S
        if behind >= TICK_S:
            self.firmware.advance(behind)
            self._publish_frame()

    def execute(self, event: Command | BadLine) -> bytes:
        if not self.lockstep:
            self.sync()
        reply = self.firmware.answer(event)
        if self.lockstep:
            self.firmware.advance(TICK_S)
            self._publish_frame()
        return reply

    def channels(self) -> list[Channel]:
        """Every open connection's channel: the pty's (if open), then the TCP clients'."""
        tcp = [client.channel for client in self.clients if client.channel is not None]
        return ([self.pty.channel] if self.pty is not None else []) + tcp

    def _publish_frame(self, force: bool = False) -> None:
        """One camera frame per control period of simulated time."""
        if self.camera is None:
            return
        slot = math.floor(self.firmware.time / self.firmware.model.control_period_s + 1e-9)
        if force or slot != self._frame_slot:
            self._frame_slot = slot
            self.camera.publish(self.firmware.world.camera())

    def describe(self) -> list[str]:
        """What is served, one `key: value` line each (tests and scripts parse these)."""
        assert self.pty is not None
        lines = [f"link: {self.link} -> {self.pty.slave_name}"]
        if self.tcp is not None:
            lines.append(f"tcp: socket://{self.tcp[0]}:{self.tcp_port}")
        if self.camera is not None:
            lines.append(f"camera: {self.camera.url}")
        return lines
