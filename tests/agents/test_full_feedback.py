"""Full-feedback data (agents.full_feedback): every action's reward against env.step, the dataset file."""

import json

import numpy as np
import pytest

from agents import full_feedback as F
from agents.evaluation import make_eval_env
from agents.oracle import all_actions, oracle_search
from tbi_env.executor import LocalExecutor

SPLIT = "train"


@pytest.fixture
def env(two_band_env_kwargs):
    e = make_eval_env(two_band_env_kwargs)
    yield e
    e.close()


def _step_all(env, k, actions):
    out = []
    for a in actions:
        env.reset(options={"scenario": k, "split": SPLIT})
        _, r, _, _, info = env.step(np.asarray(a))
        out.append((r, info))
    return out


@pytest.mark.parametrize("k", [0, 1, 2])
def test_full_feedback__rewards_are_those_of_env_step(env, k):
    fb = F.scenario_feedback(env, SPLIT, k)
    assert fb.actions.shape == (9, 2) and np.array_equal(fb.actions, all_actions(2, 3))
    assert fb.term_names == tuple(env.unwrapped.reward_terms)
    steps = _step_all(env, k, fb.actions)
    for i, (r, info) in enumerate(steps):
        if fb.exact[i]:  # contact kept everywhere: the nonlinear solve keeps it too
            assert not info["contact_lost"], i
        if fb.full_solved[i]:  # the same solve as env.step: bit for bit
            assert fb.rewards[i] == r, i
            assert fb.terms[i].tolist() == [info[n] for n in fb.term_names], i
        elif fb.exact[i]:  # superposition: exact up to its rounding
            assert fb.rewards[i] == pytest.approx(r, rel=1e-9, abs=1e-12), i
            assert fb.terms[i] == pytest.approx([info[n] for n in fb.term_names], rel=1e-9, abs=1e-12)
        else:  # contact lost (on the bridge or the approach) and not solved: the oracle's bound holds
            assert np.isfinite(fb.upper_bound[i]) and fb.upper_bound[i] >= r, i
        assert sum(fb.terms[i].tolist()) == pytest.approx(fb.rewards[i], rel=1e-12, abs=1e-12)
    # the oracle's own search gives the same choice (one code path)
    env.reset(options={"scenario": k, "split": SPLIT})
    res = oracle_search(env)
    assert tuple(fb.best_action.tolist()) == res.action
    assert fb.best_reward == res.reward and fb.proven == res.proven
    assert fb.n_full_solves == res.n_full_solves
    assert fb.full_solved[fb.best_index]
    if fb.proven:  # the best known reward is the best of all actions (step rewards, rounding aside)
        assert fb.best_reward >= max(r for r, _ in steps) - 1e-6


def test_full_feedback__exact_entries_exist_and_some_are_checked(env):
    """Guard: the scenarios above include exact-but-unsolved actions (the rtol check is exercised)."""
    n = 0
    for k in (1, 2):
        fb = F.scenario_feedback(env, SPLIT, k)
        n += int((fb.exact & ~fb.full_solved).sum())
    assert n >= 3


def test_full_feedback__contact_lost_off_the_bridge_is_not_exact(env):
    """Train scenario 1: grinding both bands keeps on-bridge contact in the superposition but loses it on the
    approach; env.step then differs from the superposition by far more than rounding (oracle version 3
    counted the action as exact; version 4 bounds it and the dataset flags it)."""
    fb = F.scenario_feedback(env, SPLIT, 1)
    i = int(F.action_index([1, 1], 3))
    assert fb.lost_off_bridge[i] and not fb.exact[i]
    ((r, info),) = _step_all(env, 1, [fb.actions[i]])
    assert not info["contact_lost"]  # on the bridge, as the superposition says
    assert fb.upper_bound[i] >= r
    if not fb.full_solved[i]:  # the linear estimate is not the response
        assert abs(fb.rewards[i] - r) > 1e-6 * abs(r)
    else:
        assert fb.rewards[i] == r


def test_full_feedback__rejects_a_wrong_observation(env):
    obs, _ = env.reset(options={"scenario": 0, "split": SPLIT})
    with pytest.raises(ValueError, match="observation must have shape"):
        F.full_feedback(env, obs[:-1])
    with pytest.raises(ValueError, match="max_full_solves"):
        F.full_feedback(env, obs, max_full_solves=-1)


