"""`khepera view --mqtt`: the page fed from a robot's MQTT telemetry, through a real broker."""

from __future__ import annotations

import asyncio
import math
from typing import Any

import pytest

from controller.behaviours import make_behaviour
from controller.loop import ControlLoop
from controller.telemetry import Telemetry, TelemetryConfig
from controller.view.mqtt import MqttView
from controller.view.sim import PacedClock
from tests.controller.conftest import Broker, broker, broker_factory  # noqa: F401
from tests.view.conftest import Seen, dataset, wait_for

pytestmark = pytest.mark.slow


async def test_page_shows_what_the_robot_published(browser: Any, broker: Broker) -> None:  # noqa: F811
    from drivers.sim import SimRobot
    from sim_backend.arena import load_arena
    from sim_backend.world import World

    world = World(load_arena("default"), seed=0)
    robot = SimRobot(world, seed=0)
    seen = Seen()
    loop = ControlLoop(robot, make_behaviour("wall-follow", robot.model),
                       clock=PacedClock(robot.clock), observers=[seen])
    telemetry = Telemetry(TelemetryConfig.from_url(broker.url, robot_id="alpha", rate_hz=20),
                          loop)
    loop.observers.append(telemetry)
    view = MqttView(TelemetryConfig.from_url(broker.url), ["alpha"], "127.0.0.1:0",
                    robot.model)
    following = asyncio.create_task(view.run())
    try:
        await asyncio.wait_for(view.connected.wait(), 10)
        async with telemetry:
            running = asyncio.create_task(loop.run())
            page = await browser.new_page()
            await page.goto(view.server.url + "?robot=alpha")
            await wait_for(page, "Number(d.step) >= 5 && d.ir !== ''")
            label = await page.inner_text("#pose-label")
            first = await dataset(page)
            await asyncio.sleep(1.5)
            shown, bars = await page.evaluate("""() => [
                Object.assign({}, document.getElementById('view').dataset),
                [...document.querySelectorAll('#ir .bar')].map(r => Number(r.dataset.value))]""")
            loop.request_stop()
            await asyncio.wait_for(running, 10)
    finally:
        following.cancel()
        await asyncio.gather(following, return_exceptions=True)
    assert "odometry" in label  # on MQTT the pose is the robot's own estimate, and says so
    reported = seen.proximity[int(shown["step"])]
    assert tuple(int(v) for v in shown["ir"].split(",")) == reported
    assert tuple(bars) == reported
    moved = math.hypot(float(shown["drawnX"]) - float(first["drawnX"]),
                       float(shown["drawnY"]) - float(first["drawnY"]))
    assert moved > 1.0
