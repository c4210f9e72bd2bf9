"""DiscreteActions: Discrete(k) over a list of MultiDiscrete actions of the track-maintenance env."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

from tbi_env.envs.wrappers import DiscreteActions

ENV_ID = "tbi_env/TrackMaintenance-v0"
KW = {"model": "small", "bands": [[0.5, 5.0], [5.0, 30.0]], "sample_dx_m": 0.1, "dt": 1e-3}
ACTIONS = [[0, 0], [2, 1], [1, 2]]


@pytest.fixture
def env():
    e = gym.make(ENV_ID, **KW)
    yield e
    e.close()


def test_maps_indices_to_the_actions(env):
    w = DiscreteActions(env, ACTIONS)
    assert w.action_space == gym.spaces.Discrete(3)
    for i, a in enumerate(ACTIONS):
        assert w.action(i).tolist() == a
        assert w.action(np.int64(i)).dtype == env.action_space.dtype
        w.reset(options={"scenario": 1, "split": "validation"})
        _, r, _, _, info = w.step(i)
        assert info["action"] == a
        env.reset(options={"scenario": 1, "split": "validation"})
        _, r_direct, _, _, _ = env.step(np.array(a))
        assert r == r_direct


def test_passes_the_gymnasium_env_checker(env):
    from gymnasium.utils.env_checker import check_env

    w = DiscreteActions(env.unwrapped, ACTIONS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the env's own (documented) warnings are tested elsewhere
        check_env(w, skip_render_check=True)


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        ([[0, 3]], "outside the action space"),
        ([[0, 0, 0]], "shape"),
        ([], "shape"),
        ([[0, 1], [0, 1]], "distinct"),
        ([[0.5, 1.0]], "integers"),
    ],
)
def test_bad_actions_raise_clear_errors(env, actions, message):
    with pytest.raises(ValueError, match=message):
        DiscreteActions(env, actions)


def test_bad_index_and_space(env):
    w = DiscreteActions(env, ACTIONS)
    for bad in (3, -1, 1.5, [0]):
        with pytest.raises(ValueError, match="integer in 0..2"):
            w.action(bad)
    with pytest.raises(TypeError, match="MultiDiscrete"):
        DiscreteActions(w, ACTIONS)
