"""The oracle on the real solver: superposition vs full solves, and against brute force over all actions."""

import itertools

import numpy as np
import pytest
from _oracle_helpers import n_changing_treatments

from agents.evaluation import make_eval_env
from agents.oracle import band_responses, oracle_search, screen_actions, superposed_summary


@pytest.fixture
def env(two_band_env_kwargs):
    e = make_eval_env(two_band_env_kwargs)
    yield e
    e.close()


def _full_rewards(env, split, k):
    out = {}
    for a in itertools.product(range(3), repeat=env.unwrapped.n_bands):
        env.reset(options={"scenario": k, "split": split})
        _, r, _, _, info = env.step(np.array(a))
        out[a] = (r, info)
    return out


@pytest.mark.parametrize("k", [0, 1])
def test_oracle__equals_brute_force_over_all_9_actions(env, k):
    brute = _full_rewards(env, "validation", k)
    env.reset(options={"scenario": k, "split": "validation"})
    res = oracle_search(env)
    best = max(brute, key=lambda a: brute[a][0])
    assert res.action == best
    assert res.reward == brute[best][0]  # the same solve as env.step, bit for bit
    assert res.proven and res.n_candidates == 9 and res.n_linear_solves == 2 + n_changing_treatments(env)


def test_superposition__matches_full_solves_where_contact_is_kept(env):
    env.reset(options={"scenario": 2, "split": "validation"})
    br = band_responses(env, keep_histories=True)
    scr = screen_actions(br)
    u = env.unwrapped
    brute = _full_rewards(env, "validation", 2)
    env.reset(options={"scenario": 2, "split": "validation"})
    for i, a in enumerate(scr["actions"]):
        r_full, info = brute[tuple(int(x) for x in a)]
        assert bool(scr["contact_lost"][i]) == bool(info["contact_lost"])  # the contact-lost flag is exact
        if info["contact_lost"]:
            continue
        s = superposed_summary(br, a)
        for key in ("carbody_acceleration_max", "unloading_ratio_max", "contact_force_min"):
            assert s[key] == pytest.approx(info["summary"][key], rel=1e-6), key
        assert scr["carbody_acceleration_max"][i] == pytest.approx(s["carbody_acceleration_max"], rel=1e-12)
        r_sup, _ = u.reward_from_summary(s, a)
        assert r_sup == pytest.approx(r_full, rel=1e-6, abs=1e-9)
