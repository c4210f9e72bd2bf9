"""The default reward's terms against hand-computed values (module docstring of tbi_env.envs.reward)."""

from __future__ import annotations

import math

import pytest

from tbi_env.envs.reward import RewardFn


def _r(**kw):
    base = dict(
        maintenance_cost_eur=0.0, carbody_acceleration_max=0.0, unloading_ratio_max=0.0, contact_lost=False
    )
    return RewardFn()(**{**base, **kw})


def test_cost_term__per_10_keur():
    total, t = _r(maintenance_cost_eur=25_000.0)
    assert t["reward_cost"] == -2.5 and total == -2.5


def test_comfort_term__quadratic_in_the_limit_ratio():
    _, t = _r(carbody_acceleration_max=0.65)
    assert t["reward_comfort"] == pytest.approx(-10 * 0.5**2)
    _, t = _r(carbody_acceleration_max=1.3)
    assert t["reward_comfort"] == pytest.approx(-10.0)


@pytest.mark.parametrize(
    "u, lost, sep, expected",
    [
        (0.3, False, None, 0.0),  # below the allowable 0.6: no safety cost
        (0.6, False, None, 0.0),
        (0.8, False, None, -2.0),  # half way to full unloading: w_s / 2
        (1.0, True, 0.5e-3, -4.0 - 5.0),  # 0.5 mm jump: half the jump penalty
        (1.0, True, 2e-3, -4.0 - 10.0),  # capped at s_ref = 1 mm
        (1.0, True, None, -14.0),  # unknown height: full penalty
        (1.0, True, float("nan"), -14.0),
    ],
)
def test_safety_term__hinge_on_unloading_and_graded_jump(u, lost, sep, expected):
    _, t = _r(unloading_ratio_max=u, contact_lost=lost, separation_max=sep)
    assert t["reward_safety"] == pytest.approx(expected)


def test_total__is_the_python_sum_and_failure_penalty():
    total, t = _r(maintenance_cost_eur=7_000.0, carbody_acceleration_max=0.4, unloading_ratio_max=0.9)
    assert total == t["reward_cost"] + t["reward_comfort"] + t["reward_safety"]
    total, t = _r(maintenance_cost_eur=1_000.0, diverged=True, carbody_acceleration_max=math.nan)
    assert t == {"reward_cost": -0.1, "reward_comfort": 0.0, "reward_safety": -25.0} and total == -25.1


def test_reward_fn__validates_fields():
    with pytest.raises(ValueError, match="unloading_ratio_limit"):
        RewardFn(unloading_ratio_limit=1.0)
    with pytest.raises(ValueError, match="separation_reference_m"):
        RewardFn(separation_reference_m=0.0)
    with pytest.raises(ValueError, match="comfort_weight"):
        RewardFn(comfort_weight=-1.0)
