"""SerialRobot, doctor and the camera driver against the real emulator (`khepera sim`)."""

from __future__ import annotations

import asyncio
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import serial
from fake_khepera import FakeKhepera, Fault
from typer.testing import CliRunner

from controller.cli import app
from drivers import RobotDisconnected
from drivers.camera import OpenCVCamera
from drivers.serial import SerialRobot
from tests.conftest import EmulatorProcess, start_emulator

pytestmark = pytest.mark.slow


async def control_loop(robot: SerialRobot, speed: int, period: float = 0.05) -> None:
    while True:
        await robot.set_speed(speed, speed)
        await robot.sense()
        await asyncio.sleep(period)


def read_speed_plainly(link: str) -> bytes:
    with serial.serial_for_url(link, baudrate=38400, timeout=1.0) as port:
        port.write(b"\r\nE\r")
        return bytes(port.readline())


async def test_emulator_killed_mid_run_gives_disconnected_within_a_second(
        sim: EmulatorProcess) -> None:
    async with SerialRobot(sim.link, timeout=2.0) as robot:
        loop = asyncio.create_task(control_loop(robot, 5))
        await asyncio.sleep(0.3)
        assert not loop.done()
        killed = time.monotonic()
        os.kill(sim.process.pid, signal.SIGKILL)
        with pytest.raises(RobotDisconnected, match=sim.link):
            await asyncio.wait_for(loop, 3.0)
        assert time.monotonic() - killed < 1.0  # well inside the 2 s reply timeout
        with pytest.raises(RobotDisconnected):
            await robot.read_proximity()


async def test_cancelling_the_control_loop_leaves_the_robot_stopped(sim: EmulatorProcess) -> None:
    async def run() -> None:
        async with SerialRobot(sim.link) as robot:
            await robot.set_speed(10, 10)
            await asyncio.sleep(0.3)
            moving.set_result(await robot.read_speed())
            await control_loop(robot, 10)

    moving: asyncio.Future[tuple[int, int]] = asyncio.get_running_loop().create_future()
    task = asyncio.create_task(run())
    assert all(abs(v - 10) <= 2 for v in await asyncio.wait_for(moving, 5.0))
    await asyncio.sleep(0.23)  # somewhere inside a step or its sleep
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    await asyncio.sleep(0.1)  # the measured speed covers the last 10 ms slot
    assert await asyncio.to_thread(read_speed_plainly, sim.link) == b"e,0,0\r\n"


async def test_pipelined_sense_over_tcp_reads_the_same_robot(sim: EmulatorProcess) -> None:
    async with SerialRobot(str(sim.tcp)) as robot:
        sensing = await robot.sense()
        assert len(sensing.proximity) == 8
        assert all(0 <= v <= 1023 for v in sensing.proximity)
        await robot.set_encoders(123, -456)
        assert await robot.read_encoders() == (123, -456)


async def test_camera_driver_reads_the_emulator_stream(sim: EmulatorProcess) -> None:
    async with OpenCVCamera(str(sim.camera_url), width=80, height=60) as camera:
        frame = await camera.grab()
    assert frame.shape == (60, 80, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # a rendered scene (walls, floor), not a blank frame


def test_doctor_passes_on_the_emulator(sim: EmulatorProcess) -> None:
    result = CliRunner().invoke(app, ["doctor", "--port", sim.link])
    assert result.exit_code == 0, result.output
    assert "BIOS 5.02" in result.output and "median" in result.output


def test_doctor_fails_on_a_silent_pty() -> None:
    master, slave = os.openpty()
    try:
        result = CliRunner().invoke(app, ["doctor", "--port", os.ttyname(slave),
                                          "--timeout", "0.1"])
    finally:
        os.close(master)
        os.close(slave)
    assert result.exit_code == 2, result.output
    assert "does not answer" in result.output


def test_doctor_fails_on_wrong_answers(fake: FakeKhepera) -> None:
    for attempt in (1, 2, 3):  # the driver retries a refusal; refuse every attempt
        fake.faults[("B", attempt)] = Fault("error")
    result = CliRunner().invoke(app, ["doctor", "--port", fake.path, "--timeout", "0.1"])
    assert result.exit_code == 3, result.output
    assert "answers wrongly" in result.output


def test_doctor_fails_on_a_missing_port() -> None:
    result = CliRunner().invoke(app, ["doctor", "--port", "/nonexistent/khepera"])
    assert result.exit_code == 1
    assert "cannot open /nonexistent/khepera" in result.output


async def test_reopening_after_the_port_comes_back_works(sim: EmulatorProcess) -> None:
    robot = SerialRobot(sim.link)
    await robot.open()
    assert len(await robot.read_proximity()) == 8
    sim.kill()
    with pytest.raises(RobotDisconnected):
        await asyncio.wait_for(robot.read_proximity(), 2.0)
    # the robot is plugged in again at the same path
    again = start_emulator(Path(sim.link).parent, name=Path(sim.link).name)
    try:
        await robot.close()
        await robot.open()
        await robot.set_encoders(1, 2)
        assert await robot.read_encoders() == (1, 2)
        assert robot.stats.retries == 0
        await robot.close()
    finally:
        again.stop()
