"""`khepera demo --via-serial`'s exploration: `khepera sim --speed 8` + SerialRobot on a
`ScaledClock` sees what the in-process simulator sees, faster than real time."""

from __future__ import annotations

import time

import numpy as np
import pytest

from controller.cli.demo import ARENA, _serial, _serial_agent, _StepCount
from controller.cli.efsm import sim_truth
from controller.efsm.agent import BranchingAgent
from controller.efsm.explore import dataset_meta, explore, random_decider
from controller.efsm.symbols import SymbolScheme

BPS = 3
# The demo runs at 8x; on a 2-core machine whose cores are both busy with other work that misses
# ~7 % of deadlines (6.25 ms of wall time per control step), while 4x keeps every deadline.
# The test checks the mechanism (ScaledClock matched to --speed), so it takes the margin.
SERIAL_SPEED = 4.0


async def _explore(agent: BranchingAgent, seed: int) -> tuple[list[str], list[float], int]:
    count = _StepCount()
    agent.observers = [count]
    async with agent:
        data = await explore(agent, BPS, random_decider(np.random.default_rng(seed)),
                             dataset_meta(agent, "test", seed))
    scheme = SymbolScheme.from_meta(data.meta)
    # The full-size demo misses 0.3 % of its deadlines; the first steps (camera warm-up) more.
    assert count.missed <= 0.05 * count.steps, count.as_dict()
    return [scheme.symbol(p.s) for p in data.points], [p.d for p in data.points], count.steps


@pytest.mark.slow
@pytest.mark.timeout(120)
async def test_serial_exploration_matches_the_in_process_one() -> None:
    seed = 0
    symbols, d, steps = await _explore(sim_truth(ARENA, seed).agent, seed)
    wall0 = time.monotonic()
    with _serial(seed, SERIAL_SPEED) as link:
        assert link is not None
        got_symbols, got_d, got_steps = await _explore(_serial_agent(*link, SERIAL_SPEED), seed)
    wall = time.monotonic() - wall0
    assert got_symbols == symbols
    assert np.max(np.abs(np.subtract(got_d, d))) <= 0.02  # 70 mm of a 3.5 m d_max
    assert abs(got_steps - steps) <= 0.05 * steps
    # Robot time passes SERIAL_SPEED times faster than wall time (plus the emulator's start-up).
    assert wall < 0.05 * steps / SERIAL_SPEED * 1.5 + 15
