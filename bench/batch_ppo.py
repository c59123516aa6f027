"""SB3 PPO on the batched worlds against PPO on the single env: environment steps per second.

PPO with the baselines' hyperparameters (`controller.rl.baselines.HYPERPARAMETERS["ppo"]`,
one torch thread) learns `--steps` environment steps in `e2` (cs from the camera): once on the
single `ArenaEnv` (SB3's DummyVecEnv of one), then on `SB3VectorEnv` over `ArenaVectorEnv`
with N worlds (the rollout length per world n_steps / N, so every update sees the same number
of steps). Printed: wall and CPU seconds of `learn`, env steps per wall second, the mean
reward per step of the last rollouts; the last line is one JSON object.

    nice -n 10 .venv/bin/python bench/batch_ppo.py [--steps 4096] [--sizes 16,64] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

import _bench
import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from controller.experiments.rl_gym import ArenaEnv
from controller.experiments.rl_vector import ArenaVectorEnv
from controller.experiments.rl_vector_sb3 import SB3VectorEnv
from controller.rl.baselines import HYPERPARAMETERS


def learn(env: Any, steps: int, n_envs: int, seed: int) -> dict[str, Any]:
    params = dict(HYPERPARAMETERS["ppo"])
    params["n_steps"] = max(8, params["n_steps"] // n_envs)
    model = PPO("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **params)
    wall, cpu = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    rewards = [float(np.mean(model.rollout_buffer.rewards))]
    return {"n_envs": n_envs, "steps": int(model.num_timesteps), "wall_s": round(wall, 2),
            "cpu_s": round(cpu, 2), "steps_per_s": round(model.num_timesteps / wall),
            "last_rollout_reward_per_step": round(rewards[0], 4)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4096)
    parser.add_argument("--sizes", default="16,64")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(_bench.machine())
    load = os.getloadavg()
    print(f"load average before: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    rows = [learn(DummyVecEnv([lambda: ArenaEnv(arena="e2")]), args.steps, 1, args.seed)]
    rows[0]["env"] = "single ArenaEnv"
    print(rows[-1], flush=True)
    for n in (int(s) for s in args.sizes.split(",")):
        envs = ArenaVectorEnv(n, arena="e2", autoreset_mode=AutoresetMode.SAME_STEP)
        rows.append({"env": f"batched, N={n}", **learn(SB3VectorEnv(envs), args.steps, n,
                                                         args.seed)})
        print(rows[-1], flush=True)
    after = os.getloadavg()
    print(f"load average after: {after[0]:.2f} {after[1]:.2f} {after[2]:.2f}")
    print(json.dumps({"machine": _bench.machine(), "load_before": load, "load_after": after,
                      "seed": args.seed, "rows": rows}))


if __name__ == "__main__":
    main()
