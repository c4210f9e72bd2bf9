"""The native vector env (one batched solve per step) and its SB3 adapter give the scalar env's trajectories.

- ``gym.make_vec(..., vectorization_mode="vector_entry_point")`` vs N scalar envs and vs ``SyncVectorEnv``
  with the same seeds: observations, rewards, terminated/truncated and infos bit for bit, over an
  autoreset, in the sequential mode (``passages=2``);
- spaces, metadata, autoreset modes (NEXT_STEP, SAME_STEP, DISABLED) checked explicitly (gymnasium has no
  vector env checker);
- a solver failure in one lane ends that sub-env's episode only;
- ``agents.vec_env.NativeVecEnv`` vs ``DummyVecEnv`` / ``SubprocVecEnv`` (same seeds, same trajectories,
  Monitor records and fixed evaluation scenarios), and a tiny ``train.py`` run with it.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import tbi_env
from tbi_env.envs import TrackMaintenanceEnv
from tbi_env.envs.vector import TrackMaintenanceVectorEnv
from tbi_env.physics.errors import DivergenceError

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

ENV_ID = "tbi_env/TrackMaintenance-v0"
SEQ = {"model": "small", "passages": 2}
#: the fast configuration of the agents tests (small model, three bands, coarse time step)
FAST = {"model": "small", "bands": [[1.0, 5.0], [5.0, 12.0], [12.0, 30.0]], "sample_dx_m": 0.1, "dt": 1e-3}
ACTIONS = np.array(
    [
        [[1, 2, 0, 0, 2, 0, 0, 0], [0, 0, 2, 2, 0, 1, 0, 0]],
        [[0, 0, 0, 0, 0, 0, 0, 0], [2, 2, 2, 2, 2, 2, 2, 2]],
        [[1, 1, 1, 0, 0, 0, 0, 0], [0, 1, 0, 1, 0, 1, 0, 1]],  # ignored: both sub-envs autoreset here
        [[0, 2, 0, 2, 0, 2, 0, 2], [1, 0, 0, 0, 0, 0, 0, 0]],
    ],
    dtype=np.int64,
)


@pytest.fixture(autouse=True)
def _quiet_under_resolved():
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*under-resolves.*")
        yield


# ------------------------------------------------------------------------------------------ helpers
def _equal(a, b) -> bool:
    """Deep, bit-for-bit equality of info values (dicts, lists, arrays; NaN equals NaN)."""
    if isinstance(a, dict) or isinstance(b, dict):
        return (
            isinstance(a, dict)
            and isinstance(b, dict)
            and a.keys() == b.keys()
            and all(_equal(a[k], b[k]) for k in a)
        )
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.dtype == object or b.dtype == object:
            return a.shape == b.shape and all(_equal(x, y) for x, y in zip(a.ravel(), b.ravel(), strict=True))
        nan = a.dtype.kind == "f"
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=nan)
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, (float, np.floating)) and isinstance(b, (float, np.floating)) and math.isnan(a):
        return math.isnan(b)
    return type(a) is type(b) and bool(a == b)


def _info_of(infos: dict, i: int) -> dict:
    """Sub-env ``i``'s info out of a vector info dict (the ``_key`` masks select the keys it has)."""
    out = {}
    for k, v in infos.items():
        if k.startswith("_") or not infos[f"_{k}"][i]:
            continue
        out[k] = _info_of(v, i) if isinstance(v, dict) else v[i]
    return out


def _scalar_equal(vec_value, scalar_value) -> bool:
    """A vector-info entry (numpy scalar / row / object) vs the scalar env's value."""
    if isinstance(scalar_value, dict):
        return (
            isinstance(vec_value, dict)
            and vec_value.keys() == scalar_value.keys()
            and all(_scalar_equal(vec_value[k], scalar_value[k]) for k in scalar_value)
        )
    if isinstance(scalar_value, np.ndarray):
        same = np.array_equal(vec_value, scalar_value, equal_nan=True)
        return same and vec_value.dtype == scalar_value.dtype
    if isinstance(scalar_value, float) and math.isnan(scalar_value):
        return math.isnan(float(vec_value))
    return vec_value == scalar_value


