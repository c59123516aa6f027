"""A fixed-seed exploration through the whole controller gives the same run, bit for bit.

The digest covers every control step (readings, odometry, camera features, the frame, the
command, the behaviour's phase), the branching points and the firmware's final state. It was
recorded from the code before the per-step speed-ups of issue 17 (commit 14e6455;
`python tests/controller/test_ctl_exploration_digest.py SEED BPS` prints it), so any change
to what a seed gives — not only to its speed — fails here. Seed 0's was recorded again when
find-wall changed on purpose (its turn ends at 90°, anything ahead hands over to the wall
follower, a coloured object ahead is passed): its sixth BP comes after a find-wall segment;
seed 3's four BPs have none and kept their digest.
"""

from __future__ import annotations

import asyncio
import hashlib
import sys

import numpy as np
import pytest

from controller.efsm.explore.run import dataset_meta, explore, random_decider
from controller.experiments.efsm import sim_truth
from controller.loop import StepRecord

#: (seed, branching points) → (control steps, SHA-256 of the run), recorded at commit 14e6455
#: (seed 0: after find-wall's change)
EXPECTED = {
    (0, 6): (1915, "6cb74a191af01592422a36fa169855eb4fdef845e3d6c6497637980b8a66cdda"),
    (3, 4): (1387, "571a596b426bf3d9b2dbefaba5f27cf36facb0fd669bd37abaf69f530476ed75"),
}


class _Digest:
    """Hashes every step the control loop reports."""

    def __init__(self) -> None:
        self.hash = hashlib.sha256()
        self.steps = 0

    def on_step(self, record: StepRecord) -> None:
        obs = record.obs
        self.steps += 1
        self.hash.update(repr((obs.step, obs.time, obs.proximity, obs.proximity_norm.tolist(),
                               obs.encoders, obs.pose, obs.distance_mm, obs.camera,
                               record.command, record.behaviour, record.phase,
                               record.missed, record.failed)).encode())
        if obs.frame is not None:
            self.hash.update(np.ascontiguousarray(obs.frame).tobytes())

    def on_end(self, summary: object) -> None:
        self.hash.update(repr(summary).encode())


async def _run(seed: int, bps: int) -> tuple[int, str]:
    truth = sim_truth("efsm", seed)
    agent, digest = truth.agent, _Digest()
    agent.observers.append(digest)
    async with agent:
        data = await explore(agent, bps, random_decider(np.random.default_rng(seed)),
                             dataset_meta(agent, "sim:efsm", seed))
    firmware = truth.sim.firmware  # type: ignore[attr-defined]  # a SimRobot
    digest.hash.update(repr((data.points, truth.pose(), firmware.state)).encode())
    return digest.steps, digest.hash.hexdigest()


def run_digest(seed: int, bps: int) -> tuple[int, str]:
    """(control steps, SHA-256) of `bps` branching points of random exploration."""
    return asyncio.run(_run(seed, bps))


@pytest.mark.parametrize(("seed", "bps"), sorted(EXPECTED))
def test_exploration_is_the_recorded_run(seed: int, bps: int) -> None:
    assert run_digest(seed, bps) == EXPECTED[seed, bps]


if __name__ == "__main__":
    print(run_digest(*(int(a) for a in sys.argv[1:])))
