"""Speed-tuned kernel paths (H6): parity with the sparse baseline on models with both block kinds.

The fast kernel treats blocks of two embankment rail nodes ("narrow": structurally zero columns
skipped) and bridge blocks (full 4 × 4) by separate code paths, runs the first backward sweep only
down to the rearmost wheel in contact and restarts the second forward sweep there. These tests
check that each path is exercised and that the result equals ``method="reference"`` (the sparse
re-assemble-and-solve Newmark baseline) to rounding, over the embankment, the abutment and the
bridge, with and without loss of contact.
"""

import dataclasses

import numpy as np
import pytest

from tbi_env.physics import api, solver
from tbi_env.physics.irregularity import generate
from tbi_env.physics.reference import reference_passage
from tbi_env.physics.results import HISTORY_FIELDS as FIELDS


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def _rough_passage(model, dt, speed_kmh, band, travel_m, seed, contact_loss):
    """Fast kernel and sparse baseline over the first ``travel_m`` [m] of a passage on a rough rail
    (twice german-high: wheels jump at 380 km/h). Returns (fast, ref, front wheel x at the end [m])."""
    speed = speed_kmh / 3.6
    x0w, n = api.passage_geometry(model, speed, dt)
    n = min(n, int(np.ceil(travel_m / (speed * dt))))
    x_lo = float(x0w.min()) - 1.0
    prof = generate(
        "german-high",
        length=float(x0w.max() + speed * n * dt) + 1.0 - x_lo,
        dx=0.02,
        band=band,
        rng=np.random.default_rng(seed),
        x0=x_lo,
    )
    r = prof(x0w[None, :] + speed * (np.arange(n + 1) * dt)[:, None]) * 2.0
    asm = solver.assembled(model, dt)
    fast = solver.run_passage(asm, speed=speed, x0w=x0w, n_steps=n, r=r, contact_loss=contact_loss)
    ref = reference_passage(model, dt=dt, speed=speed, x0w=x0w, n_steps=n, r=r, contact_loss=contact_loss)
    return fast, ref, float(x0w.max() + speed * n * dt)


def _assert_parity(fast, ref):
    for f in FIELDS:
        tol = 1e-7 if f == "carbody_acceleration" else 1e-8
        assert _rel(getattr(fast, f), getattr(ref, f)) < tol, f


def _reduced_paper():
    """The paper model cut to 2 vehicles on 2 × 40 m spans (same element, bed, vehicle, dt)."""
    m = api.load_model("paper")
    bridge = dataclasses.replace(m.bridge, spans=(m.bridge.spans[0], m.bridge.spans[1]))
    return dataclasses.replace(
        m, name="paper-reduced", bridge=bridge, train=dataclasses.replace(m.train, n_vehicles=2)
    )


@pytest.mark.parametrize("name", ["small", "reduced"])
def test_block_kinds__both_paths_present(name):
    model = api.load_model("small") if name == "small" else _reduced_paper()
    asm = solver.assembled(model, 0.001)
    kinds = asm.sm.segs[:, 3]
    assert np.any(kinds == 1) and np.any(kinds == 0)  # narrow (embankment) and full (bridge) runs
    assert np.any(asm.narrow & 1) and np.any(asm.narrow & 2) and np.any(asm.narrow == 0)
    # the skipped entries really are zero: E_b[:, :2] and F_b[:, 2:] of flagged blocks
    fd = asm.FD
    assert not np.any(fd[(asm.narrow & 1) == 1][:, 1, :, :2])
    assert not np.any(fd[(asm.narrow & 2) == 2][:, 2, :, 2:])


@pytest.mark.parametrize(
    ("speed_kmh", "band", "contact_loss"),
    [(300.0, (1.0, 30.0), True), (380.0, (0.3, 30.0), True), (300.0, (1.0, 30.0), False)],
)
def test_parity__reduced_paper_model_against_sparse_baseline(speed_kmh, band, contact_loss):
    """Front wheelset from 20 m before the bridge onto span 2 (embankment, abutment, bridge blocks)."""
    model = _reduced_paper()
    # front wheelset 20 m before the bridge -> on span 2
    fast, ref, front = _rough_passage(model, 0.001, speed_kmh, band, 65.0, 5, contact_loss)
    assert front > model.bridge.spans[0].length  # reached span 2
    _assert_parity(fast, ref)
    if contact_loss and speed_kmh > 350:
        assert np.any(fast.contact_force == 0.0)  # the flight (contact-set) path is exercised


def test_rail_compliance_band__zero_padded_storage():
    """The band of the rail compliance block carries G_PAD zero columns on either side (the kernel reads a
    wheel pair's 4 x 4 block without bounds tests) and holds G[r, r + d] at column d + w + G_PAD."""
    model = api.load_model("small")
    asm = solver.assembled(model, 0.001)
    pad = solver.G_PAD
    G = asm.Ginv
    w = (G.shape[1] - 1 - 2 * pad) // 2
    assert not np.any(G[:, :pad]) and not np.any(G[:, -pad:])
    # symmetry of the stored band: G[r, r + d] == G[r + d, r]
    n = G.shape[0]
    scale = float(np.max(np.abs(G)))
    for d in (1, 2, 7, w):
        r = np.arange(n - d)
        assert np.allclose(G[r, d + w + pad], G[r + d, -d + w + pad], rtol=1e-10, atol=1e-12 * scale)
    assert np.all(G[np.arange(n), w + pad] > 0.0)  # the diagonal (a compliance) is positive


def test_parity__wheel_pairs_beyond_the_compliance_band():
    """dt = 5e-4 s: the band of the rail compliance (decayed below 1e-17) is shorter than the train, so
    the kernel skips the far wheel pairs (exact zeros); rough rail at 380 km/h so that wheels also fly."""
    model = _reduced_paper()
    dt = 5e-4
    asm = solver.assembled(model, dt)
    w = (asm.Ginv.shape[1] - 1 - 2 * solver.G_PAD) // 2
    # far pairs exist: wheel distance in rail DOFs (2 per 0.5 m node) beyond the band
    assert 2.0 * model.train_wheel_span / model.solver.element_length > w + 6
    # front wheelset from 20 m before the bridge to 25 m on it
    fast, ref, _ = _rough_passage(model, dt, 380.0, (0.3, 30.0), 45.0, 11, True)
    _assert_parity(fast, ref)
    assert np.array_equal(fast.contact_force == 0.0, ref.contact_force == 0.0)
    assert np.any(fast.contact_force == 0.0)


def test_contact_loss_path__identical_to_linear_spring_while_in_contact():
    """With contact loss allowed but no wheel separating, the contact solve takes the same path as
    ``contact_loss=False`` (same Cholesky on all wheelsets): identical histories, bit for bit."""
    model = api.load_model("small")
    a = api.simulate(speed_kmh=250.0, band=(2.0, 30.0), seed=4, model=model, dt=0.002, contact_loss=True)
    b = api.simulate(speed_kmh=250.0, band=(2.0, 30.0), seed=4, model=model, dt=0.002, contact_loss=False)
    assert np.all(a.contact_force > 0.0)
    for f in FIELDS:
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