def _scalar_next_step(envs, done, actions):
    """N scalar envs driven like a NEXT_STEP vector env: a done env is reset by the next step."""
    out = []
    for i, env in enumerate(envs):
        if done[i]:
            obs, info = env.reset()
            out.append((obs, 0.0, False, False, info))
        else:
            out.append(env.step(actions[i]))
        done[i] = bool(out[-1][2] or out[-1][3])
    return out


# -------------------------------------------------------------------------------- gymnasium API
def test_make_vec_entry_point__same_as_scalar_envs_and_sync_vector_env_sequential_mode():
    vec = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", **SEQ)
    sync = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", **SEQ)
    scalars = [TrackMaintenanceEnv(**SEQ) for _ in range(2)]
    try:
        assert isinstance(vec.unwrapped, TrackMaintenanceVectorEnv)
        assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        assert vec.spec.kwargs["passages"] == 2 and vec.num_envs == 2
        obs, infos = vec.reset(seed=[7, 8])
        obs_s, infos_s = sync.reset(seed=[7, 8])
        np.testing.assert_array_equal(obs, obs_s)
        assert _equal(infos, infos_s)
        for i, env in enumerate(scalars):
            o, inf = env.reset(seed=7 + i)
            np.testing.assert_array_equal(obs[i], o)
            assert all(_scalar_equal(_info_of(infos, i)[k], v) for k, v in inf.items())
        done = [False, False]
        for t, actions in enumerate(ACTIONS):
            obs, rew, term, trunc, infos = vec.step(actions)
            obs_s, rew_s, term_s, trunc_s, infos_s = sync.step(actions)
            for a, b in ((obs, obs_s), (rew, rew_s), (term, term_s), (trunc, trunc_s)):
                assert a.dtype == b.dtype
                np.testing.assert_array_equal(a, b)
            assert _equal(infos, infos_s), t
            assert vec.observation_space.contains(obs)
            for i, (o, r, te, tr, inf) in enumerate(_scalar_next_step(scalars, done, actions)):
                np.testing.assert_array_equal(obs[i], o)
                assert rew[i] == r and term[i] == te and trunc[i] == tr
                vi = _info_of(infos, i)
                assert vi.keys() == inf.keys(), t
                assert all(_scalar_equal(vi[k], v) for k, v in inf.items()), t
            # the episode structure of passages=2: decision, decision (terminates), autoreset, decision
            assert term.tolist() == [[False, False], [True, True], [False, False], [False, False]][t]
            if t == 2:
                assert rew.tolist() == [0.0, 0.0] and "reward_cost" not in infos
                assert infos["passage"].tolist() == [0, 0]
    finally:
        vec.close()
        sync.close()


def test_spaces_metadata_and_errors():
    vec = TrackMaintenanceVectorEnv(3, model="small")
    single = TrackMaintenanceEnv(model="small")
    try:
        assert vec.single_observation_space == single.observation_space
        assert vec.single_action_space == single.action_space
        assert vec.observation_space.shape == (3, *single.observation_space.shape)
        assert vec.observation_space == gym.vector.utils.batch_space(single.observation_space, 3)
        assert vec.action_space == gym.vector.utils.batch_space(single.action_space, 3)
        assert isinstance(vec.metadata["autoreset_mode"], AutoresetMode)
        with pytest.raises(RuntimeError, match="reset"):
            vec.step(vec.action_space.sample())
        obs, _ = vec.reset(seed=0)
        assert vec.observation_space.contains(obs) and obs.dtype == np.float32
        bad = np.zeros((3, 8), dtype=np.int64)
        bad[1, 0] = 3
        before = [e.spectral_sample for e in vec.envs]
        with pytest.raises(ValueError):
            vec.step(bad)
        assert [e.spectral_sample for e in vec.envs] == before  # atomic: no sub-env changed
        assert vec.get_attr("n_bands") == (8, 8, 8) and vec.call("passage") == (0, 0, 0)
        vec.set_attr("_noise", [0.0, 0.0, 0.0])
        assert len(vec.np_random_seed) == 3
    finally:
        vec.close()
        single.close()
    with pytest.raises(ValueError, match="num_envs"):
        TrackMaintenanceVectorEnv(0, model="small")
    with pytest.raises(ValueError, match="n_threads"):
        TrackMaintenanceVectorEnv(2, n_threads=0, model="small")


