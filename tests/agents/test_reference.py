"""Reference sets: round trip, validity checks, spot check, the benchmark's use of them, the committed set."""

import dataclasses
import gzip
import json

import numpy as np
import pytest

from agents import reference as R
from agents.benchmark import run_benchmark
from agents.evaluation import EpisodeRecord
from agents.oracle import oracle_search
from tbi_env.envs import scenarios as sc


def _rec(policy, k, ret=-1.0, jump=0, actions="000"):
    return EpisodeRecord(
        policy=policy,
        split="test",
        scenario=k,
        episode_return=ret,
        n_passages=1,
        maintenance_cost_eur=0.0,
        reward_cost=0.0,
        reward_comfort=ret,
        reward_safety=0.0,
        carbody_acceleration_max=0.5,
        unloading_ratio_max=0.3,
        carbody_exceedances=0,
        unloading_exceedances=0,
        wheel_jumps=jump,
        speed_kmh=300.0,
        actions=actions,
    )


def test_write_load__round_trip_is_exact_and_deterministic(tmp_path, fast_env_kwargs):
    recs = [_rec("threshold", 1, -2.0 / 3.0), _rec("do-nothing", 1, np.pi), _rec("do-nothing", 0, -1e-300)]
    kw = dict(env_kwargs=fast_env_kwargs, split="test", policies={"do-nothing": {"name": "do-nothing"}})
    p1 = R.write_reference(recs, directory=tmp_path / "a", **kw)
    p2 = R.write_reference(list(reversed(recs)), directory=tmp_path / "b", **kw)
    assert p1.read_bytes() == p2.read_bytes()  # sorted, gzip without a time stamp
    ref = R.load_reference(fast_env_kwargs, "test", tmp_path / "a")
    assert ref.policies == ["do-nothing", "threshold"] and ref.scenarios("do-nothing") == [0, 1]
    assert (
        ref.records["do-nothing"][1] == recs[1] and ref.records["threshold"][1] == recs[0]
    )  # floats bit-exact
    have, missing = ref.split_records("do-nothing", [1, 5, 0])
    assert [r.scenario for r in have] == [1, 0] and missing == [5]
    meta = json.loads(p1.with_name(p1.name.replace(".csv.gz", ".json")).read_text())
    assert meta["scenarios"] == {"do-nothing": "0-1", "threshold": "1"}
    assert meta["scenario_set_version"] == sc.SCENARIO_SET_VERSION
    # other env kwargs or split: another file name, so no set
    assert R.load_reference({**fast_env_kwargs, "dt": 5e-4}, "test", tmp_path / "a") is None
    assert R.load_reference(fast_env_kwargs, "validation", tmp_path / "a") is None


def test_load__rejects_inconsistent_files(tmp_path, fast_env_kwargs):
    path = R.write_reference(
        [_rec("do-nothing", 0)], env_kwargs=fast_env_kwargs, split="test", policies={}, directory=tmp_path
    )
    meta_path = path.with_name(path.name.replace(".csv.gz", ".json"))
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**meta, "env_kwargs": {"model": "paper"}}))
    with pytest.raises(ValueError, match="does not match its name"):
        R.load_reference(fast_env_kwargs, "test", tmp_path)
    meta_path.write_text(json.dumps(meta))
    with gzip.open(path, "rt") as fh:
        text = fh.read()
    with gzip.open(path, "wt") as fh:
        fh.write(text + text.splitlines()[1] + "\n")
    with pytest.raises(ValueError, match="twice"):
        R.load_reference(fast_env_kwargs, "test", tmp_path)
    with pytest.raises(ValueError, match="not reference policies"):
        R.write_reference(
            [_rec("ppo:x", 0)], env_kwargs=fast_env_kwargs, split="test", policies={}, directory=tmp_path
        )


def test_compare_records__tolerance_and_exact_fields():
    a = _rec("do-nothing", 3, -2.0)
    assert R.compare_records(a, dataclasses.replace(a, episode_return=-2.0 * (1 + 1e-12))) == []
    assert R.compare_records(a, dataclasses.replace(a, episode_return=-2.0 * (1 + 1e-6)))
    assert R.compare_records(a, dataclasses.replace(a, actions="010"))
    assert R.compare_records(a, dataclasses.replace(a, wheel_jumps=1))


