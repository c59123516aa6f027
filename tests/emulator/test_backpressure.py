"""Back-pressure (issue 12): a TCP client that floods commands and never reads its replies is
paused, and neither the pty nor another TCP client waits for it; the emulator's memory and log
stay bounded while it floods, and SIGTERM still ends `khepera sim` at once.

The emulator runs in process (`tests/emulator/inprocess.py`), so a test can look at the
flooder's channel (is its input paused?) as well as time the other connections.
"""

from __future__ import annotations

import logging
import os
import signal
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import serial

from sim_backend.flooder import Flooder
from sim_backend.links import Channel
from tests.emulator.inprocess import InProcess

Start = Callable[..., Any]  # the `emulator` fixture (tests/conftest.py)
VERSION = b"b,5.02,5.01\r\n"
PROMPT_S = 0.5  # generous: unloaded, a B takes about a millisecond


@contextmanager
def flooded(tmp_path: Path, rcvbuf: int | None = None,
            baud: int | None = None) -> Iterator[tuple[InProcess, Flooder]]:
    emu = InProcess(tmp_path / "khepera0", baud=baud).start()
    flooder = Flooder(emu.tcp_address, rcvbuf)
    try:
        yield emu, flooder
    finally:
        flooder.close()
        emu.stop()


def flooder_channel(emu: InProcess, flooder: Flooder) -> Channel | None:
    """The emulator's channel of `flooder` (named after its address), once it is accepted."""
    name = f"tcp {flooder.sock.getsockname()}"

    def find() -> Channel | None:
        assert emu.emulator is not None
        return next((c for c in emu.emulator.channels() if c.name == name), None)
    return emu.call(find)


