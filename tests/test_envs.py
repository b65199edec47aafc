"""aara/ICubTabletop-v0: registration, spaces, the Gymnasium checker, reset options."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import aara.envs
from aara.envs import ENV_ID, ICubTabletopEnv, register_envs


@pytest.fixture(scope="module")
def env():
    from world_fixtures import shared_world

    e = ICubTabletopEnv(render_mode="rgb_array", world=shared_world())
    yield e


def test_registered_once():
    assert ENV_ID in gym.registry
    register_envs()
    register_envs()
    assert gym.registry[ENV_ID].max_episode_steps == 3000
    assert gym.registry[ENV_ID].entry_point == "aara.envs:ICubTabletopEnv"


def test_passes_the_gymnasium_checker():
    e = gym.make(ENV_ID, render_mode="rgb_array")
    try:
        check_env(e.unwrapped, skip_render_check=False)
    finally:
        e.close()


def test_spaces(env):
    assert env.action_space == gym.spaces.MultiDiscrete([4, 2])
    space = env.observation_space
    assert space["image"].shape == (240, 320, 3) and space["image"].dtype == np.uint8
    assert space["joints"].shape == (8,)
    assert space["abstractions"].shape == (390,)


def test_reset_places_the_balls_and_step_acts(env):
    obs, info = env.reset(seed=0, options={"green": "POS3", "blue": "POS1"})
    assert env.observation_space.contains(obs)
    assert info["balls"]["green"]["where"] == "POS3"
    assert info["balls"]["blue"]["where"] == "POS1"
    assert len(info["balls"]["green"]["position"]) == 3
    assert info["arm"] == {"nearest": "POS5", "target": "POS5", "settled": True}
    obs, reward, terminated, truncated, info = env.step(np.array([0, 1]))
    assert reward == 0.0 and not terminated and not truncated
    assert info["arm"]["target"] == "POS1" and info["hand"]["target"] == "closed"
    assert info["time"] == pytest.approx(0.1)
    obs, info = env.reset()
    assert info["balls"]["green"]["where"] == "POS1" and info["balls"]["blue"]["where"] == "out"
    img = env.render()
    assert img.shape == (480, 640, 3)


@pytest.mark.parametrize("action", [[4, 0], [0, 2], [0], [-1, 0], [0, 1, 0]])
def test_bad_actions_are_refused(env, action):
    env.reset()
    with pytest.raises(ValueError):
        env.step(action)


def test_bad_options_are_refused(env):
    with pytest.raises(ValueError):
        env.reset(options={"red": "POS1"})
    with pytest.raises(ValueError):
        env.reset(options={"green": "POS2"})


def test_make_by_module_path_and_truncation():
    e = gym.make("aara.envs:" + ENV_ID, max_episode_steps=3)
    try:
        e.reset(seed=1)
        truncated = [e.step(e.action_space.sample())[3] for _ in range(3)]
        assert truncated == [False, False, True]
    finally:
        e.close()
    assert aara.envs.MAX_EPISODE_STEPS == 3000
