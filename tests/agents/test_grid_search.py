"""Grid search logic against brute force on a tiny made-up problem (no env needed)."""

import math

import numpy as np
import pytest

from agents.baselines import GRIND, TAMP
from agents.grid_search import (
    DEFAULT_GRID,
    GridResult,
    grid_points,
    grid_search,
    threshold_policy_from_params,
)

LIMITS = np.array([0.05, 0.8, 1.0, 1.2])
METHODS = (GRIND, TAMP, TAMP, TAMP)
COST = np.array([0.0, 0.3, 0.4, 0.4, 0.4])  # per treated band (index: band + 1; 0 for leave)


def fake_return(rms_mm, speed_kmh, action):
    """A made-up episode return: cost of treating, penalty on what is left, worse with speed."""
    a = np.asarray(action)
    residual = np.where(a == 0, rms_mm, 0.3 * rms_mm)
    weights = np.array([20.0, 1.0, 1.0, 1.0])
    cost = float(np.sum(np.where(a > 0, 0.35, 0.0)))
    return -cost - float(np.sum(weights * residual**2)) * (speed_kmh / 300.0) ** 2


def test_grid_points__product_in_order():
    pts = grid_points({"a": (1, 2), "b": (3, 4, 5)})
    assert pts == [
        {"a": 1, "b": 3},
        {"a": 1, "b": 4},
        {"a": 1, "b": 5},
        {"a": 2, "b": 3},
        {"a": 2, "b": 4},
        {"a": 2, "b": 5},
    ]
    assert len(grid_points()) == 8 * 5 * 3
    with pytest.raises(ValueError, match="empty"):
        grid_points({"a": ()})


def test_grid_search__matches_brute_force(layout, make_obs):
    rng = np.random.default_rng(0)
    rms = rng.uniform(0.0, 2.0, size=(12, 4)) * np.array([0.05, 1.0, 1.0, 1.0])
    speed = rng.uniform(200.0, 400.0, size=12)
    obs = {k: make_obs(rms[k], speed[k])[0] for k in range(12)}
    calls = []

    def evaluate(pairs):
        calls.append(list(pairs))
        return [fake_return(rms[k], speed[k], a) for k, a in pairs]

    res = grid_search(lambda p: threshold_policy_from_params(layout, LIMITS, METHODS, p), obs, evaluate)

    # brute force: every grid point, every scenario, the policy's action through the return function
    brute = []
    for p in grid_points(DEFAULT_GRID):
        pol = threshold_policy_from_params(layout, LIMITS, METHODS, p)
        brute.append(np.mean([fake_return(rms[k], speed[k], pol.predict(obs[k])[0]) for k in range(12)]))
    best = int(np.argmax(brute))
    assert res.best_params == grid_points(DEFAULT_GRID)[best]
    assert res.best_mean_return == pytest.approx(brute[best])
    np.testing.assert_allclose([r["mean_return"] for r in res.table], brute)
    # one evaluate call, each distinct (scenario, action) once
    assert len(calls) == 1 and len(set(calls[0])) == len(calls[0]) == res.n_evaluations
    assert res.n_evaluations < 120 * 12


def test_grid_result__json_roundtrip_with_inf(layout, tmp_path):
    from agents.grid_search import load_result, save_result

    r = GridResult(
        best_params={"scale_tamp": math.inf, "scale_grind": 1.0, "speed_exponent": 0.7},
        best_mean_return=-1.5,
        table=[{"scale_tamp": math.inf, "mean_return": -1.5}],
        n_evaluations=3,
        scenarios=[0, 1],
    )
    back = load_result(save_result(r, tmp_path / "g.json"))
    assert back.best_params == r.best_params and back.table == r.table


def test_threshold_from_params__scales_grind_and_tamp_bands(layout):
    params = {"scale_tamp": 2.0, "scale_grind": math.inf, "speed_exponent": 0.0}
    pol = threshold_policy_from_params(layout, LIMITS, METHODS, params)
    np.testing.assert_allclose(pol.limits_at(None, 1)[0], [math.inf, 1.6, 2.0, 2.4])
    with pytest.raises(ValueError, match="unknown grid parameter"):
        threshold_policy_from_params(layout, LIMITS, METHODS, {"scale": 1.0})


@pytest.mark.parametrize("version", [0, 1])
def test_eval_pairs__batched_route_gives_the_env_step_returns(fast_env_kwargs, monkeypatch, version):
    """Single-passage episodes: the simulate_batch route equals env.step, bit for bit (validation
    scenario 0 loses contact for every action, 3 keeps it; several batches). v1: scored with the standard
    metrics, as its step scores them."""
    import agents.grid_search as gs
    from agents.evaluation import make_eval_env

    monkeypatch.setattr(gs, "PAIRS_PER_BATCH", 3)
    pairs = [(0, (0, 0, 0)), (3, (0, 2, 2)), (0, (2, 2, 2)), (3, (1, 0, 0)), (5, (0, 0, 0))]
    fast_env_kwargs = {**fast_env_kwargs, **({"version": 1} if version else {})}
    env = make_eval_env(fast_env_kwargs)
    try:
        stepped = gs._stepped_returns(env, "validation", pairs)
        batched = gs._batched_returns(env, "validation", pairs)
    finally:
        env.close()
    assert batched == stepped
    assert gs._eval_pairs((fast_env_kwargs, "validation", pairs)) == stepped


def test_eval_pairs__several_passages_step_the_env(fast_env_kwargs, monkeypatch):
    import agents.grid_search as gs

    def fail(*args, **kwargs):
        raise AssertionError("the batched route is for single-passage episodes only")

    monkeypatch.setattr(gs, "_batched_returns", fail)
    out = gs._eval_pairs(({**fast_env_kwargs, "passages": 2}, "validation", [(3, (0, 2, 2))]))
    assert len(out) == 1 and np.isfinite(out[0])
