"""A reset and a step of the small-model env with the real solver."""

import math

import gymnasium as gym

ENV_ID = "tbi_env/TrackMaintenance-v0"


def test_env__reset_step_small_model():
    env = gym.make(ENV_ID, model="small")
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert terminated is True and truncated is False
    assert isinstance(reward, float) and math.isfinite(reward)
    assert reward == info["reward_cost"] + info["reward_comfort"] + info["reward_safety"]
    env.close()