def wait_until_paused(emu: InProcess, flooder: Flooder, timeout: float = 30.0) -> Channel:
    """Until the flooder's socket buffers are full and the emulator has paused it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        channel = flooder_channel(emu, flooder)
        if channel is not None and paused(emu, channel):
            return channel
        time.sleep(0.05)
    raise AssertionError("the flooding client was never paused")


def pty_channel(emu: InProcess) -> Channel:
    assert emu.emulator is not None and emu.emulator.pty is not None
    return emu.emulator.pty.channel


def paused(emu: InProcess, channel: Channel) -> bool:
    """Its replies fill its buffers and the emulator has stopped reading its input."""
    return emu.call(lambda: channel.output_full and not channel.reading)


def round_trip(port: Any, command: bytes = b"B\r") -> tuple[float, bytes]:
    start = time.monotonic()
    port.write(command)
    reply = bytes(port.read_until(b"\n"))
    return time.monotonic() - start, reply


@pytest.mark.slow
def test_pty_and_another_tcp_client_are_answered_while_a_client_floods(tmp_path: Path) -> None:
    with flooded(tmp_path) as (emu, flooder):
        time.sleep(0.3)  # the flood is under way (the emulator is still taking its input)
        with serial.serial_for_url(str(emu.link), timeout=2.0) as pty:
            early = [round_trip(pty) for _ in range(10)]
        channel = wait_until_paused(emu, flooder)
        sent = flooder.sent
        host, port = emu.tcp_address
        with serial.serial_for_url(str(emu.link), timeout=2.0) as pty, \
                serial.serial_for_url(f"socket://{host}:{port}", timeout=2.0) as other:
            late = [round_trip(pty) for _ in range(20)]
            late_tcp = [round_trip(other) for _ in range(20)]
        # Paused, and it stayed paused: the flooder's later bytes wait in its kernel.
        assert paused(emu, channel)
        assert flooder.sent > 0 and sent > 0
    for took, reply in early + late + late_tcp:
        assert reply == VERSION
        assert took < PROMPT_S, (early, late, late_tcp)


@pytest.mark.slow
def test_flooding_client_holds_bounded_input_and_logs_one_line(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="sim_backend.emulator")
    with flooded(tmp_path, rcvbuf=4096) as (emu, flooder):
        channel = wait_until_paused(emu, flooder)
        time.sleep(1.0)  # paused for a while: no further warnings, nothing more taken in
        held, buffered = emu.call(lambda: (channel.held, _write_buffer(emu)))
    # One read of the socket beyond the input limit at most, and the reply buffer's cap.
    assert held <= 512 * 1024
    assert buffered <= 512 * 1024
    # (Not every warning: on a loaded machine "simulation behind real time" may come too.)
    about_it = [r.getMessage() for r in caplog.records
                if r.levelno >= logging.WARNING and "not reading its replies" in r.getMessage()]
    assert 1 <= len(about_it) <= 2, about_it[:5]


@pytest.mark.slow
def test_paced_link_stops_reading_a_client_that_sends_faster_than_the_wire(
        tmp_path: Path) -> None:
    """At 9600 baud a line of `N` takes 2.3 ms to arrive; the flood's input waits in the
    flooder's kernel, not in the emulator's memory."""
    with flooded(tmp_path, baud=9600) as (emu, flooder):
        time.sleep(1.0)
        channel = flooder_channel(emu, flooder)
        assert channel is not None
        held, reading = emu.call(lambda: (channel.held, channel.reading))
        with serial.serial_for_url(str(emu.link), timeout=2.0) as pty:
            took, reply = round_trip(pty)
    assert not reading
    assert held <= 512 * 1024 < flooder.sent
    assert reply == VERSION and took < PROMPT_S


def _write_buffer(emu: InProcess) -> int:
    assert emu.emulator is not None
    return sum(client.transport.get_write_buffer_size() for client in emu.emulator.clients
               if client.transport is not None)


def rss_kib(pid: int) -> int:
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise AssertionError("no VmRSS")


@pytest.mark.slow
def test_sigterm_ends_khepera_sim_promptly_while_a_client_floods(emulator: Start) -> None:
    emu = emulator(tcp=True)
    host, _, port = emu.tcp.removeprefix("socket://").rpartition(":")
    before = rss_kib(emu.process.pid)
    flooder = Flooder((host, int(port)))
    try:
        time.sleep(2.0)
        grown = rss_kib(emu.process.pid) - before
        start = time.monotonic()
        emu.process.send_signal(signal.SIGTERM)
        code = emu.process.wait(10)
        took = time.monotonic() - start
    finally:
        flooder.close()
    assert code == 0
    assert took < 1.5, f"SIGTERM took {took:.2f} s"
    assert grown < 10 * 1024, f"RSS grew {grown} KiB while flooded"
    assert not os.path.lexists(emu.link)
    assert len(emu.output()) < 4096  # not one warning per reply


@pytest.mark.slow
def test_a_pty_host_that_never_reads_loses_old_replies_and_delays_no_tcp_client(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """The pty is a wire: its unread replies are dropped (oldest first), one warning for many,
    and its input waits in the pty once the emulator holds enough of it."""
    caplog.set_level(logging.INFO, logger="sim_backend.emulator")
    emu = InProcess(tmp_path / "khepera0").start()
    host = os.open(emu.link, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        deadline = time.monotonic() + 2.0
        written = 0
        while time.monotonic() < deadline:
            try:
                written += os.write(host, b"N\r" * 512)
            except BlockingIOError:
                time.sleep(0.001)
        address = emu.tcp_address
        with serial.serial_for_url(f"socket://{address[0]}:{address[1]}", timeout=2.0) as other:
            trips = [round_trip(other) for _ in range(10)]
        held = emu.call(lambda: pty_channel(emu).held)
    finally:
        os.close(host)
        emu.stop()
    assert all(reply == VERSION and took < PROMPT_S for took, reply in trips), trips
    assert held <= 64 * 1024 < written
    dropped = [r.getMessage() for r in caplog.records if "reply bytes dropped" in r.getMessage()]
    assert 1 <= len(dropped) <= 2, dropped[:5]
