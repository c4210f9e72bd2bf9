"""Newmark average acceleration against exact one-DOF solutions, and its dt-convergence order —
for the generic integrator (``tbi_env.physics.newmark.integrate_linear``) and for the full solver.

Average acceleration is second order: the global error falls as dt² (slope 2 on log-log), it has no
numerical damping (the free amplitude of an undamped oscillator is kept exactly) and its period
elongation is (ω·dt)²/12 to leading order.
"""

import dataclasses

import numpy as np
import pytest
from _references import sdof_exact_free, sdof_exact_harmonic

import tbi_env
from tbi_env.physics.newmark import integrate_linear

OMEGA = 2 * np.pi * 5.0  # [rad/s]


def _free(dt: float, zeta: float, t_end: float = 3.0):
    n = int(round(t_end / dt))
    m, k = 1.0, OMEGA**2
    c = 2 * zeta * OMEGA
    t, u, v, a = integrate_linear(
        np.array([[m]]),
        np.array([[c]]),
        np.array([[k]]),
        lambda t: np.zeros(1),
        np.array([0.01]),
        np.array([0.0]),
        dt,
        n,
    )
    return t, u[:, 0], v[:, 0], a[:, 0]


@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_newmark_free_vibration__second_order(zeta):
    dts = np.array([0.01, 0.005, 0.0025, 0.00125])
    errs = []
    for dt in dts:
        t, u, _, _ = _free(dt, zeta)
        exact = sdof_exact_free(t, omega=OMEGA, zeta=zeta, u0=0.01, v0=0.0)
        errs.append(np.abs(u - exact).max() / 0.01)
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert slope == pytest.approx(2.0, abs=0.1), errs
    # the error is the phase drift of the period elongation: ω·t·(ω·dt)²/12 of the amplitude
    drift = OMEGA * 3.0 * (OMEGA * dts[-1]) ** 2 / 12
    assert errs[-1] < 1.1 * drift


def test_newmark_free_vibration__no_numerical_damping_and_period_elongation():
    dt = 0.01
    t, u, v, _ = _free(dt, 0.0, t_end=20.0)
    energy = 0.5 * v**2 + 0.5 * OMEGA**2 * u**2  # per unit mass [m²/s²]
    assert np.abs(energy / energy[0] - 1.0).max() < 1e-12  # trapezoidal rule conserves the energy exactly
    # period from the zero crossings vs the exact discrete period ω̃·dt = 2·arctan(ω·dt/2), whose
    # leading term is the (ω·dt)²/12 elongation
    s = np.sign(u)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    tz = t[idx] - u[idx] * dt / (u[idx + 1] - u[idx])
    period = 2 * np.mean(np.diff(tz))
    x = OMEGA * dt / 2
    expected = 2 * np.pi / OMEGA * x / np.arctan(x)
    assert period == pytest.approx(expected, rel=1e-4)
    assert expected / (2 * np.pi / OMEGA) - 1 == pytest.approx((OMEGA * dt) ** 2 / 12, rel=0.02)


def test_newmark_forced_damped__matches_exact_and_second_order():
    zeta, om_f, f0 = 0.03, 2 * np.pi * 3.7, 5.0  # forcing F0/m sin(Ω t)
    dts = np.array([0.01, 0.005, 0.0025, 0.00125])
    errs = []
    for dt in dts:
        n = int(round(4.0 / dt))
        t, u, _, _ = integrate_linear(
            np.array([[1.0]]),
            np.array([[2 * zeta * OMEGA]]),
            np.array([[OMEGA**2]]),
            lambda tt: np.array([f0 * np.sin(om_f * tt)]),
            np.zeros(1),
            np.zeros(1),
            dt,
            n,
        )
        exact = sdof_exact_harmonic(t, omega=OMEGA, zeta=zeta, f0_over_m=f0, omega_f=om_f)
        errs.append(np.abs(u[:, 0] - exact).max() / np.abs(exact).max())
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert slope == pytest.approx(2.0, abs=0.1), errs
    assert errs[-1] < 1e-3


def test_full_solver__dt_convergence_slope_smooth_rail():
    """Small model, smooth rail, 250 km/h: max-abs history errors against a fine-dt run fall as dt²."""
    dt_ref = 6.25e-5
    dts = np.array([1e-3, 5e-4, 2.5e-4])
    model = tbi_env.load_model("small")
    model = dataclasses.replace(model, solver=dataclasses.replace(model.solver, dt_min=1e-6))

    def run(dt):
        return tbi_env.simulate(speed_kmh=250.0, band=None, model=model, dt=dt)

    ref = run(dt_ref)
    keys = ("bridge_displacement", "carbody_acceleration", "bridge_acceleration", "contact_force")
    errs = {k: [] for k in keys}
    for dt in dts:
        res = run(dt)
        stride = int(round(dt / dt_ref))
        n = min(len(res.time), (len(ref.time) - 1) // stride + 1)
        assert np.allclose(res.time[:n], ref.time[: (n - 1) * stride + 1 : stride], atol=1e-9)
        for key in keys:
            a = getattr(res, key)[:n]
            b = getattr(ref, key)[: (n - 1) * stride + 1 : stride]
            errs[key].append(np.abs(a - b).max() / np.abs(b).max())
    slopes = {k: np.polyfit(np.log(dts), np.log(e), 1)[0] for k, e in errs.items()}
    # measured 2.04, 1.98, 1.79
    for key in ("bridge_displacement", "carbody_acceleration", "bridge_acceleration"):
        assert 1.6 < slopes[key] < 2.3, (key, errs[key], slopes[key])
    # The contact-force history converges more slowly (measured slope 0.6 on this 1 m mesh): the moving
    # contact crosses element boundaries where the Hermite shape functions are only C1, so the forcing of
    # the ~100 Hz wheel-rail mode has kinks. It must still converge.
    e = errs["contact_force"]
    assert e[0] > e[1] > e[2] and e[2] < 0.02, e
