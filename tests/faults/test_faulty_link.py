"""Wall following over `khepera sim --faults ...` through the real pty (issue 8).

The driver gets a short per-reply timeout (the pty answers in about a millisecond) and more
retries than its default: at 10 % faulty replies one command in a thousand fails three attempts
in a row, so the default of 2 retries would end a 2,000-step run about six times over.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from typing import Any

import pytest
import serial

from controller.behaviours import make_behaviour
from controller.loop import ControlLoop, LoopSummary, StepRecord
from drivers.serial import SerialRobot

Start = Callable[..., Any]  # the `emulator` fixture (tests/conftest.py)
pytestmark = pytest.mark.slow

STEPS = 2000


class CommandLog:
    """Observer: every step's command, in step order (the loop sends it before on_step)."""

    def __init__(self) -> None:
        self.steps: list[int] = []
        self.commands: list[tuple[int, int]] = []
        self.summary: LoopSummary | None = None

    def on_step(self, record: StepRecord) -> None:
        self.steps.append(record.obs.step)
        self.commands.append((record.command.left, record.command.right))

    def on_end(self, summary: LoopSummary) -> None:
        self.summary = summary


def fault_counts(output: str) -> dict[str, int]:
    match = re.search(r"faults injected \(.*?\): (.*)", output)
    assert match, output
    return {k: int(v) for k, v in (item.split("=") for item in match.group(1).split())}


async def test_wall_following_survives_5pc_corrupt_and_5pc_dropped_replies(
        emulator: Start) -> None:
    emu = emulator("--lockstep", "--seed", "4", "--faults", "drop=0.05,corrupt=0.05")
    robot = SerialRobot(emu.link, timeout=0.05, retries=5)
    log = CommandLog()
    loop = ControlLoop(robot, make_behaviour("wall-follow", robot.model), period=0.001,
                       observers=[log], open_drivers=False)
    async with robot:
        start = await robot.read_encoders()
        summary = await loop.run(steps=STEPS)
        end = await robot.read_encoders()
        stats = robot.stats
    assert summary.reason == "steps" and summary.steps == STEPS
    assert summary.stopped_cleanly
    assert log.steps == list(range(STEPS))
    # Each step is N+H (pipelined) then D; every one of the 3 x 2,000 was answered, plus the
    # 2 H reads around the run and the loop's final stop.
    assert stats.answered >= 3 * STEPS + 3
    assert stats.retries > 0 and stats.resyncs > 0 and stats.lost > 0 and stats.corrupt > 0
    # Really moved: the emulator's own counters, read after the run, say the wheels turned.
    # 2,000 steps are at least 60 s simulated (3 lines of 10 ms each) at a cruise of 42 mm/s:
    # about 2.5 m. (Not `summary.distance_mm`: a bit flip in a digit of an `h` reply still
    # parses, so the loop's odometry jumps; the protocol has no checksum to catch it.)
    wheel_mm = (abs(end[0] - start[0]) + abs(end[1] - start[1])) / 2 * robot.model.mm_per_pulse
    assert wheel_mm > 1500
    assert sum(left + right for left, right in log.commands) > 0  # net forward
    assert sum(command != (0, 0) for command in log.commands) > 0.9 * STEPS
    assert emu.stop() == 0
    counts = fault_counts(emu.output())
    replies = counts["replies"]
    assert replies >= 3 * STEPS
    for key in ("dropped", "corrupted"):
        assert 0.035 < counts[key] / replies < 0.065, counts
    assert counts["truncated"] == counts["delayed"] == counts["garbage"] == 0


def test_delay_garbage_and_truncation_through_the_pty(emulator: Start) -> None:
    emu = emulator("--lockstep", "--faults", "delay=1@0.25,garbage=1")
    with serial.serial_for_url(emu.link, timeout=2.0) as port:
        t0 = time.monotonic()
        port.write(b"B\r")
        garbage = port.read_until(b"\n")
        reply = port.read_until(b"\n")
        waited = time.monotonic() - t0
    assert garbage.endswith(b"\r\n") and b"\r" not in garbage[:-2]
    assert reply == b"b,5.02,5.01\r\n"
    assert 0.25 <= waited < 1.0
    emu.stop()
    replies = []
    for spec in ("drop=0", "truncate=1"):  # lock-step, seed 0: the same first reply
        emu = emulator("--lockstep", "--faults", spec)
        with serial.serial_for_url(emu.link, timeout=0.5) as port:
            port.write(b"N\r")
            replies.append(port.read(100))
    full, cut = replies
    assert full.startswith(b"n,") and full.endswith(b"\r\n")
    assert 1 <= len(cut.removesuffix(b"\r\n")) < len(full) - 2
    assert full.startswith(cut.removesuffix(b"\r\n"))
    emu.stop()
    counts = fault_counts(emu.output())
    assert counts["replies"] == counts["truncated"] == 1


async def test_wall_following_survives_corrupted_command_lines(emulator: Start) -> None:
    """A noisy cable damages commands too; the robot answers a damaged line with an error.

    With 2 % of the host's writes damaged a run of 500 steps meets about 20 such refusals. A
    refusal of an idempotent command may be the line noise's doing, so it must be retried like
    a corrupted reply, and only a refusal on every attempt is the robot saying no."""
    emu = emulator("--lockstep", "--seed", "5", "--faults", "corrupt_in=0.02")
    robot = SerialRobot(emu.link, timeout=0.05, retries=5)
    loop = ControlLoop(robot, make_behaviour("wall-follow", robot.model), period=0.001,
                       open_drivers=False)
    async with robot:
        summary = await loop.run(steps=500)
    assert summary.reason == "steps" and summary.steps == 500
    assert robot.stats.refused > 0  # the faults really reached the robot
    assert emu.stop() == 0
    assert fault_counts(emu.output())["corrupted_in"] > 0
