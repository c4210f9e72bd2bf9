"""Baselines fitted on full-feedback data (agents.fitted): planted tables, JSON round trips, the CLI."""

import json

import numpy as np
import pytest

from agents import fitted as FT
from agents.baselines import ThresholdPolicy
from agents.full_feedback import action_index
from agents.oracle import all_actions


def _obs(make_obs, rng, n, speed=300.0):
    rms = rng.uniform(0.05, 3.0, size=(n, 4))
    return make_obs(rms, speed), rms


def test_best_constant_action__is_the_argmax_of_the_mean():
    rng = np.random.default_rng(1)
    r = rng.normal(size=(50, 27))
    r[:, 5] += 1.0
    i, mean = FT.best_constant_action(r)
    brute = [sum(r[s, a] for s in range(50)) / 50 for a in range(27)]
    assert i == int(np.argmax(brute)) and i == 5
    assert np.allclose(mean, brute, rtol=1e-12)
    with pytest.raises(ValueError, match="finite"):
        FT.best_constant_action(np.array([[0.0, np.nan]]))
    with pytest.raises(ValueError, match="shape"):
        FT.best_constant_action(np.zeros(3))


def test_reduced_action_set__brute_force():
    rng = np.random.default_rng(2)
    r = rng.normal(size=(30, 12))
    r[:, 3] -= 10  # never best
    for tol in (0.0, 0.3):
        got = FT.reduced_action_set(r, tol=tol, always=(0,))
        brute = {0} | {a for s in range(30) for a in range(12) if r[s, a] >= r[s].max() - tol}
        assert got.tolist() == sorted(brute)
    assert 3 not in FT.reduced_action_set(r, always=())
    with pytest.raises(ValueError, match="tol"):
        FT.reduced_action_set(r, tol=-1.0)


def test_reward_table__unknown_entries_capped_at_the_best_known():
    from types import SimpleNamespace

    r = np.array([[-1.0, -2.0, 0.5, -3.0], [-1.0, -0.5, -4.0, 0.0]])
    exact = np.array([[True, True, False, False], [False, True, True, False]])
    solved = np.array([[False, False, False, False], [False, False, False, True]])
    ds = SimpleNamespace(rewards=r, known=exact | solved)
    capped = FT.reward_table(ds)
    assert capped.tolist() == [[-1.0, -2.0, -1.0, -3.0], [-1.0, -0.5, -4.0, 0.0]]
    assert np.array_equal(FT.reward_table(ds, unknown="estimate"), r)
    with pytest.raises(ValueError, match="unknown must be"):
        FT.reward_table(ds, unknown="zero")
    # the reduced set among the eligible (known) entries only
    assert FT.reduced_action_set(r, always=(), eligible=exact | solved).tolist() == [0, 3]


def test_fit_ridge__recovers_a_planted_linear_reward():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(400, 6)) * [1.0, 2.0, 0.5, 3.0, 1.0, 0.1]
    W = rng.normal(size=(6, 4))
    b = rng.normal(size=4)
    Y = b + X @ W + 1e-3 * rng.normal(size=(400, 4))
    fit = FT.fit_ridge(X, Y)
    # back on the raw features: W = coef / scale, intercept = ym - mean @ W
    w_raw = fit["coef"] / fit["scale"][:, None]
    b_raw = fit["intercept"] - fit["mean"] @ w_raw
    assert np.allclose(w_raw, W, atol=2e-3) and np.allclose(b_raw, b, atol=2e-3)
    assert fit["lam"] <= 1e-1  # little noise: a small penalty wins the cross-validation
    with pytest.raises(ValueError, match="n_folds"):
        FT.fit_ridge(X, Y, n_folds=1)
    with pytest.raises(ValueError, match="lambdas"):
        FT.fit_ridge(X, Y, lambdas=[0.0])


def _planted(rms):
    """Band b's reward: 0 if left while rms <= c_b, -1 if left above; -0.3 for the right method, -0.6 for the
    wrong one. Best: the right method exactly where rms > c_b."""
    c = np.array([0.5, 1.0, 1.5, 2.0])
    right = np.array([1, 2, 2, 1])
    acts = all_actions(4, 3)
    above = rms > c  # (n, 4)
    g = np.where(
        acts[None, :, :] == 0,
        -1.0 * above[:, None, :],
        np.where(acts[None, :, :] == right[None, None, :], -0.3, -0.6),
    )
    opt = np.where(above, right, 0)
    return g.sum(axis=2), acts, opt


