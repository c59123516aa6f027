"""A Gymnasium environment for the same task, so other agents can be compared on it.

Observation: the 8 normalised proximity values then the 8 colour sectors cs (from the camera,
as the learned policy sees them), float32. Actions: Discrete(3) = left, forward, right (the
chapter's wheel commands). Reward: minus the chapter's cost, −(collision 1 (a forward step into
the margin, `controller.rl.costs.bumped`) + turn 0.1 + red
term), one term each. Episodes are truncated after `max_steps`; there is no terminal state.

The environment drives any `Robot` + `Camera` through its own event loop; `make_session(seed)`
builds a fresh, unopened pair for each `reset` (a new simulated world, or a physical robot),
optionally with a probe of the true pose (`controller.rl.evaluate.Probe`, simulation only).
`render_mode="rgb_array"` draws `controller.rl.render.TopView` of `scene` (the arena): the pose
from the probe, else from odometry started at the scene's `start`. `render_mode="human"` serves
the live web view (`controller.view`) on `view` (HOST:PORT; port 0 = any free) from the first
`reset` to `close`, its URL on stderr and in `view_url`: every `reset` and `step` is shown, paced
to `render_fps` (the chapter's period, so a simulated run plays in real time), and `render()`
returns None, as Gymnasium's human mode does. Registered ids and the keyword options of
`gymnasium.make` are `controller.rl.registration`'s.
"""

from __future__ import annotations

import asyncio
import sys
import time
from collections.abc import Callable, Coroutine
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from controller.features import Observation
from controller.rl.actions import N_ACTIONS, wheel_commands
from controller.rl.config import RLConfig
from controller.rl.costs import bumped, is_turn, red_cost, touching
from controller.rl.evaluate import Probe
from controller.rl.render import NO_ARENA, Image, Scene, TopView
from controller.rl.runner import Sensed, Stepper
from drivers.base import Camera, Robot

if TYPE_CHECKING:
    from controller.view.threaded import ThreadedView
    from sim_backend.arena import Arena

SessionMaker = Callable[[int], tuple[Robot, Camera] | tuple[Robot, Camera, Probe | None]]
T = TypeVar("T")
CS_HIGH = 50.0  # generous bound of one colour sector (cs at 0.5 units from 3 rays)


