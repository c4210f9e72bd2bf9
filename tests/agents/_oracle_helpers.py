"""Helpers of the oracle tests."""

from __future__ import annotations

import numpy as np


def n_changing_treatments(env) -> int:
    """Treatments (band, method code 1 .. K - 1) whose band profile differs from the untreated one, counted
    from ``env.unwrapped.band_component`` (the env must be reset): the linear solves the oracle makes
    besides ``R(0)`` and ``R(r)``."""
    u = env.unwrapped
    k = int(np.asarray(env.action_space.nvec).reshape(-1)[0])
    return sum(
        bool(np.any(u.band_component(b, m).r != u.band_component(b, 0).r))
        for b in range(u.n_bands)
        for m in range(1, k)
    )
