"""The control loop: period, missed deadlines without catch-up bursts, stop on every exit."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

import numpy as np
import pytest

from controller.behaviours import WheelCommand
from controller.loop import ControlLoop, StepsFailed
from controller.rl.config import RLConfig
from controller.rl.runner import Stepper
from drivers.base import Camera, Frame, RobotDisconnected, RobotProtocolError, RobotTimeout
from protocol.robot_model import load_robot_model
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



# --- fault policy: a failed exchange costs its step, not the run ----------------------------

async def test_failed_steps_are_counted_and_the_run_completes_its_duration() -> None:
    robot = FakeRobot()
    robot.faults = {5: RobotTimeout("H: no reply"), 12: RobotProtocolError("N refused"),
                    30: RobotTimeout("N: no reply")}
    observer = Collect()
    loop = ControlLoop(robot, Scripted(robot.model), observers=[observer])
    summary = await loop.run(duration=2.0)
    assert summary.reason == "duration"
    assert summary.failed_steps == 3
    assert summary.steps == 40 - 3  # every slot was used, the failed ones skipped
    assert len(observer.records) == 37 and observer.ends == [summary]


async def test_k_consecutive_failed_steps_end_the_run_with_a_clear_reason() -> None:
    robot = FakeRobot()
    robot.faults = {k: RobotTimeout(f"/dev/fake: no reply to N (#{k})") for k in range(4, 20)}
    observer = Collect()
    loop = ControlLoop(robot, Scripted(robot.model), observers=[observer], max_failed_steps=3)
    with pytest.raises(StepsFailed, match=r"3 consecutive control steps failed .*#6"):
        await loop.run(duration=10.0)
    assert loop.summary.reason == "failed steps"
    assert (loop.summary.steps, loop.summary.failed_steps) == (3, 3)
    assert robot.commands[-2:] == [(0, 0), (0, 0)] and robot.closed == 1
    assert observer.ends == [loop.summary]


async def test_failures_in_a_row_below_k_do_not_end_the_run() -> None:
    robot = FakeRobot()
    robot.faults = {k: RobotTimeout("no reply") for k in (3, 4, 6, 7, 9, 10)}
    summary = await ControlLoop(robot, Scripted(robot.model), max_failed_steps=3).run(steps=20)
    assert (summary.reason, summary.steps, summary.failed_steps) == ("steps", 20, 6)


async def test_motors_hold_the_last_command_one_period_then_stop() -> None:
    robot = FakeRobot()
    robot.faults = {k: RobotTimeout("no reply") for k in (5, 6, 7)}  # slots 4, 5, 6 fail
    await ControlLoop(robot, Scripted(robot.model)).run(steps=6)
    timeline = list(zip([round(t / PERIOD, 6) for t in robot.command_times], robot.commands,
                        strict=False))
    # Slots 0-3 command (10, 10). Slot 4 fails: the command of slot 3 holds (one period).
    # Slot 5 fails too: the command is two periods old, so the loop stops the wheels at once,
    # and only once; slot 7 succeeds and commands afresh.
    assert timeline[:6] == [(0, (10, 10)), (1, (10, 10)), (2, (10, 10)), (3, (10, 10)),
                            (5, (0, 0)), (7, (10, 10))]


async def test_a_single_failed_step_keeps_the_wheels_going() -> None:
    robot = FakeRobot()
    robot.faults = {5: RobotTimeout("no reply")}
    await ControlLoop(robot, Scripted(robot.model)).run(steps=6)
    assert robot.commands[:6] == [(10, 10)] * 6  # no stop between slot 3 and slot 5


async def test_a_lost_port_still_ends_the_run_at_once() -> None:
    robot = FakeRobot()
    robot.faults = {2: RobotTimeout("no reply")}
    robot.fail_sense_at = 4
    loop = ControlLoop(robot, Scripted(robot.model))
    with pytest.raises(RobotDisconnected):
        await loop.run(steps=100)
    assert (loop.summary.reason, loop.summary.failed_steps) == ("error", 1)


async def test_request_stop_names_its_reason() -> None:
    robot = FakeRobot()

    def stop_at_3(obs: object) -> None:
        if len(behaviour.seen) == 3:
            loop.request_stop("SIGTERM")
            loop.request_stop("stopped")  # the first request wins

    behaviour = Scripted(robot.model, hook=stop_at_3)
    loop = ControlLoop(robot, behaviour)
    assert (await loop.run()).reason == "SIGTERM"


# --- the RL stepper keeps the same timing rule -----------------------------------------------

class _Camera(Camera):
    width, height = 80, 60

    def __init__(self, hook: Callable[[], None]) -> None:
        self.hook = hook

    async def grab(self) -> Frame:
        self.hook()
        return np.zeros((self.height, self.width, 3), np.uint8)


async def test_the_rl_stepper_skips_to_the_next_slot_after_an_overrun() -> None:
    clock = ManualClock()
    robot = FakeRobot(load_robot_model("chapter-rl"), clock=clock)  # the RL robot's camera
    period = robot.model.control_period_s
    grabs = 0

    def slow_fourth_step() -> None:
        nonlocal grabs
        grabs += 1
        if grabs == 5:  # the frame read after step 4 takes 2.3 periods
            clock.t += 2.3 * period

    stepper = Stepper(robot, _Camera(slow_fourth_step), RLConfig())
    await stepper.start()
    for _ in range(8):
        await stepper.step(5, 5)
    slots = [round(d / period, 6) for d in clock.sleeps]
    # Step 4 ends at 6.3 periods: the next waits for slot 7, then the grid; no burst of steps
    # at slots 5 and 6 that are already past.
    assert slots == [1, 2, 3, 4, 7, 8, 9, 10]
    assert stepper.missed == 1


async def test_through_the_serial_driver_a_step_without_reply_is_skipped_not_fatal() -> None:
    from drivers.serial import SerialRobot
    from tests.drivers.fake_khepera import FakeKhepera, Fault

    device = FakeKhepera()
    try:
        # Both attempts of the 6th and 7th proximity reads go unanswered: two steps fail after
        # the driver's retry (RobotTimeout); the run goes on.
        device.faults = {("N", k): Fault("drop") for k in (6, 7, 8, 9)}
        robot = SerialRobot(device.path, timeout=0.05, retries=1)
        observer = Collect()
        loop = ControlLoop(robot, Scripted(robot.model), observers=[observer])
        summary = await loop.run(steps=15)
        assert (summary.reason, summary.steps, summary.failed_steps) == ("steps", 15, 2)
        assert [r.failed for r in observer.records][-1] == 2  # type: ignore[attr-defined]
        speeds = [c.args for c in device.received if c.letter == "D"]
        assert (0, 0) in speeds[5:-2]  # the wheels were stopped during the failures
        assert speeds[-1] == (0, 0)
    finally:
        device.close()


async def test_the_heap_from_before_the_run_is_left_out_of_collections() -> None:
    import gc

    holder: list[object] = [object()]  # a container: the collector tracks it
    base = gc.get_freeze_count()
    frozen: list[bool] = []

    def look(obs: object) -> None:
        # frozen objects are in no generation a collection scans (nor in gc.get_objects())
        frozen.append(gc.get_freeze_count() > base
                      and all(o is not holder for o in gc.get_objects()))

    robot = FakeRobot()
    await ControlLoop(robot, Scripted(robot.model, hook=look)).run(steps=3)
    assert frozen == [True, True, True]
    assert gc.get_freeze_count() == base  # thawed on the way out
    assert any(o is holder for o in gc.get_objects())


async def test_loops_at_once_thaw_when_the_last_ends() -> None:
    import gc

    base = gc.get_freeze_count()
    counts: dict[str, list[int]] = {"a": [], "b": []}

    def seen(name: str) -> Callable[[object], None]:
        return lambda obs: counts[name].append(gc.get_freeze_count())

    a, b = FakeRobot(), FakeRobot()
    await asyncio.gather(ControlLoop(a, Scripted(a.model, hook=seen("a"))).run(steps=3),
                         ControlLoop(b, Scripted(b.model, hook=seen("b"))).run(steps=6))
    assert all(n > base for n in counts["a"] + counts["b"])  # b's last steps ran after a ended
    assert gc.get_freeze_count() == base
