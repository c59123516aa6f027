"""Screenshots of the live view (headless Debian Chromium through Playwright), for the record.

    .venv/bin/python bench/figures/view/shoot.py --model report/model.pt

writes `wall-follow.png` (wall following on the `default` arena, 4× real time, with its
trail) and `plan.png` (`khepera plan --execute` on the `efsm` arena, 8× real time, once the
plan's last moment on the page before the run ended, or after `--plan-seconds`) next to
this file.
"""

from __future__ import annotations

import argparse
import asyncio
import shutil
from pathlib import Path
from typing import Any

from controller.behaviours import make_behaviour
from controller.loop import ControlLoop
from controller.view.live import LiveView

HERE = Path(__file__).resolve().parent
SIZE = {"width": 1060, "height": 980}


async def wall_follow(browser: Any, seconds: float) -> None:
    from drivers.sim import SimCamera, SimRobot
    from sim_backend.arena import load_arena
    from sim_backend.world import World

    world = World(load_arena("default"), seed=0)
    robot = SimRobot(world, seed=0)
    loop = ControlLoop(robot, make_behaviour("wall-follow", robot.model),
                       camera=SimCamera(world))
    view = LiveView.for_loop("127.0.0.1:0", loop, world, "sim:default", announce=print)
    async with view:
        assert view.clock is not None
        view.clock.set_speed(4.0)
        task = asyncio.create_task(loop.run())
        page = await browser.new_page(viewport=SIZE)
        await page.goto(view.server.url)
        await asyncio.sleep(seconds)
        await page.screenshot(path=str(HERE / "wall-follow.png"))
        loop.request_stop()
        await task


async def plan(browser: Any, model: Path, seconds: float) -> None:
    from controller.experiments.plan import plan as plan_run

    port = 8917
    task = asyncio.create_task(plan_run(model, "green-reached", sim="efsm", run=True,
                                        view=f"127.0.0.1:{port}"))
    page = await browser.new_page(viewport=SIZE)
    for _ in range(100):
        try:
            await page.goto(f"http://127.0.0.1:{port}/")
            break
        except Exception:
            await asyncio.sleep(0.2)
    await page.wait_for_selector("#controls:not([hidden])")
    await page.select_option("#speed", "8")
    # the view closes with the run: keep the last picture taken while it was live
    last = None
    loop = asyncio.get_running_loop()
    give_up = loop.time() + seconds
    while not task.done() and loop.time() < give_up:
        shot = await page.screenshot()
        data = await page.evaluate("() => Object.assign({}, "
                                   "document.getElementById('view').dataset)")
        print(round(loop.time(), 1), data.get("connected"), data.get("step"),
              data.get("efsmCount"), flush=True)
        if data.get("connected") == "1" and not task.done():
            last = shot
        await asyncio.sleep(1.0)
    if last is not None:
        (HERE / "plan.png").write_bytes(last)
    if task.done():
        print(task.result())
    else:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)


async def main() -> None:
    from playwright.async_api import async_playwright

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, required=True, help="an EFSM model file")
    parser.add_argument("--wall-seconds", type=float, default=20.0)
    parser.add_argument("--plan-seconds", type=float, default=240.0)
    args = parser.parse_args()
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    async with async_playwright() as p:
        browser = await p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        try:
            await wall_follow(browser, args.wall_seconds)
            await plan(browser, args.model, args.plan_seconds)
        finally:
            await browser.close()


if __name__ == "__main__":
    asyncio.run(main())
