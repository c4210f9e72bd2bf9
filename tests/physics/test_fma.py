"""physics.fma: the explicit fused multiply-add (one rounding) and the branch-free select of the kernels."""

import numpy as np
from numba import njit

from tbi_env.physics.fma import fma, select


@njit(cache=False)
def _fma(x, y, z):
    return fma(x, y, z)


@njit(cache=False)
def _select(c, x, y):
    return select(c, x, y)


def test_fma__rounds_once():
    # (1 + e)(1 - e) - 1 = -e^2 exactly: one rounding keeps it, a separate multiply rounds it to 0
    e = 2.0**-30
    assert (1.0 + e) * (1.0 - e) - 1.0 == 0.0
    assert _fma(1.0 + e, 1.0 - e, -1.0) == -(e * e)


def test_fma__agrees_with_exact_rational_arithmetic_on_random_data():
    from fractions import Fraction

    rng = np.random.default_rng(0)
    for x, y, z in rng.standard_normal((200, 3)):
        exact = Fraction(x) * Fraction(y) + Fraction(z)
        assert _fma(x, y, z) == float(exact)  # float(Fraction) rounds to nearest, like fma


def test_select__picks_without_touching_the_other_value():
    assert _select(True, 1.5, np.nan) == 1.5
    assert np.isnan(_select(False, 1.5, np.nan))
    assert _select(False, np.inf, -2.0) == -2.0
