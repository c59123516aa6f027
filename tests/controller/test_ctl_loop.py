"""The control loop: period, missed deadlines without catch-up bursts, stop on every exit."""

from __future__ import annotations

import asyncio

import pytest

from controller.behaviours import WheelCommand
from controller.loop import ControlLoop
from drivers.base import RobotDisconnected
from tests.controller.helpers import Collect, FakeRobot, ManualClock, RealTimeClock, Scripted

PERIOD = 0.05


async def test_steps_follow_the_period_grid() -> None:
    robot = FakeRobot()
    behaviour = Scripted(robot.model)
    summary = await ControlLoop(robot, behaviour).run(steps=20)
    assert summary.steps == 20 and summary.missed_deadlines == 0
    times = [obs.time for obs in behaviour.seen]
    assert times == pytest.approx([k * PERIOD for k in range(20)])
    assert robot.opened == 1 and robot.closed == 1


async def test_duration_gives_duration_over_period_steps() -> None:
    robot = FakeRobot()
    summary = await ControlLoop(robot, Scripted(robot.model)).run(duration=2.0)
    assert summary.steps == 40 and summary.reason == "duration"


async def test_a_late_step_is_counted_and_not_caught_up() -> None:
    clock = ManualClock()
    robot = FakeRobot(clock=clock)

    def slow(obs: object) -> None:
        if len(behaviour.seen) == 5:  # step 4 (0-based) takes 2.3 periods
            clock.t += 2.3 * PERIOD

    behaviour = Scripted(robot.model, hook=slow)
    summary = await ControlLoop(robot, behaviour).run(steps=10)
    assert summary.missed_deadlines == 1
    starts = [round(obs.time / PERIOD, 6) for obs in behaviour.seen]
    # Step 4 starts at slot 4 and ends at 6.3: the next step waits for slot 7, then the grid.
    assert starts == [0, 1, 2, 3, 4, 7, 8, 9, 10, 11]


async def test_commands_are_clipped_to_the_model_limit() -> None:
    robot = FakeRobot()
    await ControlLoop(robot, Scripted(robot.model, WheelCommand(500, -500))).run(steps=2)
    assert robot.commands[0] == (127, -127)


async def test_exception_in_behaviour_stops_motors_and_closes() -> None:
    robot = FakeRobot()
    observer = Collect()

    def boom(obs: object) -> None:
        if len(behaviour.seen) == 3:
            raise RuntimeError("behaviour bug")

    behaviour = Scripted(robot.model, hook=boom)
    loop = ControlLoop(robot, behaviour, observers=[observer])
    with pytest.raises(RuntimeError, match="behaviour bug"):
        await loop.run(steps=10)
    assert robot.commands[:2] == [(10, 10), (10, 10)]
    assert robot.commands[2] == (0, 0)  # the loop's stop, before close's own stop
    assert robot.closed == 1
    assert loop.summary.reason == "error" and loop.summary.stopped_cleanly
    assert len(observer.ends) == 1 and len(observer.records) == 2


async def test_keyboard_interrupt_stops_motors() -> None:
    robot = FakeRobot()

    def interrupt(obs: object) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        await ControlLoop(robot, Scripted(robot.model, hook=interrupt)).run(steps=5)
    assert robot.commands[0] == (0, 0) and robot.closed == 1


async def test_cancellation_stops_motors() -> None:
    robot = FakeRobot()
    robot.clock = real = RealTimeClock()
    loop = ControlLoop(robot, Scripted(robot.model), clock=real)
    task = asyncio.create_task(loop.run())
    await asyncio.sleep(0.12)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert robot.commands[-2:] == [(0, 0), (0, 0)]
    assert loop.summary.reason == "cancelled" and loop.summary.steps >= 2


async def test_vanished_port_stops_the_loop_and_ends_observers() -> None:
    robot = FakeRobot()
    robot.fail_sense_at = 4
    observer = Collect()
    loop = ControlLoop(robot, Scripted(robot.model), observers=[observer])
    with pytest.raises(RobotDisconnected, match="/dev/fake"):
        await loop.run(steps=100)
    assert loop.summary.steps == 3 and len(observer.ends) == 1 and robot.closed == 1


async def test_a_stop_that_hangs_does_not_hold_the_exit() -> None:
    robot = FakeRobot()

    async def hang(left: int, right: int) -> None:
        if (left, right) == (0, 0):
            await asyncio.sleep(30)
        robot.commands.append((left, right))

    robot.set_speed = hang  # type: ignore[method-assign]
    loop = ControlLoop(robot, Scripted(robot.model))
    started = asyncio.get_running_loop().time()
    await loop.run(steps=3)
    assert asyncio.get_running_loop().time() - started < 2.5
    assert not loop.summary.stopped_cleanly


async def test_request_stop_ends_the_run() -> None:
    robot = FakeRobot()

    def stop_at_5(obs: object) -> None:
        if len(behaviour.seen) == 5:
            loop.request_stop()

    behaviour = Scripted(robot.model, hook=stop_at_5)
    loop = ControlLoop(robot, behaviour)
    summary = await loop.run()
    assert summary.steps == 5 and summary.reason == "stopped"

