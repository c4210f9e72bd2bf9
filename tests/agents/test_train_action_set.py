"""train.py --action-set: PPO in Discrete(k) over a table of the env's actions (agents.action_set).

The table is checked (shape, integers, range, distinct) before anything is written; a run saves it as
``action_set.json`` next to its models; :class:`agents.evaluation.SB3Policy` maps the model's indices back to
the env's MultiDiscrete actions; a resumed run keeps the checkpoint's table. Small model, tiny budgets.
"""

import importlib.util
import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents import train as T
from agents.action_set import ACTION_SET_FILE, load_action_set, parse_action_set
from agents.evaluation import ENV_ID

ROOT = Path(__file__).resolve().parents[2]
FAST = {"model": "small", "bands": [[1.0, 5.0], [5.0, 12.0], [12.0, 30.0]], "sample_dx_m": 0.1, "dt": 1e-3}
NVEC = [3, 3, 3]
#: four actions of the three-band env, the do-nothing action second
TABLE = [[1, 0, 0], [0, 0, 0], [0, 2, 0], [2, 2, 1]]


@pytest.fixture(scope="module")
def hp_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("action_set_hp") / "ppo.yml"
    entry = {
        "n_envs": 2,
        "n_timesteps": 16,
        "policy": "MlpPolicy",
        "n_steps": 4,
        "batch_size": 8,
        "n_epochs": 1,
        "learning_rate": "lin_1e-3",
        "policy_kwargs": "dict(net_arch=[16])",
        "env_kwargs": dict(FAST),
        "normalize": "{'norm_obs': True, 'norm_reward': True}",
        "monitor_kwargs": {"info_keywords": ["reward_cost", "contact_lost"]},
    }
    path.write_text(yaml.safe_dump({ENV_ID: entry}))
    return path


def _write(path: Path, data) -> Path:
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def _argv(hp, out, *extra):
    """train.py's arguments of a tiny run (the native vec env on one thread unless ``extra`` names one)."""
    threads = [] if "--vec-env" in extra else ["--n-threads", "1"]
    return [
        "--hyperparams",
        str(hp),
        "--out",
        str(out),
        *threads,
        "--no-progress",
        "--eval-freq",
        "8",
        "--eval-episodes",
        "2",
        "--save-freq",
        "8",
        *extra,
    ]


# --------------------------------------------------------------------------------------------------
# the table and its checks
# --------------------------------------------------------------------------------------------------
def test_parse_accepts_a_table_a_saved_table_and_a_fitted_report(tmp_path):
    a = parse_action_set({"actions": TABLE}, NVEC)
    assert a.k == len(TABLE) and a.n_bands == 3 and a.nvec == (3, 3, 3)
    np.testing.assert_array_equal(a.actions, np.asarray(TABLE))
    assert a.leave_index == TABLE.index([0, 0, 0])
    # the file a run saves reads back to the same table, with or without the env's nvec
    a.save(tmp_path / ACTION_SET_FILE)
    saved = json.loads((tmp_path / ACTION_SET_FILE).read_text())
    assert saved["nvec"] == NVEC and saved["n_bands"] == 3 and saved["k"] == len(TABLE)
    assert load_action_set(tmp_path / ACTION_SET_FILE).same_as(a)
    assert load_action_set(tmp_path / ACTION_SET_FILE, NVEC).same_as(a)
    # the committed fitted report of the default (eight-band) env
    report = ROOT / "agents" / "results" / "fitted" / "report.json"
    rows = json.loads(report.read_text())["reduced_action_set"]["actions"]
    b = load_action_set(report, [3] * 8)
    assert b.k == len(rows) and b.actions.tolist() == rows
    # lookup: indices of any shape -> rows
    np.testing.assert_array_equal(a.lookup(np.array([3, 1])), np.asarray([TABLE[3], TABLE[1]]))
    assert a.lookup(2).tolist() == TABLE[2]
    for bad in (-1, len(TABLE), 1.5):
        with pytest.raises(ValueError, match=rf"integers in 0\.\.{len(TABLE) - 1}"):
            a.lookup(bad)


