"""The oracle's batched solves (``tbi_env.simulate_batch``) give exactly the sequential results."""

import dataclasses

import numpy as np
import pytest
from _oracle_helpers import n_changing_treatments

from agents.evaluation import make_eval_env
from agents.oracle import _passage_kwargs, band_responses, oracle_search, select_best, superposition_check


def _same_result(a, b):
    da, db = dataclasses.asdict(a), dataclasses.asdict(b)
    da.pop("wall_time_s"), db.pop("wall_time_s")
    assert da == db


@pytest.mark.parametrize("seed", range(40))
@pytest.mark.parametrize("batch_size", [2, 8])
def test_select_best__chunked_speculative_search_replays_the_sequential_one(seed, batch_size):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 60))
    true = rng.normal(-5.0, 1.0, n)
    lost = rng.random(n) < rng.uniform(0.2, 1.0)
    ub = np.where(lost, true + rng.uniform(0.0, 3.0, n), true)
    lin = np.where(lost, true - rng.uniform(0.0, 3.0, n), true)
    cap = int(rng.integers(0, 12))
    always = [int(rng.integers(0, n))]
    if not lost.any() or (cap == 0 and lost.all()):
        lost[0], cap = True, max(cap, 1)
    seq = select_best(lin, lost, ub, lambda i: true[i], max_full_solves=cap, always=always)
    asked = []

    def batch(idx):
        assert 1 <= len(idx) <= batch_size and len(set(idx)) == len(idx)
        asked.extend(idx)
        return [true[i] for i in idx]

    chunked = select_best(
        lin,
        lost,
        ub,
        lambda i: true[i],
        max_full_solves=cap,
        always=always,
        full_reward_batch=batch,
        batch_size=batch_size,
    )
    for key in ("index", "reward", "full_rewards", "n_full_solves", "proven"):
        assert chunked[key] == seq[key], key
    assert seq["n_speculative_solves"] == 0
    assert len(set(asked)) == len(asked)  # no candidate solved twice
    assert set(seq["full_rewards"]) <= set(asked) | set(always)
    n_made = len(set(asked) | set(chunked["full_rewards"]))
    assert chunked["n_speculative_solves"] == n_made - chunked["n_full_solves"]


def test_select_best__rejects_a_bad_batch_size():
    with pytest.raises(ValueError, match="batch_size"):
        select_best([0.0], [True], [1.0], lambda i: 0.0, batch_size=0)


@pytest.fixture
def env(fast_env_kwargs):
    e = make_eval_env(fast_env_kwargs)
    yield e
    e.close()


@pytest.mark.parametrize(("k", "n_unchanged"), [(3, 0), (0, 2)])
def test_band_responses__batch_equals_one_solve_after_the_other(env, k, n_unchanged):
    """Every delta equals its own solve; validation scenario 0 has a band at its quality floor, whose two
    treatments change nothing and are not solved (their deltas are still those of the solve: 0)."""
    from tbi_env import simulate

    env.reset(options={"scenario": k, "split": "validation"})
    u = env.unwrapped
    br = band_responses(env, keep_histories=True)
    kw = _passage_kwargs(env)
    proto = u.band_component(0, 0)
    nb = u.n_bands

    def solve(r):
        res = simulate(
            **kw, irregularity=dataclasses.replace(proto, r=np.asarray(r, dtype=float)), contact_loss=False
        )
        cv = res.carbody_acceleration.shape[1] // 2
        on = np.asarray(res.on_bridge, dtype=bool)
        return np.concatenate([res.carbody_acceleration[:, cv], np.asarray(res.contact_force)[on]])

    v0 = solve(np.zeros_like(proto.r))
    untreated = np.sum([u.band_component(b, 0).r for b in range(nb)], axis=0)
    np.testing.assert_array_equal(br.base, solve(untreated))
    for b in range(nb):
        for m in (1, 2):
            d = solve(u.band_component(b, m).r - u.band_component(b, 0).r) - v0
            np.testing.assert_array_equal(br.delta[b, m], d)
    n_changing = n_changing_treatments(env)  # the others are not solved (delta 0, checked above)
    assert n_changing == 2 * nb - n_unchanged  # the scenario exercises what it is meant to
    assert br.n_linear_solves == 2 + n_changing


@pytest.mark.parametrize(("k", "cap"), [(0, 64), (0, 5), (3, 64)])
def test_oracle_search__batched_full_solves_give_the_sequential_result(env, k, cap):
    """Scenario 0 loses contact for all 27 actions (27 full solves; capped at 5: not proven), 3 keeps it."""
    env.reset(options={"scenario": k, "split": "validation"})
    seq = oracle_search(env, max_full_solves=cap, batch_size=1)
    env.reset(options={"scenario": k, "split": "validation"})
    bat = oracle_search(env, max_full_solves=cap, batch_size=8)
    _same_result(seq, bat)
    if k == 0:
        assert seq.n_full_solves > 1 and seq.proven == (cap == 64)


def test_superposition_check__runs_on_batched_solves(fast_env_kwargs):
    out = superposition_check(fast_env_kwargs, scenarios=[3], n_actions=2)
    assert out["contact_kept"]["n"] + out["contact_lost"]["n"] == 3
    assert max(out["superposed_vs_linear_solve_max_rel_error"].values()) < 1e-6


@pytest.mark.parametrize(
    ("n_threads", "cpus", "lane_groups"), [(1, 4, True), (None, 2, True), (None, 3, False)]
)
def test_solve_all__full_lane_groups_for_every_thread(monkeypatch, n_threads, cpus, lane_groups):
    """2 lane groups and 3 passages: the lane kernel gets the groups only where every thread has one
    (n_threads=None: the batch's default thread count, here ``cpus``); the rest goes one by one ("auto")."""
    import tbi_env
    from agents import oracle as O
    from tbi_env.physics import batched

    monkeypatch.setattr(batched, "default_threads", lambda: cpus)
    calls = []

    def fake(part, **kw):
        calls.append((len(part), kw["grouping"], kw["n_threads"]))
        return [None] * len(part)

    monkeypatch.setattr(tbi_env, "simulate_batch", fake)
    n_groups = 2 * batched.LANES
    assert len(O._solve_all({}, list(range(n_groups + 3)), n_threads=n_threads)) == n_groups + 3
    if lane_groups:
        assert calls == [(n_groups, "lanes", n_threads), (3, "auto", n_threads)]
    else:
        assert calls == [(n_groups + 3, "auto", n_threads)]
