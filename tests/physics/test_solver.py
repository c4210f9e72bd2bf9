"""Fast kernel: parity with the sparse baseline, statics, contact law, determinism, smoothness, divergence."""

import dataclasses
import warnings

import numpy as np
import pytest

import tbi_env
from tbi_env.physics import api, solver
from tbi_env.physics.errors import DivergenceError, UnderResolvedWarning
from tbi_env.physics.irregularity import generate
from tbi_env.physics.results import HISTORY_FIELDS as FIELDS

# (speed, band, seed, dt): the third case loses contact (wheel jump) on the small model
CASES = [(300.0, None, None, 0.002), (300.0, (1.0, 30.0), 3, 0.002), (380.0, (0.5, 30.0), 2, 0.001)]


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize("contact_loss", [True, False])
@pytest.mark.parametrize(("speed", "band", "seed", "dt"), CASES)
def test_parity__fast_kernel_equals_sparse_baseline(speed, band, seed, dt, contact_loss):
    kw = dict(speed_kmh=speed, band=band, seed=seed, model="small", dt=dt, contact_loss=contact_loss)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnderResolvedWarning)
        fast = tbi_env.simulate(**kw)
        ref = tbi_env.simulate(method="reference", **kw)
    for f in FIELDS:
        # car-body accelerations come from differences of large (gravity) displacements: 1e-7
        tol = 1e-7 if f == "carbody_acceleration" else 1e-8
        assert _rel(getattr(fast, f), getattr(ref, f)) < tol, f
    if band == (0.5, 30.0) and contact_loss:
        assert fast.summary()["contact_lost"]


def test_static_equilibrium__contact_forces_equal_static_wheel_loads():
    res = tbi_env.simulate(speed_kmh=300.0, model="small", dt=0.002)
    assert res.contact_force[0] == pytest.approx(res.static_wheel_loads, rel=1e-10)
    assert res.static_wheel_loads == pytest.approx(134_764.875)
    # the train stands on the embankment: the bridge carries (almost) nothing at t = 0
    assert np.max(np.abs(res.bridge_displacement[0])) < 0.01 * np.max(np.abs(res.bridge_displacement))


def test_static_equilibrium__hertz_compression():
    res = tbi_env.simulate(speed_kmh=300.0, model="small", dt=0.002)
    assert -res.separation[0] == pytest.approx(134_764.875 / 2.8e9, rel=1e-10)  # 48.1 µm


def test_contact_loss__force_never_tensile_and_contact_law_holds_at_step_end():
    kw = dict(speed_kmh=380.0, band=(0.5, 30.0), seed=2, model="small", dt=0.001)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnderResolvedWarning)
        jump = tbi_env.simulate(contact_loss=True, **kw)
        linear = tbi_env.simulate(contact_loss=False, **kw)
    kH = 2.8e9
    F, sep = jump.contact_force, jump.separation
    assert F.min() == 0.0 and np.all(F >= 0.0)
    assert np.any(sep > 0.0)  # the wheel flies
    # complementarity at the end of every step: F = k_H max(compression, 0)
    assert np.max(np.abs(F - kH * np.maximum(-sep, 0.0))) < 1e-6 * F.max()
    assert linear.contact_force.min() < 0.0  # the linear spring goes into tension
    assert np.max(np.abs(linear.contact_force + kH * linear.separation)) < 1e-6 * linear.contact_force.max()


def test_determinism__same_seed_bit_identical():
    kw = dict(speed_kmh=300.0, band=(2.0, 30.0), seed=7, model="small", dt=0.002)
    a, b = tbi_env.simulate(**kw), tbi_env.simulate(**kw)
    for f in FIELDS:
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    c = tbi_env.simulate(**{**kw, "seed": 8})
    assert not np.array_equal(a.contact_force, c.contact_force)


def test_paper_model__smooth_rail_gives_smooth_contact_force():
    """All wheels stay on modelled rail (no rail-end impact); after the start the smooth-rail contact
    force stays within ~1 % of static on the embankments and within 8 % on the bridge."""
    res = tbi_env.simulate(speed_kmh=300.0, dt=0.001)
    info = tbi_env.model_info()
    lo, hi = info["rail_x_range_m"]
    assert res.wheel_x.min() > lo + 10.0 and res.wheel_x.max() < hi - 10.0
    F, P = res.contact_force, res.static_wheel_loads
    dev = np.abs(F - P) / P
    late = (res.time * res.speed > 15.0)[:, None]
    L = info["bridge_length_m"]
    emb = late & ((res.wheel_x < -5.0) | (res.wheel_x > L + 5.0))
    assert dev[emb].max() < 0.02
    assert dev[res.on_bridge].max() < 0.08
    assert np.max(np.abs(np.diff(F, axis=0))[late[1:, 0]] / P) < 0.03
    s = res.summary()
    assert 1.0e-3 < s["bridge_displacement_max"] < 1.2e-3  # paper Table 1: 1.08 mm at 300 km/h
    assert not s["contact_lost"]


