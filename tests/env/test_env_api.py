"""Gymnasium/SB3 API conformance of TrackMaintenance-v0 on the small model."""

from __future__ import annotations

import json
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import tbi_env

ENV_ID = "tbi_env/TrackMaintenance-v0"

# Warnings the checkers may emit that are not defects of this env (each with the reason):
ALLOWED_WARNINGS = (
    # SB3's checker notes that the observation space is not normalised to [-1, 1]; ours is a documented
    # [0, x] scaling of physical values (Box bounds are finite, float32, about unit range).
    "symmetric and normalized",
    # Gymnasium's passive checker asks for a float reward etc. only; nothing else is allowed.
)


def _unexpected(records) -> list[str]:
    return [
        f"{r.category.__name__}: {r.message}"
        for r in records
        if not any(a in str(r.message) for a in ALLOWED_WARNINGS)
    ]


def test_registration__both_id_forms_make_the_env():
    for env_id in (ENV_ID, "tbi_env:" + ENV_ID):
        env = gym.make(env_id, model="small")
        assert isinstance(env.unwrapped, tbi_env.envs.TrackMaintenanceEnv)
        env.close()


def test_spec__serialises_to_json():
    env = gym.make(ENV_ID, model="small")
    text = env.spec.to_json()
    spec = gym.envs.registration.EnvSpec.from_json(text)
    assert spec.id == ENV_ID and json.loads(text)["kwargs"]["model"] == "small"
    env.close()


def test_default_kwargs__are_plain_json_values():
    import inspect

    sig = inspect.signature(tbi_env.envs.TrackMaintenanceEnv.__init__)
    defaults = {k: p.default for k, p in sig.parameters.items() if p.default is not inspect.Parameter.empty}
    # plain JSON values only (lists, not tuples): each default survives a JSON round trip unchanged
    for k, v in defaults.items():
        assert json.loads(json.dumps(v)) == v and not isinstance(v, tuple), k


def test_check_env__gymnasium_passes_without_unexpected_warnings():
    from gymnasium.utils.env_checker import check_env

    env = gym.make(ENV_ID, model="small")
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not _unexpected(rec), _unexpected(rec)
    env.close()


def test_check_env__stable_baselines3_passes_without_unexpected_warnings():
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(ENV_ID, model="small")
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        check_env(env, warn=True)
    assert not _unexpected(rec), _unexpected(rec)
    env.close()


def _rollout(seed: int, action) -> tuple:
    env = gym.make(ENV_ID, model="small")
    obs0, info0 = env.reset(seed=seed)
    obs1, rew, term, trunc, info1 = env.step(action)
    env.close()
    return obs0, info0, obs1, rew, term, trunc, info1


def _assert_same(a, b, path="") -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), path
        for k in a:
            _assert_same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), path
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), path
    else:
        assert type(a) is type(b) and a == b, (path, a, b)


def test_same_seed__identical_observation_reward_and_info():
    action = [1, 2, 0, 2, 0, 0, 1, 0]
    r1, r2 = _rollout(7, action), _rollout(7, action)
    for a, b in zip(r1, r2, strict=True):
        _assert_same(a, b)
    r3 = _rollout(8, action)
    assert not np.array_equal(r1[0], r3[0])


def test_step__types_terminated_and_info_keys():
    obs0, info0, obs, rew, term, trunc, info = _rollout(3, [0] * 8)
    assert term is True and trunc is False and type(rew) is float
    assert obs.dtype == np.float32 and obs.shape == (9,)
    for key in (
        "reward_cost",
        "reward_comfort",
        "reward_safety",
        "maintenance_cost_eur",
        "cost",
        "carbody_acceleration_max",
        "unloading_ratio_max",
        "contact_lost",
        "summary",
        "speed_kmh",
        "band_rms_true_mm",
        "band_rms_true_after_mm",
        "action",
        "scenario",
        "passage",
        "solver_failed",
        "failure_reason",
    ):
        assert key in info, key
    assert type(info["contact_lost"]) is bool and type(info["solver_failed"]) is bool
    assert info["summary"]["carbody_acceleration_max"] == info["carbody_acceleration_max"]
    assert info["maintenance_cost_eur"] == 0.0 and info["reward_cost"] == 0.0
    assert info0["scenario"]["split"] == "train"


def test_reward__equals_the_python_sum_of_its_terms_exactly(make_small):
    env = make_small()
    for seed, action in ((1, [0] * 8), (2, [1] * 8), (3, [2, 1, 0, 2, 1, 0, 2, 1])):
        env.reset(seed=seed)
        _, reward, _, _, info = env.step(action)
        terms = {k: v for k, v in info.items() if k.startswith("reward_")}
        assert set(terms) == {"reward_cost", "reward_comfort", "reward_safety"}
        assert reward == sum(terms.values())
        assert reward == info["reward_cost"] + info["reward_comfort"] + info["reward_safety"]


