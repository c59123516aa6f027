"""Exploration: random actions, each module learning on its own cost (the chapter's 5,500 steps)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from controller.rl.actions import N_ACTIONS, wheel_commands
from controller.rl.config import RLConfig
from controller.rl.policy import ModularPolicy
from controller.rl.runner import Stepper
from drivers.base import Camera, Robot


@dataclass
class TrainResult:
    policy: ModularPolicy
    gaussians_c: list[int] = field(default_factory=list)  # network sizes after each step
    gaussians_a: list[int] = field(default_factory=list)
    collision_steps: int = 0  # steps charged as a collision (`ModularPolicy.bumped`)
    seconds: float = 0.0


async def train(robot: Robot, camera: Camera, steps: int, rng: np.random.Generator,
                config: RLConfig | None = None,
                progress: Callable[[int], None] | None = None) -> TrainResult:
    """Explore for `steps` control periods with uniformly random actions.

    The robot must be open; its motors are stopped on every way out of this function.
    """
    if steps < 1:
        raise ValueError(f"training needs at least one step, got {steps}")
    policy = ModularPolicy(config)
    cfg = policy.config
    commands = wheel_commands(robot.model, cfg.forward_mm, cfg.turn_rad)
    result = TrainResult(policy)
    t0 = time.perf_counter()
    stepper = Stepper(robot, camera, cfg)
    try:
        sensed = await stepper.start()
        for i in range(steps):
            action = int(rng.integers(N_ACTIONS))
            nxt = await stepper.step(*commands[action])
            policy.learn(sensed.obs, action, nxt.obs)
            result.collision_steps += policy.bumped(action, nxt.obs)
            result.gaussians_c.append(policy.net_c.size)
            result.gaussians_a.append(policy.net_a.size)
            sensed = nxt
            if progress is not None:
                progress(i + 1)
    finally:
        await robot.stop()
    result.seconds = time.perf_counter() - t0
    return result