def test_divergence__is_detected_and_reported():
    m = tbi_env.load_model("small")
    asm = solver.assembled(m, 0.002)
    x0w, n = api.passage_geometry(m, 300 / 3.6, 0.002)
    r = np.zeros((n + 1, len(x0w)))
    r[100:, 0] = np.nan
    with pytest.raises(DivergenceError) as ei:
        solver.run_passage(asm, speed=300 / 3.6, x0w=x0w, n_steps=n, r=r, contact_loss=True)
    assert ei.value.step == 100 and ei.value.time == pytest.approx(0.2)


def test_under_resolved_input__warns_once():
    with pytest.warns(UnderResolvedWarning) as rec:
        tbi_env.simulate(speed_kmh=300.0, band=(0.1, 30.0), seed=1, model="small", dt=0.002)
    assert len([w for w in rec if issubclass(w.category, UnderResolvedWarning)]) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnderResolvedWarning)
        tbi_env.simulate(speed_kmh=300.0, band=(5.0, 30.0), seed=1, model="small", dt="auto")


def test_divergence_error__pickles():
    import pickle

    e = pickle.loads(pickle.dumps(DivergenceError("boom", step=3, time=0.5)))
    assert isinstance(e, DivergenceError) and e.step == 3 and e.time == 0.5


def test_dt_auto__resolves_shortest_wavelength_and_caps():
    m = tbi_env.load_model("paper")
    v = 300 / 3.6
    assert api.resolve_dt("auto", v, 0.1, m) == pytest.approx(0.1 / (m.solver.steps_per_wavelength * v))
    assert api.resolve_dt("auto", v, 30.0, m) == m.solver.dt_max
    assert api.resolve_dt("auto", v, None, m) == m.solver.dt_max
    assert api.resolve_dt("auto", v, 1e-4, m) == m.solver.dt_min


def test_window__matches_full_integration():
    m = tbi_env.load_model("small")
    m = dataclasses.replace(m, line=dataclasses.replace(m.line, embankment_after=150.0))
    asm = solver.assembled(m, 0.002)
    x0w, n = api.passage_geometry(m, 300 / 3.6, 0.002)
    r = np.zeros((n + 1, len(x0w)))
    a = solver.run_passage(asm, speed=300 / 3.6, x0w=x0w, n_steps=n, r=r, contact_loss=True, window=True)
    b = solver.run_passage(asm, speed=300 / 3.6, x0w=x0w, n_steps=n, r=r, contact_loss=True, window=False)
    assert _rel(a.contact_force, b.contact_force) < 1e-9
    assert _rel(a.bridge_acceleration, b.bridge_acceleration) < 1e-8


def test_window_and_reach__paper_model_irregular_rail_matches_full_sweeps():
    """Window front edge + contact-only sweeps truncated at ``reach`` vs full sweeps of the whole line."""
    m = tbi_env.load_model("paper")
    speed, dt = 300 / 3.6, 0.001
    asm = solver.assembled(m, dt)
    x0w, n = api.passage_geometry(m, speed, dt)
    prof = generate(
        "german-low", length=600.0, dx=0.05, band=(0.5, 30.0), rng=np.random.default_rng(7), x0=-200.0
    )
    r = prof(x0w[None, :] + speed * dt * np.arange(n + 1)[:, None])
    kw = dict(speed=speed, x0w=x0w, n_steps=n, r=r, contact_loss=True)
    a = solver.run_passage(asm, window=True, **kw)
    b = solver.run_passage(asm, window=False, **kw)
    assert 0 < asm.reach[0] < asm.FD.shape[0] // 2 and 0 < asm.reach[1] < asm.FD.shape[0] // 2  # it truncates
    assert _rel(a.contact_force, b.contact_force) < 1e-9
    assert _rel(a.carbody_acceleration, b.carbody_acceleration) < 1e-9
    assert _rel(a.bridge_acceleration, b.bridge_acceleration) < 1e-8
    assert _rel(a.rail_acceleration, b.rail_acceleration) < 1e-8


