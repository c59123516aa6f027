"""Watched runs and reading the page (the `browser` fixture is in tests/conftest.py)."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from typing import Any

from controller.behaviours import make_behaviour
from controller.loop import ControlLoop, LoopSummary, StepRecord
from controller.view.live import LiveView


async def dataset(page: Any) -> dict[str, str]:
    """The data-* attributes of the page's #view (what the page shows, as text)."""
    data: dict[str, str] = await page.evaluate(
        "() => Object.assign({}, document.getElementById('view').dataset)")
    return data


async def wait_for(page: Any, condition: str, timeout_s: float = 20.0) -> None:
    """Until the JS expression `condition` (on `d`, #view's dataset) holds."""
    await page.wait_for_function(
        f"() => {{ const d = document.getElementById('view').dataset; return {condition}; }}",
        timeout=timeout_s * 1000)


@dataclass
class Seen:
    """What the robot reported, step by step (a `StepObserver`)."""

    proximity: dict[int, tuple[int, ...]] = field(default_factory=dict)
    steps: int = 0

    def on_step(self, record: StepRecord) -> None:
        self.proximity[record.obs.step] = record.obs.proximity
        self.steps += 1

    def on_end(self, summary: LoopSummary) -> None:
        return None


@dataclass
class Watched:
    view: LiveView
    loop: ControlLoop
    seen: Seen
    world: Any

    @property
    def url(self) -> str:
        return self.view.server.url


@contextlib.asynccontextmanager
async def watched_run(behaviour: str = "wall-follow", arena: str = "default",
                      seed: int = 0) -> AsyncIterator[Watched]:
    """A behaviour on the in-process simulator, paced to real time, with its view served on
    a free port; stopped (motors too) on leaving the block."""
    from drivers.sim import SimCamera, SimRobot
    from sim_backend.arena import load_arena
    from sim_backend.world import World

    world = World(load_arena(arena), seed=seed)
    robot = SimRobot(world, seed=seed)
    seen = Seen()
    loop = ControlLoop(robot, make_behaviour(behaviour, robot.model), camera=SimCamera(world),
                       observers=[seen])
    view = LiveView.for_loop("127.0.0.1:0", loop, world, f"sim:{arena}",
                             announce=lambda line: None)
    async with view:
        task = asyncio.create_task(loop.run())
        try:
            yield Watched(view, loop, seen, world)
        finally:
            loop.request_stop()
            if view.clock is not None:
                view.clock.resume()  # a paused loop must get to its stop
            await asyncio.wait_for(task, 10)
