"""The RL task as a Gymnasium citizen (issue 18): registered ids, keyword options, the top view."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import controller.rl  # noqa: F401  (registers the ids)
from controller.experiments.rl_gym import ArenaEnv
from controller.rl.registration import ARENAS, EnvOptionError
from controller.rl.render import ROBOT_RGB, TopView, ray_lengths
from drivers.sim import SimCamera, SimRobot
from protocol.errors import KheperaError
from protocol.robot_model import load_robot_model
from sim_backend.arena import ArenaError, load_arena
from sim_backend.world import World

E2 = "controller.rl:khepera/E2-v0"


@pytest.fixture
def env() -> Iterator[ArenaEnv]:
    made = gymnasium.make(E2, render_mode="rgb_array", max_steps=20)
    try:
        assert isinstance(made.unwrapped, ArenaEnv)
        yield made.unwrapped
    finally:
        made.close()


def robot_pixels(env: ArenaEnv, frame: np.ndarray) -> np.ndarray:
    """(row, col) of every pixel of the robot's colour in the top view."""
    assert env._view is not None
    top = frame[:env._view.height, :env._view.width]
    return np.argwhere(np.all(top == ROBOT_RGB, axis=-1))


def test_make_works_in_a_fresh_interpreter(tmp_path: Path) -> None:
    code = (
        "import sys, json, gymnasium\n"
        "before = sorted(m for m in sys.modules if m.split('.')[0] == 'controller')\n"
        f"env = gymnasium.make({E2!r}, render_mode='rgb_array', max_steps=5)\n"
        "obs, info = env.reset(seed=3)\n"
        "obs, reward, term, trunc, info = env.step(1)\n"
        "frame = env.render()\n"
        "print(json.dumps({'before': before, 'obs': list(obs.shape), 'frame': list(frame.shape),"
        " 'dtype': str(frame.dtype), 'id': env.spec.id, 'reward': float(reward)}))\n"
        "env.close()\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["before"] == []  # nothing of ours was imported before `make`
    assert result["id"] == "khepera/E2-v0"
    assert result["obs"] == [16]
    assert result["frame"][2] == 3 and result["dtype"] == "uint8"
    assert math.isfinite(result["reward"])


def test_every_shipped_arena_has_an_id() -> None:
    assert set(ARENAS.values()) == {"default", "e1", "e2", "efsm"}
    for env_id in ARENAS:
        assert env_id in gymnasium.registry


def test_check_env_passes_with_the_render_check_on(env: ArenaEnv) -> None:
    check_env(env, skip_render_check=False)


def test_the_frame_shows_the_robot_where_it_is_and_nowhere_else(env: ArenaEnv) -> None:
    env.reset(seed=1)
    frame = env.render()
    assert frame is not None and env._view is not None
    x, y, _ = env.pose()
    col, row = env._view.pixel(x, y)
    assert tuple(frame[row, col]) == ROBOT_RGB
    pixels = robot_pixels(env, frame)
    # a filled disc of the body's radius, centred on the pose
    r_px = env._robot.model.body_radius_mm * env._view.px_per_unit  # type: ignore[union-attr]
    assert 0.7 * math.pi * r_px**2 < len(pixels) < 1.2 * math.pi * r_px**2
    assert np.allclose(pixels.mean(axis=0), (row, col), atol=1.5)

    # move the robot: the colour follows it and is gone from where it was
    world = env._robot.world  # type: ignore[union-attr]
    target = (330.0, 40.0) if math.hypot(x - 330, y - 40) > 60 else (60.0, 260.0)
    world.set_pose(*target, 0.0)
    moved = env.render()
    assert moved is not None
    assert tuple(moved[row, col]) != ROBOT_RGB
    new_col, new_row = env._view.pixel(*target)
    assert tuple(moved[new_row, new_col]) == ROBOT_RGB
    assert np.allclose(robot_pixels(env, moved).mean(axis=0), (new_row, new_col), atol=1.5)


def test_the_frame_shows_the_red_objects_and_the_camera(env: ArenaEnv) -> None:
    env.reset(seed=1)
    env.step(1)
    frame = env.render()
    assert frame is not None and env._view is not None and env._sensed is not None
    for o in load_arena("e2").objects:
        col, row = env._view.pixel(o.x, o.y)
        assert tuple(frame[row, col]) == o.colour
    # the camera frame, 3× each way, to the right of the top view
    camera = env._sensed.frame
    h, w = camera.shape[:2]
    inset = frame[10:10 + 3 * h, env._view.width:env._view.width + 3 * w]
    assert np.array_equal(inset[::3, ::3], camera)


def test_rays_are_as_long_as_the_readings_say() -> None:
    model = load_robot_model("chapter-rl")  # ps(d) = (50 − d)/40 · 1023 between 10 and 50
    lengths = ray_lengths(model, [0, 1023, 512, 0, 0, 0, 0, 0])
    assert lengths[0] == pytest.approx(model.ir.range_mm)
    table = dict(model.ir.table)
    assert lengths[1] == pytest.approx(min(d for d, r in table.items() if r >= 1023), abs=0.5)
    assert min(table) < lengths[2] < lengths[0]


def test_a_given_robot_and_camera_are_used_and_drawn_by_odometry() -> None:
    arena = load_arena("e2")
    world = World(arena, seed=5)
    made = gymnasium.make(E2, robot=SimRobot(world, seed=5), camera=SimCamera(world),
                          render_mode="rgb_array", max_steps=30)
    env = made.unwrapped
    assert isinstance(env, ArenaEnv)
    try:
        env.reset(seed=0)
        assert env._probe is None  # no ground truth: the pose is dead reckoning
        for _ in range(12):
            env.step(1)
        frame = env.render()
        assert frame is not None and env._view is not None
        assert world.pose[0] > arena.start.x + 20  # it did drive
        col, row = env._view.pixel(*world.pose[:2])
        assert np.allclose(robot_pixels(env, frame).mean(axis=0), (row, col), atol=3)
    finally:
        made.close()


def test_the_same_seed_gives_the_same_episode() -> None:
    def episode(seed: int) -> list[float]:
        made = gymnasium.make(E2, max_steps=15)
        try:
            obs, _ = made.reset(seed=seed)
            out = list(obs)
            for a in [1, 1, 0, 1, 2] * 3:
                obs, reward, *_ = made.step(a)
                out += [*obs, reward]
            return out
        finally:
            made.close()

    assert episode(7) == episode(7)
    assert episode(7) != episode(8)


def test_max_steps_truncates() -> None:
    made = gymnasium.make(E2, max_steps=4)
    try:
        made.reset(seed=0)
        flags = [made.step(0)[3] for _ in range(4)]
        assert flags == [False, False, False, True]
    finally:
        made.close()


def test_config_as_a_dict_or_an_rlconfig() -> None:
    from controller.rl.config import RLConfig

    for config in ({"turn_cost": 0.25}, RLConfig(turn_cost=0.25)):
        made = gymnasium.make("khepera/E1-v0", config=config, max_steps=12)
        try:
            made.reset(seed=2)
            steps = [made.step(0)[:2] for _ in range(12)]  # turning in place
        finally:
            made.close()
        # away from walls and red a turn costs exactly the configured 0.25
        free = [r for o, r in steps if o[:8].max() < 0.97 and o[8:].sum() == 0]
        assert len(free) >= 3
        assert free == pytest.approx([-0.25] * len(free))


def test_arena_option_takes_a_file(tmp_path: Path) -> None:
    data = json.loads((Path(__file__).parents[2] / "sim_backend/arenas/e1.json").read_text())
    data["name"] = "mine"
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(data))
    made = gymnasium.make(E2, arena=str(path), max_steps=3)
    try:
        made.reset(seed=0)
        assert made.unwrapped.scene.bounds == load_arena("e1").bounds()  # type: ignore[attr-defined]
    finally:
        made.close()