@pytest.mark.parametrize("dt", [6e-5, 1e-3, 5e-3])
def test_sweep_reach__truncated_sweeps_agree_to_rounding(dt):
    """A backward (forward) sweep started ``reach`` blocks ahead (from zero) equals the full sweep there."""
    asm = solver.assembled(tbi_env.load_model("paper"), dt)
    nb = asm.FD.shape[0]
    rb, rf = (int(x) for x in asm.reach)
    rng = np.random.default_rng(0)
    y = rng.standard_normal(4 * nb + 8)
    full = np.zeros_like(y)
    solver.sweep_backward.py_func(asm.FD, asm.narrow, y, full, 0, nb - 1)
    for front in (10, nb // 3, nb // 2):
        cut = np.zeros_like(y)
        hi = min(nb - 1, front + rb)
        solver.sweep_backward.py_func(asm.FD, asm.narrow, y, cut, 0, hi)
        sl = slice(4, 4 * front + 8)  # blocks 0..front
        assert np.max(np.abs(cut[sl] - full[sl])) <= 10 * solver.REACH_TOL * np.max(np.abs(full[sl]))
    # forward: a change of the source at blocks <= front reaches y beyond front + rf by < REACH_TOL
    src = rng.standard_normal(4 * nb + 8)
    fa = np.zeros_like(src)
    fb = np.zeros_like(src)
    solver.sweep_forward.py_func(asm.FW, asm.narrow, src, fa, 0, nb - 1, False)
    front = nb // 3
    src2 = src.copy()
    src2[4 : 4 * front + 8] += rng.standard_normal(4 * front + 4)
    solver.sweep_forward.py_func(asm.FW, asm.narrow, src2, fb, 0, nb - 1, False)
    assert front + rf < nb - 1  # blocks beyond the reach exist: the check below is not empty
    beyond = slice(4 * (front + rf) + 8, 4 * nb + 4)
    assert np.max(np.abs(fa[beyond] - fb[beyond])) <= 10 * solver.REACH_TOL * np.max(np.abs(fa))


def test_rhs_forward__equals_load_then_forward_sweep_and_matches_generator():
    import importlib.util
    import subprocess
    import sys
    from pathlib import Path

    from tbi_env.physics import _generated_rhs

    m = tbi_env.load_model("paper")
    asm = solver.assembled(m, 0.001)
    sm = asm.sm
    nb = asm.FD.shape[0]
    rng = np.random.default_rng(1)
    w1, w2, fx = (rng.standard_normal(4 * nb + 8) for _ in range(3))
    for v in (w1, w2, fx):  # padding slots and ghosts hold zeros in the kernel
        v[:4] = v[-4:] = 0.0
        v[4:-4][sm.layout.pad] = 0.0
    bs = np.zeros_like(w1)
    y = np.zeros_like(w1)
    lo, hi = 3, nb - 5
    solver.rhs_forward(sm.TM, sm.TC, sm.segs, asm.FW, asm.narrow, w1, w2, fx, bs, y, lo, hi)
    # independent: the sparse M and C of the structure in the padded block layout
    st = sm.structure
    pos = sm.layout.pos + 4
    ref = fx.copy()
    ref[pos] += st.M @ w1[pos] + st.C @ w2[pos]
    blk = slice(4 * lo + 4, 4 * hi + 8)
    # rows next to lo read w of block lo-1: ref includes them too (the kernel's load is not truncated)
    assert np.max(np.abs(bs[blk] - ref[blk])) <= 1e-12 * np.max(np.abs(ref[blk]))
    y2 = np.zeros_like(w1)
    solver.sweep_forward.py_func(asm.FW, asm.narrow, bs, y2, lo, hi, False)
    # the fused sweep is the plain one (the interpreted reference rounds without fused multiply-adds)
    assert np.max(np.abs(y[blk] - y2[blk])) <= 1e-12 * np.max(np.abs(y2[blk]))
    # the module holding rhs_forward is exactly the generator's output (header, imports and function)
    root = Path(__file__).resolve().parents[2]
    script = root / "scripts" / "generate_rhs_forward.py"
    spec = importlib.util.spec_from_file_location("generate_rhs_forward", script)
    gen_mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen_mod)
    module = root / "tbi_env" / "physics" / "_generated_rhs.py"
    assert gen_mod.MODULE == module
    assert module.read_text() == gen_mod.generate_module(), f"{module.name} differs from {script.name}"
    assert solver.rhs_forward is _generated_rhs.rhs_forward
    gen = subprocess.run([sys.executable, str(script), "--check"])
    assert gen.returncode == 0, f"{script.name} --check fails"
