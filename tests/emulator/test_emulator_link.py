"""`khepera sim` as a subprocess: the pty and TCP links, pacing, lock-step, shutdown."""

from __future__ import annotations

import os
import signal
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import serial
from typer.testing import CliRunner

from controller.cli import app
from sim_backend.camera_stream import decode_image

Start = Callable[..., Any]  # the `emulator` fixture (tests/conftest.py)
pytestmark = pytest.mark.slow


def open_port(url: str, timeout: float = 2.0) -> serial.SerialBase:
    return serial.serial_for_url(url, baudrate=38400, timeout=timeout)


def lines(port: serial.SerialBase, n: int) -> list[bytes]:
    got = [bytes(port.read_until(b"\n")) for _ in range(n)]
    assert all(line.endswith(b"\r\n") for line in got), got
    return got


def test_garbage_and_overlong_lines_then_a_valid_command(emulator: Start) -> None:
    emu = emulator(tcp=True)
    for url in (emu.link, emu.tcp):
        assert url is not None
        with open_port(url) as port:
            port.write(b"\x00\xff\x1b#!junk\rB\r" + b"H" + b",0" * 60 + b"\rN\r")
            junk, version, overlong, prox = lines(port, 4)
            assert junk == b"z,Protocol error\r\n"
            assert version == b"b,5.02,5.01\r\n"
            assert overlong == b"z,Protocol error\r\n"
            assert prox.startswith(b"n,") and prox.count(b",") == 8


def test_the_pty_keeps_working_for_the_next_client(emulator: Start) -> None:
    emu = emulator()
    for _ in range(3):
        with open_port(emu.link) as port:
            port.write(b"B\r")
            assert lines(port, 1) == [b"b,5.02,5.01\r\n"]
        with open_port(emu.link) as port:  # a client that leaves without reading its reply
            port.write(b"H\r")
        # Its reply is still queued in the pty (as on a real line); pyserial's open flushes it,
        # once it has arrived.
        time.sleep(0.2)
    with open_port(emu.link) as port:
        port.write(b"E\r")
        assert lines(port, 1)[0].startswith(b"e,")


def test_baud_pacing_9600(emulator: Start) -> None:
    emu = emulator("--baud", "9600")
    with open_port(emu.link) as port:
        for command in (b"N\r", b"B\r", b"K\r"):
            start = time.monotonic()
            port.write(command)
            reply = lines(port, 1)[0]
            took = time.monotonic() - start
            # Both wires are paced: the command's characters in, then the reply's out.
            assert took >= len(reply) * 11 / 9600
            assert took >= (len(reply) + len(command)) * 11 / 9600 * 0.95
        # Pipelined replies leave back to back at the wire rate, not faster.
        start = time.monotonic()
        port.write(b"N\r" * 10)
        total = sum(len(line) for line in lines(port, 10))
        assert time.monotonic() - start >= total * 11 / 9600


def test_real_time_at_speed_factor_5(emulator: Start) -> None:
    emu = emulator("--speed", "5")
    with open_port(emu.link) as port:
        port.write(b"G,0,0\rD,10,10\r")
        lines(port, 2)
        start = time.monotonic()
        time.sleep(0.4)
        port.write(b"H\rD,0,0\r")
        reply, _ = lines(port, 2)
        elapsed = time.monotonic() - start
    left, right = (int(v) for v in reply[2:-2].split(b","))
    expected = 5 * elapsed * 1000  # 10 pulses per 10 ms of simulated time
    assert abs(left - expected) < 0.1 * expected and abs(right - expected) < 0.1 * expected


def run_lockstep(emulator: Start, seed: int) -> list[bytes]:
    emu = emulator("--lockstep", "--seed", str(seed))
    with open_port(emu.link) as port:
        port.write(b"D,12,-4\r")
        replies = lines(port, 1)
        for _ in range(30):
            port.write(b"N\rH\rE\r")
            time.sleep(0.002)  # arbitrary client timing must not matter
            replies += lines(port, 3)
    return replies


def test_lockstep_same_seed_same_replies(emulator: Start) -> None:
    first = run_lockstep(emulator, 5)
    assert first == run_lockstep(emulator, 5)
    assert first != run_lockstep(emulator, 6)
    # 91 commands, 10 ms each: the last H is after 90 ticks at 12 and -4 pulses per tick.
    last_h = first[-2]
    left, right = (int(v) for v in last_h[2:-2].split(b","))
    assert 0.9 * 12 * 89 <= left <= 1.1 * 12 * 90
    assert -1.1 * 4 * 90 <= right <= -0.9 * 4 * 89


def test_camera_served_and_sigterm_removes_the_link(emulator: Start) -> None:
    emu = emulator("--arena", "efsm", camera=True)
    with urllib.request.urlopen(emu.camera_base + "/frame.png", timeout=5) as response:
        frame = decode_image(response.read())
    assert frame.shape == (60, 80, 3)
    assert frame.std() > 5  # a rendered scene, not a blank
    assert os.path.islink(emu.link)
    emu.process.send_signal(signal.SIGTERM)
    assert emu.process.wait(10) == 0
    assert not os.path.lexists(emu.link)


def test_sigint_also_stops_and_a_bad_arena_is_a_clear_error(emulator: Start) -> None:
    emu = emulator()
    emu.process.send_signal(signal.SIGINT)
    assert emu.process.wait(10) == 0
    assert not os.path.lexists(emu.link)
    with pytest.raises(RuntimeError, match="arena"):
        emulator("--arena", "no-such-arena")


def test_frame_changes_as_the_robot_turns(emulator: Start) -> None:
    emu = emulator("--arena", "efsm", "--speed", "4", camera=True)
    with urllib.request.urlopen(emu.camera_base + "/frame.png", timeout=5) as response:
        before = decode_image(response.read())
    with open_port(emu.link) as port:
        port.write(b"D,20,-20\r")
        lines(port, 1)
        time.sleep(0.3)
        port.write(b"D,0,0\r")
        lines(port, 1)
    time.sleep(0.1)
    with urllib.request.urlopen(emu.camera_base + "/frame.png", timeout=5) as response:
        after = decode_image(response.read())
    assert np.abs(after.astype(int) - before.astype(int)).mean() > 5


def test_link_never_replaces_a_regular_file(tmp_path: Path) -> None:
    precious = tmp_path / "notes.txt"
    precious.write_text("keep me")
    result = CliRunner().invoke(app, ["sim", "--link", str(precious)])
    assert result.exit_code != 0
    assert "not a symlink" in result.output
    assert precious.read_text() == "keep me"
