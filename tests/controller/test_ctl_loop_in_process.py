"""In-process drivers are awaited one after the other (no tasks per step); others are gathered."""

from __future__ import annotations

import asyncio
from typing import Any

import numpy as np
import pytest

from controller.loop import ControlLoop, StepRecord
from drivers.sim import SimCamera, SimRobot
from sim_backend.arena import load_arena
from sim_backend.world import World
from tests.controller.helpers import Scripted


def _robot() -> SimRobot:
    return SimRobot(World(load_arena("efsm"), seed=2), seed=2)


async def _refuse_gather(*aws: Any, **kwargs: Any) -> Any:
    raise AssertionError("gathered in-process drivers")


async def test_sim_robot_and_camera_are_not_gathered(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(asyncio, "gather", _refuse_gather)
    robot = _robot()
    behaviour = Scripted(robot.model)
    summary = await ControlLoop(robot, behaviour, camera=SimCamera(robot.world)).run(steps=5)
    assert summary.steps == 5
    assert all(obs.camera is not None for obs in behaviour.seen)


class _DuckCamera:
    """A camera without the `Camera` base class, hence without its `in_process` flag."""

    width, height = 80, 60
    grabs = 0

    async def open(self) -> None: ...

    async def close(self) -> None: ...

    async def grab(self) -> np.ndarray:
        self.grabs += 1
        return np.zeros((self.height, self.width, 3), np.uint8)


async def test_a_camera_without_the_flag_is_gathered(monkeypatch: pytest.MonkeyPatch) -> None:
    gathered: list[int] = []
    real_gather = asyncio.gather

    async def counting_gather(*aws: Any) -> Any:
        gathered.append(len(aws))
        return await real_gather(*aws)

    monkeypatch.setattr(asyncio, "gather", counting_gather)
    robot, camera = _robot(), _DuckCamera()
    control = ControlLoop(robot, Scripted(robot.model), camera=camera)  # type: ignore[arg-type]
    summary = await control.run(steps=3)
    assert summary.steps == 3 and camera.grabs == 3 and gathered == [2, 2, 2]


class _Latencies:
    def __init__(self) -> None:
        self.seen: list[float] = []

    def on_step(self, record: StepRecord) -> None:
        self.seen.append(record.latency_s)

    def on_end(self, summary: object) -> None: ...


@pytest.mark.parametrize("delay", [0.0, 0.02])
async def test_each_step_reports_its_sensing_to_command_latency(delay: float) -> None:
    robot = SimRobot(World(load_arena("efsm"), seed=2), seed=2, command_delay_s=delay)
    latencies = _Latencies()
    loop = ControlLoop(robot, Scripted(robot.model), camera=SimCamera(robot.world),
                       observers=[latencies])
    summary = await loop.run(steps=6)
    assert summary.steps == 6 and summary.missed_deadlines == 0
    assert latencies.seen == pytest.approx([delay] * 6)
