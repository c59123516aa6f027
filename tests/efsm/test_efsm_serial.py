"""The same agent through `khepera sim`, SerialRobot and the camera stream."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

import sim_backend
from controller.efsm.data.dataset import load_dataset
from controller.efsm.explore.agent import BranchingAgent
from drivers.camera import OpenCVCamera
from drivers.serial import SerialRobot


@pytest.mark.slow
@pytest.mark.timeout(120)
async def test_first_bp_over_the_serial_link(emulator: Any) -> None:
    emu = emulator("--arena", "efsm", "--lockstep", "--seed", "0", camera=True)
    agent = BranchingAgent(SerialRobot(emu.link), OpenCVCamera(emu.camera_url), period=0.005)
    async with agent:
        event = await agent.next_bp(None)
    assert event.kind == "observed" and event.colour == "red"
    assert event.s[0] == pytest.approx(0.5, abs=0.15)
    assert 150 < event.distance_mm < 600  # in process: ~290 mm


def test_a_serial_agent_keeps_robot_time_at_the_emulators_speed() -> None:
    from controller.experiments.efsm import robot_agent
    from controller.experiments.errors import InputError
    from drivers.base import ScaledClock, WallClock

    assert isinstance(robot_agent("/dev/null", "http://127.0.0.1:1/s.mjpg").robot.clock,
                      WallClock)  # hardware: wall time
    clock = robot_agent("/dev/null", "http://127.0.0.1:1/s.mjpg", 4.0).robot.clock
    assert isinstance(clock, ScaledClock) and clock.speed == 4.0
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InputError, match="positive"):
            robot_agent("/dev/null", "http://127.0.0.1:1/s.mjpg", bad)


def yellow_efsm_arena(tmp_path: Path) -> Path:
    """The efsm room with its first landmark (red, the first on the wall path) painted yellow:
    invisible to the default red-green-blue camera, which takes yellow for no colour."""
    arena = json.loads((Path(sim_backend.__file__).parent / "arenas" / "efsm.json").read_text())
    arena["objects"][0].update(colour="yellow", name="1 yellow")
    path = tmp_path / "yellow.json"
    path.write_text(json.dumps(arena))
    return path


@pytest.mark.slow
@pytest.mark.timeout(180)
async def test_a_robot_camera_told_four_colours_explores_them(emulator: Any,
                                                              tmp_path: Path) -> None:
    from controller.experiments.efsm import explore_run

    arena = yellow_efsm_arena(tmp_path)
    emu = emulator("--arena", str(arena), "--lockstep", "--seed", "0", camera=True)
    out = tmp_path / "bps.json"
    data = await explore_run(out, 2, 0, port=emu.link, camera=emu.camera_url,
                             colours="red,yellow,green,blue")
    assert data.meta.channels == ("red", "yellow", "green", "blue")
    first = data.points[0]
    assert len(first.s) == 4 and first.s[1] > 0.3  # the yellow post, seen first
    assert max(first.s[0], first.s[2], first.s[3]) < 0.1
    assert load_dataset(out).meta.channels == data.meta.channels


@pytest.mark.slow
@pytest.mark.timeout(120)
async def test_the_default_camera_does_not_see_the_yellow_post(emulator: Any,
                                                               tmp_path: Path) -> None:
    emu = emulator("--arena", str(yellow_efsm_arena(tmp_path)), "--lockstep", "--seed", "0",
                   camera=True)
    agent = BranchingAgent(SerialRobot(emu.link), OpenCVCamera(emu.camera_url), period=0.005)
    async with agent:
        event = await agent.next_bp(None)
    assert event.colour in ("green", "blue")  # past the yellow post to the next landmark