def test_n_threads_and_batch_do_not_change_results():
    a = TrackMaintenanceVectorEnv(2, n_threads=1, **FAST)
    b = TrackMaintenanceVectorEnv(2, n_threads=2, **FAST)
    try:
        oa, _ = a.reset(seed=3, options={"scenario": 5})
        ob, _ = b.reset(seed=3, options={"scenario": 5})
        np.testing.assert_array_equal(oa, ob)
        act = np.array([[1, 2, 0], [0, 0, 2]])
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        np.testing.assert_array_equal(ra[1], rb[1])
        assert _equal(ra[4], rb[4])
        assert ra[4]["scenario"]["index"].tolist() == [5, 5]
    finally:
        a.close()
        b.close()


def test_same_step_and_disabled_autoreset_modes_match_sync_vector_env():
    for mode in (AutoresetMode.SAME_STEP, AutoresetMode.DISABLED):
        vec = gym.make_vec(
            ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", autoreset_mode=mode, **FAST
        )
        sync = gym.make_vec(
            ENV_ID, num_envs=2, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **FAST
        )
        try:
            assert vec.metadata["autoreset_mode"] == mode
            a, b = vec.reset(seed=11), sync.reset(seed=11)
            np.testing.assert_array_equal(a[0], b[0])
            act = np.array([[1, 0, 2], [2, 2, 0]])
            ra, rb = vec.step(act), sync.step(act)
            for x, y in zip(ra[:4], rb[:4], strict=True):
                np.testing.assert_array_equal(x, y)
            assert ra[2].tolist() == [True, True]
            if mode == AutoresetMode.SAME_STEP:
                # the returned obs is the next episode's first; the last one is in final_obs
                assert ra[4].keys() == rb[4].keys() and "final_obs" in ra[4]
                for i in range(2):
                    np.testing.assert_array_equal(ra[4]["final_obs"][i], rb[4]["final_obs"][i])
                    assert _equal(ra[4]["final_info"], rb[4]["final_info"])
                assert _equal(
                    {k: v for k, v in ra[4].items() if k not in ("final_obs",)},
                    {k: v for k, v in rb[4].items() if k not in ("final_obs",)},
                )
            else:
                assert _equal(ra[4], rb[4])
                with pytest.raises(RuntimeError, match="DISABLED"):
                    vec.step(act)
                for m in ([True, False], [False, True]):
                    o1, i1 = vec.reset(options={"reset_mask": np.array(m)})
                    o2, i2 = sync.reset(options={"reset_mask": np.array(m)})
                    np.testing.assert_array_equal(o1, o2)
                    assert _equal(i1, i2)
                    if m[1] is False:
                        with pytest.raises(RuntimeError, match="DISABLED"):  # sub-env 1 still ended
                            vec.step(act)
                ra, rb = vec.step(act), sync.step(act)
                np.testing.assert_array_equal(ra[1], rb[1])
                assert _equal(ra[4], rb[4])
        finally:
            vec.close()
            sync.close()


