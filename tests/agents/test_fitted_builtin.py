"""The shipped fitted baselines as built-in benchmark policies, and the attainable anchor of the score."""

import json
import shutil

import numpy as np
import pytest
from test_benchmark import _rec  # the benchmark tests' episode record (tests/agents on sys.path)

from agents import registry as G
from agents.benchmark import format_table, summarize_records
from agents.evaluation import make_eval_env
from agents.fitted import load_policy
from agents.reference import policy_definitions


def test_fitted_policies__exist_for_the_default_env_only():
    assert G.fitted_policies_for() == G.FITTED_POLICIES
    assert G.fitted_policies_for({"model": "small"}) == ()
    assert set(G.FITTED_POLICIES) <= set(G.default_policies())
    small = G.default_policies({"model": "small"})
    assert not set(G.FITTED_POLICIES) & set(small) and "oracle" in small and "threshold" in small
    assert G.attainable_reference() in G.FITTED_POLICIES
    assert G.attainable_reference({"model": "small"}) is None


def test_load_fitted__is_the_committed_file_and_acts_like_it():
    env = make_eval_env(None)
    try:
        obs, _ = env.reset(seed=3)
        rng = np.random.default_rng(0)
        obs_batch = np.abs(obs[None, :] * rng.uniform(0.2, 3.0, size=(32, obs.size))).astype(obs.dtype)
        for name in G.FITTED_POLICIES:
            built, _ = G.build_policies([name])
            pol = built[name]
            ref = load_policy(G.FITTED_DIR / f"{name}.json")
            assert pol.describe() == ref.describe() and pol.name == name
            for o in obs_batch:
                a, _ = pol.predict(o, deterministic=True)
                b, _ = ref.predict(o, deterministic=True)
                assert np.array_equal(a, b) and env.action_space.contains(np.asarray(a, dtype=np.int64))
    finally:
        env.close()


def test_load_fitted__refuses_other_envs_names_and_layouts(tmp_path):
    with pytest.raises(ValueError, match="unknown fitted policy 'nope'"):
        G.load_fitted("nope")
    with pytest.raises(ValueError, match=r"fitted for env_kwargs \{\}, not \{'model': 'small'\}"):
        G.load_fitted("ridge-greedy", {"model": "small"})
    with pytest.raises(ValueError, match="does not exist"):
        G.load_fitted("best-constant", directory=tmp_path)
    for n in G.FITTED_POLICIES:
        shutil.copy(G.FITTED_DIR / f"{n}.json", tmp_path / f"{n}.json")
    d = json.loads((tmp_path / "threshold-fitted.json").read_text())
    d["layout"]["rms_scale_mm"][0] *= 2.0  # the env's observation scaling changed since the fit
    (tmp_path / "threshold-fitted.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match="observation layout is not the env's"):
        G.load_fitted("threshold-fitted", directory=tmp_path)
    assert G.load_fitted("best-constant", directory=tmp_path).name == "best-constant"


def test_attainable_reference__only_a_shipped_policy(tmp_path):
    assert G.attainable_reference(directory=tmp_path) is None  # no report
    shutil.copy(G.FITTED_DIR / "ridge-greedy.json", tmp_path / "ridge-greedy.json")
    (tmp_path / "report.json").write_text(
        json.dumps({"observation_limited_reference": {"best": "ridge-greedy"}})
    )
    assert G.attainable_reference(directory=tmp_path) == "ridge-greedy"
    (tmp_path / "report.json").write_text(
        json.dumps({"observation_limited_reference": {"best": "threshold-fitted"}})
    )
    assert G.attainable_reference(directory=tmp_path) is None  # named, but not shipped there


def test_policy_definitions__hold_the_fitted_policies_as_strict_json():
    defs = policy_definitions()
    for n in G.FITTED_POLICIES:
        d = json.loads((G.FITTED_DIR / f"{n}.json").read_text())
        assert defs[n]["name"] == n and defs[n]["dataset_sha256"] == d["dataset"]["sha256"]
    json.dumps(defs, allow_nan=False)  # infinite thresholds stored as strings, not as Infinity
    assert not set(G.FITTED_POLICIES) & set(policy_definitions({"model": "small"}))


def test_summarize__attainable_score_anchors():
    recs = []
    for k in range(5):
        recs += [
            _rec("do-nothing", k, -4.0 - k),
            _rec("att", k, -2.0 - k),
            _rec("oracle", k, -1.0 - k),
            _rec("mid", k, -3.0 - k),
        ]
    s = {x.policy: x for x in summarize_records(recs, attainable="att", n_resamples=300)}
    assert s["do-nothing"].score_attainable.estimate == pytest.approx(0.0)
    assert s["att"].score_attainable.estimate == pytest.approx(100.0)
    assert s["mid"].score_attainable.estimate == pytest.approx(50.0)
    assert s["oracle"].score_attainable.estimate == pytest.approx(150.0)  # the oracle sees more
    assert s["mid"].score.estimate == pytest.approx(100.0 / 3.0)
    table = format_table(list(s.values()), attainable="att")
    assert "score (do-nothing 0, att 100)" in table.splitlines()[0]
    assert all(line.count("|") == table.splitlines()[0].count("|") for line in table.splitlines())
    plain = summarize_records(recs, n_resamples=300)
    assert all(x.score_attainable is None for x in plain)
    assert "att 100" not in format_table(plain, attainable="att")


def test_fit_dir__finds_the_fit_of_other_env_arguments_in_a_subfolder(tmp_path):
    """One fit per folder: the root's (the default env's) and a subfolder's for other env arguments; each
    lookup takes the folder whose policies were fitted for the asked arguments."""
    for n in (*G.FITTED_POLICIES, "report"):
        shutil.copy(G.FITTED_DIR / f"{n}.json", tmp_path / f"{n}.json")
    other = {"version": 1}
    sub = tmp_path / "v1"
    sub.mkdir()
    for n in G.FITTED_POLICIES:
        d = json.loads((G.FITTED_DIR / f"{n}.json").read_text())
        d["dataset"]["env_kwargs"] = other
        (sub / f"{n}.json").write_text(json.dumps(d))
    (sub / "report.json").write_text(json.dumps({"observation_limited_reference": {"best": "best-constant"}}))
    assert G.fit_dir(directory=tmp_path) == tmp_path
    assert G.fit_dir(other, directory=tmp_path) == sub
    assert G.fit_dir({"model": "small"}, directory=tmp_path) == tmp_path  # none: the root, no policy
    assert G.fitted_policies_for(other, directory=tmp_path) == G.FITTED_POLICIES
    assert G.fitted_policies_for({"model": "small"}, directory=tmp_path) == ()
    assert G.attainable_reference(other, directory=tmp_path) == "best-constant"
    assert G.attainable_reference(directory=tmp_path) == G.attainable_reference()
    with pytest.raises(ValueError, match="fitted for env_kwargs"):
        G.load_fitted("best-constant", {"model": "small"}, directory=tmp_path)
