"""A trained model drives `khepera sim` 200 steps through `SerialRobot` and the camera stream."""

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
            await asyncio.sleep(0.1)  # E measures over the last 10 ms tick
            speed = await robot.read_speed()
        return trace, speed

    trace, speed = asyncio.run(run())
    actions = [d.action for d in trace.decisions]  # type: ignore[attr-defined]
    assert len(actions) == 200
    assert speed == (0, 0)  # stopped at the end
    assert set(actions) <= {0, 1, 2}
    # Over the real-time link the policy acts on readings up to one period old and on a camera
    # frame that may be a period stale, and it grazes obstacles more than in lock-step (0 to 6
    # contacts in 200 steps seen here, against 0 in process). A policy blind to obstacles
    # (always forward from the start pose) spends 132 of 200 steps at the contact threshold
    # 0.97, in process; bound the learned policy's at a tenth of the run.
    touched = sum(bool(c) for c in trace.collided)  # type: ignore[attr-defined]
    assert touched <= 20, f"{touched} of 200 steps at contact"
    # It gets somewhere: forward steps are 5 units, random exploration makes about 1.3 units
    # per step in E2 and the learned policy 3 to 4 in lock-step. Over the real-time link on a
    # heavily loaded machine, stale camera frames once made it turn in place for long
    # stretches (1.37 units per step), so the bound is random exploration's progress.
    forward = np.array(trace.forward_mm)  # type: ignore[attr-defined]
    assert forward.sum() >= 1.3 * 200
    assert actions.count(1) >= 52  # 1.3 units per step