# ------------------------------------------------------------------------------ solver failures
def test_solver_failure_in_one_lane_ends_only_that_episode(monkeypatch):
    real = tbi_env.simulate_batch
    calls = []

    def second_lane_diverges(passages, **kw):
        calls.append(len(passages))
        out = real(passages, **kw)
        if len(passages) == 2:
            out[1] = DivergenceError("state blew up", step=12, time=0.012)
        return out

    vec = TrackMaintenanceVectorEnv(2, n_threads=1, **{**FAST, "passages": 2})  # the batched path
    ref = TrackMaintenanceEnv(**{**FAST, "passages": 2})
    try:
        vec.reset(seed=[1, 2])
        ref.reset(seed=1)
        monkeypatch.setattr(tbi_env, "simulate_batch", second_lane_diverges)
        act = np.array([[1, 0, 2], [0, 2, 2]])
        obs, rew, term, trunc, infos = vec.step(act)
        assert calls == [2]  # one batched call for both lanes
        assert term.tolist() == [False, True] and trunc.tolist() == [False, False]
        assert infos["solver_failed"].tolist() == [False, True]
        assert "DivergenceError" in infos["failure_reason"][1] and infos["failure_reason"][0] == ""
        assert infos["reward_safety"][1] == -vec.envs[1].reward_fn.divergence_penalty
        assert infos["reward_comfort"][1] == 0.0 and math.isnan(infos["unloading_ratio_max"][1])
        assert vec.observation_space.contains(obs)
        o, r, te, _, inf = ref.step(act[0])  # lane 0 is what the scalar env gives
        np.testing.assert_array_equal(obs[0], o)
        assert rew[0] == r and te is False and _info_of(infos, 0)["summary"] == inf["summary"]
        # next step: lane 1 autoresets (fresh episode), lane 0 runs its second passage and ends
        obs, rew, term, _, infos = vec.step(act)
        assert calls == [2, 1] and term.tolist() == [True, False] and rew[1] == 0.0
        assert infos["passage"].tolist() == [1, 0]
    finally:
        vec.close()
        ref.close()


def test_a_raising_batch_is_solved_lane_by_lane_so_only_the_failing_lane_fails(monkeypatch):
    real = tbi_env.simulate_batch
    vec = TrackMaintenanceVectorEnv(3, n_threads=1, **FAST)  # the batched path
    try:
        vec.reset(seed=4)
        bad_speed = vec.envs[2].speed_kmh

        def raises_for_lane_2(passages, **kw):
            if any(p["speed_kmh"] == bad_speed for p in passages):
                raise FloatingPointError("overflow in lane 2")
            return real(passages, **kw)

        monkeypatch.setattr(tbi_env, "simulate_batch", raises_for_lane_2)
        _, _, term, _, infos = vec.step(np.zeros((3, 3), dtype=np.int64))
        assert infos["solver_failed"].tolist() == [False, False, True] and term.all()
        assert infos["failure_reason"][2] == "FloatingPointError: overflow in lane 2"
    finally:
        vec.close()


def test_step__a_failing_passage_fails_only_its_sub_env_on_two_threads(monkeypatch):
    """Three passages on two threads (single passages, ``grouping="auto"``): a diverging passage fails only
    its sub-env, the others give exactly the scalar env's step, and an invalid action raises before any
    sub-env changed."""
    real = tbi_env.simulate_batch
    vec = TrackMaintenanceVectorEnv(3, n_threads=2, **FAST)
    refs = [TrackMaintenanceEnv(**FAST) for _ in range(3)]
    try:
        vec.reset(seed=4)
        for k, r in enumerate(refs):
            r.reset(seed=4 + k)
        speeds = [e.speed_kmh for e in vec.envs]

        def diverges_for_1(passages, **kw):
            out = real(passages, **kw)
            return [
                DivergenceError("state blew up", step=12, time=0.012) if p["speed_kmh"] == speeds[1] else r
                for p, r in zip(passages, out, strict=True)
            ]

        monkeypatch.setattr(tbi_env, "simulate_batch", diverges_for_1)
        with pytest.raises(ValueError):
            vec.step(np.array([[0, 0, 0], [0, 0, 0], [0, 0, 7]]))  # sub-env 2's action is invalid
        assert [e._passage for e in vec.envs] == [0, 0, 0]  # nothing changed
        act = np.array([[1, 0, 2], [0, 2, 2], [0, 0, 0]])
        obs, rew, term, _, infos = vec.step(act)
        assert infos["solver_failed"].tolist() == [False, True, False] and term[1]
        assert "DivergenceError" in infos["failure_reason"][1]
        for k in (0, 2):
            o, r, *_, inf = refs[k].step(act[k])
            np.testing.assert_array_equal(obs[k], o)
            assert rew[k] == r and _info_of(infos, k)["summary"] == inf["summary"]
    finally:
        vec.close()
        for r in refs:
            r.close()


