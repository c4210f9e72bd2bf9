"""FE model of rail, rail bed and spans against closed forms."""

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from tbi_env.physics.config import ModelConfig, RailBedConfig, SpanConfig
from tbi_env.physics.solver import block_layout, to_blocks
from tbi_env.physics.structure import assemble, assemble_span, hermite_mass, hermite_shape, hermite_stiffness


def _beam(EI, m, L, n):
    l = L / n
    N = 2 * (n + 1)
    K = np.zeros((N, N))
    M = np.zeros((N, N))
    for e in range(n):
        d = slice(2 * e, 2 * e + 4)
        K[d, d] += hermite_stiffness(EI, l)
        M[d, d] += hermite_mass(m, l)
    return K, M


def test_cantilever_tip_load__exact_PL3_over_3EI():
    EI, L, P = 2.0e7, 10.0, 1.0e4
    K, _ = _beam(EI, 1.0, L, 5)
    free = np.arange(2, K.shape[0])
    f = np.zeros(K.shape[0])
    f[-2] = P
    u = np.linalg.solve(K[np.ix_(free, free)], f[free])
    assert u[-2] == pytest.approx(P * L**3 / (3 * EI), rel=1e-12)


def test_simply_supported_central_load__exact_PL3_over_48EI():
    EI, L, P = 7.94e11, 40.0, 1.0e5
    K, _ = _beam(EI, 1.0, L, 8)
    keep = np.setdiff1d(np.arange(K.shape[0]), [0, K.shape[0] - 2])
    f = np.zeros(K.shape[0])
    f[8] = -P  # node 4 = mid-span
    u = np.zeros(K.shape[0])
    u[keep] = np.linalg.solve(K[np.ix_(keep, keep)], f[keep])
    assert u[8] == pytest.approx(-P * L**3 / (48 * EI), rel=1e-12)


@pytest.mark.parametrize("L", [25.0, 40.0])
def test_span_frequencies__match_closed_form(L):
    s = SpanConfig(length=L)
    K, M = assemble_span(s, 0.5)
    w2 = sla.eigh(K, M, eigvals_only=True, subset_by_index=[0, 4])
    f = np.sqrt(w2) / (2 * np.pi)
    for n in range(1, 6):
        assert f[n - 1] == pytest.approx(s.frequency_hz(n), rel=1e-4)
    assert s.frequency_hz(1) == pytest.approx(
        np.pi / (2 * L**2) * np.sqrt(s.bending_stiffness / s.mass_per_length)
    )


def test_consistent_mass__total_mass_and_foundation_integral():
    m, l = 121.28, 0.5
    Me = hermite_mass(m, l)
    ones = np.array([1.0, 0.0, 1.0, 0.0])  # rigid translation
    assert ones @ Me @ ones == pytest.approx(m * l)
    N = hermite_shape(np.array([0.0, 0.3, 1.0]), l)
    assert N[0] == pytest.approx([1, 0, 0, 0]) and N[2] == pytest.approx([0, 0, 1, 0])
    assert N[1, 0] + N[1, 2] == pytest.approx(1.0)


def test_assembled_structure__mass_and_supports():
    m = ModelConfig.preset("small")
    st = assemble(m)
    rail_len = st.x_nodes[-1] - st.x_nodes[0]
    ur = np.zeros(st.n_dof)
    ur[st.rail_dof[:, 0]] = 1.0
    assert ur @ (st.M @ ur) == pytest.approx(m.rail.mass_per_length * rail_len, rel=1e-12)
    assert np.allclose((st.M - st.M.T).toarray(), 0) and np.allclose((st.K - st.K.T).toarray(), 0)
    assert np.all(st.mid_x == pytest.approx([10.0, 30.0]))


def test_rail_on_embankment__point_load_matches_hetenyi():
    """Long rail on the embankment bed under a point load: w0 = Pβ/(2k), β = (k/4EI)^¼."""
    m = ModelConfig.preset("small")
    m = dataclasses.replace(m, solver=dataclasses.replace(m.solver, element_length=0.25))
    st = assemble(m)
    EI, k = m.rail.bending_stiffness, m.rail_bed.embankment_stiffness
    i = int(np.argmin(np.abs(st.x_nodes + 30.0)))  # 30 m before the bridge, 28 m from the rail end
    f = np.zeros(st.n_dof)
    P = 1.0e5
    f[st.rail_dof[i, 0]] = -P
    u = spla.spsolve(st.K.tocsc(), f)
    beta = (k / (4 * EI)) ** 0.25
    assert u[st.rail_dof[i, 0]] == pytest.approx(-P * beta / (2 * k), rel=2e-3)


def test_rail_bed_coupling__stiff_bed_carries_load_to_span():
    """A very stiff rail bed on a single span without embankments: a mid-span rail load deflects the
    span as a simply supported beam, PL³/48EI (rail and span bending together)."""
    m = ModelConfig.preset("small")
    m = dataclasses.replace(
        m,
        rail_bed=RailBedConfig(bridge_stiffness=1e14),
        bridge=dataclasses.replace(m.bridge, spans=m.bridge.spans[:1]),
        line=dataclasses.replace(m.line, embankment_before=0.0, embankment_after=0.0),
    )
    st = assemble(m)
    s = m.bridge.spans[0]
    f = np.zeros(st.n_dof)
    f[st.mid_rail_dof[0]] = -1.0e5
    u = spla.spsolve(st.K.tocsc(), f)
    EI_tot = s.bending_stiffness + m.rail.bending_stiffness
    assert u[st.mid_bridge_dof[0]] == pytest.approx(-1.0e5 * s.length**3 / (48 * EI_tot), rel=2e-3)


def test_block_layout__is_block_tridiagonal_and_complete():
    st = assemble(ModelConfig.preset("small"))
    lay = block_layout(st)
    assert len(np.unique(lay.pos)) == st.n_dof
    for mat in (st.M, st.C, st.K):
        D, Lo = to_blocks(mat, lay)  # raises if not block tridiagonal
        n = lay.n_blocks * 4
        full = np.zeros((n, n))
        for b in range(lay.n_blocks):
            full[4 * b : 4 * b + 4, 4 * b : 4 * b + 4] = D[b]
            if b:
                full[4 * b : 4 * b + 4, 4 * b - 4 : 4 * b] = Lo[b]
                full[4 * b - 4 : 4 * b, 4 * b : 4 * b + 4] = Lo[b].T
        dense = mat.toarray()
        assert np.allclose(full[np.ix_(lay.pos, lay.pos)], dense, rtol=0, atol=1e-12 * np.abs(dense).max())
