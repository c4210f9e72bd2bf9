"""The oracle on TrackMaintenance-v1 (standard metrics): the filtered quantities superpose like the raw
ones, so the superposed reward of every contact-keeping action is env.step's v1 reward up to rounding; the
contact-losing ones are bounded by their cost term; the chosen action's reward is env.step's exactly."""

import gymnasium as gym
import numpy as np
import pytest
from _oracle_helpers import n_changing_treatments

import tbi_env  # noqa: F401  (registration)
from agents.oracle import _search, band_responses, oracle_search, screen_actions
from tbi_env.envs.metrics import StandardMetrics

SPLIT = "train"


@pytest.fixture
def env(two_band_env_kwargs):
    e = gym.make("tbi_env/TrackMaintenance-v1", **two_band_env_kwargs)
    yield e
    e.close()


def _step(env, k, a):
    env.reset(options={"scenario": k, "split": SPLIT})
    _, r, _, _, info = env.step(np.asarray(a))
    return r, info


def test_band_responses__filtered_superposition_is_the_filtered_solve(env):
    """Wb-weighted car body acceleration and the low-passed wheel forces of the untreated track: the
    filtered base response equals StandardMetrics of the same (contact-free) solve."""
    import tbi_env as t
    from agents.oracle import _passage_kwargs, _profile_like

    env.reset(options={"scenario": 0, "split": SPLIT})
    u = env.unwrapped
    assert isinstance(u.metrics, StandardMetrics)
    br = band_responses(env)
    assert br.filtered is not None and br.filtered.base.shape == br.base.shape
    comps = [u.band_component(b, 0) for b in range(u.n_bands)]
    prof = _profile_like(comps[0], np.sum([c.r for c in comps], axis=0))
    res = t.simulate(**_passage_kwargs(env), irregularity=prof, contact_loss=False)
    m = u.metrics(res)
    scr = screen_actions(br.filtered, np.zeros((1, u.n_bands), dtype=np.int64), prune=False)
    assert scr["carbody_acceleration_max"][0] == pytest.approx(
        m["carbody_acceleration_weighted_max"], rel=1e-12
    )
    assert scr["unloading_ratio_max"][0] == pytest.approx(
        m["unloading_ratio_filtered_max"], rel=1e-9, abs=1e-12
    )
    # and the v0 env has no filtered part
    with gym.make(
        "tbi_env/TrackMaintenance-v0", **{k: v for k, v in u.spec.kwargs.items() if k != "version"}
    ) as e0:
        e0.reset(options={"scenario": 0, "split": SPLIT})
        assert band_responses(e0).filtered is None


@pytest.mark.parametrize("k", [0, 1, 2, 3])
def test_search__v1_rewards_are_env_step_rewards(env, k):
    env.reset(options={"scenario": k, "split": SPLIT})
    s = _search(env)
    n_exact = 0
    for i, a in enumerate(s.actions):
        r, info = _step(env, k, a)
        if i in s.full_rewards:
            assert s.full_rewards[i] == r, i
        if not s.lost[i]:
            if not info["contact_lost"]:  # kept everywhere (not only on the bridge): exact
                assert s.lin[i] == pytest.approx(r, rel=1e-9, abs=1e-12), (i, a)
                n_exact += 1
        else:
            assert s.upper_bound[i] >= r - 1e-12, i  # the proven bound (cost term alone)
    assert n_exact > 0
    env.reset(options={"scenario": k, "split": SPLIT})
    res = oracle_search(env)
    r_best, _ = _step(env, k, res.action)
    assert res.reward == r_best
    if res.proven:
        assert res.reward >= max(_step(env, k, a)[0] for a in s.actions) - 1e-9


@pytest.mark.parametrize(("k", "n_unchanged"), [(9, 2), (1, 4)])
def test_band_responses__unchanged_treatments_are_skipped_with_the_same_bits(env, k, n_unchanged):
    """Train scenario 9 has one band at its quality floor, 1 both: their treatments change nothing and are
    not solved; every response (raw, filtered, off the bridge, the histories) is byte-identical to the one
    that solves them."""
    env.reset(options={"scenario": k, "split": SPLIT})
    u = env.unwrapped
    assert (
        2 * u.n_bands - n_changing_treatments(env) == n_unchanged
    )  # the scenario exercises what it is meant to
    fast = band_responses(env, keep_histories=True, off_bridge=True)
    full = band_responses(env, keep_histories=True, off_bridge=True, skip_unchanged=False)
    assert full.n_linear_solves == 2 + 2 * u.n_bands
    assert fast.n_linear_solves == full.n_linear_solves - n_unchanged
    for a, b in ((fast, full), (fast.filtered, full.filtered)):
        for name in ("base", "delta", "static_on"):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    assert fast.off_base.tobytes() == full.off_base.tobytes()
    assert fast.off_delta.tobytes() == full.off_delta.tobytes()
    assert fast.histories.keys() == full.histories.keys()
    for key, h in full.histories.items():
        if isinstance(h, dict):
            for name, v in h.items():
                assert np.asarray(fast.histories[key][name]).tobytes() == np.asarray(v).tobytes(), (key, name)
    assert _search(env).n_linear_solves == fast.n_linear_solves  # the search reports the solves it made