BAD_TABLES = [
    ([5], "got list"),
    ({"action": TABLE}, "must be a JSON object"),
    ({"actions": []}, r"k x 3 list of integers \(k >= 1"),
    ({"actions": [[0, 0]]}, r"actions\[0\] = \[0, 0\] is not a list of 3 integers"),
    ({"actions": [[0, 0, 0], [0, 1.0, 0]]}, r"actions\[1\] = \[0, 1.0, 0\] is not a list of 3 integers"),
    ({"actions": [[0, 0, True]]}, r"actions\[0\] = \[0, 0, True\] is not a list of 3 integers"),
    ({"actions": [[0, 0, 0], [0, 3, 0]]}, r"actions\[1\] = \[0, 3, 0\] is outside the env's MultiDiscrete"),
    ({"actions": [[0, -1, 0]]}, r"codes 0\.\.nvec-1 per band"),
    ({"actions": [[0, 0, 0], [1, 1, 1], [0, 0, 0]]}, r"actions\[2\] = \[0, 0, 0\] repeats actions\[0\]"),
    ({"actions": TABLE, "nvec": [3, 3, 4]}, r"for MultiDiscrete\(\[3, 3, 4\]\), the env's actions are"),
    ({"reduced_action_set": {"actions": [[0, 0, 0, 0]]}}, "reduced_action_set: actions"),
]


@pytest.mark.parametrize("data, match", BAD_TABLES, ids=[m for _, m in BAD_TABLES])
def test_parse_refuses_bad_tables(data, match):
    with pytest.raises(ValueError, match=match) as exc:
        parse_action_set(data, NVEC, name="--action-set 'x.json'")
    assert str(exc.value).startswith("--action-set 'x.json'")


@pytest.fixture
def no_run(monkeypatch):
    def fail(plan):
        raise AssertionError("the bad input was not refused before the run")

    monkeypatch.setattr(T, "run_plan", fail)


@pytest.mark.parametrize(
    "content, extra, fragment",
    [
        (None, [], "--action-set: no such file"),
        ("{not json", [], "is not valid JSON"),
        ({"actions": [[0, 0, 0, 0, 0, 0, 0, 0]]}, [], "is not a list of 3 integers"),  # an 8-band table
        ({"actions": [[0, 0, 3]]}, [], "is outside the env's MultiDiscrete([3, 3, 3])"),
        ({"actions": [[1, 0, 0], [1, 0, 0]]}, [], "repeats actions[0]"),
        ({"actions": [[1, 0, 0], [0, 2, 0]]}, ["--leave-prior", "0.5"], "lack (or it is the only one)"),
    ],
)
def test_cli_refuses_a_bad_action_set_before_anything(
    content, extra, fragment, hp_file, tmp_path, capsys, no_run
):
    f = tmp_path / "set.json"
    if content is not None:
        _write(f, content)
    out = tmp_path / "out"
    assert T.main(_argv(hp_file, out, "--action-set", str(f), *extra)) == 2
    err = capsys.readouterr().err
    assert "error: --" in err and "--action-set" in err and fragment in err
    assert not out.exists()


def test_plan_without_the_option_has_no_action_set(hp_file, tmp_path, monkeypatch):
    seen = []
    monkeypatch.setattr(T, "run_plan", lambda plan: seen.append(plan) or Path("x"))
    assert T.main(_argv(hp_file, tmp_path / "a")) == 0
    assert seen[-1].action_set is None and seen[-1].leave_prior == 0.8
    assert (
        T.main(
            _argv(
                hp_file, tmp_path / "b", "--action-set", str(_write(tmp_path / "s.json", {"actions": TABLE}))
            )
        )
        == 0
    )
    assert seen[-1].action_set.actions.tolist() == TABLE and seen[-1].leave_prior == 0.8
    # a set without the do-nothing action: the default prior is off (uniform start)
    no_leave = _write(tmp_path / "n.json", {"actions": [r for r in TABLE if any(r)]})
    assert T.main(_argv(hp_file, tmp_path / "c", "--action-set", str(no_leave))) == 0
    assert seen[-1].leave_prior == 0.0
    assert "action_set.json" in T.RUN_ENTRIES  # --overwrite removes a previous run's table
    assert "--action-set" in T.build_parser().format_help()


