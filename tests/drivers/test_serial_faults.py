"""SerialRobot against a scripted misbehaving device on a pty: every fault path of the driver."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest
from fake_khepera import PROXIMITY, FakeKhepera, Fault

from drivers import RobotDisconnected, RobotProtocolError, RobotTimeout
from drivers.serial import SerialRobot, SerialStats
from protocol import Command
from tests.conftest import on_time

TIMEOUT = 0.15


def robot_on(fake: FakeKhepera, **kwargs: float) -> SerialRobot:
    return SerialRobot(fake.path, timeout=kwargs.pop("timeout", TIMEOUT), **kwargs)  # type: ignore[arg-type]


async def test_pipelined_commands_go_in_one_write_and_replies_come_back_in_order(
        fake: FakeKhepera) -> None:
    async with robot_on(fake) as robot:
        fake.chunks.clear()
        prox, enc, ver, status = await robot.transact(Command("N"), Command("H"), Command("B"),
                                                      Command("K"))
        assert fake.chunks[0] == b"N\rH\rB\rK\r"
        assert prox.ints() == PROXIMITY
        assert enc.ints() == (1000, -2000)
        assert ver.values == ("5.02", "5.01")
        assert status.ints() == (0, 1, 0, 0, 1, 0)
        sensing = await robot.sense()
        assert sensing.proximity == PROXIMITY and sensing.encoders == (1000, -2000)
        assert robot.stats.retries == 0 and robot.stats.stray == 0


async def test_typed_calls_decode_their_replies(fake: FakeKhepera) -> None:
    async with robot_on(fake) as robot:
        await robot.set_speed(10, -12)
        assert await robot.read_speed() == (10, -12)
        await robot.set_encoders(5, 6)
        assert await robot.read_encoders() == (5, 6)
        assert (await robot.version()).bios == "5.02"
        status = await robot.status()
        assert status.speed_mode == (True, True) and status.on_target == (False, False)
        assert await robot.read_ambient() == (500,) * 8
        with pytest.raises(ValueError, match="left wheel speed 128"):
            await robot.set_speed(128, 0)
        with pytest.raises(ValueError, match="invalid command I,9"):
            await robot.transact(Command("B"), Command("I", (9,)))
    assert fake.letters() == "DEGHBKOD"  # the last D is the stop of close()


async def test_no_reply_is_retried_after_a_resync(fake: FakeKhepera,
                                                  caplog: pytest.LogCaptureFixture) -> None:
    fake.faults[("N", 1)] = Fault("drop")
    async with robot_on(fake) as robot:
        start = time.monotonic()
        assert await robot.read_proximity() == PROXIMITY
        elapsed = time.monotonic() - start
        assert TIMEOUT <= elapsed < TIMEOUT + 0.25
        s = robot.stats
        assert (s.timeouts, s.resyncs, s.retries) == (1, 1, 1)
    resyncs = [r for r in caplog.records if "resynchronising" in r.getMessage()]
    assert len(resyncs) == 1 and fake.path in resyncs[0].getMessage()
    assert fake.letters().startswith("NN")


async def test_silence_gives_robot_timeout_after_bounded_retries(fake: FakeKhepera) -> None:
    fake.silent = True
    robot = robot_on(fake, retries=2)
    await robot.open()
    start = time.monotonic()
    with pytest.raises(RobotTimeout, match="no valid reply after 3 attempts"):
        await robot.read_encoders()
    elapsed = time.monotonic() - start
    assert 3 * TIMEOUT <= elapsed < 3 * TIMEOUT + 1.0
    assert fake.letters() == "HHH"
    assert (robot.stats.retries, robot.stats.timeouts, robot.stats.resyncs) == (2, 3, 3)
    await robot.close()  # bounded even though nothing answers
    assert fake.letters()[-1] == "D"


async def test_toggling_an_led_is_not_resent(fake: FakeKhepera) -> None:
    fake.faults[("L", 1)] = Fault("drop")
    async with robot_on(fake) as robot:
        with pytest.raises(RobotTimeout):
            await robot.transact(Command("L", (0, 2)))
        assert fake.letters() == "L"


async def test_wrong_letter_is_dropped_and_the_command_resent(fake: FakeKhepera) -> None:
    fake.faults[("N", 1)] = Fault("wrong_letter")
    async with robot_on(fake) as robot:
        assert await robot.read_proximity() == PROXIMITY
        assert robot.stats.stray == 1 and robot.stats.retries == 1


async def test_a_skipped_reply_in_a_pipeline_is_resent_without_waiting(fake: FakeKhepera) -> None:
    fake.faults[("N", 1)] = Fault("drop")
    async with robot_on(fake) as robot:
        sensing = await robot.sense()  # H's reply shows N's was lost: no need to wait
        assert sensing.proximity == PROXIMITY and sensing.encoders == (1000, -2000)
        assert robot.stats.lost == 1 and robot.stats.timeouts == 0 and robot.stats.retries == 1


async def test_garbage_line_before_the_reply_costs_nothing(fake: FakeKhepera) -> None:
    fake.faults[("H", 1)] = Fault("garbage_line")
    async with robot_on(fake) as robot:
        assert await robot.read_encoders() == (1000, -2000)
        assert robot.stats.stray == 1 and robot.stats.retries == 0


async def test_garbage_glued_to_the_reply_is_resynchronised(fake: FakeKhepera) -> None:
    fake.faults[("H", 1)] = Fault("garbage_glued")
    async with robot_on(fake) as robot:
        assert await robot.read_encoders() == (1000, -2000)
        assert robot.stats.stray == 1 and robot.stats.resyncs == 1


async def test_truncated_reply_is_corrupt_and_resent(fake: FakeKhepera) -> None:
    fake.faults[("N", 1)] = Fault("truncate")
    async with robot_on(fake) as robot:
        assert await robot.read_proximity() == PROXIMITY
        assert robot.stats.corrupt == 1 and robot.stats.timeouts == 0


async def test_a_refusal_every_attempt_raises_protocol_error_and_the_link_stays_usable(
        fake: FakeKhepera) -> None:
    for attempt in (1, 2, 3):  # retries=2: three attempts, all refused
        fake.faults[("D", attempt)] = Fault("error")
    async with robot_on(fake) as robot:
        with pytest.raises(RobotProtocolError, match=r"D,3,4 refused with 'z,Protocol error'"):
            await robot.set_speed(3, 4)
        assert fake.letters() == "DDD"
        assert await robot.read_encoders() == (1000, -2000)
        assert robot.stats.refused == 3


async def test_a_one_off_refusal_is_retried_like_line_noise(fake: FakeKhepera) -> None:
    # Line noise can damage a command so that the robot refuses it: resend once.
    fake.faults[("D", 1)] = Fault("error")
    async with robot_on(fake) as robot:
        await robot.set_speed(3, 4)
        assert fake.letters() == "DD"
        assert robot.stats.refused == 1 and robot.stats.retries == 1


async def test_an_error_reply_in_a_pipeline_keeps_the_others_in_order(
        fake: FakeKhepera) -> None:
    for attempt in (1, 2, 3):
        fake.faults[("N", attempt)] = Fault("error")
    async with robot_on(fake) as robot:
        with pytest.raises(RobotProtocolError, match="N refused"):
            await robot.transact(Command("N"), Command("H"))
        assert await robot.read_proximity() == PROXIMITY


async def test_reply_late_but_within_the_timeout_is_taken(fake: FakeKhepera) -> None:
    fake.faults[("H", 1)] = Fault("delay", delay=TIMEOUT * 0.6)
    async with robot_on(fake) as robot:
        assert await robot.read_encoders() == (1000, -2000)
        assert robot.stats.retries == 0


async def test_reply_after_the_timeout_becomes_stray_and_never_answers_a_later_call(
        fake: FakeKhepera) -> None:
    fake.faults[("H", 1)] = Fault("delay", delay=TIMEOUT * 1.5)
    async with robot_on(fake) as robot:
        assert await robot.read_encoders() == (1000, -2000)
        await robot.set_encoders(7, 8)
        assert await robot.read_encoders() == (7, 8)  # not the stale (1000, -2000)
        assert robot.stats.stray == 1 and robot.stats.retries == 1


async def test_port_closed_mid_call_raises_disconnected_promptly(fake: FakeKhepera) -> None:
    fake.silent = True
    robot = robot_on(fake, timeout=5.0)
    await robot.open()
    call = asyncio.create_task(robot.read_proximity())
    await asyncio.sleep(0.05)
    start = time.monotonic()
    fake.hang_up()
    with pytest.raises(RobotDisconnected, match=fake.path):
        await asyncio.wait_for(call, 2.0)
    assert time.monotonic() - start < 1.0
    with pytest.raises(RobotDisconnected):
        await robot.read_encoders()
    await asyncio.wait_for(robot.close(), 2.0)


async def test_cancelling_a_call_sends_stop(fake: FakeKhepera) -> None:
    async with robot_on(fake, timeout=5.0) as robot:
        await robot.set_speed(20, 20)
        fake.faults[("N", 1)] = Fault("drop")
        call = asyncio.create_task(robot.read_proximity())
        await asyncio.sleep(0.05)
        call.cancel()
        with pytest.raises(asyncio.CancelledError):
            await call
        await asyncio.sleep(0.05)
        assert fake.received[-1] == Command("D", (0, 0))
        assert fake.speeds == [0, 0]
        # The stop's reply pairs with the stop, so the link is in step for the next call.
        assert await robot.read_encoders() == (1000, -2000)
        assert robot.stats.resyncs == 0


async def test_exception_inside_async_with_sends_stop(fake: FakeKhepera) -> None:
    with pytest.raises(ZeroDivisionError):
        async with robot_on(fake) as robot:
            await robot.set_speed(30, 30)
            _ = 1 / 0
    assert fake.received[-1] == Command("D", (0, 0))
    assert fake.speeds == [0, 0]


async def test_opening_a_missing_port_names_it() -> None:
    with pytest.raises(RobotDisconnected, match="cannot open /nonexistent/tty"):
        await SerialRobot("/nonexistent/tty").open()


async def test_calls_before_open_are_refused() -> None:
    with pytest.raises(RobotDisconnected, match="not open"):
        await SerialRobot("/dev/null").read_encoders()


@pytest.mark.slow
async def test_random_faults_never_misalign_replies() -> None:
    """200 pipelined sense() calls with 25 % of replies damaged: every call returns the right
    kind of data, encoder readings never go back (a stale reply would), and afterwards a clean
    call reads exactly the device's latest count.

    The 50 ms timeout makes the fault paths quick; a machine too loaded to answer within it
    would exhaust the retries through no fault of the driver, so a run counts only when the
    timing probe says the machine kept time."""

    async def attempt() -> tuple[list[str], SerialStats, tuple[int, int], int] | RobotTimeout:
        fake = FakeKhepera()
        rng = np.random.default_rng(7)
        kinds = ("drop", "wrong_letter", "garbage_line", "garbage_glued", "truncate", "delay")
        for letter in "NH":
            for count in range(1, 700):
                if rng.random() < 0.25:
                    kind = kinds[rng.integers(len(kinds))]
                    fake.faults[(letter, count)] = Fault(kind, delay=0.08)  # type: ignore[arg-type]
        fake.count_h = True
        problems: list[str] = []
        try:
            async with SerialRobot(fake.path, timeout=0.05, retries=4) as robot:
                last = 0
                for i in range(200):
                    sensing = await robot.sense()
                    left, right = sensing.encoders
                    if sensing.proximity != PROXIMITY or not (left > last and right == -left):
                        problems.append(f"call {i}: {sensing.proximity} {sensing.encoders} "
                                        f"after {last}")
                    last = left
                fake.faults.clear()
                await asyncio.sleep(0.2)
                final = await robot.read_encoders()
                return problems, robot.stats, final, fake.letters().count("H")
        except RobotTimeout as exc:
            return exc
        finally:
            fake.close()

    outcome = await on_time(attempt)
    assert not isinstance(outcome, RobotTimeout), f"retries exhausted on time: {outcome}"
    problems, s, final, h_count = outcome
    assert problems == []
    assert s.retries > 50 and s.resyncs > 10 and s.lost > 5 and s.corrupt > 5
    assert final == (h_count, -h_count)