@pytest.mark.parametrize(("options", "named"), [
    ({"max_step": 10}, "'max_step'"),
    ({"max_steps": 0}, "max_steps"),
    ({"max_steps": "ten"}, "max_steps"),
    ({"config": {"eta": 5}}, "config.eta"),
    ({"config": {"colour": 1}}, "config.colour"),
    ({"config": 3}, "config"),
    ({"render_mode": "ascii"}, "render_mode"),
    ({"robot": object(), "camera": object()}, "robot"),
    ({"camera": "http://x"}, "camera"),
    ({"random_start": "no"}, "random_start"),
])
def test_a_bad_option_is_one_line_naming_it(options: dict[str, Any], named: str) -> None:
    with pytest.raises(EnvOptionError) as info:
        gymnasium.make(E2, **options)
    message = str(info.value)
    assert named in message and "\n" not in message
    assert isinstance(info.value, KheperaError)


def test_a_missing_arena_file_is_named(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere.json"
    with pytest.raises(ArenaError, match=re.escape("nowhere.json")):
        gymnasium.make(E2, arena=str(missing))


def test_record_video_writes_an_mp4(tmp_path: Path) -> None:
    from gymnasium.wrappers import RecordVideo

    made = gymnasium.make(E2, render_mode="rgb_array", max_steps=8)
    video = RecordVideo(made, str(tmp_path), episode_trigger=lambda e: True,
                        disable_logger=True)
    try:
        video.reset(seed=0)
        truncated = False
        while not truncated:
            *_, truncated, _ = video.step(1)
    finally:
        video.close()
    files = list(tmp_path.glob("*.mp4"))
    assert len(files) == 1 and files[0].stat().st_size > 1000


def test_the_top_view_of_a_robot_without_an_arena_is_centred() -> None:
    model = load_robot_model("chapter-rl")
    from controller.rl.render import Scene

    view = TopView(Scene(walls=(), bounds=(-100, -100, 100, 100)), model)
    frame = view.draw((0.0, 0.0, 0.0), [0] * 8, None)
    centre = np.argwhere(np.all(frame == ROBOT_RGB, axis=-1)).mean(axis=0)
    assert np.allclose(centre, (view.height / 2, view.width / 2), atol=1.5)