# --------------------------------------------------------------------------------------------------
# the vec-env wrapper and the Discrete leave prior
# --------------------------------------------------------------------------------------------------
def test_vec_action_table_steps_the_rows_bit_for_bit():
    from agents.vec_env import NativeVecEnv, VecActionTable

    aset = parse_action_set({"actions": TABLE}, NVEC)
    plain = NativeVecEnv(2, env_kwargs=FAST, n_threads=1)
    wrapped = VecActionTable(NativeVecEnv(2, env_kwargs=FAST, n_threads=1), aset)
    try:
        assert wrapped.action_space.n == len(TABLE) and wrapped.num_envs == 2
        for v in (plain, wrapped):
            v.seed(7)
        o1, o2 = plain.reset(), wrapped.reset()
        np.testing.assert_array_equal(o1, o2)
        idx = np.array([3, 2])
        r1 = plain.step(np.asarray([TABLE[i] for i in idx]))
        r2 = wrapped.step(idx)
        for a, b in zip(r1[:3], r2[:3], strict=True):
            np.testing.assert_array_equal(a, b)
        assert [info["action"] for info in r2[3]] == [TABLE[i] for i in idx]
        with pytest.raises(ValueError, match=r"integers in 0\.\.3"):
            wrapped.step(np.array([0, 4]))
        with pytest.raises(ValueError, match="one index per env"):
            wrapped.step_async(np.array([0, 1, 2]))
        with pytest.raises(ValueError, match=r"MultiDiscrete\(\[3, 3, 3, 3\]\)"):
            VecActionTable(plain, parse_action_set({"actions": [[0] * 4]}, [3] * 4))
        with pytest.raises(TypeError, match="MultiDiscrete action space"):
            VecActionTable(wrapped, aset)
    finally:
        plain.close()
        wrapped.close()


def test_leave_prior_of_a_discrete_policy():
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.evaluation import make_eval_env
    from agents.ppo import set_leave_prior
    from agents.vec_env import VecActionTable

    aset = parse_action_set({"actions": TABLE}, NVEC)
    venv = VecActionTable(DummyVecEnv([lambda: make_eval_env(FAST)]), aset)
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=8, seed=0, device="cpu")
    set_leave_prior(model, 0.7, leave_action=aset.leave_index)
    env = make_eval_env(FAST)
    obs = np.stack([env.reset(options={"scenario": k})[0] for k in range(3)])
    probs = model.policy.get_distribution(torch.as_tensor(obs)).distribution.probs.detach().numpy()
    want = np.full(len(TABLE), 0.3 / (len(TABLE) - 1))
    want[aset.leave_index] = 0.7
    np.testing.assert_allclose(probs, np.broadcast_to(want, probs.shape), atol=0.03)
    assert np.all(model.predict(obs, deterministic=True)[0] == aset.leave_index)
    with pytest.raises(ValueError, match="index of its do-nothing action"):
        set_leave_prior(model, 0.7)
    with pytest.raises(ValueError, match=r"leave_action must be in 0\.\.3"):
        set_leave_prior(model, 0.7, leave_action=4)
    env.close()
    venv.close()


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="Ray is the optional extra tbi-env[ray]")
def test_vec_action_table_over_ray_equals_native():
    ray = pytest.importorskip("ray")
    from agents.ray_vec_env import RayVecEnv
    from agents.vec_env import NativeVecEnv, VecActionTable

    started = not ray.is_initialized()
    if started:
        ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="WARNING")
    aset = parse_action_set({"actions": TABLE}, NVEC)
    native = VecActionTable(NativeVecEnv(2, env_kwargs=FAST, n_threads=1), aset)
    remote = VecActionTable(RayVecEnv(2, n_workers=1, env_kwargs=FAST, n_threads=1), aset)
    try:
        for v in (native, remote):
            v.seed(3)
        np.testing.assert_array_equal(native.reset(), remote.reset())
        a, b = native.step(np.array([2, 3])), remote.step(np.array([2, 3]))
        for x, y in zip(a[:3], b[:3], strict=True):
            np.testing.assert_array_equal(x, y)
        assert [i["action"] for i in b[3]] == [TABLE[2], TABLE[3]]
    finally:
        native.close()
        remote.close()
        if started:
            ray.shutdown()


# --------------------------------------------------------------------------------------------------
# a short run, its saved table, SB3Policy, the evaluation path and resuming
# --------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def trained(hp_file, tmp_path_factory):
    base = tmp_path_factory.mktemp("action_set_run")
    table = _write(base / "table.json", {"actions": TABLE})
    out = base / "run"
    assert T.main(_argv(hp_file, out, "--action-set", str(table), "--total-steps", "16", "--seed", "2")) == 0
    return {"base": base, "out": out, "table": table}


