"""Gymnasium ids of the RL task, registered when `controller.rl` is imported.

`gymnasium.make("controller.rl:khepera/E2-v0")` imports this package, which registers
`khepera/E1-v0` and `khepera/E2-v0` (the chapter's arenas), `khepera/Default-v0` and
`khepera/EFSM-v0` (the other shipped arenas, on the Khepera II preset; cs is scaled for the
20-unit objects of E1/E2, so there the colour sectors read taller objects as nearer). The entry
point, `controller.experiments.rl_gym.ArenaEnv`, is loaded only by `make`: importing
`controller.rl` stays cheap and loads neither the simulator nor OpenCV.
"""

from __future__ import annotations

import gymnasium as gym

from protocol.errors import KheperaError

ENTRY_POINT = "controller.experiments.rl_gym:ArenaEnv"
#: N batched simulated worlds (`gymnasium.make_vec(id, num_envs=N)`)
VECTOR_ENTRY_POINT = "controller.experiments.rl_vector:ArenaVectorEnv"
#: id → the shipped arena it runs in
ARENAS = {"khepera/E1-v0": "e1", "khepera/E2-v0": "e2", "khepera/Default-v0": "default",
          "khepera/EFSM-v0": "efsm"}


class EnvOptionError(KheperaError, ValueError):
    """A keyword option of a registered environment that is unknown or has a bad value."""


def register_envs() -> None:
    """Register every id of `ARENAS` not registered yet (importing twice is harmless)."""
    for env_id, arena in ARENAS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT,
                         kwargs={"arena": arena})
