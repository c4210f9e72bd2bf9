"""Rail, rail bed and bridge FE model against closed forms, with mesh-convergence slopes.

- Static deflection of the rail on the elastic rail bed under one wheel load vs Hetényi's infinite
  beam on a Winkler foundation; the nodal error of Hermite cubics converges as h⁴.
- Natural frequencies of a simply supported span vs (n²π/2L²)·√(EI/m); error ∝ h⁴ (consistent mass).
"""

import dataclasses

import numpy as np
import pytest
import scipy.sparse.linalg as sla
from _references import hetenyi_deflection, ss_beam_frequencies

from tbi_env.physics.config import (
    BridgeConfig,
    ModelConfig,
    RailBedConfig,
    RailConfig,
    SpanConfig,
    TrainConfig,
)
from tbi_env.physics.structure import assemble

LOAD = 134_764.875  # [N] SKS static wheelset load


def _embankment_model(h: float) -> ModelConfig:
    """Paper rail and rail bed, one span, a 40 m embankment before the bridge, element length h."""
    m = ModelConfig()
    return dataclasses.replace(
        m,
        bridge=BridgeConfig(spans=(SpanConfig(),)),
        train=TrainConfig(n_vehicles=1),
        line=dataclasses.replace(m.line, embankment_before=40.0, embankment_after=5.0),
        solver=dataclasses.replace(m.solver, element_length=h),
    )


def _static_rail_deflection(model: ModelConfig, x_load: float):
    s = assemble(model)
    i = int(np.argmin(np.abs(s.x_nodes - x_load)))
    f = np.zeros(s.n_dof)
    f[s.rail_dof[i, 0]] = -LOAD  # downward wheel load on a rail node
    u = sla.spsolve(s.K.tocsc(), f)
    return s.x_nodes - s.x_nodes[i], -u[s.rail_dof[:, 0]]  # distance from the load [m], deflection down [m]


def test_rail_on_embankment__matches_hetenyi_and_converges_h4():
    m = ModelConfig()
    ei, k = m.rail.bending_stiffness, m.rail_bed.embankment_stiffness
    hs = np.array([1.0, 0.5, 0.25, 0.125])
    errs = []
    for h in hs:
        r, w = _static_rail_deflection(_embankment_model(h), x_load=-20.0)
        assert np.abs(r).min() == 0.0
        near = np.abs(r) <= 5.0  # about 6 decay lengths 1/β
        ref = hetenyi_deflection(r[near], load=LOAD, ei=ei, k=k)
        errs.append(np.abs(w[near] - ref).max() / ref.max())
    errs = np.array(errs)
    # the default element length (0.5 m) is within 0.1 % of the closed form
    assert errs[1] < 1e-3
    assert errs[-1] < 1e-5
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert slope == pytest.approx(4.0, abs=0.3), (hs, errs)


def test_rail_on_bridge_deck__relative_deflection_matches_hetenyi():
    # a very stiff span: the rail deflects on the deck rail bed as on a Winkler foundation
    m = ModelConfig()
    stiff = SpanConfig(length=40.0, mass_per_length=36_000.0, bending_stiffness=1e18, damping_ratio=0.02)
    model = dataclasses.replace(_embankment_model(0.25), bridge=BridgeConfig(spans=(stiff,)))
    r, w = _static_rail_deflection(model, x_load=20.0)
    near = np.abs(r) <= 5.0
    ref = hetenyi_deflection(r[near], load=LOAD, ei=m.rail.bending_stiffness, k=m.rail_bed.bridge_stiffness)
    assert np.abs(w[near] - ref).max() < 1e-4 * ref.max()


def _span_frequencies(h: float, span: SpanConfig, n: int = 4) -> np.ndarray:
    """FE frequencies [Hz] of one span carrying a negligible rail (EI 1 N·m², 1 g/m) on a stiff bed."""
    m = ModelConfig()
    model = dataclasses.replace(
        m,
        bridge=BridgeConfig(spans=(span,)),
        train=TrainConfig(n_vehicles=1),
        rail=RailConfig(bending_stiffness=1.0, mass_per_length=1e-3, damping_ratio=0.0),
        rail_bed=RailBedConfig(
            bridge_stiffness=1e12, bridge_damping=0.0, embankment_stiffness=9.4e7, embankment_damping=0.0
        ),
        line=dataclasses.replace(m.line, embankment_before=0.0, embankment_after=0.0),
        solver=dataclasses.replace(m.solver, element_length=h),
    )
    s = assemble(model)
    lam = sla.eigsh(s.K.tocsc(), k=n, M=s.M.tocsc(), sigma=0.0, which="LM", return_eigenvectors=False)
    return np.sort(np.sqrt(lam)) / (2 * np.pi)


@pytest.mark.parametrize(
    "span",
    [
        SpanConfig(),
        SpanConfig(length=25.0, mass_per_length=2303.0, bending_stiffness=2.87e9 * 2.9, damping_ratio=0.0),
    ],
    ids=["paper-40m", "yang-25m"],
)
def test_span_frequencies__closed_form_and_h4_convergence(span):
    ref = ss_beam_frequencies(span.length, span.bending_stiffness, span.mass_per_length + 1e-3, 4)
    assert span.frequency_hz(1) == pytest.approx(
        ss_beam_frequencies(span.length, span.bending_stiffness, span.mass_per_length, 1)[0], rel=1e-12
    )
    hs = np.array([span.length / 10, span.length / 20, span.length / 40])
    errs = np.array([np.abs(_span_frequencies(h, span) / ref - 1.0) for h in hs])  # (n_h, 4)
    assert errs[-1].max() < 1e-5  # 40 elements per span
    for mode in (0, 2):  # the modes that move the mid-span
        slope = np.polyfit(np.log(hs), np.log(errs[:, mode]), 1)[0]
        assert slope == pytest.approx(4.0, abs=0.3), (mode, errs[:, mode])


def test_paper_model__first_span_frequency_is_4_61_hz():
    span = ModelConfig().bridge.spans[0]
    f = _span_frequencies(0.5, span, n=1)[0]
    assert f == pytest.approx(4.61, abs=0.01)
