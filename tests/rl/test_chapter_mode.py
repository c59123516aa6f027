"""The chapter mode of the RL learner (`RLConfig.chapter()`): each switch changes what it claims."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import numpy as np
import pytest

from controller.experiments.errors import InputError
from controller.experiments.rl import parse_settings, sim_session
from controller.features import Observation
from controller.rl.actions import Action
from controller.rl.behaviour import RLBehaviour
from controller.rl.config import CHAPTER_CHANGES, RLConfig
from controller.rl.model_file import load_model, save_model
from controller.rl.policy import ModularPolicy, mirrored
from controller.rl.runner import ColourSourceError, Stepper
from drivers.sim import SimCamera
from protocol.robot_model import load_robot_model
from sim_backend.arena import load_arena

CHAPTER = RLConfig.chapter()
RED_LEFT = np.array([2.0, 1.0, 0, 0, 0, 0, 0, 0])


def test_every_change_is_a_real_difference_and_all_of_them_are_the_default() -> None:
    config = CHAPTER
    for change, fields in CHAPTER_CHANGES.items():
        one = CHAPTER.with_change(change)
        assert one != CHAPTER, change
        assert {f for f in RLConfig.model_fields if getattr(one, f) != getattr(CHAPTER, f)} \
            == set(fields)
        config = config.with_change(change)
    assert config == RLConfig()  # the default is the chapter plus every change, nothing else
    assert CHAPTER.regime == "chapter" and RLConfig().regime == "default"
    assert CHAPTER.with_change("mirrored_a").regime == "custom"


def _facing_red() -> tuple[Stepper, object]:
    """A stepper in E2, the robot 25 units from a red object and facing it."""
    arena = load_arena("e2")
    red = next(o for o in arena.objects if o.is_red)
    robot, camera, _ = sim_session(arena, 0, random_start=False)
    world = robot.world  # type: ignore[attr-defined]
    for angle in np.linspace(0, 2 * math.pi, 16, endpoint=False):
        x = red.x + (red.radius + 25) * math.cos(angle)
        y = red.y + (red.radius + 25) * math.sin(angle)
        world.set_pose(x, y, angle + math.pi)
        if world.colour_range().sum() > 0.5 and world.collisions == 0:
            break
    return Stepper(robot, camera, CHAPTER), world


def test_chapter_cs_are_the_colour_range_rays_not_the_camera() -> None:
    stepper, world = _facing_red()

    async def read() -> Observation:
        async with stepper.robot, stepper.camera:
            return (await stepper.start()).obs

    obs = asyncio.run(read())
    rays = world.colour_range()  # type: ignore[attr-defined]
    assert rays.sum() > 0.5  # red is in view
    np.testing.assert_array_equal(obs.colour_sectors(), rays)
    # the camera's estimate of the same view is close but not the rays' values
    camera_cs = Stepper(stepper.robot, stepper.camera, RLConfig()).cs(
        np.asarray(world.camera(), dtype=np.uint8))  # type: ignore[attr-defined]
    assert camera_cs.sum() > 0 and not np.array_equal(camera_cs, rays)


class _NotSimulated:
    model = load_robot_model("chapter-rl")


def test_colour_range_rays_need_a_simulated_robot() -> None:
    arena = load_arena("e2")
    _, camera, _ = sim_session(arena, 0)
    with pytest.raises(ColourSourceError, match="simulated robot"):
        Stepper(_NotSimulated(), camera, CHAPTER)  # type: ignore[arg-type]
    assert isinstance(camera, SimCamera)
    with pytest.raises(ColourSourceError, match="chapter mode"):
        RLBehaviour(load_robot_model("chapter-rl"), ModularPolicy(CHAPTER))


def test_chapter_inputs_are_unscaled_proximity_and_linear_cs() -> None:
    ps = np.array([0.1, 0.4, 0.9, 0, 0, 0, 0.2, 0])
    obs = Observation.synthetic(ps, RED_LEFT)
    chapter, default = ModularPolicy(CHAPTER), ModularPolicy(RLConfig())
    np.testing.assert_array_equal(chapter.x_c(obs), ps)
    np.testing.assert_array_equal(chapter.x_a(obs), RED_LEFT)
    np.testing.assert_allclose(default.x_c(obs), 2 * ps)
    np.testing.assert_allclose(default.x_a(obs), np.log1p(RED_LEFT / 0.1))
    assert CHAPTER.sigma == 0.5


def test_chapter_act_a_is_the_sum_of_cs_without_a_ceiling() -> None:
    chapter, default = ModularPolicy(CHAPTER), ModularPolicy(RLConfig())
    assert chapter.act_a(6.0, 1.0) == pytest.approx(6.0)
    assert chapter.act_a(6.0, 0.5) == pytest.approx(3.0)
    assert chapter.act_a(0.05, 1.0) == 0.0  # Σcs < 0.1: A is off, as the chapter says
    assert default.act_a(6.0, 1.0) == pytest.approx(0.15)


def _turn_seeker(config: RLConfig) -> ModularPolicy:
    """Module C prefers left at proximity input 0 and right at input 1 on sensor 0."""
    policy = ModularPolicy(config)
    centres = np.zeros((2, 8))
    centres[1, 0] = 1.0 * config.ps_input_scale
    weights = np.array([[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]])  # action × Gaussian
    policy.net_c.load_state(centres, weights)
    return policy


def test_plain_greedy_may_reverse_a_turn_committed_greedy_does_not() -> None:
    ps_left, ps_right = np.zeros(8), np.zeros(8)
    ps_left[0], ps_right[0] = 0.06, 1.0  # both activate module C
    seen = []
    for config in (CHAPTER, RLConfig()):
        policy = _turn_seeker(config)
        a = policy.decide(Observation.synthetic(ps_left, np.zeros(8))).action
        b = policy.decide(Observation.synthetic(ps_right, np.zeros(8))).action
        seen.append((a, b))
    assert seen[0] == (Action.LEFT, Action.RIGHT)  # chapter: the greedy action, reversed
    assert seen[1] == (Action.LEFT, Action.LEFT)  # ours: the turn is kept


def test_without_mirroring_module_a_learns_only_the_observed_steps() -> None:
    obs = Observation.synthetic(np.zeros(8), RED_LEFT)
    nxt = Observation.synthetic(np.zeros(8), np.roll(RED_LEFT, 1))
    for config, expected in ((CHAPTER, 1), (CHAPTER.with_change("mirrored_a"), 2)):
        policy = ModularPolicy(config)
        seen: list[np.ndarray] = []
        learn = policy.net_a.learn

        def spy(x: np.ndarray, *rest: object, learn: object = learn,
                seen: list[np.ndarray] = seen) -> object:
            seen.append(np.array(x))
            return learn(x, *rest)  # type: ignore[operator]

        policy.net_a.learn = spy  # type: ignore[method-assign]
        policy.learn(obs, Action.LEFT, nxt)
        assert len(seen) == expected
        np.testing.assert_array_equal(seen[0], policy.x_a(obs))
        if expected == 2:
            np.testing.assert_array_equal(seen[1], policy.x_a(mirrored(obs)))


def test_chapter_collision_is_contact_and_module_a_pays_no_collision() -> None:
    near = np.zeros(8)
    near[2] = 0.85  # inside our 0.8 margin, short of contact
    touch = np.zeros(8)
    touch[2] = 0.99
    chapter, default = ModularPolicy(CHAPTER), ModularPolicy(RLConfig())
    fwd = int(Action.FORWARD)
    assert not chapter.bumped(fwd, Observation.synthetic(near, np.zeros(8)))
    assert default.bumped(fwd, Observation.synthetic(near, np.zeros(8)))
    assert chapter.bumped(fwd, Observation.synthetic(touch, np.zeros(8)))
    red_touch = Observation.synthetic(touch, RED_LEFT)
    assert default.cost_a(fwd, red_touch) - chapter.cost_a(fwd, red_touch) == pytest.approx(1.0)


def test_model_file_records_the_chapter_mode(tmp_path: Path) -> None:
    save_model(ModularPolicy(CHAPTER), tmp_path / "m.npz", {"regime": CHAPTER.regime})
    policy, meta = load_model(tmp_path / "m.npz")
    assert policy.config == CHAPTER and policy.config.cs_source == "range"
    assert meta["regime"] == "chapter"


def test_regime_switch_of_rl_train() -> None:
    assert parse_settings([], 0.3, "chapter") == CHAPTER
    assert parse_settings([], 0.3) == RLConfig()
    tweaked = parse_settings(["commit_turns=true"], 0.2, "chapter")
    assert tweaked.commit_turns and tweaked.eta == 0.2 and tweaked.cs_source == "range"
    with pytest.raises(InputError, match="--regime 'paper'"):
        parse_settings([], 0.3, "paper")


def test_a_chapter_model_is_refused_on_a_serial_robot(tmp_path: Path) -> None:
    from controller.experiments.rl import rl_evaluate

    save_model(ModularPolicy(CHAPTER), tmp_path / "m.npz")
    with pytest.raises(InputError, match="simulation only"):
        asyncio.run(rl_evaluate(tmp_path / "m.npz", 10, 1, port="socket://localhost:1",
                                camera="0"))
