"""The chapter's costs: a collision 1, a turn 0.1, seeing red −Σ cs_i (1 − |i − ⟨i⟩| / 4)."""

from __future__ import annotations

import numpy as np

from controller.rl.actions import Action
from controller.rl.sensing import N_SECTORS, FloatArray, Observation

_INDEX = np.arange(1, N_SECTORS + 1, dtype=np.float64)
#: frontal sectors weigh 0.875, the outermost 0.125 (⟨i⟩ = 4.5)
RED_WEIGHTS: FloatArray = 1.0 - np.abs(_INDEX - _INDEX.mean()) / 4.0


def red_cost(cs: FloatArray) -> float:
    return -float(np.asarray(cs, dtype=np.float64) @ RED_WEIGHTS)


def collided(obs: Observation, threshold: float) -> bool:
    """A collision as the robot itself can tell: some proximity reading at the threshold."""
    return bool(obs.proximity.max() >= threshold)


def is_turn(action: int) -> bool:
    return action != Action.FORWARD
