"""A trained model drives `khepera sim` for 200 steps through `SerialRobot` and the camera stream."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

import numpy as np
import pytest

from controller.rl.evaluate import LearnedController, commands_for, run_controller
from controller.rl.train import TrainResult
from drivers.camera import OpenCVCamera
from drivers.serial import SerialRobot

pytestmark = pytest.mark.slow


def test_trained_model_runs_200_steps_over_the_serial_link(
        full_training: TrainResult, emulator: Callable[..., object]) -> None:
    emu = emulator("--arena", "e2", "--seed", "1", camera=True)
    robot = SerialRobot(emu.link, "chapter-rl")  # type: ignore[attr-defined]
    camera = OpenCVCamera(emu.camera_url)  # type: ignore[attr-defined]
    policy = full_training.policy

    async def run() -> tuple[object, tuple[int, int]]:
        async with robot, camera:
            trace = await run_controller(robot, camera, LearnedController(
                policy, commands_for(robot, policy.config)), 200, policy.config)
            speed = await robot.read_speed()
        return trace, speed

    trace, speed = asyncio.run(run())
    actions = [d.action for d in trace.decisions]  # type: ignore[attr-defined]
    assert len(actions) == 200
    assert speed == (0, 0)  # stopped at the end
    # it drives, not just runs: mostly forward, and it travels (the emulator's contact friction
    # can pin it against the object it approaches, so the whole-run mean is not asserted)
    assert actions.count(1) >= 100
    forward = np.array(trace.forward_mm)  # type: ignore[attr-defined]
    assert forward.sum() >= 40.0
    assert forward[:20].mean() >= 2.0