def test_fit_reward_model__greedy_on_a_planted_reward(layout, make_obs):
    rng = np.random.default_rng(4)
    obs, rms = _obs(make_obs, rng, 600)
    # a reward linear in the features [o, o^2] for 9 actions
    feats = FT.observation_features(obs)
    W = rng.normal(size=(feats.shape[1], 9))
    r_small = feats @ W
    acts = np.zeros((9, 4), dtype=np.int64)
    acts[:, 0] = np.arange(9) % 3
    acts[:, 1] = np.arange(9) // 3
    pol = FT.fit_reward_model(layout, obs, r_small, acts, candidates=list(range(9)))
    pred, _ = pol.predict(obs)
    truth = acts[np.argmax(r_small, axis=1)]
    assert np.mean(np.all(pred == truth, axis=1)) > 0.97
    with pytest.raises(ValueError, match="do not fit"):
        FT.fit_reward_model(layout, obs[:10], r_small, acts)


def test_tune_threshold__finds_the_planted_rule(layout, make_obs):
    rng = np.random.default_rng(5)
    obs, rms = _obs(make_obs, rng, 500)
    r, acts, opt = _planted(layout.band_rms_mm(obs))
    pol = FT.tune_threshold(layout, obs, r, n_levels=64)
    assert isinstance(pol, ThresholdPolicy)
    a, _ = pol.predict(obs)
    got = r[np.arange(500), action_index(a, 3)].mean()
    best = r[np.arange(500), action_index(opt, 3)].mean()
    const = FT.best_constant_action(r)[1].max()
    assert got >= best - 0.05 and got > const + 0.3
    assert list(pol.methods) == [1, 2, 2, 1]
    with pytest.raises(ValueError, match="columns"):
        FT.tune_threshold(layout, obs, r[:, :10])


def test_json_round_trip__same_actions(layout, make_obs, tmp_path):
    rng = np.random.default_rng(6)
    obs, rms = _obs(make_obs, rng, 200)
    r, acts, _ = _planted(layout.band_rms_mm(obs))
    pols = [
        FT.ConstantActionPolicy(layout, acts[FT.best_constant_action(r)[0]]),
        FT.fit_reward_model(layout, obs, r, acts),
        FT.tune_threshold(layout, obs, r),
    ]
    for pol in pols:
        p = FT.save_policy(pol, tmp_path / f"{pol.name}.json", dataset={"sha256": "x"})
        back = FT.load_policy(p)
        assert type(back) is type(pol) and back.name == pol.name
        assert np.array_equal(back.predict(obs)[0], pol.predict(obs)[0])
        assert json.loads(p.read_text())["dataset"] == {"sha256": "x"}
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "something else"}))
    with pytest.raises(ValueError, match="not a fitted policy"):
        FT.load_policy(bad)
    with pytest.raises(ValueError, match="action must be"):
        FT.ConstantActionPolicy(layout, [0, 3, 0, 0])


def test_observation_limited_reference__out_of_fold(layout, make_obs):
    rng = np.random.default_rng(7)
    obs, rms = _obs(make_obs, rng, 200)
    r, acts, opt = _planted(layout.band_rms_mm(obs))
    ref = FT.observation_limited_reference(layout, obs, r, acts, n_folds=4)
    means = ref["out_of_fold_mean"]
    assert set(means) == {"best-constant", "ridge-greedy", "threshold-fitted"}
    assert ref["best_mean"] == max(means.values()) and means[ref["best"]] == ref["best_mean"]
    best = r[np.arange(200), action_index(opt, 3)].mean()
    assert all(v <= best + 1e-12 for v in means.values())  # no policy beats the per-scenario best
    assert means["threshold-fitted"] > means["best-constant"]


