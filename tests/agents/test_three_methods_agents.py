"""The agents with a third maintenance method (``maintenance="three-methods"``): everything derives from the
env's MaintenanceModel (baselines, grid search, oracle, PPO prior)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from _oracle_helpers import n_changing_treatments

from agents.baselines import (
    ObservationLayout,
    RandomPolicy,
    TreatEverythingPolicy,
    baselines_from_env,
    env_policy_defaults,
)
from agents.evaluation import make_eval_env
from agents.grid_search import DEFAULT_GRID, default_grid, grid_points, threshold_policy_from_params
from agents.oracle import band_responses, n_choices_of, oracle_search

STONEBLOW = 3


@pytest.fixture
def env3(fast_env_kwargs):
    e = make_eval_env({**fast_env_kwargs, "maintenance": "three-methods"})
    yield e
    e.close()


def test_layout_and_baselines__read_the_methods_from_the_env(env3):
    layout = ObservationLayout.from_env(env3)
    assert layout.methods == ("leave", "grind", "tamp", "stoneblow") and layout.method_codes == (1, 2, 3)
    d = env_policy_defaults(env3)
    # bands 1-5, 5-12, 12-30 m: stone-blowing (3-70 m, the same centre residual as tamping) leaves the least
    assert d["methods"] == (STONEBLOW, STONEBLOW, STONEBLOW)
    pols = baselines_from_env(env3)
    obs, _ = env3.reset(options={"scenario": 0})
    te = pols["treat-everything"]
    assert te.predict(obs)[0].tolist() == [3, 3, 3] and te.describe()["methods"] == ["stoneblow"] * 3
    _, r, _, _, info = env3.step(te.predict(obs)[0])
    assert info["cost"]["cost_stoneblow_eur"] > 0 and math.isfinite(r)
    # the random baseline draws every code of the four, and only those
    rnd = RandomPolicy(layout, seed=1)
    batch = np.repeat(obs[None, :], 64, axis=0) * np.linspace(0.5, 1.5, 64, dtype=np.float32)[:, None]
    acts = rnd.predict(batch)[0]
    assert set(np.unique(acts).tolist()) == {0, 1, 2, 3}
    with pytest.raises(ValueError, match="3 \\(stoneblow\\)"):
        TreatEverythingPolicy(layout, methods=[4, 3, 3])


def test_grid__has_a_parameter_per_method(env3):
    layout = ObservationLayout.from_env(env3)
    grid = default_grid(layout.methods)
    assert list(grid) == ["scale_tamp", "scale_grind", "scale_stoneblow", "speed_exponent"]
    assert grid["scale_stoneblow"] == DEFAULT_GRID["scale_tamp"]
    assert default_grid() == DEFAULT_GRID and list(default_grid()) == list(DEFAULT_GRID)  # v0 unchanged
    assert len(grid_points(grid)) == 8 * 5 * 8 * 3
    d = env_policy_defaults(env3)
    pol = threshold_policy_from_params(
        layout,
        d["limits_mm"],
        (1, 2, 3),
        {"scale_grind": 2.0, "scale_tamp": 0.5, "scale_stoneblow": math.inf},
    )
    assert pol.scale.tolist() == [2.0, 0.5, math.inf]
    with pytest.raises(ValueError, match="scale_stoneblow"):
        threshold_policy_from_params(layout, d["limits_mm"], (1, 2, 3), {"scale_mill": 1.0})


def test_oracle__equals_brute_force_over_all_16_actions(two_band_env_kwargs):
    env = make_eval_env({**two_band_env_kwargs, "maintenance": "three-methods"})
    try:
        assert n_choices_of(env) == 4
        brute = {}
        for a in itertools.product(range(4), repeat=2):
            env.reset(options={"scenario": 0, "split": "validation"})
            _, r, _, _, _ = env.step(np.array(a))
            brute[a] = r
        env.reset(options={"scenario": 0, "split": "validation"})
        br = band_responses(env)
        assert br.delta.shape[:2] == (2, 4) and br.n_linear_solves == 2 + n_changing_treatments(env)
        res = oracle_search(env)
        best = max(brute, key=brute.get)
        assert res.action == best and res.reward == brute[best]  # the same solve as env.step, bit for bit
        assert res.n_candidates == 16 and res.n_linear_solves == br.n_linear_solves and res.proven
    finally:
        env.close()


def test_ppo_leave_prior__k_logits_per_band(fast_env_kwargs):
    torch = pytest.importorskip("torch")
    from gymnasium import spaces
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.ppo import set_leave_prior

    kw = {**fast_env_kwargs, "maintenance": "three-methods"}
    venv = DummyVecEnv([lambda: make_eval_env(kw)])
    try:
        model = PPO("MlpPolicy", venv, n_steps=8, batch_size=8, seed=0, device="cpu")
        set_leave_prior(model, 0.7)
        obs = np.stack([venv.envs[0].reset(options={"scenario": k})[0] for k in range(3)])
        dist = model.policy.get_distribution(torch.as_tensor(obs))
        probs = torch.stack([d.probs for d in dist.distribution], dim=1).detach().numpy()  # (3, n_bands, 4)
        assert probs.shape == (3, 3, 4)
        np.testing.assert_allclose(probs, np.broadcast_to([0.7, 0.1, 0.1, 0.1], probs.shape), atol=0.03)
        assert np.all(model.predict(obs, deterministic=True)[0] == 0)
    finally:
        venv.close()

    class _Stub:  # a mixed action space is refused
        class policy:  # noqa: N801
            action_net = torch.nn.Linear(4, 11)

        action_space = spaces.MultiDiscrete([4, 3, 4])

    with pytest.raises(ValueError, match="MultiDiscrete"):
        set_leave_prior(_Stub(), 0.7)
