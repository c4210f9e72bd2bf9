"""Newmark-β time integration: coefficients, a generic linear integrator and dt validation.

Average-acceleration Newmark (β = 1/4, γ = 1/2) is used throughout: unconditionally stable for
linear systems, second-order accurate, no numerical damping; its period elongation is about
(ω·dt)²/12. With the coefficients ``a0..a7`` (Bathe's notation) one step reads::

    (K + a0 M + a1 C) u₊ = f₊ + M (a0 u + a2 v + a3 a) + C (a1 u + a4 v + a5 a)
    a₊ = a0 (u₊ − u) − a2 v − a3 a,       v₊ = v + a6 a + a7 a₊
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

DT_ABS_MIN = 1e-7  # [s] smallest accepted time step
DT_ABS_MAX = 0.01  # [s] largest accepted time step (beyond it the ~200 Hz wheel mode is meaningless)
MAX_STEPS = 20_000_000  # [-] largest accepted number of steps of one passage


@dataclass(frozen=True, kw_only=True)
class NewmarkCoefficients:
    """Newmark integration constants for step ``dt`` [s] (a0 [1/s²], a1 [1/s], ... a7 [s])."""

    dt: float
    beta: float = 0.25
    gamma: float = 0.5

    def __post_init__(self) -> None:
        validate_dt(self.dt)
        if not (0.0 < self.beta <= 0.5) or not (0.0 < self.gamma <= 1.0):
            raise ValueError(
                f"Newmark beta = {self.beta}, gamma = {self.gamma} invalid; valid: 0<beta<=0.5, 0<gamma<=1"
            )
        if 2 * self.beta < self.gamma:
            raise ValueError(
                f"Newmark beta = {self.beta} < gamma/2 = {self.gamma / 2}: only conditionally stable; "
                "valid: 2·beta >= gamma >= 1/2"
            )

    @property
    def a(self) -> tuple[float, ...]:
        """(a0, a1, a2, a3, a4, a5, a6, a7)."""
        b, g, dt = self.beta, self.gamma, self.dt
        return (
            1 / (b * dt * dt),
            g / (b * dt),
            1 / (b * dt),
            1 / (2 * b) - 1,
            g / b - 1,
            dt / 2 * (g / b - 2),
            dt * (1 - g),
            g * dt,
        )


def validate_dt(dt: float, name: str = "dt") -> float:
    """Return ``dt`` as float; ValueError unless finite and in [DT_ABS_MIN, DT_ABS_MAX] s."""
    if isinstance(dt, bool) or not isinstance(dt, int | float | np.floating):
        raise ValueError(
            f"{name} = {dt!r} is invalid; valid: 'auto' or a number of seconds in "
            f"[{DT_ABS_MIN:g}, {DT_ABS_MAX:g}]"
        )
    dt = float(dt)
    if not math.isfinite(dt) or not (DT_ABS_MIN <= dt <= DT_ABS_MAX):
        raise ValueError(
            f"{name} = {dt!r} s is invalid; valid range [{DT_ABS_MIN:g}, {DT_ABS_MAX:g}] s "
            "(average-acceleration Newmark is unconditionally stable, but larger steps cannot "
            "represent the wheel-rail dynamics)"
        )
    return dt


def integrate_linear(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    force: Callable[[float], np.ndarray],
    u0: np.ndarray,
    v0: np.ndarray,
    dt: float,
    n_steps: int,
    beta: float = 0.25,
    gamma: float = 0.5,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Integrate M ü + C u̇ + K u = f(t) for a small dense system.

    Parameters
    ----------
    M, C, K : (n, n) arrays; force : callable t [s] -> (n,) force [N]; u0, v0 : (n,) initial state;
    dt : step [s]; n_steps : number of steps.

    Returns
    -------
    t : (n_steps+1,) [s]; u, v, a : (n_steps+1, n) displacement, velocity, acceleration.
    """
    co = NewmarkCoefficients(dt=dt, beta=beta, gamma=gamma)
    a0, a1, a2, a3, a4, a5, a6, a7 = co.a
    M, C, K = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (M, C, K))
    n = M.shape[0]
    u = np.zeros((n_steps + 1, n))
    v = np.zeros((n_steps + 1, n))
    acc = np.zeros((n_steps + 1, n))
    u[0], v[0] = u0, v0
    acc[0] = np.linalg.solve(M, force(0.0) - C @ v0 - K @ u0)
    Ainv = np.linalg.inv(K + a0 * M + a1 * C)
    for i in range(n_steps):
        t1 = (i + 1) * dt
        rhs = (
            force(t1) + M @ (a0 * u[i] + a2 * v[i] + a3 * acc[i]) + C @ (a1 * u[i] + a4 * v[i] + a5 * acc[i])
        )
        u[i + 1] = Ainv @ rhs
        acc[i + 1] = a0 * (u[i + 1] - u[i]) - a2 * v[i] - a3 * acc[i]
        v[i + 1] = v[i] + a6 * acc[i] + a7 * acc[i + 1]
    return np.arange(n_steps + 1) * dt, u, v, acc
