"""Time integrators: generalised-α (Chung & Hulbert) beside average-acceleration Newmark.

ρ∞ = 1 reproduces average acceleration to rounding (fast kernel and sparse reference); the scheme is
second order (convergence slope in dt) and its spectral radius at high ω·dt is ρ∞; the fast kernel
equals the independently written reference; with a near-rigid contact (k_H = 1e11 N/m) at dt = 1 ms
it is stable, keeps contact on a smooth rail and agrees with the converged run; the contact-stiffness
warning fires where average acceleration is unsafe and not where the scheme damps the contact mode.
"""

import dataclasses
import warnings

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

import tbi_env
from tbi_env.physics import api, solver
from tbi_env.physics.config import ContactConfig, ModelConfig
from tbi_env.physics.errors import ContactStiffnessWarning, DivergenceError, UnderResolvedWarning
from tbi_env.physics.newmark import GeneralizedAlphaCoefficients, integrate_linear, spectral_radius
from tbi_env.physics.results import HISTORY_FIELDS as FIELDS

GA = "generalized-alpha"
# (speed, band, seed, dt, contact_loss): smooth, irregular (linear spring), wheel jump (contact loss)
CASES = [
    (300.0, None, None, 0.002, True),
    (300.0, (1.0, 30.0), 3, 0.002, False),
    (380.0, (0.5, 30.0), 2, 0.001, True),
]


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def _run(**kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnderResolvedWarning)
        warnings.simplefilter("ignore", ContactStiffnessWarning)
        return tbi_env.simulate(**kw)


# ---- coefficients and one-DOF closed-form behaviour ----


def test_coefficients__chung_hulbert_formulas_and_rho_one_is_average_acceleration():
    for rho in (0.0, 0.5, 0.8, 1.0):
        co = GeneralizedAlphaCoefficients(dt=1e-3, rho_inf=rho)
        assert co.alpha_m == pytest.approx((2 * rho - 1) / (rho + 1))
        assert co.alpha_f == pytest.approx(rho / (rho + 1))
        assert co.gamma == pytest.approx(0.5 - co.alpha_m + co.alpha_f)
        assert co.beta == pytest.approx((1 - co.alpha_m + co.alpha_f) ** 2 / 4)
        assert co.kernel[11] == pytest.approx(rho)  # r = αf / (1 − αf) = ρ∞
    one = GeneralizedAlphaCoefficients(dt=1e-3, rho_inf=1.0)
    assert (one.beta, one.gamma) == (0.25, 0.5)
    with pytest.raises(ValueError, match=r"rho_inf = 1.5 is invalid; valid range: \[0, 1\]"):
        GeneralizedAlphaCoefficients(dt=1e-3, rho_inf=1.5)


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.8, 0.9, 1.0])
def test_spectral_radius__tends_to_rho_inf_and_is_one_for_average_acceleration(rho):
    assert spectral_radius(1e7, GA, rho) == pytest.approx(rho, abs=1e-4)
    assert spectral_radius(0.01, GA, rho) == pytest.approx(1.0, abs=1e-5)  # no low-frequency damping
    for wdt in (0.1, 1.0, 10.0, 1e4):
        assert spectral_radius(wdt, "newmark") == pytest.approx(1.0, abs=1e-12)
    # monotone between (the scheme damps more the less the mode is resolved)
    r = [spectral_radius(w, GA, rho) for w in (0.1, 1.0, 3.0, 10.0, 100.0)]
    assert all(a >= b - 1e-12 for a, b in zip(r, r[1:], strict=False))


@pytest.mark.parametrize("rho", [0.0, 0.6, 0.9])
def test_one_dof__free_vibration_decays_by_the_spectral_radius_when_unresolved(rho):
    # ω·dt = 200: the amplitude decays per step by the spectral radius (≈ ρ∞; 0: annihilated)
    w, dt, n = 2 * np.pi * 1e4, 200.0 / (2 * np.pi * 1e4), 200
    _, u, _, _ = integrate_linear(
        [[1.0]],
        [[0.0]],
        [[w * w]],
        lambda t: np.zeros(1),
        np.array([1.0]),
        np.array([0.0]),
        dt,
        n,
        integrator=GA,
        rho_inf=rho,
    )
    if rho == 0.0:
        assert np.max(np.abs(u[6:, 0])) < 1e-8
    else:
        k = np.arange(100, n + 1)  # (a double root at infinity: u ~ n·λⁿ, the fitted rate is within 1 %)
        rate = np.exp(np.polyfit(k, np.log(np.abs(u[100:, 0])), 1)[0])
        assert rate == pytest.approx(spectral_radius(w * dt, GA, rho), rel=0.01)
        assert rate == pytest.approx(rho, abs=0.03)