def test_a_run_saves_the_table_and_trains_in_discrete_k(trained):
    from gymnasium import spaces
    from stable_baselines3 import PPO

    out = trained["out"]
    for folder in (out, out / "checkpoints"):
        assert load_action_set(folder / ACTION_SET_FILE, NVEC).actions.tolist() == TABLE
    model = PPO.load(str(out / "final_model.zip"), device="cpu")
    assert model.action_space == spaces.Discrete(len(TABLE)) and model.num_timesteps == 16
    cfg = yaml.safe_load((out / "config.yml").read_text())
    assert cfg["action_set"] == {
        "source": str(trained["table"]),
        "file": ACTION_SET_FILE,
        "k": len(TABLE),
        "leave_index": TABLE.index([0, 0, 0]),
    }
    assert cfg["leave_prior"] == 0.8
    ev = np.load(out / "eval" / "evaluations.npz")
    assert ev["results"].shape == (2, 2) and np.all(np.isfinite(ev["results"]))  # learning curve: 2 points
    assert sorted(p.name for p in (out / "checkpoints").glob("ppo_*_steps.zip")) == [
        "ppo_16_steps.zip",
        "ppo_8_steps.zip",
    ]


def test_sb3_policy_predicts_the_envs_actions(trained):
    from stable_baselines3 import PPO

    from agents.evaluation import SB3Policy, evaluate_policy, make_eval_env
    from agents.model_files import check_model_zip

    final = trained["out"] / "final_model.zip"
    env = make_eval_env(FAST)
    env_nvec = [int(x) for x in env.action_space.nvec]
    assert check_model_zip(final)["n_actions"] == len(TABLE) and check_model_zip(final)["nvec"] is None
    pol = SB3Policy(final)
    assert pol.info["nvec"] == env_nvec  # what agents.benchmark checks against the env
    assert pol.describe()["action_set"]["actions"] == TABLE
    obs = np.stack([env.reset(options={"scenario": k, "split": "validation"})[0] for k in range(6)])
    acts, _ = pol.predict(obs, deterministic=True)
    assert acts.shape == (6, 3)
    assert all(a.tolist() in TABLE and env.action_space.contains(a) for a in acts)
    # the same as the model's own indices through the table (normalised observations, as in training)
    idx, _ = PPO.load(str(final), device="cpu").predict(pol.stats.normalize_obs(obs), deterministic=True)
    np.testing.assert_array_equal(acts, np.asarray(TABLE)[idx])
    one, _ = pol.predict(obs[0], deterministic=True)
    assert one.tolist() == acts[0].tolist()
    # picklable (the benchmark's workers), the table travelling with it
    again = pickle.loads(pickle.dumps(pol))
    np.testing.assert_array_equal(again.predict(obs, deterministic=True)[0], acts)
    # and the one evaluation path
    recs = evaluate_policy(pol, [0, 1], split="validation", env=env)
    for r in recs:
        assert np.isfinite(r.episode_return)
        for step in r.actions.split(";"):
            assert [int(c) for c in step] in TABLE
    env.close()


def test_sb3_policy_refuses_a_discrete_model_without_its_table(trained, tmp_path):
    from agents.evaluation import SB3Policy

    final = trained["out"] / "final_model.zip"
    lone = tmp_path / "lone"
    lone.mkdir()
    shutil.copy(final, lone / "final_model.zip")
    shutil.copy(trained["out"] / "vecnormalize.json", lone / "vecnormalize.json")
    with pytest.raises(ValueError, match=r"acts in Discrete\(4\).*needs its action table, action_set.json"):
        SB3Policy(lone / "final_model.zip")
    # named explicitly it works (a saved table, or a checked one); a table of another size is refused
    saved = trained["out"] / ACTION_SET_FILE
    assert SB3Policy(lone / "final_model.zip", action_set=saved).info["nvec"] == NVEC
    pol = SB3Policy(lone / "final_model.zip", action_set=parse_action_set({"actions": TABLE}, NVEC))
    assert pol.describe()["action_set"] == {"path": None, "actions": TABLE}
    with pytest.raises(ValueError, match="states no nvec, which is needed to check the actions"):
        SB3Policy(lone / "final_model.zip", action_set=trained["table"])  # the user's file: no nvec
    three = _write(tmp_path / "three.json", {"actions": TABLE[:3], "nvec": NVEC})
    with pytest.raises(ValueError, match=r"holds 3 actions, the model acts in Discrete\(4\)"):
        SB3Policy(lone / "final_model.zip", action_set=three)