def test_spot_check_scenarios__includes_the_first_wheel_jump():
    ref = R.ReferenceSet(records={"p": {k: _rec("p", k, jump=int(k in (7, 9))) for k in range(10)}}, meta={})
    assert R.spot_check_scenarios(ref, "p", 2) == [0, 7]
    assert R.spot_check_scenarios(ref, "p", 3) == [0, 1, 7]
    assert R.spot_check_scenarios(ref, "p", 2, among=[8, 9]) == [8, 9]
    assert R.spot_check_scenarios(ref, "p", 2, among=[20]) == []


def test_benchmark_uses_a_valid_set_and_rejects_a_stale_one(tmp_path, fast_env_kwargs):
    """A generated set gives the same table as a live run; a tampered record fails the spot check and the
    benchmark falls back to live evaluation (same table again)."""
    ref_dir = tmp_path / "ref"
    gen = dict(
        policies=["do-nothing", "threshold", "oracle"],
        env_kwargs=fast_env_kwargs,
        n_workers=1,
        cache_dir=tmp_path / "cache",
        directory=ref_dir,
        log=lambda m: None,
    )
    R.generate(scenarios=[0, 1, 2], oracle_scenarios=[0, 1], **gen)
    ref = R.load_reference(fast_env_kwargs, "test", ref_dir)
    assert ref.scenarios("do-nothing") == [0, 1, 2] and ref.scenarios("oracle") == [0, 1]
    assert set(ref.meta["oracle_results"]) == {"0", "1"}
    assert ref.meta["policies"] == R.policy_definitions(fast_env_kwargs)
    kw = dict(
        policies=["do-nothing", "threshold", "oracle"],
        scenarios=[0, 1, 2],
        oracle_scenarios=[0, 1],
        env_kwargs=fast_env_kwargs,
        n_workers=1,
        cache_dir=None,
        plot=False,
        progress=False,
        log=lambda m: None,
    )
    live = run_benchmark(out=tmp_path / "live", reference=False, **kw)
    used = run_benchmark(out=tmp_path / "used", reference=True, reference_dir=ref_dir, **kw)
    assert used["meta"]["reference"]["status"] == "used"
    assert used["meta"]["reference"]["used_for"] == {"do-nothing": 3, "threshold": 3, "oracle": 2}
    assert used["meta"]["reference"]["spot_check"]["problems"] == []
    assert used["table"] == live["table"] and used["results"] == live["results"]
    assert used["meta"]["policy_info"]["oracle"]["n"] == 2
    # tamper with one stored return: the spot check (first scenario of each policy) catches it
    recs = [r for p in ref.policies for r in ref.records[p].values()]
    recs = [
        dataclasses.replace(r, episode_return=r.episode_return + 1e-3)
        if (r.policy, r.scenario) == ("threshold", 0)
        else r
        for r in recs
    ]
    R.write_reference(
        recs,
        env_kwargs=fast_env_kwargs,
        split="test",
        policies=ref.meta["policies"],
        oracle_results={int(k): v for k, v in ref.meta["oracle_results"].items()},
        directory=ref_dir,
    )
    stale = run_benchmark(out=tmp_path / "stale", reference=True, reference_dir=ref_dir, **kw)
    assert stale["meta"]["reference"]["status"] == "spot check failed"
    assert any(
        "threshold on test scenario 0" in p for p in stale["meta"]["reference"]["spot_check"]["problems"]
    )
    assert stale["table"] == live["table"]
    # extending a set made from other env sources (here: none recorded) first re-runs one stored episode of
    # each kept policy, and refuses to keep records that no longer reproduce
    with pytest.raises(ValueError, match="no longer reproduces .*threshold on test scenario 0"):
        R.generate(scenarios=[0, 1, 2, 3], oracle_scenarios=[0, 1], **gen)
    # the untampered records of other sources pass the check and are kept; the set is extended
    R.write_reference(
        [r for p in ref.policies for r in ref.records[p].values()],
        env_kwargs=fast_env_kwargs,
        split="test",
        policies=ref.meta["policies"],
        oracle_results={int(k): v for k, v in ref.meta["oracle_results"].items()},
        generated={"env_source_fingerprint": "000000000000"},
        directory=ref_dir,
    )
    R.generate(scenarios=[0, 1, 2, 3], oracle_scenarios=[0, 1], **gen)
    ext = R.load_reference(fast_env_kwargs, "test", ref_dir)
    assert ext.scenarios("threshold") == [0, 1, 2, 3]
    assert ext.records["threshold"][0] == ref.records["threshold"][0]


