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

How connections carry the bytes (pacing, back-pressure, the pty and TCP links):
`sim_backend.links`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from pathlib import Path

from protocol import DEFAULT_ERROR_FORMS, BadLine, Command, ErrorForms
from sim_backend.camera_stream import CameraStream
from sim_backend.faults import FaultInjector
from sim_backend.firmware import TICK_S, Firmware
from sim_backend.links import Channel, PtyLink, TcpClient

log = logging.getLogger(__name__)

MAX_CATCH_UP_S = 0.5  # if the CPU falls behind by more, the world skips (and logs) the rest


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
