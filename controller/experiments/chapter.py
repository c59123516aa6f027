"""The chapter's EFSM regime, one switch (`--regime chapter`) beside the project's defaults.

Exploration as the chapter's: random decisions at a fixed budget of branching points (101),
no on-line training, and the agent's re-observation refractory off, so that a re-observation
of the object just seen is recorded and the chapter's automatic preprocessing removes it
(101 → 87 in the chapter). Training as the chapter's: `models.train.chapter_config`.

controller.efsm loads torch and the simulator is only needed in simulation: both are imported
inside the functions that use them.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from controller.experiments.efsm import exploration_rig
from controller.experiments.errors import InputError
from protocol.files import check_output_path

if TYPE_CHECKING:
    from controller.efsm.data.dataset import EfsmDataset
    from controller.efsm.explore.agent import BranchingAgent

REGIMES = ("default", "chapter")
#: "The whole path included 101 branching points."
CHAPTER_BRANCHING_POINTS = 101


def check_regime(regime: str) -> str:
    if regime not in REGIMES:
        raise InputError(f"--regime {regime!r}: expected one of {', '.join(REGIMES)}")
    return regime


def chapter_agent(agent: BranchingAgent) -> BranchingAgent:
    """The agent with the refractory off (every other setting kept)."""
    agent.config = replace(agent.config, refractory_mm=0.0)
    return agent


async def chapter_explore_run(out: Path | None, seed: int, arena: str | None = None,
                              port: str | None = None, camera: str | None = None,
                              speed: float = 1.0,
                              branching_points: int = CHAPTER_BRANCHING_POINTS,
                              progress: bool = False) -> EfsmDataset:
    """Random decisions (seeded) at `branching_points` BPs, refractory off, in the simulated
    `arena` (true state names recorded) or on the robot at `port` with its `camera`; the
    dataset is rewritten to `out` after every BP."""
    if out is not None:
        check_output_path(out)
    import numpy as np

    from controller.efsm.explore.run import dataset_meta, explore, random_decider

    agent, labeller, source = exploration_rig(arena, port, camera, speed, seed)
    chapter_agent(agent)
    meta = dataset_meta(agent, source, seed, regime="chapter", refractory_mm=0.0)
    async with agent:
        return await explore(agent, branching_points,
                             random_decider(np.random.default_rng(seed)), meta, out=out,
                             labeller=labeller, progress=progress)