class KheperaRLEnv(gym.Env[npt.NDArray[np.float32], np.int64]):
    metadata: ClassVar[dict[str, Any]] = {  # type: ignore[misc]
        "render_modes": ["rgb_array", "human"], "render_fps": 20}  # the chapter's 50 ms

    def __init__(self, make_session: SessionMaker, config: RLConfig | None = None,
                 max_steps: int = 500, render_mode: str | None = None,
                 scene: Scene | None = None, start: tuple[float, float, float] = (0, 0, 0),
                 view: str = "127.0.0.1:0", arena: Arena | None = None) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or "
                             f"None, got {render_mode!r}")
        self.make_session = make_session
        self.config = config or RLConfig()
        self.max_steps = max_steps
        self.render_mode = render_mode
        self.scene = scene or NO_ARENA
        self.start = start
        self._view: TopView | None = None
        self.view = view  # where human mode serves its page
        self.arena = arena  # what the page draws (None: it scales to the robot's trail)
        self.view_url: str | None = None
        self._page: ThreadedView | None = None
        self._shown_at = 0.0
        self._action: int | None = None
        self._probe: Probe | None = None
        self._sensed: Sensed | None = None
        high = np.concatenate([np.ones(8), np.full(8, CS_HIGH)]).astype(np.float32)
        self.observation_space = gym.spaces.Box(np.zeros(16, np.float32), high, dtype=np.float32)
        self.action_space = gym.spaces.Discrete(N_ACTIONS)
        # One loop for the env's life, run a step at a time. Not `asyncio.Runner`: each of its
        # `run` calls swaps the SIGINT handler back, and Python 3.11's `signal.signal` then
        # formats the repr of the finished task, result and camera frame included: under a
        # profiler that was most of a step's time.
        self._loop = asyncio.new_event_loop()
        self._robot: Robot | None = None
        self._camera: Camera | None = None
        self._stepper: Stepper | None = None
        self._commands: list[tuple[int, int]] = []
        self._t = 0

    def _run(self, work: Coroutine[Any, Any, T]) -> T:
        return self._loop.run_until_complete(work)

    @staticmethod
    def vector(obs: Observation) -> npt.NDArray[np.float32]:
        v = np.concatenate([obs.proximity_norm, np.minimum(obs.colour_sectors(), CS_HIGH)])
        return v.astype(np.float32)

    def cost(self, action: int, obs_next: Observation) -> float:
        cfg = self.config
        bump = bumped(action, obs_next, cfg.collision_sensors, cfg.collision_threshold)
        hit = cfg.collision_cost if bump else 0.0
        turn = cfg.turn_cost if is_turn(action) else 0.0
        return hit + turn + red_cost(obs_next.colour_sectors())

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None,
              ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        self._close_session()
        session_seed = int(self.np_random.integers(2**31))
        robot, camera, *probe = self.make_session(session_seed)
        self._probe = probe[0] if probe else None
        self._run(robot.open())
        self._run(camera.open())
        self._robot, self._camera = robot, camera
        self._commands = wheel_commands(robot.model, self.config.forward_mm, self.config.turn_rad)
        self._stepper = Stepper(robot, camera, self.config)
        sensed = self._sensed = self._run(self._stepper.start())
        self._t, self._action = 0, None
        if self.render_mode == "human":
            self._show()
        return self.vector(sensed.obs), {"session_seed": session_seed}

    def step(self, action: np.int64 | int) -> tuple[npt.NDArray[np.float32], float, bool, bool,
                                                   dict[str, Any]]:
        if self._stepper is None:
            raise RuntimeError("call reset() before step()")
        a = int(action)
        if not self.action_space.contains(a):
            raise ValueError(f"action must be 0, 1 or 2, got {action!r}")
        sensed = self._sensed = self._run(self._stepper.step(*self._commands[a]))
        self._t += 1
        self._action = a
        if self.render_mode == "human":
            self._show()
        info = {"collided": touching(sensed.obs, self.config.contact_threshold)}
        return (self.vector(sensed.obs), -self.cost(a, sensed.obs), False,
                self._t >= self.max_steps, info)

    def pose(self) -> tuple[float, float, float]:
        """Where the robot is: the probe's true pose, else odometry from `start`."""
        if self._probe is not None:
            p = self._probe()
            return p.x, p.y, p.theta
        if self._sensed is None:
            return self.start
        x0, y0, t0 = self.start
        o = self._sensed.pose
        c, s = np.cos(t0), np.sin(t0)
        return x0 + c * o.x - s * o.y, y0 + s * o.x + c * o.y, t0 + o.theta

    def render(self) -> Image | None:
        """The top view in "rgb_array" mode; None otherwise ("human" shows every step)."""
        if self.render_mode != "rgb_array":
            return None
        if self._robot is None or self._sensed is None:
            raise RuntimeError("call reset() before render()")
        if self._view is None or self._view.model != self._robot.model:
            self._view = TopView(self.scene, self._robot.model)
        return self._view.draw(self.pose(), self._sensed.obs.proximity, self._sensed.frame)

    def _show(self) -> None:
        """Human mode: the newest step to the page, then wait out the rest of its frame."""
        from controller.behaviours.base import WheelCommand
        from controller.loop import StepRecord
        from controller.rl.actions import Action
        from controller.view.live import step_snapshot

        assert self._robot is not None and self._sensed is not None
        if self._page is None:
            self._page = self._serve(self._robot)
        command = WheelCommand(*self._commands[self._action]) if self._action is not None \
            else WheelCommand(0, 0)
        phase = Action(self._action).name.lower() if self._action is not None else "reset"
        assert self._stepper is not None
        record = StepRecord(self._sensed.obs, command, "gymnasium agent", phase,
                            self._stepper.missed)
        # without the probe the pose drawn is odometry from `start`, not the truth
        self._page.publish(step_snapshot(record, self.pose(), frame=self._sensed.frame.copy(),
                                         pose_kind="true" if self._probe else "odometry"))
        frame_s = 1.0 / self.metadata["render_fps"]
        wait = self._shown_at + frame_s - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        self._shown_at = time.monotonic()

    def _serve(self, robot: Robot) -> ThreadedView:
        from controller.view.state import scene
        from controller.view.threaded import ThreadedView

        truth = self._probe is not None
        source = f"gymnasium:{self.arena.name}" if self.arena is not None else "gymnasium"
        page = ThreadedView(self.view, scene(robot.model, self.arena, source,
                                             "true" if truth else "odometry"))
        self.view_url = page.start()
        print(f"view: {self.view_url}", file=sys.stderr, flush=True)
        return page

    def _close_session(self) -> None:
        if self._robot is not None:
            robot, camera = self._robot, self._camera
            self._robot = self._camera = self._stepper = None
            try:
                self._run(robot.stop())
            finally:
                self._run(robot.close())
                if camera is not None:
                    self._run(camera.close())

    def close(self) -> None:
        try:
            self._close_session()
        finally:
            self._loop.close()
            if self._page is not None:
                self._page.close()
                self._page = None