def test_fit_all_and_cli_on_a_real_dataset(tmp_path, two_band_env_kwargs, capsys):
    from agents import full_feedback as F

    p = F.generate_dataset(range(6), out=tmp_path / "d.npz", env_kwargs=two_band_env_kwargs, n_workers=1)
    assert FT.main([str(p), "--out", str(tmp_path / "fit"), "--folds", "2"]) == 0
    report = json.loads((tmp_path / "fit" / "report.json").read_text())
    assert report["n_scenarios_used"] == 6
    ds = F.load_dataset(p)
    known = ds.exact | ds.full_solved
    assert report["oracle_mean_best_known"] == pytest.approx(
        np.where(known, ds.rewards, -np.inf).max(1).mean()
    )
    for name in ("best-constant", "ridge-greedy", "threshold-fitted"):
        pol = FT.load_policy(tmp_path / "fit" / f"{name}.json")
        rows = action_index(pol.predict(ds.obs)[0], 3)
        table = FT.reward_table(ds)
        assert report["in_sample_mean"][name] == pytest.approx(table[np.arange(6), rows].mean())
        assert report["in_sample_mean"][name] <= report["oracle_mean_best_known"] + 1e-12
    assert 0 in report["reduced_action_set"]["indices"]
    assert "out-of-fold" in capsys.readouterr().out
    assert FT.main([str(p), "--out", str(tmp_path / "fit"), "--folds", "2", "--curve", "2,4"]) == 0
    cur = json.loads((tmp_path / "fit" / "report.json").read_text())["data_curve"]
    assert cur["held_out"] == 1 and cur["sizes"] == [2, 4] and len(cur["mean"]["ridge-greedy"]) == 2
    assert "data curve (1 held out) ridge-greedy" in capsys.readouterr().out
    assert FT.main([str(p), "--out", str(tmp_path / "fit"), "--curve", "2,x"]) == 2
    assert FT.main([str(p), "--out", str(tmp_path / "fit"), "--curve", "2,6"]) == 2
    assert FT.main([str(p), "--out", str(tmp_path / "fit"), "--folds", "1"]) == 2
    assert FT.main([str(tmp_path / "missing.npz"), "--out", str(tmp_path / "fit")]) == 2


def test_data_curve__nested_fits_scored_on_the_held_out_part(layout, make_obs):
    rng = np.random.default_rng(8)
    obs, rms = _obs(make_obs, rng, 300)
    r, acts, opt = _planted(layout.band_rms_mm(obs))
    cur = FT.data_curve(layout, obs, r, acts, sizes=[4, 30, 240], seed=3)
    assert cur["held_out"] == 60 and cur["sizes"] == [4, 30, 240]
    perm = np.random.default_rng(3).permutation(300)
    test, pool = perm[:60], perm[60:]
    # independently: the threshold rule tuned on the 240 scenarios, scored on the 60
    pol = FT.tune_threshold(layout, obs[pool], r[pool])
    rows = action_index(pol.predict(obs[test])[0], 3)
    assert cur["mean"]["threshold-fitted"][-1] == r[test, rows].mean()
    best = r[test, action_index(opt[test], 3)].mean()
    assert cur["oracle_mean_best_known"] == pytest.approx(best)  # the planted optimum is the row maximum
    assert cur["do_nothing_mean"] == r[test, 0].mean()
    # the planted rule is learnable: more data helps the threshold and the ridge fit and no fit beats the best
    for name in ("threshold-fitted", "ridge-greedy"):
        assert cur["mean"][name][-1] > cur["mean"][name][0]
        assert max(cur["mean"][name]) <= best + 1e-12
    assert cur["mean"]["threshold-fitted"][-1] >= best - 0.05


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"sizes": []}, "non-empty"),
        ({"sizes": [10, 20.5]}, "integers"),
        ({"sizes": [True, 10]}, "integers"),
        ({"sizes": [10, 10]}, "increase"),
        ({"sizes": [1]}, "increase"),
        ({"sizes": [41]}, "within 2..40"),
        ({"sizes": [10], "held_out": 1.0}, "fraction"),
        ({"sizes": [10], "held_out": 0.001}, "leaves 0 held out"),
    ],
)
def test_data_curve__bad_arguments(layout, make_obs, kw, message):
    rng = np.random.default_rng(9)
    obs, rms = _obs(make_obs, rng, 50)
    r, acts, _ = _planted(layout.band_rms_mm(obs))
    with pytest.raises(ValueError, match=message):
        FT.data_curve(layout, obs, r, acts, **kw)


def test_docstring_examples_hold():
    import doctest

    result = doctest.testmod(FT, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
