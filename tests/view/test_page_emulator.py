"""The page of `khepera sim --view` in a real browser: pause, step, placing, a restart."""

from __future__ import annotations

import asyncio
import contextlib
import math
import socket
from collections.abc import AsyncIterator, Callable
from typing import Any

import pytest

from drivers.serial import SerialRobot
from tests.conftest import EmulatorProcess
from tests.view.conftest import dataset, wait_for

pytestmark = pytest.mark.slow
PERIOD_S = 0.05  # khepera2's control period: what one step of the page advances


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.asynccontextmanager
async def driving(emu: EmulatorProcess, left: int, right: int) -> AsyncIterator[SerialRobot]:
    """The wheels set over the serial link for the block (closing the driver stops them)."""
    assert emu.tcp is not None
    robot = SerialRobot(emu.tcp)
    await robot.open()
    try:
        await robot.set_speed(left, right)
        yield robot
    finally:
        with contextlib.suppress(Exception):
            await robot.close()


async def test_pause_holds_the_world_and_step_advances_one_period(
        browser: Any, emulator: Callable[..., EmulatorProcess]) -> None:
    emu = emulator("--view", "127.0.0.1:0", tcp=True)
    assert emu.view_url is not None
    async with driving(emu, 6, 6):
        await _pause_and_step(browser, emu.view_url)


async def _pause_and_step(browser: Any, url: str) -> None:
    page = await browser.new_page()
    await page.goto(url)
    await wait_for(page, "d.connected === '1' && d.t !== undefined && d.paused === '0'")
    await page.click("#pause")
    await wait_for(page, "d.paused === '1'")
    held = await dataset(page)
    await asyncio.sleep(1.0)
    still = await dataset(page)
    assert (still["t"], still["poseX"], still["poseY"]) == \
        (held["t"], held["poseX"], held["poseY"])
    await page.click("#step")
    await wait_for(page, f"d.t !== '{held['t']}'")
    await asyncio.sleep(0.5)  # nothing more comes while paused
    stepped = await dataset(page)
    assert float(stepped["t"]) - float(held["t"]) == pytest.approx(PERIOD_S, abs=1e-9)
    # 6 units = 48 mm/s for 50 ms: about 2.4 mm straight ahead
    moved = math.hypot(float(stepped["poseX"]) - float(held["poseX"]),
                       float(stepped["poseY"]) - float(held["poseY"]))
    assert 1.0 < moved < 4.0
    await page.click("#pause")  # resume: the world runs on
    await wait_for(page, f"d.paused === '0' && d.t !== '{stepped['t']}'")


async def test_dragging_the_robot_places_it(browser: Any,
                                            emulator: Callable[..., EmulatorProcess]) -> None:
    emu = emulator("--view", "127.0.0.1:0", tcp=True)
    assert emu.view_url is not None
    page = await browser.new_page()
    await page.goto(emu.view_url)
    await wait_for(page, "d.connected === '1' && d.drawnX !== undefined")
    before = await dataset(page)
    box = await page.locator("#arena").bounding_box()
    assert box is not None
    x0, y0 = box["x"] + float(before["drawnX"]), box["y"] + float(before["drawnY"])
    await page.mouse.move(x0, y0)
    await page.mouse.down()
    await page.mouse.move(x0 + 60, y0 - 40, steps=5)
    await page.mouse.up()
    await wait_for(page, f"Math.abs(Number(d.drawnX) - {float(before['drawnX']) + 60}) < 3")
    after = await dataset(page)
    assert float(after["drawnY"]) == pytest.approx(float(before["drawnY"]) - 40, abs=3)
    assert float(after["poseX"]) > float(before["poseX"]) + 20  # the world's pose, in mm


async def test_the_page_survives_the_emulator_restarting(
        browser: Any, emulator: Callable[..., EmulatorProcess]) -> None:
    port = free_port()
    emu = emulator("--view", f"127.0.0.1:{port}", tcp=True)
    page = await browser.new_page()
    await page.goto(f"http://127.0.0.1:{port}/")
    await wait_for(page, "d.connected === '1' && d.scenes === '1' && d.t !== undefined")
    emu.stop()
    await wait_for(page, "d.connected === '0'")
    emu2 = emulator("--view", f"127.0.0.1:{port}", "--seed", "1", tcp=True)
    async with driving(emu2, 5, 5):
        await wait_for(page, "d.connected === '1' && d.scenes === '2'", timeout_s=30)
        first = await dataset(page)
        await asyncio.sleep(1.0)
        second = await dataset(page)
    assert float(second["t"]) > float(first["t"])  # the new simulator's world, live
    assert second["poseX"] != first["poseX"]
