"""The page in a real browser, fed by a behaviour running on the in-process simulator."""

from __future__ import annotations

import asyncio
import math
from typing import Any

import pytest

from tests.conftest import PROBE_OWN_PROCESSES, on_time
from tests.view.conftest import dataset, wait_for, watched_run

pytestmark = pytest.mark.slow


async def test_drawn_robot_moves_between_two_moments(browser: Any) -> None:
    async with watched_run("wall-follow") as run:
        page = await browser.new_page()
        await page.goto(run.url)
        await wait_for(page, "d.connected === '1' && Number(d.step) >= 5 && d.drawnX")
        first = await dataset(page)
        await asyncio.sleep(1.5)  # wall-follow drives at once; 1.5 s is tens of mm
        second = await dataset(page)
    assert int(second["step"]) > int(first["step"])
    moved_px = math.hypot(float(second["drawnX"]) - float(first["drawnX"]),
                          float(second["drawnY"]) - float(first["drawnY"]))
    assert moved_px > 2.0
    # and the drawn pose is the simulator's
    moved_mm = math.hypot(float(second["poseX"]) - float(first["poseX"]),
                          float(second["poseY"]) - float(first["poseY"]))
    assert moved_mm > 10.0


async def test_ir_readings_shown_are_those_the_robot_reported(browser: Any) -> None:
    async with watched_run("wall-follow") as run:
        page = await browser.new_page()
        await page.goto(run.url)
        checked = 0
        for _ in range(6):  # several moments, as the readings change near the walls
            await wait_for(page, "d.ir !== undefined && d.ir !== ''")
            # one moment: the step, its readings and the bars drawn, read together
            shown, bars = await page.evaluate("""() => [
                Object.assign({}, document.getElementById('view').dataset),
                [...document.querySelectorAll('#ir .bar')].map(r => Number(r.dataset.value))]""")
            step = int(shown["step"])
            reported = run.seen.proximity[step]
            assert tuple(int(v) for v in shown["ir"].split(",")) == reported
            assert tuple(bars) == reported  # the bars drawn say the same
            checked += 1
            await asyncio.sleep(0.4)
    assert checked == 6


async def test_pause_holds_the_pose_and_step_advances_one_period(browser: Any) -> None:
    async with watched_run("wall-follow") as run:
        period = run.loop.period
        page = await browser.new_page()
        await page.goto(run.url)
        await wait_for(page, "Number(d.step) >= 10")
        await page.click("#pause")
        await wait_for(page, "d.paused === '1'")
        await asyncio.sleep(0.5)  # the step under way when the pause came finishes
        held = await dataset(page)
        await asyncio.sleep(1.0)
        still = await dataset(page)
        assert (still["step"], still["poseX"], still["poseY"]) == \
            (held["step"], held["poseX"], held["poseY"])
        await page.click("#step")
        await wait_for(page, f"d.step === '{int(held['step']) + 1}'")
        await asyncio.sleep(0.5)  # one step only: nothing more comes
        stepped = await dataset(page)
        await page.click("#pause")  # resume
        await wait_for(page, "d.paused === '0'")
    assert int(stepped["step"]) == int(held["step"]) + 1
    assert float(stepped["t"]) - float(held["t"]) == pytest.approx(period, abs=1e-9)
    assert (stepped["poseX"], stepped["poseY"]) != (held["poseX"], held["poseY"])


async def test_several_pages_watch_at_once_and_a_closed_one_is_dropped(browser: Any) -> None:
    async with watched_run("braitenberg") as run:
        pages = [await browser.new_page() for _ in range(3)]
        for page in pages:
            await page.goto(run.url)
        for page in pages:
            await wait_for(page, "Number(d.seq) > 0")
        assert run.view.hub.clients == 3
        await pages[0].close()
        for _ in range(50):
            if run.view.hub.clients == 2:
                break
            await asyncio.sleep(0.1)
        assert run.view.hub.clients == 2
        before = [int((await dataset(p))["seq"]) for p in pages[1:]]
        await asyncio.sleep(0.5)
        after = [int((await dataset(p))["seq"]) for p in pages[1:]]
    assert all(b > a for a, b in zip(before, after, strict=True))  # the others still update


async def test_each_of_several_pages_gets_at_least_20_updates_a_second(browser: Any) -> None:
    async with watched_run("braitenberg") as run:
        assert run.view.clock is not None
        run.view.clock.set_speed(4.0)  # 80 steps a second: more than the pages are sent
        pages = [await browser.new_page() for _ in range(2)]
        for page in pages:
            await page.goto(run.url)
            await wait_for(page, "Number(d.seq) > 0")

        async def rates() -> list[float]:
            """Snapshots each page received a second, over 2 s."""
            clock = asyncio.get_running_loop().time
            before = [await p.evaluate("() => window.khepera.snapshots") for p in pages]
            started = clock()
            await asyncio.sleep(2.0)
            after = [await p.evaluate("() => window.khepera.snapshots") for p in pages]
            seconds = clock() - started
            return [(b - a) / seconds for a, b in zip(before, after, strict=True)]

        # the browser's renderer and GPU processes run beside the test's own
        per_page = await on_time(rates, own_processes=PROBE_OWN_PROCESSES + 2)
    assert all(rate >= 20.0 for rate in per_page), per_page
