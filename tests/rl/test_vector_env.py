"""The RL task on batched worlds behind gymnasium.vector.VectorEnv (issue 17)."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import controller.rl  # noqa: F401  (registers the ids)
from controller.experiments.rl_gym import ArenaEnv
from controller.experiments.rl_vector import ArenaVectorEnv
from controller.rl.actions import Action
from controller.rl.registration import EnvOptionError

E2 = "controller.rl:khepera/E2-v0"


def make(n: int, **kwargs: Any) -> ArenaVectorEnv:
    envs = gymnasium.make_vec(E2, num_envs=n, vectorization_mode="vector_entry_point",
                              **kwargs)
    assert isinstance(envs, ArenaVectorEnv)
    return envs


def test_make_vec_spaces_and_metadata() -> None:
    envs = make(8, max_steps=5)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.single_observation_space == ArenaEnv(arena="e2").observation_space
    assert envs.single_action_space == gymnasium.spaces.Discrete(3)
    assert envs.observation_space.shape == (8, 16)
    assert envs.action_space == gymnasium.spaces.MultiDiscrete([3] * 8)
    obs, info = envs.reset(seed=1)
    assert obs.dtype == np.float32 and obs in envs.observation_space
    assert info["_session_seed"].all()
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert obs in envs.observation_space
    assert reward.shape == (8,) and reward.dtype == np.float64
    assert terminated.dtype == truncated.dtype == np.bool_ and not terminated.any()
    assert info["collided"].shape == (8,)


@pytest.mark.parametrize("options", [{}, {"arena": "default", "config": {"cs_source": "range"}}])
def test_same_seed_same_trajectories_other_seed_others(options: dict[str, Any]) -> None:
    """e2 (chapter-rl, noise-free) and default (Khepera II: wheel and IR noise)."""
    runs = []
    for seed in (3, 3, 4):
        envs = ArenaVectorEnv(4, **{"arena": "e2", "max_steps": 7, **options})
        rng = np.random.default_rng(0)
        steps = [envs.reset(seed=seed)]
        steps += [envs.step(rng.integers(0, 3, 4)) for _ in range(20)]  # two autoresets
        runs.append(steps)
    assert data_equivalence(runs[0], runs[1], exact=True)
    assert not data_equivalence(runs[0], runs[2])


def test_matches_gymnasiums_sync_vector_env_of_single_envs_while_turning() -> None:
    """Turning in place never touches anything (the body is round), so there the physics
    agree: observations, rewards, truncations and autoresets (NEXT_STEP and SAME_STEP,
    with their final observations) equal SyncVectorEnv over the single ArenaEnv's."""
    for mode in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        envs = make(3, max_steps=4, autoreset_mode=mode)
        sync = SyncVectorEnv([lambda: ArenaEnv(arena="e2", max_steps=4)] * 3,
                             autoreset_mode=mode)
        assert data_equivalence(envs.reset(seed=11), sync.reset(seed=11), exact=True)
        rng = np.random.default_rng(1)
        for _ in range(10):
            turns = np.where(rng.random(3) < 0.5, Action.LEFT, Action.RIGHT)
            ours, theirs = envs.step(turns), sync.step(turns)
            assert data_equivalence(ours[:4], theirs[:4], exact=True)
            if mode == AutoresetMode.SAME_STEP and ours[3].any():
                done = np.flatnonzero(ours[3])
                assert data_equivalence(list(ours[4]["final_obs"][done]),
                                        list(theirs[4]["final_obs"][done]), exact=True)
        sync.close()


@pytest.mark.parametrize("config", [{}, {"cs_source": "range"}])
def test_one_world_equals_the_single_env_until_contact(config: dict[str, Any]) -> None:
    """Random actions from the same seeded start: the same observations and rewards, bit for
    bit, while the single world has had no contact (the models part only there)."""
    single = ArenaEnv(arena="e2", max_steps=400, config=config)
    envs = make(1, max_steps=400, config=config)
    compared = 0
    for seed in range(3):
        assert data_equivalence(single.reset(seed=seed)[0], envs.reset(seed=seed)[0][0],
                                exact=True)
        rng = np.random.default_rng(seed)
        for _ in range(400):
            a = int(rng.integers(3))
            obs, reward, _, _, _ = single.step(a)
            vobs, vreward, _, _, _ = envs.step(np.array([a]))
            assert single._robot is not None
            if single._robot.world.collisions:  # type: ignore[attr-defined]
                break
            assert data_equivalence(obs, vobs[0], exact=True) and reward == vreward[0]
            compared += 1
    assert compared >= 100
    single.close()


