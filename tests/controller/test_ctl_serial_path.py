"""The behaviours through the real serial path: `khepera sim` (a subprocess) + `SerialRobot`,
and the emulator's camera stream through `OpenCVCamera`. Safety: every exit leaves it stopped."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path

import pytest

from controller.behaviours import make_behaviour
from controller.loop import ControlLoop
from controller.recording import RecordingWriter, load_recording
from drivers.base import RobotDisconnected
from drivers.camera import OpenCVCamera
from drivers.serial import SerialRobot
from tests.conftest import EmulatorProcess
from tests.controller.helpers import Scripted

pytestmark = pytest.mark.slow
Emulator = Callable[..., EmulatorProcess]


async def measured_speed(link: str) -> tuple[int, int]:
    async with SerialRobot(link) as probe:
        return await probe.read_speed()


def arena_with_start(tmp_path: Path, x: float, y: float, theta_deg: float) -> str:
    data = json.loads(resources.files("sim_backend").joinpath("arenas/default.json").read_text())
    data["start"] = {"x": x, "y": y, "theta_deg": theta_deg}
    path = tmp_path / "arena.json"
    path.write_text(json.dumps(data))
    return str(path)


async def test_wall_following_over_the_serial_link(emulator: Emulator, tmp_path: Path) -> None:
    emu = emulator("--arena", arena_with_start(tmp_path, 500, 70, 0), "--baud", "38400")
    robot = SerialRobot(emu.link, baud=38400)
    record = tmp_path / "serial.jsonl"
    loop = ControlLoop(robot, make_behaviour("wall-follow", robot.model),
                       observers=[RecordingWriter(record, robot.model, 0.05)])
    summary = await loop.run(duration=4.0)
    assert summary.steps >= 76 and summary.missed_deadlines <= 4  # 80 slots of 50 ms
    rec = load_recording(record)
    assert {s.phase for s in rec.steps[5:]} == {"follow"}  # the wall stayed in sight
    # Cruise ≈ 5 units = 40 mm/s: about 160 mm in 4 s, measured by the robot's encoders.
    assert 100 < summary.distance_mm < 220
    assert await measured_speed(emu.link) == (0, 0)


async def test_approach_through_the_camera_stream(emulator: Emulator, tmp_path: Path) -> None:
    # 300 mm from the red post at (250, 600), facing 30° to its right.
    emu = emulator("--arena", arena_with_start(tmp_path, 470, 400, 112), camera=True)
    robot = SerialRobot(emu.link)
    camera = OpenCVCamera(emu.camera_url or "")
    approach = make_behaviour("approach-red", robot.model)
    loop = ControlLoop(robot, approach, camera=camera)
    task = asyncio.create_task(loop.run(duration=20.0))
    while not task.done() and not approach.done:
        await asyncio.sleep(0.05)
    loop.request_stop()
    summary = await task
    assert approach.done, f"red not reached in {summary.steps} steps"
    assert await measured_speed(emu.link) == (0, 0)


async def test_exception_in_a_behaviour_leaves_the_robot_stopped(emulator: Emulator) -> None:
    emu = emulator()
    robot = SerialRobot(emu.link)

    def boom(obs: object) -> None:
        if len(behaviour.seen) == 10:
            raise RuntimeError("behaviour bug")

    behaviour = Scripted(robot.model, hook=boom)
    with pytest.raises(RuntimeError):
        await ControlLoop(robot, behaviour).run(duration=5.0)
    assert await measured_speed(emu.link) == (0, 0)


async def test_cancelling_the_loop_leaves_the_robot_stopped(emulator: Emulator) -> None:
    emu = emulator()
    robot = SerialRobot(emu.link)
    behaviour = Scripted(robot.model)
    task = asyncio.create_task(ControlLoop(robot, behaviour).run())
    while len(behaviour.seen) < 10:
        await asyncio.sleep(0.02)
    async with SerialRobot(emu.link) as probe:  # moving before the cancel
        assert await probe.read_speed() != (0, 0)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert await measured_speed(emu.link) == (0, 0)


def test_port_closed_mid_run_exits_nonzero_naming_the_port(emulator: Emulator,
                                                           tmp_path: Path) -> None:
    emu = emulator()
    record = tmp_path / "cut.jsonl"
    run = subprocess.Popen(
        [sys.executable, "-m", "controller.cli", "run", "--port", emu.link, "--behaviour",
         "braitenberg", "--record", str(record), "--no-status", "--duration", "60"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (
                not record.exists() or record.read_bytes().count(b"\n") < 21):  # header + 20 steps
            time.sleep(0.05)
        emu.process.kill()
        killed = time.monotonic()
        _, err = run.communicate(timeout=10)
        took = time.monotonic() - killed
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 1
    assert took < 1.0 + 0.5  # the second, plus interpreter shutdown
    assert emu.link in err.decode()
    rec = load_recording(record)
    assert len(rec.steps) >= 20 and rec.end is not None and rec.end.summary["reason"] == "error"


async def test_vanished_port_raises_disconnected_in_process(emulator: Emulator) -> None:
    emu = emulator()
    robot = SerialRobot(emu.link)
    behaviour = Scripted(robot.model, hook=lambda obs: emu.process.kill()
                         if obs.step == 5 else None)
    loop = ControlLoop(robot, behaviour)
    started = time.monotonic()
    with pytest.raises(RobotDisconnected):
        await loop.run(duration=30)
    assert time.monotonic() - started < 5 and loop.summary.steps >= 5
