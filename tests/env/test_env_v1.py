"""TrackMaintenance-v1: standard metrics, their reward, the calibrated network; v0 unchanged beside it."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import tbi_env  # noqa: F401  (registers the ids)
from tbi_env.envs import TrackMaintenanceEnv
from tbi_env.envs.metrics import METRIC_KEYS
from tbi_env.envs.reward import RewardFn, StandardRewardFn
from tbi_env.envs.scenarios_v1 import CalibratedScenarioGenerator, load_network, network_preset_names

V0, V1 = "tbi_env/TrackMaintenance-v0", "tbi_env/TrackMaintenance-v1"
SMALL = {"model": "small"}
ACTION = [1, 2, 0, 0, 0, 0, 0, 0]


def _make(env_id=V1, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # gymnasium: "v0 is out of date"
        return gym.make(env_id, **{**SMALL, **kw})


def test_v1__is_registered_with_v0s_spaces_and_the_v1_parts():
    e0, e1 = _make(V0), _make(V1)
    assert e1.spec.kwargs["version"] == 1 and e1.spec.to_json()
    assert e1.action_space == e0.action_space and e1.observation_space == e0.observation_space
    u = e1.unwrapped
    assert u.version == 1 and isinstance(u.reward_fn, StandardRewardFn) and u.metrics is not None
    assert isinstance(u.scenario_generator, CalibratedScenarioGenerator)
    assert u.scenario_generator.speed_range_kmh == (250.0, 350.0)
    assert (
        e0.unwrapped.version == 0
        and e0.unwrapped.metrics is None
        and type(e0.unwrapped.reward_fn) is RewardFn
    )


def test_v0__is_not_called_out_of_date_now_that_v1_exists():
    import subprocess
    import sys

    code = "import gymnasium as gym, tbi_env; gym.make('tbi_env/TrackMaintenance-v0', model='small')"
    r = subprocess.run(
        [sys.executable, "-W", "default", "-c", code], capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert "out of date" not in r.stderr, r.stderr


def test_v1__passes_gymnasium_and_sb3_check_env():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = _make()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*symmetric and normalized.*")
        check_env(env.unwrapped)
        sb3_check_env(env, warn=True)


def test_v1__step_info_has_raw_and_filtered_metrics_and_the_reward_is_their_function():
    env = _make()
    obs, info0 = env.reset(options={"scenario": 4, "split": "test"})
    assert info0["scenario"] == {"split": "test", "index": 4, "version": 3}
    assert 250.0 <= info0["speed_kmh"] <= 350.0
    _, reward, term, trunc, info = env.step(ACTION)
    assert term and not trunc and not info["solver_failed"]
    for k in (*METRIC_KEYS, "carbody_acceleration_max", "unloading_ratio_max", "contact_lost"):
        assert k in info, k
    assert info["summary"]["separation_max"] is not None  # the raw lift stays in the summary
    assert info["unloading_ratio_filtered_max"] < info["unloading_ratio_max"]  # filtering removes peaks
    terms = env.unwrapped.reward_terms
    assert reward == sum(info[k] for k in terms)
    total, t = StandardRewardFn()(info["summary"], info["cost"])
    assert total == reward and all(info[f"reward_{n}"] == v for n, v in t.items())
    a_w = info["carbody_acceleration_weighted_max"]
    assert info["reward_comfort"] == pytest.approx(-30.0 * 10.0 * (a_w / 1.3) ** 2, rel=1e-12)  # k w_c (.)^2


def test_v1__deterministic_per_seed_and_apart_from_v0s_scenarios():
    def roll(env_id, seed):
        env = _make(env_id)
        obs0, info0 = env.reset(seed=seed)
        obs1, r, *_, info = env.step(ACTION)
        return obs0, r, info0["scenario"], {k: info.get(k) for k in METRIC_KEYS}

    a, b = roll(V1, 7), roll(V1, 7)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1] and a[2] == b[2] and a[3] == b[3]
    c = roll(V0, 7)
    assert c[2]["version"] == 2 and a[2]["version"] == 3
    assert not np.array_equal(a[0], c[0])
    assert all(v is None for v in c[3].values())  # v0: no metric keys in info


def test_v0_with_metrics__reward_unchanged_metrics_added():
    plain, extra = _make(V0), _make(V0, metrics="standard")
    o1, _ = plain.reset(options={"scenario": 2})
    o2, _ = extra.reset(options={"scenario": 2})
    np.testing.assert_array_equal(o1, o2)
    _, r1, _, _, i1 = plain.step(ACTION)
    _, r2, _, _, i2 = extra.step(ACTION)
    assert r1 == r2 and i1["reward_safety"] == i2["reward_safety"]
    assert set(METRIC_KEYS) <= set(i2) and not set(METRIC_KEYS) & set(i1)


def test_v1__native_vector_env_gives_the_scalar_envs_steps():
    vec = gym.make_vec(V1, num_envs=2, vectorization_mode="vector_entry_point", **SMALL)
    vobs, _ = vec.reset(seed=3)
    acts = np.array([ACTION, [0] * 8])
    _, vr, _, _, vinfo = vec.step(acts)
    for i in range(2):
        env = _make()
        obs, _ = env.reset(seed=3 + i)
        np.testing.assert_array_equal(obs, vobs[i])
        _, r, *_, info = env.step(acts[i])
        assert r == vr[i]
        assert info["carbody_acceleration_weighted_max"] == vinfo["carbody_acceleration_weighted_max"][i]
    vec.close()


def test_v1__arguments_and_reward_are_checked():
    with pytest.raises(ValueError, match="version must be 0 or 1"):
        TrackMaintenanceEnv(**SMALL, version=2)
    with pytest.raises(ValueError, match="unknown field"):
        TrackMaintenanceEnv(**SMALL, version=1, metrics={"bad": 1})
    env = TrackMaintenanceEnv(
        **SMALL, version=1, reward_fn={"comfort_weight": 5.0}, speed_range_kmh=[260, 270]
    )
    assert isinstance(env.reward_fn, StandardRewardFn) and env.reward_fn.comfort_weight == 5.0
    assert env.scenario_generator.speed_range_kmh == (260.0, 270.0)
    with pytest.raises(ValueError, match="belongs to 0 condition groups"):
        TrackMaintenanceEnv(**SMALL, version=1, bands=[[0.1, 1.0], [1.0, 150.0], [150.0, 400.0]])
    with pytest.raises(KeyError, match="filtered metrics"):
        StandardRewardFn()({"carbody_acceleration_max": 0.1}, {"maintenance_cost_eur": 0.0})
    total, terms = StandardRewardFn(exposure_scale=1)(None, {"maintenance_cost_eur": 1e4})
    assert terms == {"cost": -1.0, "comfort": 0.0, "safety": -25.0} and total == -26.0
    total, terms = StandardRewardFn()(None, {"maintenance_cost_eur": 1e4})  # k = 30: failure stays worst
    assert terms == {"cost": -1.0, "comfort": 0.0, "safety": -750.0} and total == -751.0
    s = {
        "carbody_acceleration_weighted_max": 1.3,
        "unloading_ratio_filtered_max": 0.8,
        "wheel_lifted": True,
        "wheel_lift_max": 5e-4,
    }
    _, terms = StandardRewardFn(exposure_scale=1)(s, {"maintenance_cost_eur": 0.0})
    assert terms["comfort"] == -10.0 and terms["safety"] == pytest.approx(-2.0 - 5.0)
    assert StandardRewardFn(exposure_scale=1)({**s, "wheel_lifted": False}, {"maintenance_cost_eur": 0.0})[1][
        "safety"
    ] == pytest.approx(-2.0)
    # the default k = 30 scales both exposure terms and leaves the cost
    total, terms = StandardRewardFn()(s, {"maintenance_cost_eur": 5e3})
    assert terms == pytest.approx({"cost": -0.5, "comfort": -300.0, "safety": -210.0}, rel=1e-12)
    assert total == sum(terms.values())
    assert StandardRewardFn().exposure_scale == 30.0
    for bad in (0, -1.0, math.inf, True, "30"):
        with pytest.raises(ValueError, match="exposure_scale"):
            StandardRewardFn(exposure_scale=bad)
    assert env.judged_info_keys == {
        "carbody_acceleration": "carbody_acceleration_weighted_max",
        "unloading_ratio": "unloading_ratio_filtered_max",
        "wheel_lift": "wheel_lifted",
    }
    assert TrackMaintenanceEnv(**SMALL).judged_info_keys == RewardFn.judged_info_keys


def test_network_preset__has_sources_and_the_documented_statistics():
    assert "network-v1" in network_preset_names()
    gen = load_network()
    assert gen.scenario_set_version == 3 and len(gen.sources) >= 5
    assert any("13848-5" in s for s in gen.sources) and any("1299/2014" in s for s in gen.sources)
    # the section factors of the longitudinal-level group: D1 SD ~ c_g * 0.98 mm (german-low)
    rng = np.random.default_rng(0)
    bands = [
        (0.1, 1.0),
        (1.0, 5.0),
        (5.0, 12.0),
        (12.0, 20.0),
        (20.0, 30.0),
        (30.0, 60.0),
        (60.0, 90.0),
        (90.0, 150.0),
    ]
    c = np.array([gen.draw_condition(rng, np.full(8, 0.2), 0.3, bands=bands).factors for _ in range(4000)])
    assert np.median(c[:, 0]) == pytest.approx(0.6, rel=0.05)
    d1 = 0.98 * np.exp(np.mean(np.log(c[:, 1:5]), axis=1))
    assert 0.07 < np.mean(d1 > 1.0) < 0.16 and np.mean(d1 > 1.5) < 0.03
    with pytest.raises(ValueError, match="needs the env's bands"):
        gen.draw_condition(rng, np.full(8, 0.2), 0.3)
    with pytest.raises(ValueError, match="preset name"):
        load_network("nope")
    with pytest.raises(ValueError, match="unknown field"):
        load_network(speed=3)
    assert load_network(speed_range_kmh=[260, 300]).speed_range_kmh == (260.0, 300.0)


def test_v1_sequential_mode_runs_with_the_calibrated_network():
    env = _make(passages=2)
    obs, info = env.reset(options={"scenario": 1})
    assert np.all(np.isfinite(obs))
    _, _, term, _, info = env.step([0] * 8)
    assert not term and not math.isnan(info["unloading_ratio_filtered_max"])
    _, _, term, _, _ = env.step([0] * 8)
    assert term


@pytest.mark.parametrize("env_id", [V0, V1])
def test_step_summary__scores_an_outside_solve_as_step_does(env_id):
    """A passage solved outside the env (simulate with passage_profile / passage_kwargs) scored through
    step_summary + reward_from_summary gives step's reward bit for bit (v1: the standard metrics joined);
    a solver failure gives None, which reward_from_summary scores as the divergence penalty."""
    from tbi_env.physics.errors import DivergenceError

    env = _make(env_id)
    u = env.unwrapped
    env.reset(options={"scenario": 2, "split": "test"})
    res = tbi_env.simulate(irregularity=u.passage_profile(ACTION), **u.passage_kwargs())
    summary = u.step_summary(res)
    assert (set(METRIC_KEYS) <= set(summary)) == (env_id == V1)
    r, terms = u.reward_from_summary(summary, ACTION)
    _, reward, _, _, info = env.step(ACTION)
    assert r == reward and terms == {k: info[k] for k in terms}
    assert u.step_summary(DivergenceError("diverged")) is None
    _, t_fail = u.reward_from_summary(None, ACTION)
    k = getattr(u.reward_fn, "exposure_scale", 1.0)  # v1: the failure's safety term is scaled too
    assert t_fail["reward_safety"] == -k * u.reward_fn.divergence_penalty
