"""The efsm arena's world decides each outcome by the state: one decision from one place leads
to one place.

Before find-wall passed the objects its leg aimed at and handed over to the wall follower on
anything ahead, seed 1's first 100 random BPs took (R2sw, 0) to O1w three times and to O2s
once, and (R1ne, 0) to O1w and to O3ne: where the leg met a wall, or an object taken for one,
decided the next BP, and the state's name does not carry that. A map that knows the state
could then not be right about both.
"""

from __future__ import annotations

from collections import Counter, defaultdict

import numpy as np
import pytest

from controller.efsm.explore.run import dataset_meta, explore, random_decider
from controller.experiments.efsm import sim_truth

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("seed", [1, 2])
async def test_every_state_and_decision_has_one_outcome(seed: int) -> None:
    truth = sim_truth("efsm", seed)
    async with truth.agent:
        data = await explore(truth.agent, 100, random_decider(np.random.default_rng(seed)),
                             dataset_meta(truth.agent, "sim:efsm", seed),
                             labeller=truth.label)
    outcomes: dict[tuple[str, int], Counter[str]] = defaultdict(Counter)
    for here, there in zip(data.points, data.points[1:], strict=False):
        assert here.state is not None and there.state is not None
        outcomes[(here.state, here.a)][there.state] += 1
    assert len(outcomes) >= 15  # both decisions at most of the arena's states were tried
    several = {pair: dict(c) for pair, c in outcomes.items() if len(c) > 1}
    assert several == {}
