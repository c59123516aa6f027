"""Stable-Baselines3 on the batched worlds: `SB3VectorEnv`, SB3's `VecEnv` over an
`ArenaVectorEnv` (the `sb3` extra).

SB3 does not take a Gymnasium `VectorEnv`; its own `VecEnv` resets a finished sub-environment
in the same step and hands the last observation over as `info["terminal_observation"]`,
which is Gymnasium's `SAME_STEP` autoreset with `info["final_obs"]`. So the vector env must be
made with `autoreset_mode=SAME_STEP`. SB3's `seed(s)` gives sub-environment i the seed s + i,
as the vector env's `reset(seed=s)` does.

    envs = ArenaVectorEnv(16, arena="e2", autoreset_mode=AutoresetMode.SAME_STEP)
    PPO("MlpPolicy", SB3VectorEnv(envs)).learn(10_000)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from controller.experiments.rl_vector import ArenaVectorEnv


class SB3VectorEnv(VecEnv):
    def __init__(self, envs: ArenaVectorEnv) -> None:
        if envs.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError("SB3's VecEnv resets in the same step: make the vector env with "
                             "autoreset_mode=AutoresetMode.SAME_STEP")
        self.envs = envs
        self.render_mode = None
        self._actions = np.zeros(envs.num_envs, dtype=np.int64)
        super().__init__(envs.num_envs, envs.single_observation_space,
                         envs.single_action_space)

    def reset(self) -> VecEnvObs:
        seed = self._seeds[0]  # SB3's seed() gave sub-environment i seed + i: so does ours
        obs, _ = self.envs.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.int64).reshape(self.num_envs)

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, truncated, info = self.envs.step(self._actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [
            {"TimeLimit.truncated": bool(t and not d)}
            for t, d in zip(truncated.tolist(), terminated.tolist(), strict=True)]
        for i in np.flatnonzero(dones).tolist():
            infos[i]["terminal_observation"] = info["final_obs"][i]
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.envs.close()

    def _count(self, indices: VecEnvIndices) -> int:
        return len(list(self._get_indices(indices)))

    # The sub-environments are one object here: attributes are the vector env's.
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self, attr_name) if attr_name == "render_mode" else getattr(
            self.envs, attr_name)
        return [value] * self._count(indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.envs, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        result = getattr(self.envs, method_name)(*method_args, **method_kwargs)
        return [result] * self._count(indices)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]],
                       indices: VecEnvIndices = None) -> list[bool]:
        return [False] * self._count(indices)
