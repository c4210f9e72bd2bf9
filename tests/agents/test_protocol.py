"""agents.protocol: seed aggregation, tails, paired-vs-best, P(X > Y), learning curves (synthetic data)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agents import protocol as P
from agents.evaluation import EpisodeRecord
from tbi_env.envs.reward import REWARD_TERMS

LIMITS = {"carbody_acceleration_limit": 1.0, "unloading_ratio_limit": 0.6}


def rec(policy, k, ret, *, acc=0.5, ur=0.3):
    return EpisodeRecord(
        policy=policy,
        split="test",
        scenario=k,
        episode_return=float(ret),
        n_passages=1,
        maintenance_cost_eur=0.0,
        **dict.fromkeys(REWARD_TERMS, 0.0),
        carbody_acceleration_max=acc,
        unloading_ratio_max=ur,
        carbody_exceedances=int(acc > LIMITS["carbody_acceleration_limit"]),
        unloading_exceedances=int(ur > LIMITS["unloading_ratio_limit"]),
        wheel_jumps=0,
        speed_kmh=200.0,
        actions="000",
    )


def recs(policy, returns, **kw):
    return [rec(policy, k, r, **kw) for k, r in enumerate(returns)]


# ---- CVaR -------------------------------------------------------------------------------------------
def test_cvar_hand_computed():
    x = [5.0, -1.0, 2.0, 3.0, 4.0, 6.0, 7.0, 8.0, 9.0, 10.0]
    assert P.cvar(x) == -1.0  # n = 10: the single worst value
    assert P.cvar(np.arange(20.0)) == 0.5  # n = 20: mean of the two worst (0, 1)
    assert P.cvar(np.arange(30.0)) == 1.0  # 0.1 * 30 = 3.0000000000000004 in floating point: still 3 values
    assert P.cvar(np.arange(15.0)) == pytest.approx((0.0 + 0.5 * 1.0) / 1.5)  # k = 1.5: fractional weight
    assert P.cvar([3.0, 1.0, 2.0]) == 1.0  # alpha n < 1: the minimum
    assert P.cvar([4.0, 1.0, 2.0, 3.0], alpha=0.5) == 1.5
    assert P.cvar([4.0, 1.0, 2.0, 3.0], alpha=1.0) == 2.5  # the whole mean
    # vectorised along the last axis, as the bootstrap needs
    np.testing.assert_allclose(P.cvar(np.array([np.arange(20.0), np.arange(20.0) + 1]), axis=-1), [0.5, 1.5])


@pytest.mark.parametrize("alpha", [0.0, -0.1, 1.5, True, "0.1"])
def test_cvar_rejects_bad_alpha(alpha):
    with pytest.raises(ValueError, match="alpha"):
        P.cvar([1.0, 2.0], alpha=alpha)


# ---- probability of improvement -------------------------------------------------------------------
def test_probability_of_improvement_hand_computed():
    # one task, x = (1, 2, 3), y = (1, 1, 4): x > y pairs: 2>1, 2>1, 3>1, 3>1 = 4; ties 1=1, 1=1 -> 2 * 1/2
    assert P.probability_of_improvement([[1.0], [2.0], [3.0]], [[1.0], [1.0], [4.0]]) == pytest.approx(5 / 9)
    # one run per task: per task 1, 1/2 (tie) or 0; averaged over tasks
    assert P.probability_of_improvement([1.0, 2.0, 3.0, 4.0], [0.0, 2.0, 5.0, 3.0]) == pytest.approx(2.5 / 4)
    assert P.probability_of_improvement([1.0, 1.0], [1.0, 1.0]) == 0.5
    # symmetry: P(X > Y) + P(Y > X) = 1
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(5, 7)).round(1), rng.normal(size=(3, 7)).round(1)
    assert P.probability_of_improvement(x, y) + P.probability_of_improvement(y, x) == pytest.approx(1.0)


def test_probability_of_improvement_shape_errors():
    with pytest.raises(ValueError, match="same number of tasks"):
        P.probability_of_improvement(np.zeros((2, 3)), np.zeros((2, 4)))
    with pytest.raises(ValueError, match="NaN"):
        P.probability_of_improvement([np.nan, 1.0], [0.0, 1.0])


def test_probability_of_improvement_agrees_with_rliable():
    metrics = pytest.importorskip("rliable.metrics")
    rng = np.random.default_rng(1)
    x = rng.normal(size=(5, 12)).round(1)  # rounded: ties occur
    y = rng.normal(0.2, size=(4, 12)).round(1)
    y[:, 0] = x[:4, 0]  # a task with shared values
    assert P.probability_of_improvement(x, y) == pytest.approx(
        float(metrics.probability_of_improvement(x, y))
    )
    z = x[:1].copy()
    assert P.probability_of_improvement(z, z) == pytest.approx(
        float(metrics.probability_of_improvement(z, z))
    )


# ---- seeds ----------------------------------------------------------------------------------------
def _study():
    r = []
    r += recs("do-nothing", [0.0, -10.0, -2.0, -4.0])
    r += recs("oracle", [0.0, -2.0, 0.0, -2.0])
    r += recs("rule", [-1.0, -6.0, -1.0, -4.0])
    r += recs("ppo:0", [0.0, -8.0, -1.0, -3.0])
    r += recs("ppo:1", [-1.0, -4.0, -1.0, -2.0])
    r += recs("ppo:2", [0.0, -6.0, 0.0, -2.0])
    return r


def test_seed_table_rows_and_across_seed_mean():
    t = P.seed_table(_study(), {"ppo": ["ppo:0", "ppo:1", "ppo:2"]}, n_resamples=500)
    ppo = t["ppo"]
    assert ppo["n_seeds"] == 3 and ppo["n_scenarios"] == 4
    means = [row["mean_return"] for row in ppo["seeds"]]
    assert means == [-3.0, -2.0, -2.0]
    # do-nothing mean -4, oracle mean -1: score 100 (R + 4) / 3
    assert [row["score"] for row in ppo["seeds"]] == pytest.approx([100 / 3, 200 / 3, 200 / 3])
    assert [row["cvar10_return"] for row in ppo["seeds"]] == [-8.0, -4.0, -6.0]
    assert [row["iqm_return"] for row in ppo["seeds"]] == [-2.0, -1.5, -1.0]  # trims one of four at each end
    a = ppo["across_seeds"]["mean_return"]
    assert a["estimate"] == pytest.approx(-7 / 3)
    assert a["std"] == pytest.approx(np.std(means, ddof=1))
    assert -3.0 <= a["low"] <= a["estimate"] <= a["high"] <= -2.0  # a bootstrap over the three seeds
    assert ppo["across_seeds"]["score"]["estimate"] == pytest.approx(500 / 9)
    md = P.format_seed_table(t)
    assert "| ppo | ppo:1 | -2.000 |" in md and "mean of 3 seeds" in md
    # the same seed gives the same numbers
    assert P.seed_table(_study(), {"ppo": ["ppo:0", "ppo:1", "ppo:2"]}, n_resamples=500) == t


def test_seed_table_without_anchors_and_bad_groups():
    r = [x for x in _study() if x.policy != "oracle"]
    t = P.seed_table(r, {"ppo": ["ppo:0"]}, n_resamples=200)
    assert t["ppo"]["seeds"][0]["score"] is None and t["ppo"]["across_seeds"]["score"] is None
    a = t["ppo"]["across_seeds"]["mean_return"]
    assert a["estimate"] == a["low"] == a["high"] == -3.0 and a["std"] == 0.0
    with pytest.raises(ValueError, match="more than once"):
        P.seed_table(r, {"a": ["ppo:0"], "b": ["ppo:0"]})
    with pytest.raises(ValueError, match="no records"):
        P.seed_table(r, {"a": ["ppo:9"]})
    with pytest.raises(ValueError, match="other scenarios"):
        P.seed_table([*r, rec("ppo:3", 0, 0.0)], {"a": ["ppo:0", "ppo:3"]})


# ---- tails ----------------------------------------------------------------------------------------
def test_exceedance_magnitudes_hand_computed():
    r = [rec("p", 0, 0, acc=0.5, ur=0.7), rec("p", 1, 0, acc=1.5, ur=0.9), rec("p", 2, 0, acc=1.25, ur=0.6)]
    e = P.exceedance_magnitudes(r, LIMITS)
    a, u = e["carbody_acceleration"], e["unloading_ratio"]
    assert a["n_exceeded"] == 2 and a["rate"] == pytest.approx(2 / 3)
    assert a["mean_excess_where_exceeded"] == pytest.approx((0.5 + 0.25) / 2)
    assert a["mean_excess"] == pytest.approx(0.75 / 3)
    assert u["n_exceeded"] == 2  # 0.6 is at the limit, not above
    assert u["mean_excess_where_exceeded"] == pytest.approx((0.1 + 0.3) / 2)
    none = P.exceedance_magnitudes([rec("p", 0, 0)], LIMITS)
    assert none["carbody_acceleration"]["mean_excess_where_exceeded"] == 0.0
    with pytest.raises(ValueError, match="unloading_ratio_limit"):
        P.exceedance_magnitudes(r, {"carbody_acceleration_limit": 1.0})


def test_tail_table():
    rows = P.tail_table(_study(), LIMITS, policies=["rule", "ppo:0"], n_resamples=300)
    assert [r["policy"] for r in rows] == ["rule", "ppo:0"]
    assert rows[0]["cvar10_return"]["estimate"] == -6.0 and rows[1]["cvar10_return"]["estimate"] == -8.0
    assert rows[0]["mean_return"]["estimate"] == -3.0
    assert rows[0]["cvar10_return"]["low"] >= -6.0  # no resample has a worse tail than the worst value
    assert "CVaR10" in P.format_tail_table(rows)


# ---- paired against the best baseline ---------------------------------------------------------------
def test_paired_vs_best():
    res = P.paired_vs_best(
        _study(),
        baselines=["do-nothing", "rule"],
        groups={"ppo": ["ppo:0", "ppo:1", "ppo:2"]},
        n_resamples=400,
    )
    assert res["best_baseline"] == "rule" and res["best_mean_return"] == -3.0
    rows = {r["policy"]: r for r in res["rows"]}
    assert "rule" not in rows and set(rows) == {"do-nothing", "oracle", "ppo:0", "ppo:1", "ppo:2"}
    # ppo:1 - rule per scenario: 0, +2, 0, +2 -> mean +1; P = (1/2 + 1 + 1/2 + 1) / 4
    assert rows["ppo:1"]["mean_difference"]["estimate"] == pytest.approx(1.0)
    assert rows["ppo:1"]["probability_of_improvement"]["estimate"] == pytest.approx(0.75)
    assert rows["ppo:1"]["win_rate"] == 0.5 and rows["ppo:1"]["loss_rate"] == 0.0
    # ppo:0 - rule: +1, -2, 0, +1
    assert rows["ppo:0"]["mean_difference"]["estimate"] == pytest.approx(0.0)
    assert rows["ppo:0"]["probability_of_improvement"]["estimate"] == pytest.approx(2.5 / 4)
    (m,) = res["methods"]
    assert m["mean_difference_over_seeds"]["estimate"] == pytest.approx((0.0 + 1.0 + 1.0) / 3)
    # seeds as runs: per scenario the fraction of seeds above rule (ties 1/2)
    per_task = [(1 + 0.5 + 1) / 3, (0 + 1 + 0.5) / 3, (0.5 + 0.5 + 1) / 3, (1 + 1 + 1) / 3]
    assert m["probability_of_improvement"] == pytest.approx(np.mean(per_task)) == pytest.approx(0.75)
    assert m["probability_of_improvement_ci"]["estimate"] == pytest.approx(np.mean(per_task))
    assert (
        min(per_task)
        <= m["probability_of_improvement_ci"]["low"]
        <= m["probability_of_improvement_ci"]["high"]
    )
    assert "Against the best baseline, rule" in P.format_paired_vs_best(res)


# ---- learning curves ------------------------------------------------------------------------------
def _fake_run(folder, *, seed, timesteps, returns, episode_ends_s, t_start=1000.0):
    (folder / "eval").mkdir(parents=True)
    res = np.array(returns, dtype=float)
    np.savez(
        folder / "eval" / "evaluations.npz",
        timesteps=np.array(timesteps),
        results=res,
        ep_lengths=np.ones_like(res, dtype=int),
    )
    (folder / "monitor").mkdir()
    # two training envs, one-passage episodes; env 1 started 1 s after env 0 (the earlier t_start counts)
    for i, ends in enumerate(episode_ends_s):
        lines = ["#" + json.dumps({"t_start": t_start + i, "env_id": "x"}), "r,l,t"]
        lines += [f"-1.0,1,{t - i:.6f}" for t in ends]  # t: seconds since the file's own t_start
        (folder / "monitor" / f"train_{i}.monitor.csv").write_text("\n".join(lines) + "\n")
    (folder / "monitor" / "eval_0.monitor.csv").write_text("#" + json.dumps({"t_start": 0.0}) + "\nr,l,t\n")
    (folder / "config.yml").write_text(f"seed: {seed}\nenv_id: x\n")


def test_read_run_steps_and_wall_time(tmp_path):
    # env 0 ends episodes at 1, 3, 5, 7 s; env 1 at 2, 4, 6, 8 s: step n is done at n s
    _fake_run(
        tmp_path / "s0",
        seed=7,
        timesteps=[2, 4, 8],
        returns=[[-4.0, -2.0], [-2.0, -2.0], [-1.0, -1.0]],
        episode_ends_s=[[1.0, 3.0, 5.0, 7.0], [2.0, 4.0, 6.0, 8.0]],
    )
    c = P.read_run(tmp_path / "s0")
    assert c.seed == 7 and c.run == "s0"
    np.testing.assert_array_equal(c.steps, [2, 4, 8])
    np.testing.assert_allclose(c.wall_s, [2.0, 4.0, 8.0])
    np.testing.assert_allclose(c.returns, [-3.0, -2.0, -1.0])
    np.testing.assert_allclose(c.score((-3.0, -1.0)), [0.0, 50.0, 100.0])
    with pytest.raises(ValueError, match="R100 > R0"):
        c.score((-1.0, -3.0))


def test_read_run_errors(tmp_path):
    with pytest.raises(ValueError, match="evaluations.npz"):
        P.read_run(tmp_path)
    (tmp_path / "eval").mkdir()
    np.savez(tmp_path / "eval" / "evaluations.npz", timesteps=np.array([1, 2]), results=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="do not match"):
        P.read_run(tmp_path)


def test_aggregate_curves_median_and_iqr(tmp_path):
    ends = [[1.0, 3.0, 5.0, 7.0], [2.0, 4.0, 6.0, 8.0]]
    for s, rets in enumerate(([-4.0, -2.0, -1.0], [-3.0, -3.0, -1.0], [-2.0, -1.0, 0.0])):
        _fake_run(
            tmp_path / f"s{s}", seed=s, timesteps=[2, 4, 8], returns=[[v] for v in rets], episode_ends_s=ends
        )
    curves = [P.read_run(tmp_path / f"s{s}") for s in range(3)]
    agg = P.aggregate_curves(curves, x="steps")
    assert agg["grid"] == [2.0, 4.0, 8.0] and agg["n_runs"] == 3 and not agg["normalised"]
    assert agg["median"] == [-3.0, -2.0, -1.0]
    assert agg["q25"] == [-3.5, -2.5, -1.0] and agg["q75"] == [-2.5, -1.5, -0.5]
    wall = P.aggregate_curves(curves, x="wall", anchors=(-4.0, 0.0), n_points=3)
    assert wall["grid"] == [2.0, 5.0, 8.0] and wall["normalised"]
    # at 5 s (step 5: a quarter of the way from step 4 to 8): scores interpolated, median of the three
    s5 = sorted(
        100 * (np.interp(5.0, [2, 4, 8], r) + 4) / 4 for r in ([-4, -2, -1], [-3, -3, -1], [-2, -1, 0])
    )
    assert wall["median"][1] == pytest.approx(s5[1])
    out = P.write_curves_csv(agg, tmp_path / "curves.csv")
    lines = out.read_text().splitlines()
    assert lines[0] == "steps,median,q25,q75,n_runs" and lines[1] == "2,-3,-3.5,-2.5,3"
    with pytest.raises(ValueError, match="'steps' or 'wall'"):
        P.aggregate_curves(curves, x="time")


def test_plot_curves(tmp_path):
    pytest.importorskip("matplotlib")
    _fake_run(
        tmp_path / "s0", seed=0, timesteps=[2, 4], returns=[[-2.0], [-1.0]], episode_ends_s=[[1, 3], [2, 4]]
    )
    c = P.read_run(tmp_path / "s0")
    p = P.plot_curves([P.aggregate_curves([c]), P.aggregate_curves([c], x="wall")], tmp_path / "curves.png")
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ---- the seed study (agents.seed_study): training and benchmark replaced by fakes ----------------------
def test_seed_study_end_to_end_with_fakes(tmp_path, capsys):
    from agents import seed_study as S
    from agents.evaluation import write_csv

    calls = []

    def fake_train(argv):
        calls.append(argv)
        s, out = int(argv[argv.index("--seed") + 1]), tmp_path / "study" / argv[argv.index("--seed") + 1]
        assert argv[argv.index("--out") + 1] == str(out)
        rets = [[-4.0 + s], [-2.0 + s], [-1.0 + s]]
        _fake_run(out, seed=s, timesteps=[2, 4, 8], returns=rets, episode_ends_s=[[1, 3, 5, 7], [2, 4, 6, 8]])
        (out / "final_model.zip").write_bytes(b"not a model")
        return 0

    def fake_benchmark(*, policies, ppo, out, **kw):
        assert kw["seed"] == 3 and kw["scenarios"] == [0, 1, 2, 3]
        r = recs("do-nothing", [0.0, -10.0, -2.0, -4.0]) + recs("oracle", [0.0, -2.0, 0.0, -2.0])
        r += recs("threshold", [-1.0, -6.0, -1.0, -4.0])
        for path, rets in zip(ppo, ([0.0, -8.0, -1.0, -3.0], [-1.0, -4.0, -1.0, -2.0]), strict=True):
            r += recs(f"ppo:{Path(path).parent.name}/final_model", rets, acc=1.5)
        write_csv(r, Path(out) / "episodes.csv")
        return {"meta": {"limits": LIMITS}}

    argv = [
        "--seeds", "0-1", "--total-steps", "64", "--out", str(tmp_path / "study"), "--scenarios", "0-3",
        "--baselines", "do-nothing,threshold,oracle", "--seed", "3", "--n-resamples", "200", "--no-plot",
        "--env-kwargs", '{"model": "small"}',
    ]  # fmt: skip
    args = S.build_parser().parse_args(argv)
    assert S.run_from_args(args, train_main=fake_train, run_benchmark=fake_benchmark, log=lambda m: None) == 0
    assert [c[:4] for c in calls] == [["--seed", "0", "--out", str(tmp_path / "study" / "0")]] + [
        ["--seed", "1", "--out", str(tmp_path / "study" / "1")]
    ]
    assert "--total-steps" in calls[0] and calls[0][calls[0].index("--total-steps") + 1] == "64"
    assert json.loads(calls[0][calls[0].index("--env-kwargs") + 1]) == {"model": "small"}
    rep = json.loads((tmp_path / "study" / "protocol.json").read_text())
    assert [r["mean_return"] for r in rep["seeds"]["ppo"]["seeds"]] == [-3.0, -2.0]
    assert rep["seeds_oracle_subset"]["ppo"]["across_seeds"]["score"]["estimate"] == pytest.approx(50.0)
    assert rep["paired_vs_best"]["best_baseline"] == "threshold"  # the oracle is no baseline
    tails = {r["policy"]: r for r in rep["tails"]}
    assert (
        tails["ppo:0/final_model"]["exceedance"]["carbody_acceleration"]["mean_excess_where_exceeded"] == 0.5
    )
    # learning curves of the two runs: median of (-4, -3), (-2, -1), (-1, 0)
    assert rep["curves"][0]["median"] == [-3.5, -1.5, -0.5] and rep["curves"][1]["x"] == "wall"
    assert (tmp_path / "study" / "curves_steps.csv").is_file() and (
        tmp_path / "study" / "protocol.md"
    ).is_file()
    assert "Against the best baseline, threshold" in capsys.readouterr().out
    # a second run trains nothing: the finished runs of these seeds are kept
    calls.clear()
    assert S.run_from_args(args, train_main=fake_train, run_benchmark=fake_benchmark, log=lambda m: None) == 0
    assert calls == []


def test_seed_study_counts_fitted_policies_among_the_baselines(tmp_path):
    """--fitted goes to the benchmark; the fitted policy competes for the best baseline of paired-vs-best."""
    from agents import seed_study as S
    from agents.evaluation import write_csv

    def fake_train(argv):
        out = tmp_path / "study" / argv[argv.index("--seed") + 1]
        _fake_run(out, seed=0, timesteps=[2, 4], returns=[[-4.0], [-2.0]], episode_ends_s=[[1, 3], [2, 4]])
        (out / "final_model.zip").write_bytes(b"not a model")
        return 0

    seen = {}

    def fake_benchmark(*, policies, ppo, out, fitted, **kw):
        seen["fitted"] = fitted
        r = recs("do-nothing", [0.0, -10.0, -2.0, -4.0]) + recs("threshold", [-1.0, -6.0, -1.0, -4.0])
        r += recs("fitted:threshold-fitted", [-0.5, -3.0, -1.0, -2.0])
        r += recs(f"ppo:{Path(ppo[0]).parent.name}/final_model", [0.0, -8.0, -1.0, -3.0])
        write_csv(r, Path(out) / "episodes.csv")
        return {"meta": {"limits": LIMITS, "fitted": ["fitted:threshold-fitted"]}}

    argv = [
        "--seeds", "0", "--out", str(tmp_path / "study"), "--scenarios", "0-3", "--baselines",
        "do-nothing,threshold", "--fitted", str(tmp_path / "f.json"), "--n-resamples", "200", "--no-plot",
    ]  # fmt: skip
    args = S.build_parser().parse_args(argv)
    assert S.run_from_args(args, train_main=fake_train, run_benchmark=fake_benchmark, log=lambda m: None) == 0
    assert seen["fitted"] == [str(tmp_path / "f.json")]
    rep = json.loads((tmp_path / "study" / "protocol.json").read_text())
    assert rep["paired_vs_best"]["best_baseline"] == "fitted:threshold-fitted"


def test_seed_study_refuses_bad_arguments(tmp_path, capsys):
    from agents import seed_study as S

    assert S.main(["--seeds", "0-1", "--baselines", "nope", "--out", str(tmp_path / "x")]) == 2
    assert "unknown policies ['nope']" in capsys.readouterr().err
    assert S.main(["--n-resamples", "5", "--out", str(tmp_path / "x")]) == 2
    with pytest.raises(SystemExit):
        S.main(["--curve-anchors", "1,0"])
    assert not (tmp_path / "x").exists()

    def failing(argv):
        return 2

    args = S.build_parser().parse_args(["--seeds", "0", "--out", str(tmp_path / "y")])
    with pytest.raises(RuntimeError, match="training seed 0 failed"):
        S.run_from_args(args, train_main=failing, run_benchmark=None, log=lambda m: None)


@pytest.mark.slow
def test_seed_study_real_tiny_budget(tmp_path):
    """Two seeds of a 128-step training on the small model, benchmarked on four test scenarios (~35 s)."""
    from agents import seed_study as S

    out = tmp_path / "study"
    argv = [
        "--seeds", "0-1", "--total-steps", "32", "--n-envs", "2", "--eval-freq", "32", "--eval-episodes", "2",
        "--env-kwargs", '{"model": "small"}', "--baselines", "do-nothing,threshold", "--scenarios", "0-3",
        "--no-reference", "--n-workers", "1", "--n-resamples", "200", "--no-progress", "--no-plot",
        "--out", str(out),
    ]  # fmt: skip
    assert S.main(argv) == 0
    rep = json.loads((out / "protocol.json").read_text())
    assert [r["policy"] for r in rep["seeds"]["ppo"]["seeds"]] == ["ppo:0/final_model", "ppo:1/final_model"]
    assert rep["seeds"]["ppo"]["n_scenarios"] == 4
    assert rep["paired_vs_best"]["best_baseline"] in ("do-nothing", "threshold")
    steps = rep["curves"][0]
    assert steps["n_runs"] == 2 and steps["grid"][-1] == 128.0  # one rollout of 2 envs x 64 steps
    assert (out / "curves_wall.csv").is_file() and (out / "benchmark" / "episodes.csv").is_file()


def test_benchmark_protocol_option(tmp_path, capsys):
    """``agents.benchmark --protocol`` adds protocol.md / .json; without it nothing new is written."""
    from agents import benchmark as B

    common = [
        "--policies", "do-nothing,threshold", "--n-scenarios", "3", "--env-kwargs", '{"model": "small"}',
        "--no-reference", "--n-workers", "1", "--no-plot", "--no-progress",
    ]  # fmt: skip
    assert B.main([*common, "--out", str(tmp_path / "plain")]) == 0
    assert not (tmp_path / "plain" / "protocol.md").exists()
    assert B.main([*common, "--out", str(tmp_path / "p"), "--protocol"]) == 0
    rep = json.loads((tmp_path / "p" / "protocol.json").read_text())
    assert rep["seeds"] is None and [r["policy"] for r in rep["tails"]] == ["do-nothing", "threshold"]
    assert rep["paired_vs_best"]["best_baseline"] in ("do-nothing", "threshold")
    assert "CVaR10" in capsys.readouterr().out
    plain = json.loads((tmp_path / "plain" / "summary.json").read_text())["results"]
    with_p = json.loads((tmp_path / "p" / "summary.json").read_text())["results"]
    assert plain == with_p  # the benchmark's own numbers do not change