def test_action_index__rows_of_all_actions():
    acts = all_actions(3, 3)
    assert np.array_equal(F.action_index(acts, 3), np.arange(27))
    assert int(F.action_index([2, 0, 1], 3)) == 19
    with pytest.raises(ValueError, match="action codes"):
        F.action_index([3, 0], 3)


class _Reversed(LocalExecutor):
    def __init__(self):
        super().__init__(1)
        self.order = []

    def map(self, fn, tasks, *, progress=None):
        for tid, payload in reversed(list(dict(tasks).items())):
            self.order.append(tid)
            yield tid, fn(payload)


def test_generate_dataset__same_bytes_for_any_worker_count_and_checked_on_load(
    tmp_path, two_band_env_kwargs, env
):
    ks = [0, 1, 2]
    p1 = F.generate_dataset(ks, out=tmp_path / "w1.npz", env_kwargs=two_band_env_kwargs, n_workers=1)
    # another completion order (as several workers give): a local executor that yields the tasks reversed
    ex = _Reversed()
    p2 = F.generate_dataset(ks, out=tmp_path / "w2.npz", env_kwargs=two_band_env_kwargs, executor=ex)
    assert ex.order == ["train|2", "train|1", "train|0"]
    assert p1.read_bytes() == p2.read_bytes()
    assert not (tmp_path / "w1.parts").exists()
    ds = F.load_dataset(p1)
    meta = json.loads((tmp_path / "w1.json").read_text())
    assert meta["env_kwargs"] == two_band_env_kwargs and meta["n_scenarios"] == 3
    assert meta["scenarios"] == "0-2" and len(meta["sha256"]) == 64
    assert ds.obs.dtype == np.float32 and ds.obs.shape == (3, env.observation_space.shape[0])
    assert ds.rewards.shape == (3, 9) and ds.terms.shape == (3, 9, 3) and ds.split == SPLIT
    for row, k in enumerate(ks):
        fb = F.scenario_feedback(env, SPLIT, k)
        obs, _ = env.reset(options={"scenario": k, "split": SPLIT})
        assert np.array_equal(ds.obs[row], obs)
        assert np.array_equal(ds.rewards[row], fb.rewards)
        assert np.array_equal(ds.exact[row], fb.exact)
        assert np.array_equal(ds.full_solved[row], fb.full_solved)
        assert ds.best_index[row] == fb.best_index and ds.best_reward[row] == fb.best_reward
    sub = ds.subset([2, 0])
    assert sub.scenarios.tolist() == [2, 0] and np.array_equal(sub.rewards[1], ds.rewards[0])


def test_load_dataset__a_tampered_file_fails_the_checksum(tmp_path, two_band_env_kwargs):
    p = F.generate_dataset([3], out=tmp_path / "d.npz", env_kwargs=two_band_env_kwargs, n_workers=1)
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0xFF
    p.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="sha256"):
        F.load_dataset(p)
    (tmp_path / "d.json").unlink()
    with pytest.raises(ValueError, match="no sidecar"):
        F.load_dataset(p)


def test_generate_dataset__resumes_an_interrupted_run(tmp_path, two_band_env_kwargs, monkeypatch):
    real = F._feedback_task
    calls = []

    def failing(payload):
        if payload[2] == 1:
            # the record of this run is on disk before it ends (a SIGKILL would leave it too)
            rec = json.loads((tmp_path / "r.parts" / "run-1.json").read_text())
            assert (rec["command"], rec["n_scenarios_computed"]) == ("first", 1)
            raise KeyboardInterrupt  # interrupted after scenario 0
        calls.append(payload[2])
        return real(payload)

    monkeypatch.setattr(F, "_feedback_task", failing)
    with pytest.raises(KeyboardInterrupt):
        F.generate_dataset(
            [0, 1], out=tmp_path / "r.npz", env_kwargs=two_band_env_kwargs, n_workers=1, command="first"
        )
    assert (tmp_path / "r.parts" / "0.npz").is_file() and not (tmp_path / "r.npz").exists()

    def counting(payload):
        calls.append(payload[2])
        return real(payload)

    monkeypatch.setattr(F, "_feedback_task", counting)
    calls.clear()
    p = F.generate_dataset(
        [0, 1], out=tmp_path / "r.npz", env_kwargs=two_band_env_kwargs, n_workers=1, command="second"
    )
    assert calls == [1]  # scenario 0 came from the parts folder
    meta = json.loads(F.sidecar_path(p).read_text())
    # the sidecar tells both invocations apart: what each computed and how long it took
    assert [(r["command"], r["n_scenarios_computed"]) for r in meta["runs"]] == [("first", 1), ("second", 1)]
    assert meta["command"] == "second" and meta["wall_time_s_all_runs"] >= meta["wall_time_s"]
    assert meta["n_scenarios_unrecorded"] == 0
    fresh = F.generate_dataset(
        [0, 1], out=tmp_path / "f.npz", env_kwargs=two_band_env_kwargs, n_workers=1, resume=False
    )
    assert p.read_bytes() == fresh.read_bytes()