def test_reward_from_summary__reproduces_step(make_small):
    env = make_small()
    env.reset(options={"scenario": 4})
    action = [1, 2, 2, 0, 0, 0, 0, 0]
    state = env.np_random.bit_generator.state
    expected = env.reward_from_summary(None, action)  # failure branch: documented penalty
    assert expected[1]["reward_safety"] == -env.reward_fn.divergence_penalty
    _, reward, _, _, info = env.step(action)
    r2, terms = env.reward_from_summary(info["summary"], action)
    assert r2 == reward and terms == {k: info[k] for k in terms}
    assert env.np_random.bit_generator.state == state


@pytest.mark.parametrize(
    "action, match",
    [
        ([0] * 7, r"shape \(8,\)"),
        ([[0] * 8], r"shape \(8,\)"),
        ([0, 0, 0, 3, 0, 0, 0, 0], r"out of range at band index\(es\) \[3\]"),
        ([0, -1, 0, 0, 0, 0, 0, 0], "out of range"),
        ([0.5, 0, 0, 0, 0, 0, 0, 0], "non-integer"),
        ([float("nan")] + [0] * 7, "finite"),
        (["a"] * 8, "integers"),
        (None, "integers"),
    ],
)
def test_step__bad_action_refused_with_clear_error(make_small, action, match):
    env = make_small()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)
    # the env is still usable after a refused action
    _, _, term, _, _ = env.step(np.zeros(8, dtype=np.int64))
    assert term is True


def test_step__integral_floats_and_numpy_ints_accepted(make_small):
    env = make_small()
    env.reset(seed=0)
    assert env._action_codec.decode(np.array([1.0, 2.0, 0, 0, 0, 0, 0, 0])).tolist() == [
        1,
        2,
        0,
        0,
        0,
        0,
        0,
        0,
    ]
    assert env._action_codec.decode(np.array([1, 2, 0, 0, 0, 0, 0, 0], dtype=np.int8)).dtype == np.int64


def test_step__before_reset_and_after_end_raise(make_small):
    env = make_small()
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0] * 8)
    env.reset(seed=0)
    env.step([0] * 8)
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0] * 8)


def test_close__twice_is_safe():
    env = gym.make(ENV_ID, model="small")
    env.reset(seed=0)
    env.close()
    env.close()


def test_constructor__bad_arguments_refused():
    E = tbi_env.envs.TrackMaintenanceEnv
    with pytest.raises(ValueError, match="passages"):
        E(model="small", passages=0)
    with pytest.raises(ValueError, match="contiguous"):
        E(model="small", bands=[[0.1, 1.0], [2.0, 5.0]])
    with pytest.raises(ValueError, match="sample_dx_m"):
        E(model="small", sample_dx_m=0.2)
    with pytest.raises(ValueError, match="speed_range_kmh"):
        E(model="small", speed_range_kmh=[400.0, 200.0])
    with pytest.raises(ValueError, match="unknown field"):
        E(model="small", reward_fn={"comfort_wieght": 1.0})
    with pytest.raises(ValueError, match="tamp_residual"):
        E(model="small", maintenance={"tamp_residual": 1.5})
    with pytest.raises(ValueError, match="render_mode"):
        E(model="small", render_mode="human")


def test_solver_failure__ends_episode_cleanly_with_flag_and_penalty(make_small, monkeypatch):
    from tbi_env.physics.errors import DivergenceError

    def diverging(**kwargs):
        raise DivergenceError("state blew up", step=12, time=0.012)

    env = make_small()
    env.reset(seed=0)
    monkeypatch.setattr(tbi_env, "simulate", diverging, raising=False)
    obs, reward, term, trunc, info = env.step([1, 0, 0, 0, 0, 0, 0, 0])
    assert term is True and trunc is False and env.observation_space.contains(obs)
    assert info["solver_failed"] is True and "DivergenceError" in info["failure_reason"]
    assert info["reward_safety"] == -env.reward_fn.divergence_penalty and info["reward_comfort"] == 0.0
    assert reward == sum(info[k] for k in ("reward_cost", "reward_comfort", "reward_safety"))
    assert math.isnan(info["unloading_ratio_max"]) and info["summary"] == {}


def test_custom_reward_fn__injected_object_is_used(make_small):
    calls = []

    def reward(**kw):
        calls.append(kw)
        return -1.0, {"reward_cost": -0.25, "reward_comfort": -0.25, "reward_safety": -0.5}

    env = make_small(reward_fn=reward)
    env.reset(seed=0)
    _, r, _, _, info = env.step([0] * 8)
    assert r == -1.0 and info["reward_safety"] == -0.5 and calls[0]["maintenance_cost_eur"] == 0.0