def test_sub_world_i_is_the_one_world_env_seeded_seed_plus_i() -> None:
    envs, one = make(4, max_steps=50), make(1, max_steps=50)
    obs = envs.reset(seed=20)[0]
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 3, (30, 4))
    steps = [envs.step(a)[0] for a in actions]
    for i in range(4):
        assert data_equivalence(one.reset(seed=20 + i)[0][0], obs[i], exact=True)
        for k, a in enumerate(actions):
            assert data_equivalence(one.step(a[i:i + 1])[0][0], steps[k][i], exact=True)


def test_bad_options_and_actions_are_named() -> None:
    with pytest.raises(EnvOptionError, match="unknown option 'speed'"):
        make(2, speed=3)
    with pytest.raises(EnvOptionError, match="autoreset_mode"):
        make(2, autoreset_mode="Sometimes")
    envs = make(2)
    with pytest.raises(RuntimeError, match="reset"):
        envs.step(np.array([0, 1]))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=r"2 whole numbers in 0\.\.2"):
        envs.step(np.array([0, 3]))


def test_sb3_vec_env_hands_over_the_final_observation_and_seeds_as_sb3_does() -> None:
    """SB3's VecEnv contract over the batched worlds: seed(s) then reset() is the vector
    env's reset(seed=s); at truncation done is set, the terminal observation is the episode's
    last and the returned one the next episode's first."""
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    from controller.experiments.rl_vector_sb3 import SB3VectorEnv

    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VectorEnv(make(2))
    sb3 = SB3VectorEnv(make(3, max_steps=3, autoreset_mode=AutoresetMode.SAME_STEP))
    reference = make(3, max_steps=3, autoreset_mode=AutoresetMode.SAME_STEP)
    assert isinstance(sb3, VecEnv) and sb3.get_attr("render_mode") == [None] * 3
    sb3.seed(5)
    assert data_equivalence(sb3.reset(), reference.reset(seed=5)[0], exact=True)
    actions = np.array([0, 1, 2])
    for k in range(3):
        obs, reward, dones, infos = sb3.step(actions)
        ref = reference.step(actions)
        assert reward.dtype == np.float32 and np.allclose(reward, ref[1])
        assert dones.tolist() == [k == 2] * 3
        if k == 2:
            assert all(info["TimeLimit.truncated"] for info in infos)
            for i, info in enumerate(infos):
                assert data_equivalence(info["terminal_observation"], ref[4]["final_obs"][i])
            assert data_equivalence(obs, ref[0], exact=True)
            assert not data_equivalence(obs, np.stack([i["terminal_observation"]
                                                       for i in infos]))


def test_reset_mask_resets_only_those_worlds_and_returned_data_is_not_reused() -> None:
    """Khepera II in the default arena (noisy IR): a world not reset keeps its observation
    and draws no noise, as SyncVectorEnv leaves a sub-env it does not reset alone."""
    envs = ArenaVectorEnv(2, arena="default", max_steps=50, config={"cs_source": "range"})
    first, _ = envs.reset(seed=7)
    kept = first.copy()
    for _ in range(3):
        obs, *_ = envs.step(np.array([1, 1]))
    assert data_equivalence(first, kept, exact=True)  # not written over by later steps
    before = obs.copy()
    again, info = envs.reset(options={"reset_mask": np.array([False, True])})
    assert info["_session_seed"].tolist() == [False, True]
    assert data_equivalence(again[0], before[0], exact=True)  # world 0 not reset
    assert envs._t.tolist() == [3, 0]
    state = envs.world.rngs[0].bit_generator.state
    envs.reset(options={"reset_mask": np.array([False, True])})
    assert envs.world.rngs[0].bit_generator.state == state
    with pytest.raises(EnvOptionError, match="first reset"):
        make(2).reset(options={"reset_mask": np.array([True, False])})