def test_single_and_lane_plans_give_the_same_steps(monkeypatch):
    """The vector env's batched step with the passages on the single-passage kernel and on lane groups
    (the plan forced either way) gives the same observations, rewards and infos, bit for bit."""
    from tbi_env.physics import batched

    act = np.array([[1, 2, 0], [0, 0, 2], [2, 2, 2]])
    outs = []
    for plan in ("single", "lanes"):
        monkeypatch.setattr(batched, "plan_grouping", lambda n, nt, g="auto", plan=plan: plan)
        vec = TrackMaintenanceVectorEnv(3, n_threads=2, **{**FAST, "passages": 2})
        try:
            vec.reset(seed=11)
            outs.append([vec.step(act) for _ in range(3)])
        finally:
            vec.close()
    for sa, sb in zip(*outs, strict=True):
        for x, y in zip(sa[:4], sb[:4], strict=True):
            np.testing.assert_array_equal(x, y)
        assert _equal(sa[4], sb[4])


# ------------------------------------------------------------------------------ the SB3 adapter
def _run_sb3(venv, actions, seed):
    venv.seed(seed)
    out = [(venv.reset(), [dict(i) for i in venv.reset_infos])]
    for a in actions:
        out.append(venv.step(a))
    venv.close()
    return out


def _assert_same_sb3(a, b, *, exact_rewards=True):
    (oa, ria), (ob, rib) = a[0], b[0]
    np.testing.assert_array_equal(oa, ob)
    assert all(_equal(x, y) for x, y in zip(ria, rib, strict=True))
    for sa, sb in zip(a[1:], b[1:], strict=True):
        np.testing.assert_array_equal(sa[0], sb[0])
        np.testing.assert_array_equal(sa[2], sb[2])
        if exact_rewards:
            np.testing.assert_array_equal(sa[1], sb[1])
        else:
            np.testing.assert_array_equal(np.float32(sa[1]), np.float32(sb[1]))
        for ia, ib in zip(sa[3], sb[3], strict=True):
            ia, ib = dict(ia), dict(ib)
            ea, eb = ia.pop("episode", None), ib.pop("episode", None)
            assert (ea is None) == (eb is None)
            if ea is not None:
                ea, eb = dict(ea), dict(eb)
                ea.pop("t"), eb.pop("t")  # wall-clock time
                assert ea == eb
            assert _equal(ia, ib), sorted(ia)


@pytest.mark.slow
def test_sb3_adapter__same_trajectories_as_dummy_and_subproc_vec_env(tmp_path):
    from agents import ppo as H
    from agents.vec_env import NativeVecEnv

    kwargs = {**FAST, "passages": 2}
    actions = [
        np.array([[1, 0, 2], [0, 2, 2]]),
        np.array([[0, 0, 0], [2, 1, 0]]),
        np.array([[1, 1, 1], [0, 0, 1]]),
    ]
    native = H.make_vec_env(2, seed=20, env_kwargs=kwargs, monitor_dir=tmp_path / "n")
    assert isinstance(native, NativeVecEnv)
    assert native.env_is_wrapped(__import__("stable_baselines3").common.monitor.Monitor) == [True, True]
    a = _run_sb3(native, actions, 20)
    d = _run_sb3(
        H.make_vec_env(2, seed=20, env_kwargs=kwargs, monitor_dir=tmp_path / "d", vec_env="dummy"),
        actions,
        20,
    )
    _assert_same_sb3(a, d)
    # two steps per episode: done after the 2nd step, with the terminal observation and a reset
    assert a[2][2].tolist() == [True, True] and a[1][2].tolist() == [False, False]
    assert "terminal_observation" in a[2][3][0] and a[2][3][0]["TimeLimit.truncated"] is False
    ep = a[2][3][1]["episode"]
    assert ep["l"] == 2 and set(H.INFO_KEYWORDS) <= set(ep)
    assert math.isclose(ep["r"], float(a[1][1][1]) + float(a[2][1][1]), rel_tol=1e-6)
    # the same monitor files and columns as the per-worker Monitors
    for i in range(2):
        fn, fd = tmp_path / "n" / f"train_{i}.monitor.csv", tmp_path / "d" / f"train_{i}.monitor.csv"
        ln, ld = fn.read_text().splitlines(), fd.read_text().splitlines()
        assert ln[1] == ld[1] and len(ln) == len(ld) == 3  # header line, columns, one episode
        assert [c.split(",")[0] for c in ln[2:]] == [c.split(",")[0] for c in ld[2:]]  # r
    # SubprocVecEnv (fresh worker processes) on the same seeds: rewards as float64 there, float32 here
    s = _run_sb3(H.make_vec_env(2, seed=20, env_kwargs=kwargs, vec_env="subproc"), actions[:2], 20)
    _assert_same_sb3(a[:3], s, exact_rewards=False)