def test_one_dof__generalized_alpha_is_second_order():
    w = 2 * np.pi * 5.0
    errs = []
    dts = np.array([0.004, 0.002, 0.001, 0.0005])
    for dt in dts:
        n = int(round(1.0 / dt))
        t, u, _, _ = integrate_linear(
            [[1.0]],
            [[0.0]],
            [[w * w]],
            lambda t: np.zeros(1),
            np.array([0.01]),
            np.array([0.0]),
            dt,
            n,
            integrator=GA,
            rho_inf=0.8,
        )
        errs.append(np.max(np.abs(u[:, 0] - 0.01 * np.cos(w * t))) / 0.01)
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert slope == pytest.approx(2.0, abs=0.2), errs


# ---- the solver: ρ∞ = 1, parity, convergence ----


@pytest.mark.parametrize(("speed", "band", "seed", "dt", "contact_loss"), CASES)
def test_rho_inf_one__reproduces_average_acceleration_to_rounding(speed, band, seed, dt, contact_loss):
    kw = dict(speed_kmh=speed, band=band, seed=seed, model="small", dt=dt, contact_loss=contact_loss)
    nm = _run(**kw)
    g1 = _run(integrator=GA, rho_inf=1.0, **kw)
    for f in FIELDS:  # in fact bit for bit: at ρ∞ = 1 the residual stays exactly 0
        assert _rel(getattr(g1, f), getattr(nm, f)) <= 1e-12, f
    if band == (0.5, 30.0):
        assert nm.summary()["contact_lost"]
        assert np.array_equal(g1.contact_force > 0.0, nm.contact_force > 0.0)


def test_rho_inf_one__reference_reproduces_average_acceleration_to_rounding():
    # the reference's textbook form carries K_c u − f of the step before: at ρ∞ = 1 its rounding (a
    # cancellation of the large elastic forces) alternates undamped; to the reference's own rounding
    # level (its Newmark parity with the kernel: displacements 1e-10, car body 1e-8)
    kw = dict(speed_kmh=300.0, band=(1.0, 30.0), seed=3, model="small", dt=0.002, method="reference")
    nm = _run(**kw)
    g1 = _run(integrator=GA, rho_inf=1.0, **kw)
    for f in FIELDS:
        tol = 1e-7 if f == "carbody_acceleration" else (1e-9 if "acceleration" in f else 1e-11)
        assert _rel(getattr(g1, f), getattr(nm, f)) <= tol, f


@pytest.mark.parametrize(("speed", "band", "seed", "dt", "contact_loss"), CASES)
def test_parity__generalized_alpha_fast_kernel_equals_sparse_reference(speed, band, seed, dt, contact_loss):
    kw = dict(
        speed_kmh=speed,
        band=band,
        seed=seed,
        model="small",
        dt=dt,
        contact_loss=contact_loss,
        integrator=GA,
        rho_inf=0.8,
    )
    fast = _run(**kw)
    ref = _run(method="reference", **kw)
    for f in FIELDS:
        tol = 1e-7 if f == "carbody_acceleration" else 1e-8  # as for Newmark (test_solver.py)
        assert _rel(getattr(fast, f), getattr(ref, f)) < tol, f
    if band == (0.5, 30.0):
        assert fast.summary()["contact_lost"]
        # complementarity at the end of every step, as for Newmark
        kH = 2.8e9
        F, sep = fast.contact_force, fast.separation
        assert np.all(F >= 0.0) and np.max(np.abs(F - kH * np.maximum(-sep, 0.0))) < 1e-6 * F.max()


