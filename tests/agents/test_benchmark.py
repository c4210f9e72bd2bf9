"""The benchmark: table, CSV, JSON and plot on a few scenarios; aggregation against hand computation."""

import csv
import json

import numpy as np
import pytest

from agents.benchmark import _parse_scenarios, format_table, main, summarize_records
from agents.evaluation import CSV_FIELDS, EpisodeRecord


def _rec(policy, k, ret, cost=0.0, cb=0.5, ur=0.3, cbx=0, urx=0, jump=0):
    return EpisodeRecord(
        policy=policy,
        split="test",
        scenario=k,
        episode_return=ret,
        n_passages=1,
        maintenance_cost_eur=cost,
        reward_cost=-cost / 1e4,
        reward_comfort=0.0,
        reward_safety=ret + cost / 1e4,
        carbody_acceleration_max=cb,
        unloading_ratio_max=ur,
        carbody_exceedances=cbx,
        unloading_exceedances=urx,
        wheel_jumps=jump,
        speed_kmh=300.0,
        actions="000",
    )


def test_summarize__score_anchors_rates_and_cost():
    recs = []
    for k in range(4):
        recs += [
            _rec("do-nothing", k, -3.0 - k, urx=int(k < 2), jump=int(k == 0)),
            _rec("oracle", k, -1.0 - k, cost=5000.0),
            _rec("mid", k, -2.0 - k, cost=1000.0, cbx=1),
        ]
    s = {x.policy: x for x in summarize_records(recs, n_resamples=500)}
    assert s["do-nothing"].score.estimate == pytest.approx(0.0)
    assert s["oracle"].score.estimate == pytest.approx(100.0)
    assert s["mid"].score.estimate == pytest.approx(50.0)
    assert s["mid"].score.low == pytest.approx(50.0) and s["mid"].score.high == pytest.approx(
        50.0
    )  # exact shift
    assert s["do-nothing"].unloading_rate == 0.5 and s["do-nothing"].wheel_jump_rate == 0.25
    assert s["mid"].carbody_rate == 1.0 and s["mid"].mean_cost_eur == 1000.0
    assert (s["mid"].vs_zero.estimate, s["mid"].vs_zero.low, s["mid"].vs_zero.high) == pytest.approx(
        (1.0, 1.0, 1.0)
    )
    assert s["oracle"].mean_return.estimate == pytest.approx(-2.5)
    table = format_table(
        list(s.values()), limits={"carbody_acceleration_limit": 1.3, "unloading_ratio_limit": 0.8}
    )
    lines = table.splitlines()
    assert len(lines) == 2 + 3 and all(line.startswith("|") and line.endswith("|") for line in lines)
    assert all(line.count("|") == lines[0].count("|") for line in lines)
    assert "> 1.3 m/s²" in lines[0] and "| mid | -3.500 [" in table and "| +1.000 [+1.000, +1.000] |" in table
    assert "| car body acc. > 1.3 m/s² | unloading ratio > 0.8 | wheel jump |" in lines[0]
    # v1's judged quantities name the rate columns
    from tbi_env.envs.reward import StandardRewardFn

    v1 = format_table(
        list(s.values()),
        limits={"carbody_acceleration_limit": 1.3, "unloading_ratio_limit": 0.6},
        judged=StandardRewardFn.judged_info_keys,
    ).splitlines()[0]
    assert (
        "| car body acc. (Wb) > 1.3 m/s² | unloading ratio (20 Hz) > 0.6 | wheel lifted (height, duration) |"
        in v1
    )


def test_summarize__needs_common_scenarios():
    with pytest.raises(ValueError, match="common random numbers"):
        summarize_records([_rec("a", 0, -1.0), _rec("b", 1, -1.0)])


def test_summarize__no_score_without_anchors():
    (s,) = summarize_records([_rec("a", 0, -1.0), _rec("a", 1, -2.0)], n_resamples=200)
    assert s.score is None and "n/a" in format_table([s])


def test_parse_scenarios():
    assert _parse_scenarios("0-3,7, 9") == [0, 1, 2, 3, 7, 9]
    with pytest.raises(ValueError):
        _parse_scenarios(" , ")


