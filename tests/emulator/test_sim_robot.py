"""SimRobot / SimClock / SimCamera: lock-step determinism and save/restore of world + firmware."""

from __future__ import annotations

import numpy as np
import pytest

from drivers import RobotError
from drivers.sim import SimCamera, SimRobot
from sim_backend.arena import load_arena
from sim_backend.world import World

PERIOD = 0.05


def robot(seed: int, arena: str = "default") -> SimRobot:
    return SimRobot(World(load_arena(arena), seed=seed), seed=seed)


async def wander(bot: SimRobot, steps: int, camera: SimCamera | None = None) -> list[object]:
    """A Braitenberg-ish loop; returns everything it read, the poses and the frames' sums."""
    trace: list[object] = []
    for _ in range(steps):
        sensing = await bot.sense()
        left = sum(sensing.proximity[:3]) // 60
        right = sum(sensing.proximity[3:6]) // 60
        await bot.set_speed(max(-20, 12 - right), max(-20, 12 - left))
        trace.append((sensing, await bot.read_speed(), bot.world.pose))
        if camera is not None:
            trace.append(int((await camera.grab()).astype(np.int64).sum()))
        await bot.clock.sleep_until(bot.clock.now() + PERIOD)
    return trace


async def test_same_seed_same_run_other_seed_differs() -> None:
    runs = []
    for seed in (7, 7, 8):
        bot = robot(seed)
        async with bot:
            runs.append(await wander(bot, 200, SimCamera(bot.world)))
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]
    moved = runs[0][-2][2][:2], runs[0][0][2][:2]  # type: ignore[index]
    assert np.hypot(moved[0][0] - moved[1][0], moved[0][1] - moved[1][1]) > 50  # it went


async def test_snapshot_restore_gives_the_same_future() -> None:
    bot = robot(3)
    camera = SimCamera(bot.world)
    async with bot:
        await wander(bot, 40)
        await bot.move_to(500, -200)  # mid-move in position mode: controller state matters
        await bot.clock.sleep_until(bot.clock.now() + 0.33)
        state = bot.snapshot()
        first = await wander(bot, 60, camera)
        bot.restore(state)
        second = await wander(bot, 60, camera)
    assert first == second


async def test_sim_clock_advances_exactly_to_the_deadline() -> None:
    bot = robot(0)
    async with bot:
        await bot.set_speed(10, 10)
        await bot.clock.sleep_until(0.05)
        assert bot.clock.now() == pytest.approx(0.05, abs=1e-12)
        assert bot.world.time == pytest.approx(0.05, abs=1e-12)
        await bot.clock.sleep_until(0.01)  # in the past: nothing happens
        assert bot.clock.now() == pytest.approx(0.05, abs=1e-12)
        for k in range(2, 1001):
            await bot.clock.sleep_until(k * 0.05)
        assert bot.world.time == pytest.approx(50.0, abs=1e-6)


async def test_position_mode_and_status_through_the_driver() -> None:
    bot = robot(0)
    async with bot:
        assert (await bot.version()).bios == "5.02"
        await bot.set_encoders(0, 0)
        await bot.move_to(400, -400)
        status = await bot.status()
        assert status.speed_mode == (False, False) and status.on_target == (False, False)
        await bot.clock.sleep_until(bot.clock.now() + 1.5)
        status = await bot.status()
        assert status.on_target == (True, True)
        left, right = await bot.read_encoders()
        assert abs(left - 400) <= 1 and abs(right + 400) <= 1
        assert len(await bot.read_ambient()) == 8


async def test_close_stops_the_motors_and_bad_speeds_are_refused() -> None:
    bot = robot(0)
    async with bot:
        await bot.set_speed(30, 30)
        with pytest.raises(RobotError, match="outside"):
            await bot.set_speed(200, 0)
    assert bot.firmware.state.speed_target == (0.0, 0.0)
    await bot.clock.sleep_until(bot.clock.now() + 0.1)
    assert await bot.read_speed() == (0, 0)


async def test_camera_frame_shape() -> None:
    bot = robot(0)
    frame = await SimCamera(bot.world).grab()
    assert frame.shape == (bot.model.camera.height, bot.model.camera.width, 3)
    assert frame.dtype == np.uint8


async def test_a_remembered_command_is_still_validated_by_type() -> None:
    # The command round trip is remembered per argument types: True must not pass as 1 (hash
    # and == agree), and a refused command must be refused again, not remembered.
    bot = robot(0)
    async with bot:
        bot._call("D", 1, 1)
        for _ in range(2):
            with pytest.raises(RobotError, match="integer"):
                bot._call("D", True, 1)
            with pytest.raises(RobotError, match="outside"):
                bot._call("D", 128, 0)
        assert bot.firmware.state.speed_target == (1.0, 1.0)


async def test_command_delay_keeps_the_old_speeds_for_that_long() -> None:
    delay = 0.03
    late = SimRobot(World(load_arena("default"), seed=1), seed=1, command_delay_s=delay)
    now = robot(1)
    async with late, now:
        await now.set_speed(20, 20)
        t0 = late.clock.now()
        await late.set_speed(20, 20)
        # the command took effect `delay` later, after the world ran on at the old speed (0)
        assert late.clock.now() - t0 == pytest.approx(delay)
        assert late.world.pose == now.world.pose
        await late.clock.sleep_until(t0 + 0.5)
        await now.clock.sleep_until(t0 + 0.5 - delay)
        # the same 0.47 s of driving (4.8 mm short of the undelayed robot's 0.5 s), up to
        # the motors' noise
        assert late.world.pose[:2] == pytest.approx(now.world.pose[:2], abs=1.0)
        assert late.world.pose[2] == pytest.approx(now.world.pose[2], abs=0.01)


@pytest.mark.parametrize("delay", [-0.01, float("nan"), float("inf")])
def test_command_delay_must_be_a_finite_non_negative_time(delay: float) -> None:
    with pytest.raises(RobotError, match="command delay"):
        SimRobot(World(load_arena("default"), seed=1), command_delay_s=delay)
