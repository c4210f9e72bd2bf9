"""agents.benchmark --fitted: a fitted baseline (agents.fitted JSON) evaluated like any other policy."""

import csv
import json

import pytest

from agents.baselines import ObservationLayout
from agents.benchmark import main
from agents.evaluation import evaluate_policy, make_eval_env
from agents.fitted import ConstantActionPolicy, save_policy


@pytest.fixture
def fitted_file(tmp_path, fast_env_kwargs):
    env = make_eval_env(fast_env_kwargs)
    try:
        layout = ObservationLayout.from_env(env)
    finally:
        env.close()
    pol = ConstantActionPolicy(layout, [0, 2, 2], name="best-constant")
    return save_policy(pol, tmp_path / "best-constant.json"), pol


def test_benchmark__evaluates_a_fitted_policy(tmp_path, fast_env_kwargs, fitted_file, capsys):
    path, pol = fitted_file
    out = tmp_path / "bench"
    argv = ["--policies", "do-nothing", "--fitted", str(path), "--n-scenarios", "2", "--out", str(out)]
    argv += ["--env-kwargs", json.dumps(fast_env_kwargs), "--n-workers", "1", "--no-reference"]
    argv += ["--no-cache", "--no-plot", "--no-progress"]
    assert main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [r["policy"] for r in summary["results"]] == ["do-nothing", "best-constant"]
    assert summary["meta"]["fitted"] == ["best-constant"]
    assert summary["meta"]["policies"]["best-constant"] == {"name": "best-constant", "action": [0, 2, 2]}
    with open(out / "episodes.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if r["policy"] == "best-constant"]
    live = evaluate_policy(pol, [0, 1], split="test", env_kwargs=fast_env_kwargs, name="best-constant")
    assert [float(r["episode_return"]) for r in rows] == [r.episode_return for r in live]


def test_benchmark__refuses_a_fitted_policy_of_other_spaces(tmp_path, fitted_file, capsys):
    path, _ = fitted_file
    argv = ["--policies", "do-nothing", "--fitted", str(path), "--n-scenarios", "1"]
    argv += ["--env-kwargs", json.dumps({"model": "small"}), "--out", str(tmp_path / "b"), "--no-reference"]
    assert main(argv) == 2
    assert "--fitted" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    argv[3] = str(bad)
    assert main(argv) == 2
    assert "not a fitted policy" in capsys.readouterr().err
