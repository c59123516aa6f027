"""The registered Gymnasium environments (`controller.rl.registration`): the RL task on the
simulator by default, or on a given `Robot` + `Camera`, built from `gymnasium.make`'s keywords.

    gymnasium.make("controller.rl:khepera/E2-v0", max_steps=500, config={"eta": 0.2},
                   arena="my_arena.json", render_mode="rgb_array")
    gymnasium.make("controller.rl:khepera/E2-v0", robot=SerialRobot(...), camera=OpenCVCamera(...))
    gymnasium.make("controller.rl:khepera/E2-v0", render_mode="human", view="127.0.0.1:8765")

Each `reset(seed=s)` builds a fresh world whose start pose is drawn from the session seed (as
`khepera rl evaluate` draws its start poses; `random_start=False` starts at the arena's own
pose). A given robot is reused by every reset, and its top view is odometry from the arena's
start pose (no ground truth on hardware).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from controller.rl.env import KheperaRLEnv
from controller.rl.registration import EnvOptionError
from controller.rl.render import NO_ARENA, Disc, Scene

if TYPE_CHECKING:
    from controller.rl.config import RLConfig
    from controller.rl.env import SessionMaker
    from sim_backend.arena import Arena

OPTIONS = ("arena", "max_steps", "config", "render_mode", "robot", "camera", "random_start",
           "view")


def scene_of(arena: Arena) -> Scene:
    """The top view's picture of `arena`: walls, objects, a light version of its floor."""
    floor = arena.floor_colour
    light = (floor[0] // 2 + 128, floor[1] // 2 + 128, floor[2] // 2 + 128)
    return Scene(walls=[(w.x1, w.y1, w.x2, w.y2) for w in arena.walls],
                 discs=[Disc(o.x, o.y, o.radius, o.colour) for o in arena.objects],
                 floor_rgb=light, bounds=arena.bounds())


def _config(value: object) -> RLConfig:
    from pydantic import ValidationError

    from controller.rl.config import RLConfig

    if isinstance(value, RLConfig):
        return value
    if not isinstance(value, dict):
        raise EnvOptionError(f"option config: expected an RLConfig or a dict, got "
                             f"{type(value).__name__}")
    try:
        return RLConfig.model_validate(value)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise EnvOptionError(f"option config.{where}: {first['msg']}") from None


def _max_steps(value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise EnvOptionError(f"option max_steps: expected a whole number ≥ 1, got {value!r}")
    return value


def _view(value: object, render_mode: object) -> str:
    from controller.experiments.errors import InputError
    from controller.view.server import parse_view

    if value is None:
        return "127.0.0.1:0"
    if render_mode != "human":
        raise EnvOptionError(f"option view: the page is served in render_mode 'human', got "
                             f"render_mode {render_mode!r}")
    if not isinstance(value, str):
        raise EnvOptionError(f"option view: expected 'HOST:PORT', got {type(value).__name__}")
    try:
        parse_view(value)
    except InputError:
        raise EnvOptionError(f"option view: expected HOST:PORT (port 0..65535, 0 = any free), "
                             f"got {value!r}") from None
    return value


class ArenaEnv(KheperaRLEnv):
    """`KheperaRLEnv` from keyword options (`OPTIONS`), as `gymnasium.make` passes them."""

    def __init__(self, **options: Any) -> None:
        from drivers.base import Camera, Robot
        from sim_backend.arena import load_arena

        unknown = sorted(set(options) - set(OPTIONS))
        if unknown:
            raise EnvOptionError(f"unknown option {unknown[0]!r}; the options are "
                                 f"{', '.join(OPTIONS)}")
        render_mode = options.get("render_mode")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise EnvOptionError(f"option render_mode: expected one of "
                                 f"{self.metadata['render_modes']} or None, got {render_mode!r}")
        view = _view(options.get("view"), render_mode)
        robot, camera = options.get("robot"), options.get("camera")
        if robot is not None and not isinstance(robot, Robot):
            raise EnvOptionError(f"option robot: expected a drivers.base.Robot, got "
                                 f"{type(robot).__name__}")
        if camera is not None and not isinstance(camera, Camera):
            raise EnvOptionError(f"option camera: expected a drivers.base.Camera, got "
                                 f"{type(camera).__name__}")
        if (robot is None) != (camera is None):
            raise EnvOptionError("options robot and camera go together (cs comes from the "
                                 "camera): give both or neither")
        arena_opt = options.get("arena")
        arena = load_arena(str(arena_opt)) if arena_opt is not None else None
        if arena is None and robot is None:
            raise EnvOptionError("option arena: the simulator needs an arena (name or file)")
        random_start = options.get("random_start", True)
        if not isinstance(random_start, bool):
            raise EnvOptionError(f"option random_start: expected True or False, got "
                                 f"{random_start!r}")
        make: SessionMaker
        if robot is not None and camera is not None:
            pair = (robot, camera)

            def make(seed: int) -> tuple[Robot, Camera]:
                return pair
        else:
            assert arena is not None
            from controller.experiments.rl import sim_session

            def make(seed: int) -> tuple[Robot, Camera] | tuple[Robot, Camera, Any]:
                return sim_session(arena, seed, random_start=random_start)

        if arena is not None:
            scene = scene_of(arena)
            start = (arena.start.x, arena.start.y, arena.start.theta)
        else:
            scene, start = NO_ARENA, (0.0, 0.0, 0.0)
        super().__init__(make, _config(options.get("config", {})),
                         _max_steps(options.get("max_steps", 500)), render_mode, scene, start,
                         view, arena)
