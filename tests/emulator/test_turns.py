"""Running a long write in turns (back-pressure) changes nothing a client can see: in lock-step
with faults, 1,000 lines written at once get exactly the replies that the firmware and the fault
injector give line by line, in order, as before turns existed."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import serial

from protocol import RobotSession
from sim_backend.arena import load_arena
from sim_backend.faults import FaultInjector, fault_rng, parse_faults
from sim_backend.firmware import TICK_S, Firmware, firmware_rng
from sim_backend.links import TURN_LINES
from sim_backend.world import World
from tests.emulator.inprocess import InProcess

SEED = 3
SPEC = "drop=0.1,corrupt=0.1,truncate=0.05,garbage=0.05"
LINES = b"D,5,-5\r" + b"N\rH\rE\rI,2\r" * 250


def expected_bytes() -> bytes:
    """What lock-step means, written out: answer a line, then one 10 ms tick."""
    firmware = Firmware(World(load_arena("default"), seed=SEED), rng=firmware_rng(SEED))
    faults = FaultInjector(parse_faults(SPEC), fault_rng(SEED))
    out = b""
    for event in RobotSession().receive(LINES):
        reply = firmware.answer(event)
        firmware.advance(TICK_S)
        out += faults.apply(reply)[0]
    return out


@pytest.mark.slow
def test_a_long_write_runs_in_turns_with_the_same_replies(tmp_path: Path) -> None:
    assert LINES.count(b"\r") > 10 * TURN_LINES  # many turns
    expected = expected_bytes()
    faults = FaultInjector(parse_faults(SPEC), fault_rng(SEED))
    emu = InProcess(tmp_path / "khepera0", seed=SEED, lockstep=True, faults=faults).start()
    try:
        with serial.serial_for_url(str(emu.link), timeout=0.5) as port:
            port.write(LINES)
            got = b""
            deadline = time.monotonic() + 20
            while len(got) < len(expected) and time.monotonic() < deadline:
                got += port.read(len(expected) - len(got))
    finally:
        emu.stop()
    assert faults.counts.replies == LINES.count(b"\r")
    assert got == expected