def test_benchmark_cli__handful_of_scenarios(tmp_path, fast_env_kwargs, capsys):
    out = tmp_path / "bench"
    rc = main(
        [
            "--n-scenarios",
            "3",
            "--env-kwargs",
            json.dumps(fast_env_kwargs),
            "--out",
            str(out),
            "--cache-dir",
            str(tmp_path / "cache"),
            "--n-workers",
            "1",
            "--grid-scenarios",
            "3",
            "--no-progress",
        ]
    )
    assert rc == 0
    printed = capsys.readouterr().out
    text = (out / "table.md").read_text().strip()
    assert text in printed
    main_part, sub_part = text.split("Oracle subset")[0], text.split("Oracle subset")[1]
    assert "All 3 test scenarios" in main_part and "(0-2, 3 scenarios" in sub_part

    def names_of(part):
        return [
            r.split("|")[1].strip() for r in part.splitlines() if r.startswith("| ") and "policy" not in r
        ]

    assert names_of(main_part) == ["do-nothing", "treat-everything", "random", "threshold", "threshold-tuned"]
    assert names_of(sub_part.split("Marginal")[0]) == [
        "do-nothing",
        "treat-everything",
        "random",
        "threshold",
        "threshold-tuned",
        "oracle",
    ]
    assert "score (do-nothing 0, oracle 100)" in sub_part and "score" not in main_part
    with open(out / "episodes.csv") as fh:
        data = list(csv.DictReader(fh))
    assert tuple(data[0]) == CSV_FIELDS and len(data) == 6 * 3
    assert {d["split"] for d in data} == {"test"} and sorted({int(d["scenario"]) for d in data}) == [0, 1, 2]
    summary = json.loads((out / "summary.json").read_text())
    assert [r["policy"] for r in summary["results"]] == names_of(main_part)
    res = {r["policy"]: r for r in summary["results_oracle_subset"]}
    if res["oracle"]["mean_return"]["estimate"] > res["do-nothing"]["mean_return"]["estimate"]:
        assert res["do-nothing"]["score"]["estimate"] == pytest.approx(0.0)
        assert res["oracle"]["score"]["estimate"] == pytest.approx(100.0)
    else:  # the oracle found nothing worth doing on these scenarios: no score scale
        assert res["oracle"]["mean_return"]["estimate"] == res["do-nothing"]["mean_return"]["estimate"]
        assert res["oracle"]["score"] is None
    # the separation verdicts: every policy but the two anchors against both anchors, consistent with the CIs
    sep = summary["separation"]
    assert {(r["policy"], r["against"]) for r in sep} == {
        (p, a) for p in ["random", "threshold", "threshold-tuned"] for a in ["do-nothing", "treat-everything"]
    }
    for r in sep:
        assert r["separated"] == (r["policy_ci"][0] > r["against_ci"][1]) == (r["verdict"] == "above")
        assert (r["verdict"] == "below") == (r["policy_ci"][1] < r["against_ci"][0])
    # the oracle is the best policy on every scenario
    ret = {}
    for d in data:
        ret.setdefault(d["policy"], []).append(float(d["episode_return"]))
    assert all(np.all(np.array(ret["oracle"]) >= np.array(v) - 1e-9) for v in ret.values())
    assert (out / "benchmark.png").stat().st_size < 300_000
    assert (
        summary["meta"]["split"] == "test"
        and summary["meta"]["policy_info"]["grid_search"]["split"] == "train"
    )
    assert summary["meta"]["reference"]["status"] == "no reference set for these env kwargs and split"
    # second run uses the caches (grid search and oracle) and gives the same table
    rc = main(
        [
            "--n-scenarios",
            "3",
            "--env-kwargs",
            json.dumps(fast_env_kwargs),
            "--out",
            str(out),
            "--cache-dir",
            str(tmp_path / "cache"),
            "--n-workers",
            "1",
            "--grid-scenarios",
            "3",
            "--no-progress",
            "--no-plot",
        ]
    )
    assert rc == 0 and (out / "table.md").read_text().strip() == text


def test_benchmark_cli__bad_input(capsys):
    assert main(["--n-scenarios", "0"]) == 2
    assert "--n-scenarios" in capsys.readouterr().err
    assert main(["--policies", "nonsense", "--n-scenarios", "1", "--env-kwargs", '{"model": "small"}']) == 2


def test_separation__verdicts_distances_and_lines():
    """Marginal-CI separation: above, below and overlapping intervals, their signed distance and the printed
    line (the distance between the facing ends, not the far ends)."""
    from types import SimpleNamespace

    from agents.benchmark import format_separation, separation

    def s(name, lo, hi):
        return SimpleNamespace(policy=name, mean_return=SimpleNamespace(low=lo, high=hi))

    rows = separation(
        [s("do-nothing", -1.0, -0.5), s("up", -0.3, 0.0), s("down", -3.0, -2.0), s("over", -0.7, -0.2)],
        against=("do-nothing",),
    )
    by = {r["policy"]: r for r in rows}
    assert set(by) == {"up", "down", "over"}
    assert by["up"]["verdict"] == "above" and by["up"]["separated"]
    assert by["up"]["gap"] == pytest.approx(0.2) and by["up"]["distance"] == pytest.approx(0.2)
    assert by["down"]["verdict"] == "below" and not by["down"]["separated"]
    assert by["down"]["gap"] == pytest.approx(-2.5)  # lower bound minus the reference's upper bound
    assert by["down"]["distance"] == pytest.approx(-1.0)  # -2.0 vs -1.0: the facing ends
    assert by["over"]["verdict"] == "overlapping" and by["over"]["distance"] == 0.0
    text = format_separation(rows).splitlines()
    assert text[0].endswith("entirely above ([-0.300, 0.000] vs [-1.000, -0.500]; gap +0.200)")
    assert text[1].endswith("entirely below ([-3.000, -2.000] vs [-1.000, -0.500]; gap -1.000)")
    assert text[2].endswith(
        "overlapping ([-0.700, -0.200] vs [-1.000, -0.500]; short of separating by 0.200)"
    )
