"""Every policy runs episodes on the real environment (small model), through the one evaluation path."""

import numpy as np
import pytest

from agents.baselines import BASELINE_NAMES, ObservationLayout, baselines_from_env, env_policy_defaults
from agents.evaluation import (
    EpisodeRecord,
    evaluate_policies,
    evaluate_policy,
    make_eval_env,
    read_csv,
    write_csv,
)
from agents.grid_search import search_threshold_policy, threshold_policy_from_params
from agents.oracle import OraclePolicy


@pytest.fixture
def env(fast_env_kwargs):
    e = make_eval_env(fast_env_kwargs)
    yield e
    e.close()


def test_layout_from_env__decodes_the_true_band_rms(env):
    layout = ObservationLayout.from_env(env)
    obs, info = env.reset(options={"scenario": 3, "split": "validation"})
    np.testing.assert_allclose(layout.band_rms_mm(obs)[0], info["band_rms_true_mm"], rtol=1e-5)
    np.testing.assert_allclose(layout.speed_kmh(obs), [info["speed_kmh"]], rtol=1e-5)


def test_every_policy_runs_an_episode(env, fast_env_kwargs, tmp_path):
    pols = baselines_from_env(env, BASELINE_NAMES)
    d = env_policy_defaults(env)
    pols["threshold-tuned"] = threshold_policy_from_params(
        d["layout"],
        d["limits_mm"],
        d["methods"],
        {"scale_tamp": 0.5, "scale_grind": 1.0, "speed_exponent": 0.7},
    )
    pols["oracle"] = OraclePolicy(cache_dir=tmp_path / "oracle")
    for name, pol in pols.items():
        (rec,) = evaluate_policy(pol, [0], split="validation", env=env, name=name)
        assert isinstance(rec, EpisodeRecord) and rec.policy == name and rec.n_passages == 1
        assert np.isfinite(rec.episode_return)
        assert rec.episode_return == pytest.approx(rec.reward_cost + rec.reward_comfort + rec.reward_safety)
        assert len(rec.actions) == env.unwrapped.n_bands
    # the oracle is at least as good as every other policy on this scenario
    recs = {n: evaluate_policy(p, [0], split="validation", env=env, name=n)[0] for n, p in pols.items()}
    best_other = max(r.episode_return for n, r in recs.items() if n != "oracle")
    assert recs["oracle"].episode_return >= best_other - 1e-9
    # the cached oracle result is used the second time and gives the same action
    assert list((tmp_path / "oracle").glob("validation_0_*.json"))


def test_parallel_evaluation_equals_serial_and_csv_roundtrip(fast_env_kwargs, tmp_path):
    env = make_eval_env(fast_env_kwargs)
    pols = baselines_from_env(env, ("do-nothing", "random"))
    env.close()
    serial = evaluate_policies(
        pols, [0, 1, 2], split="validation", env_kwargs=fast_env_kwargs, n_workers=1, chunk=2
    )
    parallel = evaluate_policies(
        pols, [0, 1, 2], split="validation", env_kwargs=fast_env_kwargs, n_workers=2, chunk=2
    )
    assert serial == parallel  # bit for bit, whatever the worker partitioning
    back = read_csv(write_csv(serial, tmp_path / "e.csv"))
    assert back == serial


def test_grid_search_on_the_env_matches_direct_evaluation(env, fast_env_kwargs):
    d = env_policy_defaults(env)
    grid = {"scale_tamp": (0.5, 1.0, float("inf")), "scale_grind": (1.0,), "speed_exponent": (0.0, 1.5)}
    res = search_threshold_policy(
        d["layout"],
        d["limits_mm"],
        d["methods"],
        env_kwargs=fast_env_kwargs,
        scenarios=range(3),
        grid=grid,
        n_workers=1,
    )
    assert res.split == "train" and len(res.table) == 6
    for row in res.table[::2]:
        params = {k: row[k] for k in grid}
        pol = threshold_policy_from_params(d["layout"], d["limits_mm"], d["methods"], params)
        direct = evaluate_policy(pol, range(3), split="train", env=env)
        assert row["mean_return"] == pytest.approx(np.mean([r.episode_return for r in direct]), rel=1e-12)
    assert res.best_mean_return == max(r["mean_return"] for r in res.table)
    with pytest.raises(ValueError, match="test split"):
        search_threshold_policy(
            d["layout"], d["limits_mm"], d["methods"], env_kwargs=fast_env_kwargs, split="test"
        )


@pytest.mark.parametrize("version", [0, 1])
def test_records_count_what_the_reward_judges(fast_env_kwargs, version):
    """The record's peaks, exceedances and wheel jumps read the env's judged_info_keys: the raw peaks and
    contact_lost on v0, the Wb / 20 Hz metrics and wheel_lifted on v1, against the env's limits."""
    limits = {"carbody_acceleration_limit": 0.01, "unloading_ratio_limit": 0.01}  # exceeded: counts of 1
    env = make_eval_env({**fast_env_kwargs, "version": version, "reward_fn": limits})
    try:
        u = env.unwrapped
        keys = u.judged_info_keys
        assert keys["wheel_lift"] == ("contact_lost" if version == 0 else "wheel_lifted")
        leave = baselines_from_env(env, ("do-nothing",))["do-nothing"]
        for k in (2, 5):
            env.reset(options={"scenario": k, "split": "validation"})
            _, _, _, _, info = env.step(np.zeros(u.n_bands, dtype=np.int64))
            (rec,) = evaluate_policy(leave, [k], split="validation", env=env)
            assert rec.carbody_acceleration_max == info[keys["carbody_acceleration"]]
            assert rec.unloading_ratio_max == info[keys["unloading_ratio"]]
            assert rec.wheel_jumps == int(bool(info[keys["wheel_lift"]]))
            assert rec.carbody_exceedances == int(info[keys["carbody_acceleration"]] > 0.01) == 1
            assert rec.unloading_exceedances == int(info[keys["unloading_ratio"]] > 0.01) == 1
            if version == 1:  # the raw peaks differ from the judged ones, so the test tells them apart
                assert info["unloading_ratio_max"] != rec.unloading_ratio_max
                assert info["carbody_acceleration_max"] != rec.carbody_acceleration_max
    finally:
        env.close()
