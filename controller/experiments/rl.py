"""Reactive learning as experiments: simulated sessions, training, the three-policy evaluation
and the demo's RL report. `controller.rl` only sees the driver interfaces; this module builds
them (the simulator, or a serial robot and its camera)."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from controller.experiments.errors import InputError
from controller.experiments.rigs import free_pose
from controller.rl.config import REGIMES, RLConfig
from protocol.files import check_output_path

if TYPE_CHECKING:
    from controller.rl.evaluate import Comparison, Session
    from controller.rl.train import TrainResult
    from sim_backend.arena import Arena

#: a red object counts as visited when the robot's centre is this close to its surface (units)
VISIT_MM = 25.0


def sim_session(arena: Arena, seed: int, random_start: bool = True) -> Session:
    """A fresh world for `seed` (start pose drawn from the seed unless `random_start` is off):
    its robot, camera and a probe of the true pose, collisions and the red object nearby."""
    from controller.rl.evaluate import ProbeSample
    from drivers.sim import SimCamera, SimRobot
    from sim_backend.world import World

    world = World(arena, seed=seed)
    if random_start:
        world.set_pose(*free_pose(arena, world.model.body_radius_mm, np.random.default_rng(seed)))
    red = [o for o in arena.objects if o.is_red]

    def probe() -> ProbeSample:
        x, y, theta = world.pose
        near = next((o.id for o in red if math.hypot(o.x - x, o.y - y) <= o.radius + VISIT_MM),
                    None)
        return ProbeSample(x, y, theta, world.collisions, near)

    return SimRobot(world, seed=seed), SimCamera(world), probe


def check_rl_regime(regime: str) -> str:
    """`--regime` of `khepera rl train`: the names and message of the EFSM's `check_regime`."""
    if regime not in REGIMES:
        raise InputError(f"--regime {regime!r}: expected one of {', '.join(REGIMES)}")
    return regime


def parse_settings(settings: Sequence[str], eta: float, regime: str = "default") -> RLConfig:
    """`RLConfig` of `regime` (`RLConfig.for_regime`) with `KEY=VALUE` overrides (VALUE as
    JSON, else as text) and the step η."""
    from pydantic import ValidationError

    check_rl_regime(regime)
    values: dict[str, object] = {"eta": eta}
    for item in settings:
        key, sep, text = item.partition("=")
        if not sep or key not in RLConfig.model_fields:
            raise InputError(f"--set {item!r}: expected KEY=VALUE with KEY one of "
                             f"{', '.join(RLConfig.model_fields)}")
        try:
            values[key] = json.loads(text)
        except json.JSONDecodeError:
            values[key] = text
    try:
        return RLConfig.for_regime(regime, **values)
    except ValidationError as exc:
        first = exc.errors()[0]
        field = ".".join(str(p) for p in first["loc"]) or "--set"
        raise InputError(f"--set {field}: {first['msg']}") from None


@dataclass
class Trained:
    result: TrainResult
    meta: dict[str, Any]


async def rl_train(out: Path, arena: str, steps: int, seed: int, config: RLConfig,
                   progress: Callable[[int], None] | None = None) -> Trained:
    """Explore `steps` random actions in `arena` from its start pose; save the policy to `out`.
    `progress(i)` after each step."""
    check_output_path(out)  # before the work, not after it
    from controller.rl.model_file import save_model
    from controller.rl.train import train
    from sim_backend.arena import load_arena

    robot, camera, _ = sim_session(load_arena(arena), seed, random_start=False)
    async with robot, camera:
        result = await train(robot, camera, steps, np.random.default_rng(seed), config,
                             progress=progress)
    meta = {"arena": arena, "steps": steps, "seed": seed, "robot": robot.model.name,
            "regime": config.regime,
            "seconds": result.seconds, "gaussians_c": result.gaussians_c,
            "gaussians_a": result.gaussians_a, "collision_steps": result.collision_steps}
    save_model(result.policy, out, meta)
    return Trained(result, meta)


async def rl_evaluate(model: Path, steps: int, seeds: int, sim: str | None = None,
                      port: str | None = None, camera: str | None = None,
                      robot_preset: str = "chapter-rl", figures: Path | None = None,
                      progress: Callable[[str, int], None] | None = None) -> dict[str, Any]:
    """Learned vs random vs Braitenberg from `seeds` start poses, in the arena `sim` or on the
    robot at `port` with its `camera`; the report (figures into `figures`, simulation only).
    `progress(policy, seed)` after each run."""
    from controller.behaviours import Braitenberg
    from controller.rl.evaluate import compare
    from controller.rl.model_file import load_model

    if (sim is None) == (port is None):
        raise InputError("give exactly one of --sim ARENA or --port URL")
    if port is not None and camera is None:
        raise InputError("--port needs --camera (cs comes from the camera)")
    policy, meta = load_model(model)
    if port is not None and policy.config.cs_source == "range":
        raise InputError(f"{model}: a chapter-mode model (cs from the simulator's colour range "
                         "rays) runs in simulation only: give --sim ARENA")
    the_arena = _load_arena(sim) if sim is not None else None

    def sessions(seed: int) -> Session:
        if the_arena is not None:
            return sim_session(the_arena, seed)
        from drivers.camera import OpenCVCamera
        from drivers.serial import SerialRobot
        return SerialRobot(str(port), robot_preset), OpenCVCamera(str(camera)), None

    result = await compare(policy, sessions, list(range(seeds)), steps,
                           lambda robot: Braitenberg(robot.model), progress=progress)
    report: dict[str, Any] = {**result.report, "model": str(model), "trained": {
        k: meta.get(k) for k in ("arena", "steps", "seed")}, "where": sim or port}
    if figures is not None and the_arena is not None:
        from controller.rl.figures import write_figures
        report["figures"] = write_figures(figures, the_arena, result, meta)
    return report


async def rl_report(folder: Path, arena_name: str = "e2", steps: int = 5500, seed: int = 0,
                    eval_seeds: int = 3, eval_steps: int = 500) -> dict[str, Any]:
    """Train in `arena_name`, compare learned / random / Braitenberg, write the figures.

    The reactive-learning part of `khepera demo`: the same code as `rl train` + `rl evaluate
    --figures`, with fewer evaluation seeds so that it fits the demo's time budget.
    """
    from controller.behaviours import Braitenberg
    from controller.files import write_json_atomic
    from controller.rl.evaluate import compare
    from controller.rl.figures import write_figures
    from controller.rl.model_file import save_model
    from controller.rl.train import train

    the_arena = _load_arena(arena_name)
    config = RLConfig()
    robot, camera, _ = sim_session(the_arena, seed, random_start=False)
    async with robot, camera:
        result = await train(robot, camera, steps, np.random.default_rng(seed), config)
    meta = {"arena": arena_name, "steps": steps, "seed": seed,
            "gaussians_c": result.gaussians_c, "gaussians_a": result.gaussians_a}
    save_model(result.policy, folder / f"rl_{arena_name}.npz", meta)
    comparison: Comparison = await compare(
        result.policy, lambda s: sim_session(the_arena, s), list(range(eval_seeds)), eval_steps,
        lambda r: Braitenberg(r.model))
    report: dict[str, Any] = {**comparison.report, "trained": {
        "arena": arena_name, "steps": steps, "seed": seed, "seconds": result.seconds}}
    report["figures"] = write_figures(folder, the_arena, comparison, meta)
    write_json_atomic(folder / "evaluation.json", report)
    return report


def _load_arena(name: str) -> Arena:
    from sim_backend.arena import load_arena
    return load_arena(name)
