"""`khepera demo --via-serial`'s exploration: `khepera sim --speed S` + SerialRobot on a
`ScaledClock(S)` sees what the in-process simulator sees, faster than real time."""

from __future__ import annotations

import time

import numpy as np
import pytest

from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.explore.agent import BranchingAgent
from controller.efsm.explore.run import dataset_meta, explore, random_decider
from controller.experiments.demo import (
    ARENA,
    SERIAL_SPEED,
    StepCount,
    serial_agent,
    serial_emulator,
)
from controller.experiments.efsm import sim_truth
from tests.conftest import on_time

BPS = 3
SEED = 0
# The run goes at the demo's SERIAL_SPEED (4x); at 8x a 2-core machine whose cores are both
# busy with other work missed ~7 % of deadlines (6.25 ms of wall time per control step).
# A run that kept time: the full-size demo misses 0.3 % of its deadlines (camera warm-up).
ON_TIME = 0.01


async def _explore(agent: BranchingAgent) -> tuple[list[str], list[float], StepCount, float]:
    count = StepCount()
    agent.observers = [count]
    wall0 = time.monotonic()
    async with agent:
        data = await explore(agent, BPS, random_decider(np.random.default_rng(SEED)),
                             dataset_meta(agent, "test", SEED))
    scheme = SymbolScheme.from_meta(data.meta)
    return ([scheme.symbol(p.s) for p in data.points], [p.d for p in data.points], count,
            time.monotonic() - wall0)


async def _serial_explore() -> tuple[list[str], list[float], StepCount, float]:
    with serial_emulator(SEED, SERIAL_SPEED) as emu:
        return await _explore(serial_agent(emu, SERIAL_SPEED))


@pytest.mark.slow
@pytest.mark.timeout(180)
async def test_serial_exploration_matches_the_in_process_one() -> None:
    symbols, d, count, _ = await _explore(sim_truth(ARENA, SEED).agent)
    assert count.missed == 0  # lock-step
    got_symbols, got_d, got, wall = await on_time(_serial_explore)
    assert got.missed <= ON_TIME * got.steps, got.as_dict()
    # lock-step: the command acts at the instant of its sensing; through the link it cannot
    assert count.as_dict()["latency_ms"]["p90"] == 0.0
    assert got.as_dict()["latency_ms"]["p50"] > 0.0
    assert got_symbols == symbols
    assert np.max(np.abs(np.subtract(got_d, d))) <= 0.02  # 70 mm of a 3.5 m d_max
    assert abs(got.steps - count.steps) <= 0.05 * count.steps
    # Robot time passes SERIAL_SPEED times faster than wall time (the emulator starts before
    # `wall` is measured).
    assert wall < 0.05 * got.steps / SERIAL_SPEED * 1.5 + 5