def test_generate_dataset__counts_the_scenarios_no_run_record_accounts_for(
    tmp_path, two_band_env_kwargs, monkeypatch
):
    real = F._feedback_task

    def failing(payload):
        if payload[2] == 1:
            raise KeyboardInterrupt
        return real(payload)

    monkeypatch.setattr(F, "_feedback_task", failing)
    with pytest.raises(KeyboardInterrupt):
        F.generate_dataset([0, 1], out=tmp_path / "r.npz", env_kwargs=two_band_env_kwargs, n_workers=1)
    (tmp_path / "r.parts" / "run-1.json").unlink()  # as if that run had been killed before it kept a record
    monkeypatch.setattr(F, "_feedback_task", real)
    p = F.generate_dataset([0, 1], out=tmp_path / "r.npz", env_kwargs=two_band_env_kwargs, n_workers=1)
    meta = json.loads(F.sidecar_path(p).read_text())
    assert [r["n_scenarios_computed"] for r in meta["runs"]] == [1]
    assert meta["n_scenarios_unrecorded"] == 1


def test_generate_dataset__ray_address_and_executor_exclude_each_other(tmp_path, two_band_env_kwargs):
    with LocalExecutor(1) as ex, pytest.raises(ValueError, match="ray_address or executor"):
        F.generate_dataset(
            [0], out=tmp_path / "x.npz", env_kwargs=two_band_env_kwargs, executor=ex, ray_address="auto"
        )
    assert not (tmp_path / "x.parts").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scenarios", "5-2"], "empty"),
        (["--scenarios", "0-1", "--split", "validation", "--out", "x.txt"], "ending in .npz"),
        (["--scenarios", "0-2000", "--split", "test"], "outside the split"),
        (["--scenarios", "0", "--n-workers", "0"], "--n-workers"),
        (["--scenarios", "0", "--env-kwargs", '{"model": "no-such-model"}'], "env_kwargs"),
    ],
)
def test_cli__bad_input_is_one_line_and_exit_code_2(tmp_path, capsys, args, message):
    argv = list(args)
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "d.npz")]
    assert F.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("agents.full_feedback: error:") and message in err
    assert len(err.strip().splitlines()) == 1


def test_cli__argparse_refuses_bad_json(tmp_path):
    with pytest.raises(SystemExit) as exc:
        F.main(["--scenarios", "0", "--out", str(tmp_path / "d.npz"), "--env-kwargs", "{bad"])
    assert exc.value.code == 2


def test_cli__writes_the_dataset(tmp_path, two_band_env_kwargs, capsys):
    out = tmp_path / "sub" / "t.npz"
    rc = F.main(
        [
            "--scenarios",
            "0,3",
            "--out",
            str(out),
            "--n-workers",
            "1",
            "--env-kwargs",
            json.dumps(two_band_env_kwargs),
            "--no-progress",
        ]
    )
    assert rc == 0
    ds = F.load_dataset(out)
    assert ds.scenarios.tolist() == [0, 3]
    assert ds.meta["command"].startswith("python -m agents.full_feedback --scenarios 0,3")
    assert "2 train scenarios x 9 actions" in capsys.readouterr().out