def test_convergence__solver_is_second_order_in_dt():
    # mid-span deflection and car-body acceleration histories of the small model (smooth rail) at
    # common instants (every 2 ms) against a run at dt/8 of the finest
    kw = dict(speed_kmh=250.0, model="small", integrator=GA, rho_inf=0.8)
    dts = [1e-3, 5e-4, 2.5e-4]
    ref = _run(dt=3.125e-5, record_every=64, **kw)
    errs = []
    for dt in dts:
        r = _run(dt=dt, record_every=int(round(2e-3 / dt)), **kw)
        n = min(len(r.time), len(ref.time))
        assert np.allclose(r.time[:n], ref.time[:n])
        errs.append(_rel(r.bridge_displacement[:n], ref.bridge_displacement[:n]))
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert slope == pytest.approx(2.0, abs=0.2), errs


# ---- near-rigid contact ----


def _rigid(model="small"):
    m = api.load_model(model)
    return dataclasses.replace(m, contact=ContactConfig(hertz_stiffness=1e11))


def _filtered_peak(res, fc=30.0):
    sos = butter(4, fc, fs=1.0 / res.dt, output="sos")
    return float(np.max(np.abs(sosfiltfilt(sos, res.bridge_acceleration, axis=0))))


def _near_rigid_agreement(model, speed):
    m = _rigid(model)
    kw = dict(speed_kmh=speed, model=m, contact_loss=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ContactStiffnessWarning)  # the damped scheme is not warned about
        ga = _run(dt=1e-3, integrator=GA, rho_inf=0.8, **kw)
        conv = _run(dt=2.5e-4, **kw)  # average acceleration, converged: ω_H·dt = 1.87
    s, c = ga.summary(), conv.summary()
    assert not s["contact_lost"] and np.all(ga.contact_force > 0.0)  # smooth rail: contact kept
    # no chatter: the contact force stays near the converged run's range
    P = ga.static_wheel_loads[0]
    assert ga.contact_force.min() > 0.85 * P and ga.contact_force.max() < 1.15 * P
    out = {
        "deflection": abs(s["bridge_displacement_max"] / c["bridge_displacement_max"] - 1),
        "car body": abs(s["carbody_acceleration_max"] / c["carbody_acceleration_max"] - 1),
        "filtered deck acceleration": abs(_filtered_peak(ga) / _filtered_peak(conv) - 1),
    }
    for k, v in out.items():
        assert v < 0.01, (k, out)
    return out


def test_near_rigid_contact__small_model_generalized_alpha_at_1ms_agrees_with_converged_run():
    _near_rigid_agreement("small", 300.0)


@pytest.mark.slow
def test_near_rigid_contact__paper_model_generalized_alpha_at_1ms_agrees_with_converged_run():
    _near_rigid_agreement("paper", 300.0)


def test_near_rigid_contact__average_acceleration_at_1ms_is_warned_and_chatters():
    m = _rigid()
    with pytest.warns(ContactStiffnessWarning, match=r"omega_H\*dt = 7\.5"):
        try:
            res = tbi_env.simulate(speed_kmh=300.0, model=m, dt=1e-3)
        except DivergenceError:
            return
    F = res.contact_force[res.on_bridge]
    assert res.summary()["contact_lost"] or F.max() > 1.5 * res.static_wheel_loads[0]


def test_contact_stiffness_warning__criterion():
    paper = api.load_model("paper")
    assert not api.contact_mode_check(paper, 1e-3)["unsafe"]  # the paper's k_H at the paper's step
    c = api.contact_mode_check(_rigid("paper"), 1e-3)
    assert c["m_w"] == 1780.0 and c["omega_h"] == pytest.approx(np.sqrt(1e11 / 1780.0))
    assert c["unsafe"] and c["spectral_radius"] == 1.0
    assert not api.contact_mode_check(_rigid("paper"), 2.5e-4)["unsafe"]  # ω_H·dt = 1.87: resolved
    assert not api.contact_mode_check(paper, 2e-3)["unsafe"]  # ω_H·dt = 2.5 (the small-model tests' step)
    rigid = _rigid("paper")
    for rho, unsafe in ((0.8, False), (0.9, True)):
        so = dataclasses.replace(rigid.solver, integrator=GA, rho_inf=rho)
        c = api.contact_mode_check(dataclasses.replace(rigid, solver=so), 1e-3)
        assert c["unsafe"] is unsafe and c["spectral_radius"] == pytest.approx(
            spectral_radius(7.4953, GA, rho), abs=1e-4
        )
    with warnings.catch_warnings():
        warnings.simplefilter("error", ContactStiffnessWarning)
        api.prepare_passage(speed_kmh=300.0, dt=1e-3)  # the default model is not warned about


