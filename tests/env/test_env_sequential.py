"""Sequential mode (passages > 1): deterioration between passages, treated bands restored, termination."""

from __future__ import annotations

import numpy as np
import pytest

from tbi_env.envs.maintenance import LEAVE, TAMP


def test_sequential__three_passages_deteriorate_and_terminate(make_small):
    env = make_small(passages=3)
    n = env.n_bands
    obs, info = env.reset(options={"scenario": 2})
    assert obs.shape == (2 * n + 2,) and env.observation_space.contains(obs)
    assert env.observation_names[n + 1 :] == [f"years_since_{b[0]:g}-{b[1]:g}m" for b in env.bands] + [
        "passages_left"
    ]
    years0 = env.years_since_treated
    rates = env._rates.copy()
    interval = env.deterioration.interval_years
    action = [LEAVE, TAMP] + [LEAVE] * (n - 2)
    speeds = []
    for p in range(3):
        rms_before = env.band_rms_true_mm
        sample_before = env.spectral_sample
        obs, reward, term, trunc, info = env.step(action)
        speeds.append(info["speed_kmh"])
        assert info["passage"] == p and trunc is False and term is (p == 2)
        assert reward == info["reward_cost"] + info["reward_comfort"] + info["reward_safety"]
        after = info["band_rms_true_after_mm"]
        growth = np.exp(rates * interval)
        # untreated bands: RMS grows by exp(b * dt) exactly, phases unchanged
        untreated = np.array(action) == LEAVE
        np.testing.assert_allclose(
            env.band_rms_true_mm[untreated], (rms_before * growth)[untreated], rtol=1e-9
        )
        np.testing.assert_array_equal(env.spectral_sample.turns, sample_before.turns)
        # treated band: restored (reduced) first, then one interval of growth
        assert after[1] <= rms_before[1]
        np.testing.assert_allclose(env.band_rms_true_mm[1], after[1] * growth[1], rtol=1e-9)
        phys = env.decode_observation(obs)
        assert phys["passages_left"] == pytest.approx(2 - p, rel=1e-6)
    years = env.years_since_treated
    np.testing.assert_allclose(years[0], years0[0] + 3 * interval)
    np.testing.assert_allclose(years[1], interval)
    assert len(set(speeds)) == 3  # a new train (speed) per passage


def test_sequential__episode_reproducible_from_scenario(make_small):
    def run():
        env = make_small(passages=2)
        env.reset(options={"scenario": 4, "split": "train"})
        out = []
        for _ in range(2):
            o, r, *_ = env.step([1, 2, 0, 0, 0, 0, 0, 0])
            out.append((o.tobytes(), r))
        return out

    assert run() == run()