def test_full_feedback__fallback_when_a_linear_solve_fails(env, monkeypatch):
    from agents import oracle as O

    def failing(*a, **kw):
        raise FloatingPointError("linear solve failed")

    monkeypatch.setattr(O, "_search", failing)
    fb = F.scenario_feedback(env, SPLIT, 1)
    assert fb.fallback == "FloatingPointError: linear solve failed" and not fb.proven
    # do-nothing and the four single-band treatments, fully solved; nothing else known
    solved = sorted(F.action_index(fb.actions[fb.full_solved], 3).tolist())
    assert solved == sorted(F.action_index([[0, 0], [1, 0], [2, 0], [0, 1], [0, 2]], 3).tolist())
    assert np.all(np.isnan(fb.rewards[~fb.full_solved])) and np.all(np.isinf(fb.upper_bound[~fb.full_solved]))
    assert not fb.exact.any()
    env.reset(options={"scenario": 1, "split": SPLIT})
    res = oracle_search(env)
    assert tuple(fb.best_action.tolist()) == res.action and fb.best_reward == res.reward
    for i in np.flatnonzero(fb.full_solved):
        ((r, _),) = _step_all(env, 1, [fb.actions[i]])
        assert fb.rewards[i] == r


def test_first_loss_prefix__the_full_solve_is_the_linear_one_before_the_first_loss(env):
    """Oracle version 4's bound: up to the first record with a contact force <= 0 anywhere, the nonlinear
    solve equals the superposed linear response, so its peaks are at least the prefix peaks; after that record
    the two differ (the test would not notice a prefix that is too long)."""
    import tbi_env
    from agents import oracle as O

    env.reset(options={"scenario": 1, "split": SPLIT})
    u = env.unwrapped
    br = O.band_responses(env, off_bridge=True)
    a = np.array([[1, 1]])
    assert O.contact_lost_off_bridge(br, a)[0] and not O.screen_actions(br, a)["contact_lost"][0]
    pre = O.first_loss_prefix(br, a)
    first = int(pre["first"][0])
    assert 0 < first < br.n_t and not pre["on_bridge_first"][0]  # lost on the approach first
    res = tbi_env.simulate(
        **O._passage_kwargs(env), irregularity=O._passage_profile(u, a[0]), contact_loss=True
    )
    cv = res.carbody_acceleration.shape[1] // 2
    on = np.asarray(br.histories["on_bridge"], dtype=bool)
    lin = br.base + br.delta[0, 1] + br.delta[1, 1]  # (q,) [car body (n_t), F on the bridge]
    cb = np.asarray(res.carbody_acceleration[:, cv])
    scale = np.abs(cb).max()
    assert np.allclose(cb[:first], lin[: br.n_t][:first], rtol=0, atol=1e-9 * scale)
    assert np.abs(cb[first:] - lin[: br.n_t][first:]).max() > 1e-6 * scale
    assert pre["carbody_acceleration_max"][0] == pytest.approx(np.abs(cb[:first]).max(), rel=1e-9)
    t_on = np.nonzero(on)[0]
    f_on = np.asarray(res.contact_force)[on]
    p0 = br.static_on
    g_pre = (f_on / p0)[t_on < first]
    assert pre["unloading_ratio_max"][0] == pytest.approx(1.0 - g_pre.min(), rel=1e-9, abs=1e-12)
    # the bound: the true peaks are at least the prefix ones
    assert np.abs(cb).max() >= pre["carbody_acceleration_max"][0] * (1 - 1e-12)
    assert 1.0 - (f_on / p0).min() >= pre["unloading_ratio_max"][0] - 1e-12


def test_first_loss_prefix__no_loss_means_the_whole_record(env):
    from agents import oracle as O

    env.reset(options={"scenario": 1, "split": SPLIT})
    br = O.band_responses(env, off_bridge=True)
    acts = all_actions(2, 3)
    kept = ~O.screen_actions(br, acts)["contact_lost"] & ~O.contact_lost_off_bridge(br, acts)
    assert kept.any()
    pre = O.first_loss_prefix(br, acts[kept], chunk=2)
    assert np.all(pre["first"] == br.n_t) and not pre["on_bridge_first"].any()
    scr = O.screen_actions(br, acts[kept])
    assert np.allclose(pre["carbody_acceleration_max"], scr["carbody_acceleration_max"], rtol=1e-12)
    assert np.allclose(pre["unloading_ratio_max"], scr["unloading_ratio_max"], rtol=1e-12)
    with pytest.raises(ValueError, match="off_bridge=True"):
        O.first_loss_prefix(O.band_responses(env), acts)
