"""The chapter's learner against Stable-Baselines3 DQN and PPO on the same task (issue 18).

    nice -n 10 .venv/bin/python bench/rl_baselines.py --out runs.jsonl [--steps 5500 55000]
        [--arenas e1 e2] [--seeds 0 1 2] [--methods chapter chapter-mode dqn ppo] [--shard 0/2]
    .venv/bin/python bench/rl_baselines.py --table runs.jsonl

Each run trains one method in one arena on one training seed, then evaluates its greedy policy
by `khepera rl evaluate`'s metrics from the same start poses (evaluation seeds 0..9, 500
steps each); random actions and Braitenberg are evaluated once per arena for reference. One
JSON line per run is appended to `--out` as it finishes (a run already in the file is skipped,
so an interrupted bench resumes; `--shard i/n` runs every n-th job, for n processes). `--table`
prints the Markdown table: per method, arena and budget the mean over training seeds of each
seed's mean over the 10 start poses, with a 95 % t-interval over the training seeds, and the
mean wall time. Without --out and --table (as `make bench` calls it) a small smoke run.
Method `chapter-mode` (not run unless named) is the chapter's learner in `RLConfig.chapter()`:
cs from the simulator's colour range rays, so its "near red" is the rays' Σcs ≥ 1.5.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import _bench
import numpy as np

from controller.experiments.rl import sim_session
from controller.experiments.rl_baselines import evaluate_controller
from controller.rl.config import RLConfig
from sim_backend.arena import load_arena

METRICS = ("collisions_per_1000", "collisions_per_1000_world", "near_red_fraction",
           "distinct_objects", "forward_per_step")
LABELS = {"collisions_per_1000": "contacts /1000 (robot)", "collisions_per_1000_world":
          "contacts /1000 (world)", "near_red_fraction": "near red", "distinct_objects":
          "red objects visited", "forward_per_step": "forward /step"}


def _chapter(arena: str, steps: int, seed: int, config: RLConfig | None = None
             ) -> tuple[Any, float]:
    from controller.rl.train import train

    robot, camera, _ = sim_session(load_arena(arena), seed, random_start=False)

    async def run() -> Any:
        async with robot, camera:
            return await train(robot, camera, steps, np.random.default_rng(seed),
                               config or RLConfig())

    t0 = time.perf_counter()
    result = asyncio.run(run())
    policy = result.policy

    def make(robot: Any, s: int) -> Any:
        from controller.rl.evaluate import LearnedController, commands_for
        return LearnedController(policy, commands_for(robot, policy.config))

    return make, time.perf_counter() - t0


def _sb3(algo: str, arena: str, steps: int, seed: int) -> tuple[Any, float]:
    from controller.experiments.rl_gym import ArenaEnv
    from controller.rl.baselines import BaselineController, train_baseline
    from controller.rl.evaluate import commands_for

    env = ArenaEnv(arena=arena, max_steps=500)
    try:
        result = train_baseline(algo, env, steps, seed)  # type: ignore[arg-type]
    finally:
        env.close()

    def make(robot: Any, s: int) -> Any:
        return BaselineController(result.model, algo, commands_for(robot, RLConfig()))

    return make, result.seconds


def _reference(name: str) -> Any:
    from controller.behaviours import Braitenberg
    from controller.rl.evaluate import BehaviourController, RandomController, commands_for

    def make(robot: Any, s: int) -> Any:
        if name == "random":
            return RandomController(commands_for(robot, RLConfig()), np.random.default_rng(s))
        return BehaviourController(Braitenberg(robot.model))

    return make


def jobs(args: argparse.Namespace) -> list[tuple[str, str, int, int]]:
    out = [(ref, arena, 0, 0) for arena in args.arenas for ref in ("random", "braitenberg")]
    # The small budgets first, and within one budget a seed of every method and arena before
    # the next seed: what an interrupted bench leaves is still a comparison.
    for steps in args.steps:
        out += [(m, arena, steps, seed) for seed in args.seeds for arena in args.arenas
                for m in args.methods]
    return out


def run_one(method: str, arena: str, steps: int, seed: int, args: argparse.Namespace,
            ) -> dict[str, Any]:
    if method in ("random", "braitenberg"):
        make, train_s = _reference(method), 0.0
    elif method == "chapter":
        make, train_s = _chapter(arena, steps, seed)
    elif method == "chapter-mode":  # the same learner in `RLConfig.chapter()`, cs from the rays
        make, train_s = _chapter(arena, steps, seed, RLConfig.chapter())
    else:
        make, train_s = _sb3(method, arena, steps, seed)
    config = RLConfig.chapter() if method == "chapter-mode" else RLConfig()
    report = evaluate_controller(make, arena, list(range(args.eval_seeds)), args.eval_steps,
                                 config)
    means = {k: report["summary"][k]["mean"] for k in METRICS}
    return {"method": method, "arena": arena, "steps": steps, "seed": seed,
            "train_seconds": round(train_s, 2), "eval_seconds": round(report["seconds"], 2),
            "eval_seeds": args.eval_seeds, "eval_steps": args.eval_steps, "metrics": means,
            "machine": _bench.machine(), "command": " ".join(sys.argv)}


def _key(r: dict[str, Any]) -> tuple[str, str, int, int]:
    return r["method"], r["arena"], r["steps"], r["seed"]


def table(path: Path) -> str:
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    groups: dict[tuple[str, str, int], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(r["arena"], r["method"], r["steps"])].append(r)
    order = {"random": 0, "braitenberg": 1, "chapter": 2, "chapter-mode": 3, "dqn": 4, "ppo": 5}
    head = ["arena", "method", "train steps", "seeds", *[LABELS[k] for k in METRICS],
            "train s", "eval s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (arena, method, steps), rs in sorted(groups.items(), key=lambda g: (
            g[0][0], g[0][2], order.get(g[0][1], 9))):
        cells = [_bench.mean_ci_cell([r["metrics"][k] for r in rs if r["metrics"][k] is not None])
                 for k in METRICS]
        seeds = ",".join(str(r["seed"]) for r in sorted(rs, key=lambda r: r["seed"]))
        lines.append("| " + " | ".join([
            arena, method, f"{steps:,}" if steps else "–", seeds if steps else "–", *cells,
            f"{np.mean([r['train_seconds'] for r in rs]):.0f}",
            f"{np.mean([r['eval_seconds'] for r in rs]):.0f}"]) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path)
    parser.add_argument("--table", type=Path)
    parser.add_argument("--steps", type=int, nargs="+", default=[5500, 55000])
    parser.add_argument("--arenas", nargs="+", default=["e1", "e2"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--methods", nargs="+", default=["chapter", "dqn", "ppo"])
    parser.add_argument("--eval-seeds", type=int, default=10)
    parser.add_argument("--eval-steps", type=int, default=500)
    parser.add_argument("--shard", default="0/1", help="i/n: run jobs i, i+n, i+2n, ...")
    args = parser.parse_args()
    if args.table is not None:
        print(table(args.table))
        return
    if args.out is None:  # `make bench`: a smoke run that prints numbers in a minute or two
        args.steps, args.arenas, args.seeds, args.eval_seeds = [1000], ["e2"], [0], 2
        args.out = Path("/tmp") / f"rl_baselines_smoke_{time.time_ns()}.jsonl"
    i, n = (int(v) for v in args.shard.split("/"))
    done = set()
    if args.out.exists():
        done = {_key(json.loads(line)) for line in args.out.read_text().splitlines() if line}
    print(f"machine: {_bench.machine()}", flush=True)
    for job in jobs(args)[i::n]:
        if job in done:
            continue
        record = run_one(*job, args)
        with args.out.open("a") as f:
            f.write(json.dumps(record) + "\n")
        print(json.dumps(record), flush=True)
    print(table(args.out))


if __name__ == "__main__":
    main()
