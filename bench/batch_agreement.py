"""How far the batched worlds' task statistics are from the single simulator's, contacts included.

The batched physics equals the single World's only without contact (`sim_backend.batch.physics`).
This runs the same random actions from the same seeded starts on `ArenaVectorEnv` (N worlds)
and on Gymnasium's `SyncVectorEnv` over N single `ArenaEnv`s, `--steps` steps each (one episode),
and prints per implementation: mean reward per step, sensed contacts per 1,000 steps (a reading
≥ the contact threshold, the env's `info["collided"]`), steps until the first observation that
differs, and the fraction of steps whose observations are identical. The last line is JSON.

    nice -n 10 .venv/bin/python bench/batch_agreement.py [--worlds 16] [--steps 500] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import os

import _bench
import gymnasium as gym
import numpy as np

from controller.experiments.rl_gym import ArenaEnv
from controller.experiments.rl_vector import ArenaVectorEnv
from controller.rl.stats import mean_ci95


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=16)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--arena", default="e2")
    args = parser.parse_args()
    n, steps = args.worlds, args.steps
    print(_bench.machine())
    load = os.getloadavg()
    print(f"load average: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    batched = ArenaVectorEnv(n, arena=args.arena, max_steps=steps)
    single = gym.vector.SyncVectorEnv([lambda: ArenaEnv(arena=args.arena, max_steps=steps)] * n)
    ob, _ = batched.reset(seed=args.seed)
    os_, _ = single.reset(seed=args.seed)
    rng = np.random.default_rng(args.seed)
    rewards = np.zeros((2, steps, n))
    collided = np.zeros((2, steps, n), dtype=bool)
    same = np.zeros((steps, n), dtype=bool)
    for k in range(steps):
        actions = rng.integers(0, 3, n)
        ob, rb, _, _, ib = batched.step(actions)
        os_, rs, _, _, is_ = single.step(actions)
        rewards[:, k] = rb, rs
        collided[:, k] = ib["collided"], is_["collided"]
        same[k] = (ob == os_).all(axis=1)
    first = [int(np.argmin(same[:, i])) if not same[:, i].all() else steps for i in range(n)]
    rows = {}
    for j, name in enumerate(("batched", "single")):
        per_world_reward = rewards[j].mean(0)
        per_world_contacts = 1000.0 * collided[j].mean(0)
        rows[name] = {"reward_per_step": mean_ci95(per_world_reward.tolist()),
                      "sensed_contacts_per_1000": mean_ci95(per_world_contacts.tolist())}
    diff = {"reward_per_step": mean_ci95((rewards[0] - rewards[1]).mean(0).tolist()),
            "sensed_contacts_per_1000": mean_ci95(
                (1000.0 * (collided[0].mean(0) - collided[1].mean(0))).tolist())}
    rows["batched - single (paired)"] = diff
    print(f"{n} worlds × {steps} steps, arena {args.arena}, seed {args.seed} "
          "(mean over worlds, 95 % t-interval)")
    for name, row in rows.items():
        r, c = row["reward_per_step"], row["sensed_contacts_per_1000"]
        (rlo, rhi), (clo, chi) = r["ci95"], c["ci95"]  # type: ignore[misc]
        print(f"  {name:26s} reward/step {r['mean']:.4f} [{rlo:.4f}, {rhi:.4f}]   "
              f"sensed contacts /1000 {c['mean']:.1f} [{clo:.1f}, {chi:.1f}]")
    print(f"  identical observations: {same.mean():.1%} of steps; first difference at step "
          f"(per world) {sorted(first)}")
    print(json.dumps({"machine": _bench.machine(), "load": load, "worlds": n, "steps": steps,
                      "seed": args.seed, "arena": args.arena, "rows": rows,
                      "identical_fraction": float(same.mean()), "first_difference": first}))
    single.close()


if __name__ == "__main__":
    main()