# ---- configuration and API ----


def test_config__integrator_and_rho_inf_from_a_model_file(tmp_path):
    p = tmp_path / "ga.toml"
    p.write_text('base = "small"\n[solver]\nintegrator = "generalized-alpha"\nrho_inf = 0.8\n')
    m = ModelConfig.from_toml(p)
    assert (m.solver.integrator, m.solver.rho_inf) == (GA, 0.8)
    a = _run(speed_kmh=300.0, model=str(p), dt=0.002)
    b = _run(speed_kmh=300.0, model="small", dt=0.002, integrator=GA, rho_inf=0.8)
    assert np.array_equal(a.contact_force, b.contact_force)
    assert tbi_env.load_model().solver.integrator == "newmark"  # the default is the paper's scheme
    assert "integrator" in tbi_env.load_model().to_toml()


@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        (dict(integrator="hht"), r"solver.integrator = 'hht' is invalid"),
        (dict(integrator=1), r"solver.integrator = 1 is invalid"),
        (dict(rho_inf=1.2), r"solver.rho_inf = 1.2 is invalid; valid range: \[0, 1\]"),
        (dict(rho_inf=-0.1), r"solver.rho_inf = -0.1 is invalid"),
        (dict(rho_inf="0.9"), r"solver.rho_inf = '0.9' is invalid"),
    ],
)
def test_config__invalid_integrator_settings_are_refused(kw, msg):
    from tbi_env.physics.config import SolverConfig

    with pytest.raises((ValueError, TypeError), match=msg):
        SolverConfig(**kw)


def test_simulate__integrator_arguments_are_validated():
    with pytest.raises(
        ValueError, match=r"integrator = 'hht' is invalid; valid: \['newmark', 'generalized-alpha'\]"
    ):
        tbi_env.simulate(model="small", dt=0.002, integrator="hht")
    with pytest.raises(ValueError, match=r"rho_inf = 2.0 is invalid; valid range: \[0, 1\]"):
        tbi_env.simulate(model="small", dt=0.002, integrator=GA, rho_inf=2.0)
    with pytest.raises(
        ValueError, match=r"rho_inf = 0.8 is given but integrator = 'newmark' does not read it"
    ):
        tbi_env.simulate(model="small", dt=0.002, rho_inf=0.8)


def test_batch__generalized_alpha_runs_on_the_single_kernel_bit_for_bit():
    kw = dict(model="small", dt=0.002, integrator=GA, rho_inf=0.8)
    speeds = (250.0, 300.0, 350.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ContactStiffnessWarning)
        runs = tbi_env.simulate_batch([{"speed_kmh": v} for v in speeds], n_threads=2, **kw)
    for v, r in zip(speeds, runs, strict=True):
        one = _run(speed_kmh=v, **kw)
        for f in FIELDS:
            assert np.array_equal(getattr(r, f), getattr(one, f)), f
    # the lane kernel refuses a generalised-α model (it would read the wrong constants)
    from tbi_env.physics.batched import LaneInput, run_batch

    m = api._with_integrator(api.load_model("small"), GA, 0.8)
    asm = solver.assembled(m, 0.002)
    x0w, n = api.passage_geometry(m, 80.0, 0.002)
    lanes = [LaneInput(speed=80.0, x0w=x0w, n_steps=n, r=np.zeros((n + 1, len(x0w))), contact_loss=True)] * 3
    with pytest.raises(ValueError, match="the batched lane kernel runs 'newmark' only"):
        run_batch(asm, lanes, n_threads=1, grouping="lanes")
    # "auto" runs them on the single-passage kernel, whatever their number
    one = solver.run_passage(asm, speed=80.0, x0w=x0w, n_steps=n, r=lanes[0].r, contact_loss=True)
    for out in run_batch(asm, lanes * 3, n_threads=1):
        assert np.array_equal(out.contact_force, one.contact_force)