# --------------------------------------------------------------------------------------------------
# The committed reference sets: the default environment (v0) and TrackMaintenance-v1
# --------------------------------------------------------------------------------------------------
COMMITTED = {"v0": {}, "v1": {"version": 1}}


@pytest.fixture(scope="module", params=sorted(COMMITTED))
def committed(request):
    kw = COMMITTED[request.param]
    ref = R.load_reference(kw, "test")
    if ref is None:
        pytest.fail(
            f"no committed reference set for env kwargs {kw} (agents/results); run python -m agents.reference"
        )
    return kw, ref


def test_committed_set__covers_the_benchmark_and_matches_the_current_definitions(committed):
    from agents.registry import default_policies

    kw, committed = committed
    n_test = sc.n_scenarios("test")
    baselines = tuple(p for p in default_policies(kw) if p != "oracle")
    assert {"do-nothing", "treat-everything", "random", "threshold", "threshold-tuned"} <= set(baselines)
    for p in baselines:
        assert committed.scenarios(p) == list(range(n_test)), p
    assert committed.scenarios("oracle") == list(range(200))
    assert committed.meta["policies"] == R.policy_definitions(kw)
    assert sorted(int(k) for k in committed.meta["oracle_results"]) == list(range(200))
    # where the oracle is proven optimal it is never worse than any baseline (it searched all actions)
    res = committed.meta["oracle_results"]
    proven = [k for k in range(200) if res[str(k)]["proven"]]
    assert len(proven) >= 100
    for k in proven:
        o = committed.records["oracle"][k].episode_return
        assert all(o >= committed.records[p][k].episode_return - 1e-9 for p in baselines), k
    # and it never loses to do-nothing anywhere (version >= 3 always solves the all-leave action)
    assert all(
        committed.records["oracle"][k].episode_return
        >= committed.records["do-nothing"][k].episode_return - 1e-9
        for k in range(200)
    )


def test_committed_set__reproduces_live(committed):
    """Three stored episodes per policy (incl. a wheel jump) re-run through env.step: same to rtol 1e-9."""
    kw, committed = committed
    problems = R.spot_check(committed, R.live_policies(committed, kw), n_per_policy=3, env_kwargs=kw)
    assert problems == []


def test_committed_set__oracle_search_reproduces_a_stored_choice(committed):
    """The oracle's search itself (not only its replayed action) on the cheapest stored scenario."""
    from agents.evaluation import make_eval_env

    kw, committed = committed
    res = committed.meta["oracle_results"]
    k = min(
        (int(s) for s in res if res[s]["proven"] and res[s]["n_full_solves"] == 1),
        key=lambda s: res[str(s)]["wall_time_s"],
    )
    env = make_eval_env(kw)
    try:
        env.reset(options={"scenario": k, "split": "test"})
        found = oracle_search(env)
    finally:
        env.close()
    assert "".join(str(int(a)) for a in found.action) == committed.records["oracle"][k].actions
    assert found.reward == pytest.approx(committed.records["oracle"][k].episode_return, rel=1e-9)


def test_scenario_set_version__is_the_envs_own_in_names_and_metadata():
    """v1 draws from scenario-set version 3 (its network): the reference set's name and metadata say so, and
    a set recorded under another version is not the set of these env arguments."""
    from agents.registry import scenario_set_version

    assert scenario_set_version() == 2 and scenario_set_version({"version": 1}) == 3
    assert R.reference_stem().startswith("test_v2_")
    assert R.reference_stem({"version": 1}).startswith("test_v3_")
    meta = {"env_kwargs": {"version": 1}, "split": "test", "scenario_set_version": 3}
    assert R._same_set(meta, {"version": 1}, "test")
    assert not R._same_set({**meta, "scenario_set_version": 2}, {"version": 1}, "test")
