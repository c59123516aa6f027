"""Deep-RL baselines as experiments: train SB3 DQN / PPO on a registered arena, and evaluate any
controller by `khepera rl evaluate`'s metrics over the same start poses (seed s → the world and
start pose of `sim_session(arena, s)`, as `rl evaluate` draws them).

Training runs episodes of `max_steps` (500, as `rl evaluate` runs) from random start poses
drawn from the training seed's stream, never the evaluation's seeds 0..n−1 (the session seeds
are 31-bit draws). The chapter's learner instead explores one run from the arena's start pose
(`rl_train`): each learner is trained its own usual way on the same budget of steps.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from controller.experiments.errors import InputError
from protocol.files import check_output_path

if TYPE_CHECKING:
    from controller.rl.config import RLConfig
    from controller.rl.evaluate import Controller
    from drivers.base import Robot

ControllerMaker = Callable[["Robot", int], "Controller"]  # (robot, seed) → a controller


def baseline_train(out: Path, algo: str, arena: str, steps: int, seed: int,
                   max_steps: int = 500, config: RLConfig | None = None,
                   progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Train `algo` for `steps` in `arena` from `seed`; save it to `out`; its header."""
    check_output_path(out)  # before the work, not after it
    from controller.experiments.rl_gym import ArenaEnv
    from controller.rl.baselines import ALGORITHMS, save_baseline, train_baseline

    if algo not in ALGORITHMS:
        raise InputError(f"--algo {algo!r}: expected one of {', '.join(ALGORITHMS)}")
    env = ArenaEnv(arena=arena, max_steps=max_steps,
                   config=config.model_dump() if config is not None else {})
    try:
        result = train_baseline(algo, env, steps, seed, progress)
    finally:
        env.close()
    meta = {"arena": arena, "steps": steps, "seed": seed, "episode_steps": max_steps,
            "config": env.config.model_dump()}
    save_baseline(result, out, meta)
    return {"algo": algo, "seconds": result.seconds, **meta}


def evaluate_controller(make: ControllerMaker, arena: str, seeds: Sequence[int], steps: int,
                        config: RLConfig,
                        progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """`make(robot, seed)`'s runs of `steps` from each seed's start pose in `arena`: the
    summary (mean and 95 % interval per metric), every run's metrics and the wall time."""
    import asyncio

    from controller.experiments.rl import _load_arena, sim_session
    from controller.rl.evaluate import metrics, run_controller, summarise

    the_arena = _load_arena(arena)
    runs: list[dict[str, float | None]] = []

    async def one(seed: int) -> dict[str, float | None]:
        robot, camera, probe = sim_session(the_arena, seed)
        async with robot, camera:
            trace = await run_controller(robot, camera, make(robot, seed), steps, config, probe)
        return metrics(trace)

    t0 = time.perf_counter()
    for seed in seeds:
        runs.append(asyncio.run(one(seed)))
        if progress is not None:
            progress(seed)
    return {"summary": summarise(runs), "runs": runs, "seconds": time.perf_counter() - t0,
            "steps": steps, "seeds": list(seeds), "arena": arena}


def baseline_controller(path: Path) -> tuple[ControllerMaker, dict[str, Any]]:
    """The SB3 model in `path` as a `ControllerMaker`, and the model's header."""
    from controller.rl.baselines import BaselineController, load_baseline
    from controller.rl.evaluate import commands_for

    model, header = load_baseline(path)
    config = _header_config(header)

    def make(robot: Robot, seed: int) -> Controller:
        return BaselineController(model, f"sb3-{header['algo']}", commands_for(robot, config))

    return make, header


def _header_config(header: dict[str, Any]) -> RLConfig:
    from controller.rl.config import RLConfig

    meta = header.get("metadata", {})
    return RLConfig.model_validate(meta.get("config", {}) if isinstance(meta, dict) else {})


def baseline_evaluate(path: Path, sim: str, steps: int, seeds: int,
                      progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """`khepera rl evaluate --policy sb3:PATH --sim ARENA`: the report of the one policy."""
    make, header = baseline_controller(path)
    result = evaluate_controller(make, sim, list(range(seeds)), steps, _header_config(header),
                                 progress)
    name = f"sb3-{header['algo']}"
    meta = header.get("metadata", {})
    return {"steps": steps, "seeds": result["seeds"], "policies": {name: result["summary"]},
            "model": str(path), "where": sim,
            "trained": {k: meta.get(k) for k in ("arena", "steps", "seed")}}
