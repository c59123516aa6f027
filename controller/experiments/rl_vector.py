"""The RL task on N batched worlds behind Gymnasium's vector API: `ArenaVectorEnv`.

    envs = gymnasium.make_vec("controller.rl:khepera/E2-v0", num_envs=64,
                              vectorization_mode="vector_entry_point", max_steps=500)
    obs, info = envs.reset(seed=0)          # sub-world i seeded with 0 + i
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())

Each sub-world is the single `ArenaEnv`'s task: the same observation (8 normalised
proximities, 8 colour sectors cs, float32), actions (left, forward, right), reward (minus the
chapter's cost) and truncation after `max_steps`, computed by `controller.rl.batch` (the
single env's functions, vectorised). The worlds are `sim_backend.batch.BatchWorld`: sensors
as the single simulator's, physics of its own (equal without contact). A sub-world reset with
seed s draws its session seed and start pose exactly as `ArenaEnv.reset(seed=s)` does.

Autoreset: Gymnasium's default `NEXT_STEP` (the step after a truncation resets that world and
returns its first observation, reward 0), or `SAME_STEP` (`autoreset_mode=`: the final
observation goes to `info["final_obs"]`, what Stable-Baselines3's VecEnv expects).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from controller.experiments.rigs import free_pose
from controller.experiments.rl_gym import _config, _max_steps
from controller.features import MAX_READING
from controller.rl.actions import N_ACTIONS, wheel_commands
from controller.rl.batch import colour_sectors_batch, observations, step_costs
from controller.rl.env import CS_HIGH
from controller.rl.registration import EnvOptionError
from controller.rl.sensing import ColourSectors
from protocol.robot_model import RobotModel, load_robot_model

OPTIONS = ("arena", "max_steps", "config", "random_start", "autoreset_mode", "robot_model")
Obs = npt.NDArray[np.float32]
IntArray = npt.NDArray[np.intp]


class ArenaVectorEnv(VectorEnv[Obs, npt.NDArray[np.int64], npt.NDArray[Any]]):
    def __init__(self, num_envs: int = 1, **options: Any) -> None:
        from sim_backend.arena import load_arena
        from sim_backend.batch import BatchWorld
        from sim_backend.world import TICK_S

        unknown = sorted(set(options) - set(OPTIONS))
        if unknown:
            raise EnvOptionError(f"unknown option {unknown[0]!r}; the vector env's options "
                                 f"are {', '.join(OPTIONS)}")
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise EnvOptionError(f"option num_envs: expected a whole number ≥ 1, got "
                                 f"{num_envs!r}")
        if options.get("arena") is None:
            raise EnvOptionError("option arena: the batched simulator needs an arena")
        mode = options.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        try:
            mode = AutoresetMode(mode)
        except ValueError:
            raise EnvOptionError(f"option autoreset_mode: expected NextStep or SameStep, got "
                                 f"{mode!r}") from None
        if mode == AutoresetMode.DISABLED:
            raise EnvOptionError("option autoreset_mode: Disabled is not supported")
        random_start = options.get("random_start", True)
        if not isinstance(random_start, bool):
            raise EnvOptionError(f"option random_start: expected True or False, got "
                                 f"{random_start!r}")
        model = options.get("robot_model")
        self.arena = arena = load_arena(str(options["arena"]))
        if model is not None and not isinstance(model, RobotModel):
            model = load_robot_model(str(model))
        self.config = _config(options.get("config", {}))
        self.max_steps = _max_steps(options.get("max_steps", 500))
        self.random_start = random_start
        self.autoreset_mode = mode
        self.metadata = {"autoreset_mode": mode, "render_modes": []}
        self.num_envs = num_envs
        self._camera = self.config.cs_source == "camera"
        self.world = BatchWorld(arena, num_envs, model, camera=self._camera)
        m = self.world.model
        ticks = m.control_period_s / TICK_S
        if abs(ticks - round(ticks)) > 1e-9:
            raise EnvOptionError(f"robot {m.name!r}: control period {m.control_period_s} s is "
                                 f"not a whole number of {TICK_S} s ticks")
        self._ticks = round(ticks)
        self._commands = np.array(wheel_commands(m, self.config.forward_mm,
                                                 self.config.turn_rad), dtype=np.float64)
        self._sectors = ColourSectors(m.camera.width, m.camera.fov_deg,
                                      self.config.colour_arc_deg) if self._camera else None
        high = np.concatenate([np.ones(8), np.full(8, CS_HIGH)]).astype(np.float32)
        self.single_observation_space = gym.spaces.Box(np.zeros(16, np.float32), high,
                                                       dtype=np.float32)
        self.single_action_space = gym.spaces.Discrete(N_ACTIONS)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._t = np.zeros(num_envs, dtype=np.int64)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._started = False
        self._obs = np.zeros((num_envs, 16), dtype=np.float32)  # the last observations

    # --- sub-worlds ---------------------------------------------------------------------
    def _reset_world(self, i: int, seed: int | None) -> int:
        """Start world i as `ArenaEnv.reset(seed=seed)` starts its session; the session seed."""
        rng = self._rngs[i]
        if seed is not None or rng is None:
            rng = self._rngs[i] = gym.utils.seeding.np_random(seed)[0]
        session_seed = int(rng.integers(2**31))
        self.world.reseed(i, session_seed)
        start = self.arena.start
        pose = (free_pose(self.arena, self.world.model.body_radius_mm,
                          np.random.default_rng(session_seed)) if self.random_start
                else (start.x, start.y, start.theta))
        self.world.set_pose(i, *pose)
        self.world.target[i] = 0.0
        self.world.collisions[i] = 0  # a session's count, as a fresh World's
        self._t[i] = 0
        return session_seed

    def _sense(self, index: IntArray | None = None
               ) -> tuple[Obs, npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """Observations, normalised proximity and cs of every world (or of worlds `index`)."""
        w, cfg = self.world, self.config
        readings = w.proximity(index)
        if self._sectors is not None:
            cs = colour_sectors_batch(w.camera(index), self._sectors, cfg.red_min,
                                      cfg.red_ratio, cfg.cs_per_pixel)
        else:
            cs = w.colour_range(index)
        obs = observations(readings, cs, CS_HIGH)
        return obs, readings / MAX_READING, cs  # as features.normalise_proximity

    # --- Gymnasium ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None,
              ) -> tuple[Obs, dict[str, Any]]:
        super().reset(seed=seed)
        mask = np.ones(self.num_envs, dtype=bool)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], dtype=bool).reshape(self.num_envs)
            if not self._started and not mask.all():
                raise EnvOptionError("option reset_mask: the first reset must reset every "
                                     "sub-world")
        seeds = np.zeros(self.num_envs, dtype=np.int64)
        for i in np.flatnonzero(mask).tolist():
            seeds[i] = self._reset_world(i, None if seed is None else seed + i)
        self._autoreset[mask] = False
        if mask.all():
            obs = self._sense()[0]
        else:  # the others keep their last observation and draw no sensor noise
            obs = self._obs.copy()
            obs[mask] = self._sense(np.flatnonzero(mask))[0]
        self._started = True
        self._obs = obs.copy()
        return obs, {"session_seed": seeds, "_session_seed": mask}

    def step(self, actions: npt.ArrayLike
             ) -> tuple[Obs, npt.NDArray[np.float64], npt.NDArray[np.bool_],
                        npt.NDArray[np.bool_], dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions).reshape(-1)
        if a.shape[0] != self.num_envs or not np.all((a >= 0) & (a < N_ACTIONS)) or \
                a.dtype.kind not in "iu":
            raise ValueError(f"actions must be {self.num_envs} whole numbers in 0..2, got "
                             f"{np.asarray(actions)!r}")
        a = a.astype(np.int64)
        resetting = self._autoreset.copy()
        self.world.set_wheel_speeds(self._commands[a])
        for i in np.flatnonzero(resetting).tolist():
            self._reset_world(i, None)
        self.world.step_ticks(self._ticks, active=~resetting)
        obs, norm, cs = self._sense()
        reward = -step_costs(a, norm, cs, self.config)
        reward[resetting] = 0.0
        self._t[~resetting] += 1
        truncated = self._t >= self.max_steps
        terminated = np.zeros(self.num_envs, dtype=bool)
        collided = norm.max(axis=1) >= self.config.contact_threshold  # costs.touching
        info: dict[str, Any] = {"collided": collided, "_collided": np.ones_like(collided)}
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._autoreset = truncated.copy()
        elif truncated.any():
            done = np.flatnonzero(truncated)
            final = np.full(self.num_envs, None, dtype=object)
            for i in done.tolist():
                final[i] = obs[i].copy()
                self._reset_world(i, None)
            info["final_obs"], info["_final_obs"] = final, truncated.copy()
            obs[done] = self._sense(done)[0]
        self._obs = obs.copy()
        return obs, reward, terminated, truncated, info
