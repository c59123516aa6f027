"""The chapter's RL method, each of the project's changes added to it one at a time (issue 14).

    nice -n 10 .venv/bin/python bench/rl_ablation.py --out bench/figures/rl_chapter/ablation.jsonl
        [--arenas e1 e2] [--seeds 0 1 2] [--variants chapter +mirrored_a ... default]
    .venv/bin/python bench/rl_ablation.py --table bench/figures/rl_chapter/ablation.jsonl
    nice -n 10 .venv/bin/python bench/rl_ablation.py --figures bench/figures/rl_chapter
        [--variants chapter default]

Variants: `chapter` (`RLConfig.chapter()`), `+CHANGE` (chapter mode with one of
`controller.rl.config.CHAPTER_CHANGES` set to the project's value), `default` (all of them:
`RLConfig()`) and `-CHANGE` (the default with that one change taken back to the chapter's).
Each run trains one variant by `khepera rl train`'s exploration (5,500 random steps from the
arena's start pose, the training seed seeding world and actions), then runs its greedy policy
by `khepera rl evaluate`'s metrics from the same start poses (evaluation seeds 0..9, 500 steps
each; cs as the variant perceives it, so "near red" is the camera's estimate of Σcs ≥ 1.5 for
camera variants and the rays' value for the others). One JSON line per run is appended to
`--out` as it finishes (a run already there is skipped: an interrupted bench resumes).
`--table` prints the Markdown table: the mean over training seeds of each seed's mean over the
start poses, with a 95 % t-interval over the training seeds. Without --out and --table a small
smoke run. `--figures DIR` trains each named variant on the first `--seeds` in each arena and
writes, as `khepera rl evaluate --figures` does, the test path from start pose
`--figure-start` (500 steps, step numbers every 50), Q_C, Q_A and the joint Q over its first
200 steps and the Gaussians allocated, into DIR/VARIANT/ARENA_seedS_startP/ (+ and − spelled
plus_, minus_).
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
from controller.rl.config import CHAPTER_CHANGES, RLConfig
from sim_backend.arena import load_arena

METRICS = ("collisions_per_1000", "collisions_per_1000_world", "near_red_fraction",
           "distinct_objects", "forward_per_step")
LABELS = {"collisions_per_1000": "contacts /1000 (robot)", "collisions_per_1000_world":
          "contacts /1000 (world)", "near_red_fraction": "near red", "distinct_objects":
          "red objects visited", "forward_per_step": "forward /step"}
VARIANTS = ("chapter", *(f"+{c}" for c in CHAPTER_CHANGES), "default",
            *(f"-{c}" for c in CHAPTER_CHANGES))


def variant_config(name: str) -> RLConfig:
    if name == "chapter":
        return RLConfig.chapter()
    if name == "default":
        return RLConfig()
    change = name[1:]
    if name[:1] not in "+-" or change not in CHAPTER_CHANGES:
        raise SystemExit(f"unknown variant {name!r}: expected one of {', '.join(VARIANTS)}")
    if name[0] == "+":
        return RLConfig.chapter().with_change(change)
    chapter = RLConfig.chapter()  # the default with this one change taken back
    return RLConfig().model_copy(update={f: getattr(chapter, f)
                                         for f in CHAPTER_CHANGES[change]})


def run_one(variant: str, arena: str, seed: int, args: argparse.Namespace) -> dict[str, Any]:
    from controller.rl.evaluate import LearnedController, commands_for
    from controller.rl.train import train

    config = variant_config(variant)
    robot, camera, _ = sim_session(load_arena(arena), seed, random_start=False)

    async def explore() -> Any:
        async with robot, camera:
            return await train(robot, camera, args.steps, np.random.default_rng(seed), config)

    result = asyncio.run(explore())
    policy = result.policy

    def make(robot: Any, s: int) -> Any:
        return LearnedController(policy, commands_for(robot, config))

    report = evaluate_controller(make, arena, list(range(args.eval_seeds)), args.eval_steps,
                                 config)
    spin = [r["forward_per_step"] for r in report["runs"]]
    return {"variant": variant, "arena": arena, "seed": seed, "steps": args.steps,
            "gaussians_c": policy.net_c.size, "gaussians_a": policy.net_a.size,
            "train_seconds": round(result.seconds, 2), "eval_seconds": round(report["seconds"], 2),
            "eval_seeds": args.eval_seeds, "eval_steps": args.eval_steps,
            "metrics": {k: report["summary"][k]["mean"] for k in METRICS},
            "forward_per_step_runs": spin, "machine": _bench.machine(),
            "command": " ".join(sys.argv)}


async def _train_and_test(variant: str, arena: Any, steps: int, eval_steps: int, seed: int,
                          start: int) -> tuple[Any, Any]:
    from controller.behaviours import Braitenberg
    from controller.rl.evaluate import compare
    from controller.rl.train import train

    robot, camera, _ = sim_session(arena, seed, random_start=False)
    async with robot, camera:
        result = await train(robot, camera, steps, np.random.default_rng(seed),
                             variant_config(variant))
    comparison = await compare(result.policy, lambda s: sim_session(arena, s), [start],
                               eval_steps, lambda r: Braitenberg(r.model))
    return result, comparison


def write_variant_figures(folder: Path, variants: list[str], arenas: list[str],
                          steps: int, eval_steps: int, seed: int, start: int) -> list[str]:
    from controller.rl.figures import write_figures

    written: list[str] = []
    for variant in variants:
        for arena_name in arenas:
            arena = load_arena(arena_name)
            result, comparison = asyncio.run(_train_and_test(variant, arena, steps, eval_steps,
                                                             seed, start))
            name = variant.replace("+", "plus_").replace("-", "minus_")
            written += write_figures(folder / name / f"{arena_name}_seed{seed}_start{start}",
                                     arena,
                                     comparison, {"gaussians_c": result.gaussians_c,
                                                  "gaussians_a": result.gaussians_a})
            print(f"{variant} {arena_name}: {comparison.report['policies']['learned']}",
                  flush=True)
    return written


def table(path: Path) -> str:
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(r["arena"], r["variant"])].append(r)
    order = {v: i for i, v in enumerate(VARIANTS)}
    head = ["arena", "variant", "seeds", *[LABELS[k] for k in METRICS], "Gaussians C / A",
            "train s", "eval s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (arena, variant), rs in sorted(groups.items(),
                                       key=lambda g: (g[0][0], order.get(g[0][1], 99))):
        cells = [_bench.mean_ci_cell([r["metrics"][k] for r in rs if r["metrics"][k] is not None])
                 for k in METRICS]
        seeds = ",".join(str(r["seed"]) for r in sorted(rs, key=lambda r: r["seed"]))
        sizes = (f"{np.mean([r['gaussians_c'] for r in rs]):.0f} / "
                 f"{np.mean([r['gaussians_a'] for r in rs]):.0f}")
        lines.append("| " + " | ".join([
            arena, variant, seeds, *cells, sizes,
            f"{np.mean([r['train_seconds'] for r in rs]):.0f}",
            f"{np.mean([r['eval_seconds'] for r in rs]):.0f}"]) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path)
    parser.add_argument("--table", type=Path)
    parser.add_argument("--figures", type=Path)
    parser.add_argument("--figure-start", type=int, default=0,
                        help="with --figures: the start pose (evaluation seed) drawn")
    parser.add_argument("--steps", type=int, default=5500)
    parser.add_argument("--arenas", nargs="+", default=["e1", "e2"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS))
    parser.add_argument("--eval-seeds", type=int, default=10)
    parser.add_argument("--eval-steps", type=int, default=500)
    args = parser.parse_args()
    if args.table is not None:
        print(table(args.table))
        return
    for v in args.variants:
        variant_config(v)  # an unknown name fails before any work
    if args.figures is not None:
        names = args.variants if args.variants != list(VARIANTS) else ["chapter", "default"]
        for path in write_variant_figures(args.figures, names, args.arenas, args.steps,
                                          args.eval_steps, args.seeds[0], args.figure_start):
            print(path)
        return
    if args.out is None:  # a smoke run that prints numbers in a minute or two
        args.steps, args.arenas, args.seeds, args.eval_seeds = 1000, ["e2"], [0], 2
        args.variants = ["chapter", "default"]
        args.out = Path("/tmp") / f"rl_ablation_smoke_{time.time_ns()}.jsonl"
    done = set()
    if args.out.exists():
        done = {(r["variant"], r["arena"], r["seed"]) for r in
                (json.loads(line) for line in args.out.read_text().splitlines() if line)}
    print(f"machine: {_bench.machine()}", flush=True)
    # a seed of every variant and arena before the next seed: an interrupted bench still compares
    for seed in args.seeds:
        for arena in args.arenas:
            for variant in args.variants:
                if (variant, arena, seed) in done:
                    continue
                record = run_one(variant, arena, seed, args)
                args.out.parent.mkdir(parents=True, exist_ok=True)
                with args.out.open("a") as f:
                    f.write(json.dumps(record) + "\n")
                print(json.dumps(record), flush=True)
    print(table(args.out))


if __name__ == "__main__":
    main()
