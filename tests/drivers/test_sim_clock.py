"""When a `SimClock` gives the event loop a turn.

Alone on the loop it yields about once a millisecond of wall time; with another task it
yields at every call, as a clock did before (telemetry and the live page depend on it). The
counts below are of the loop's own iterations (a callback that schedules itself again), so
they do not depend on how fast this machine runs.
"""

from __future__ import annotations

import asyncio
import time

import pytest

from drivers.sim import LOOK_EVERY_S, YIELD_EVERY_S, SimClock, SimRobot
from sim_backend.arena import load_arena
from sim_backend.world import World

CALLS = 3000


def _clock() -> SimClock:
    return SimRobot(World(load_arena("default"), seed=0)).clock


class _Turns:
    """Counts the event loop's iterations: a callback (not a task) that re-schedules itself."""

    def __init__(self) -> None:
        self.count = 0
        self._loop = asyncio.get_running_loop()
        self._handle = self._loop.call_soon(self._tick)

    def _tick(self) -> None:
        self.count += 1
        self._handle = self._loop.call_soon(self._tick)

    def stop(self) -> None:
        self._handle.cancel()


async def _calls(clock: SimClock) -> float:
    """CALLS lock-step waits of one simulated millisecond each; their wall seconds."""
    start = time.perf_counter()
    for i in range(CALLS):
        await clock.sleep_until((i + 1) * 0.001)
    return time.perf_counter() - start


async def test_a_lone_clock_yields_about_once_a_millisecond() -> None:
    clock = _clock()
    turns = _Turns()
    wall = await _calls(clock)
    turns.stop()
    assert turns.count >= 1  # the loop did get its turns (signals, cancellation)
    # at most one yield per YIELD_EVERY_S of wall time, plus the first call's
    assert turns.count <= wall / YIELD_EVERY_S + 2, (turns.count, wall)
    assert clock.now() >= CALLS * 0.001 - 1e-9


class _Other:
    """Another task on the loop, counting its turns."""

    def __init__(self) -> None:
        self.turns = 0
        self.task = asyncio.create_task(self._spin())

    async def _spin(self) -> None:
        while True:
            self.turns += 1
            await asyncio.sleep(0)


async def test_with_another_task_every_call_yields() -> None:
    clock = _clock()
    other = _Other()
    await asyncio.sleep(0)
    try:
        await _calls(clock)
    finally:
        other.task.cancel()
    assert other.turns >= CALLS  # the other task ran between every two calls


async def test_a_task_that_comes_later_is_noticed() -> None:
    clock = _clock()
    await _calls(clock)  # alone so far
    other = _Other()
    try:
        deadline = time.perf_counter() + 3 * LOOK_EVERY_S
        t = clock.now()
        while time.perf_counter() < deadline:  # until the clock has looked again
            t += 0.001
            await clock.sleep_until(t)
        before = other.turns
        await _calls(clock)
    finally:
        other.task.cancel()
    assert other.turns - before >= CALLS


async def test_a_cancellation_reaches_a_lone_lock_step_run() -> None:
    # The run is this test's own task, the only one: a timer (not a task) cancels it.
    clock = _clock()
    me = asyncio.current_task()
    assert me is not None and len(asyncio.all_tasks()) == 1
    asyncio.get_running_loop().call_later(0.05, me.cancel)
    t, start = 0.0, time.perf_counter()
    with pytest.raises(asyncio.CancelledError):
        while time.perf_counter() - start < 30:
            t += 0.001
            await clock.sleep_until(t)
    me.uncancel()
    assert time.perf_counter() - start < 30  # cancelled, not run out