def test_sb3_policy_refuses_a_table_for_a_multidiscrete_model(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.evaluation import SB3Policy, make_eval_env

    venv = DummyVecEnv([lambda: make_eval_env(FAST)])
    PPO("MlpPolicy", venv, n_steps=8, batch_size=8, device="cpu").save(str(tmp_path / "m.zip"))
    venv.close()
    assert SB3Policy(tmp_path / "m.zip").info["nvec"] == NVEC  # a MultiDiscrete model: unchanged
    table = _write(tmp_path / "t.json", {"actions": TABLE, "nvec": NVEC})
    with pytest.raises(ValueError, match=r"is for a Discrete\(k\) model"):
        SB3Policy(tmp_path / "m.zip", action_set=table)
    shutil.copy(table, tmp_path / ACTION_SET_FILE)
    with pytest.raises(ValueError, match="lies next to the model, but the model acts in MultiDiscrete"):
        SB3Policy(tmp_path / "m.zip")


def test_resume_keeps_the_action_set_or_refuses(trained, hp_file, tmp_path, capsys):
    from gymnasium import spaces
    from stable_baselines3 import PPO

    ck8 = trained["out"] / "checkpoints" / "ppo_8_steps.zip"
    # another table is refused, and so is a checkpoint without its table
    other = _write(tmp_path / "other.json", {"actions": TABLE[::-1]})
    argv = _argv(hp_file, tmp_path / "r1", "--resume", str(ck8), "--total-steps", "24")
    assert T.main([*argv, "--action-set", str(other)]) == 2
    assert "differs from the action set the checkpoint was trained with" in capsys.readouterr().err
    lone = tmp_path / "lone"
    lone.mkdir()
    shutil.copy(ck8, lone / "ppo_8_steps.zip")
    shutil.copy(trained["out"] / "checkpoints" / "ppo_vecnormalize_8_steps.json", lone)
    assert (
        T.main(
            _argv(hp_file, tmp_path / "r2", "--resume", str(lone / "ppo_8_steps.zip"), "--total-steps", "24")
        )
        == 2
    )
    assert (
        "acts in Discrete(4) (trained with --action-set) but has no action_set.json"
        in capsys.readouterr().err
    )
    assert not (tmp_path / "r1").exists() and not (tmp_path / "r2").exists()
    # without --action-set the checkpoint's own table is used (and saved with the resumed run)
    out = tmp_path / "resumed"
    assert T.main(_argv(hp_file, out, "--resume", str(ck8), "--total-steps", "24", "--vec-env", "dummy")) == 0
    model = PPO.load(str(out / "final_model.zip"), device="cpu")
    assert model.action_space == spaces.Discrete(len(TABLE)) and model.num_timesteps == 24
    assert load_action_set(out / ACTION_SET_FILE).actions.tolist() == TABLE
    assert yaml.safe_load((out / "config.yml").read_text())["action_set"]["k"] == len(TABLE)


def test_resume_of_a_multidiscrete_checkpoint_refuses_an_action_set(hp_file, tmp_path, capsys, no_run):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.evaluation import make_eval_env

    venv = DummyVecEnv([lambda: make_eval_env(FAST)] * 2)
    model = PPO("MlpPolicy", venv, n_steps=4, batch_size=8, policy_kwargs={"net_arch": [16]}, device="cpu")
    model.num_timesteps = 8
    model.save(str(tmp_path / "ppo_8_steps.zip"))
    venv.close()
    table = _write(tmp_path / "t.json", {"actions": TABLE})
    argv = _argv(
        hp_file, tmp_path / "r", "--resume", str(tmp_path / "ppo_8_steps.zip"), "--total-steps", "24"
    )
    assert T.main([*argv, "--action-set", str(table)]) == 2
    assert "acts in MultiDiscrete([3, 3, 3]) (trained without --action-set)" in capsys.readouterr().err


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="Ray is the optional extra tbi-env[ray]")
def test_train_py_ray_with_an_action_set_gives_the_local_runs_model(trained, hp_file, tmp_path):
    import torch
    from stable_baselines3 import PPO

    ray = pytest.importorskip("ray")
    started = not ray.is_initialized()
    out = tmp_path / "ray"
    argv = _argv(hp_file, out, "--action-set", str(trained["table"]), "--total-steps", "16", "--seed", "2")
    try:
        assert T.main([*argv, "--ray", "--ray-workers", "2"]) == 0
    finally:
        if started and ray.is_initialized():
            ray.shutdown()
    assert (out / ACTION_SET_FILE).read_text() == (trained["out"] / ACTION_SET_FILE).read_text()
    pl = PPO.load(str(trained["out"] / "final_model.zip"), device="cpu").policy.state_dict()
    pr = PPO.load(str(out / "final_model.zip"), device="cpu").policy.state_dict()
    assert pl.keys() == pr.keys() and all(torch.equal(pl[k], pr[k]) for k in pl)
    el, er = (np.load(o / "eval" / "evaluations.npz") for o in (trained["out"], out))
    np.testing.assert_array_equal(el["results"], er["results"])