def test_sb3_adapter__eval_env_cycles_the_same_validation_scenarios():
    from agents import ppo as H

    act = [np.zeros((2, 3), dtype=np.int64)] * 3
    a = _run_sb3(H.make_eval_vec_env(range(4), env_kwargs=FAST, n_envs=2), act, 0)
    d = _run_sb3(H.make_eval_vec_env(range(4), env_kwargs=FAST, n_envs=2, vec_env="dummy"), act, 0)
    _assert_same_sb3(a, d)
    # env 0 cycles scenarios 0, 1, env 1 scenarios 2, 3 (validation split), one per episode
    assert [r["scenario"]["index"] for r in a[0][1]] == [0, 2]
    assert [[i["scenario"]["index"] for i in step[3]] for step in a[1:]] == [[0, 2], [1, 3], [0, 2]]
    assert all(i["scenario"]["split"] == "validation" for step in a[1:] for i in step[3])


@pytest.mark.slow
def test_train_py_runs_with_the_native_vec_env(tmp_path):
    import yaml

    spec = importlib.util.spec_from_file_location("tbi_train_script_native", ROOT / "train.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["tbi_train_script_native"] = mod
    spec.loader.exec_module(mod)
    hp = tmp_path / "ppo.yml"
    hp.write_text(
        yaml.safe_dump(
            {
                ENV_ID: {
                    "n_envs": 2,
                    "n_timesteps": 8,
                    "policy": "MlpPolicy",
                    "n_steps": 4,
                    "batch_size": 8,
                    "n_epochs": 1,
                    "policy_kwargs": "dict(net_arch=[8])",
                    "env_kwargs": FAST,
                    "normalize": True,
                    "monitor_kwargs": {"info_keywords": ["reward_cost", "reward_safety", "contact_lost"]},
                }
            }
        )
    )
    out = tmp_path / "run"
    argv = [
        "--hyperparams",
        str(hp),
        "--out",
        str(out),
        "--no-progress",
        "--eval-freq",
        "4",
        "--eval-episodes",
        "2",
        "--save-freq",
        "4",
        "--total-steps",
        "8",
        "--n-threads",
        "1",
    ]
    assert mod.main(argv) == 0
    cfg = yaml.safe_load((out / "config.yml").read_text())
    assert cfg["vec_env"] == "native" and cfg["n_threads"] == 1 and cfg["num_timesteps"] == 8
    assert (out / "final_model.zip").is_file() and (out / "vecnormalize.json").is_file()
    assert (out / "eval" / "evaluations.npz").is_file()
    for name in ("train_0", "train_1", "eval_0", "eval_1"):
        lines = (out / "monitor" / f"{name}.monitor.csv").read_text().splitlines()
        assert lines[1] == "r,l,t,reward_cost,reward_safety,contact_lost" and len(lines) > 2
    # resume from the 4-step checkpoint with the VecNormalize statistics next to it
    out2 = tmp_path / "resumed"
    argv2 = [c if c != str(out) else str(out2) for c in argv]
    argv2 += ["--resume", str(out / "checkpoints" / "ppo_4_steps.zip"), "--eval-freq", "0"]
    argv2[argv2.index("--total-steps") + 1] = "12"
    assert mod.main(argv2) == 0
    assert yaml.safe_load((out2 / "config.yml").read_text())["num_timesteps"] == 12
