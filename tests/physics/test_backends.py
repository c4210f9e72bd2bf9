"""Passage backends: the registry, simulate's dispatch, and simulate = prepare → backend.run → finish."""

import dataclasses
import warnings

import numpy as np
import pytest

import tbi_env
from tbi_env.physics import api, backends, reference, solver
from tbi_env.physics.errors import UnderResolvedWarning
from tbi_env.physics.results import HISTORY_FIELDS, KernelOutput

pytestmark = pytest.mark.filterwarnings("ignore::tbi_env.physics.errors.UnderResolvedWarning")

KW = dict(speed_kmh=300.0, band=(1.0, 30.0), seed=3, model="small", dt=0.002)


@pytest.fixture
def registry(monkeypatch):
    """A private copy of the registry for the test (restored afterwards)."""
    monkeypatch.setattr(backends, "_REGISTRY", dict(backends._REGISTRY))
    return backends


class _Spy:
    """A backend that records its calls and runs the fast kernel."""

    def __init__(self, name):
        self.name = name
        self.calls = []

    def run(self, asm, *, speed, x0w, n_steps, r, contact_loss, record_every):
        self.calls.append(dict(asm=asm, speed=speed, n_steps=n_steps, contact_loss=contact_loss))
        return solver.run_passage(
            asm,
            speed=speed,
            x0w=x0w,
            n_steps=n_steps,
            r=r,
            contact_loss=contact_loss,
            record_every=record_every,
        )


def _assert_same(a, b):
    for f in (*HISTORY_FIELDS, "time", "wheel_x", "on_bridge", "static_wheel_loads"):
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), f
    for f in ("speed", "dt", "contact_loss", "model_name", "info"):
        assert getattr(a, f) == getattr(b, f), f


def test_registry__fast_and_reference_are_registered():
    assert backends.backend_names()[:2] == ("fast", "reference")
    assert isinstance(backends.get_backend("fast"), backends.FastBackend)
    assert isinstance(backends.get_backend("reference"), backends.ReferenceBackend)
    for n in ("fast", "reference"):
        b = backends.get_backend(n)
        assert b.name == n and isinstance(b, backends.PassageBackend)


@pytest.mark.parametrize("name", ["magic", "", None, 3])
def test_unknown_backend__error_lists_the_registered_names(name):
    listed = ", ".join(repr(n) for n in backends.backend_names())
    with pytest.raises(ValueError, match="not registered") as e:
        backends.get_backend(name)
    assert listed in str(e.value)
    with pytest.raises(ValueError, match="method") as e:
        tbi_env.simulate(method=name, **KW)
    assert str(e.value) == f"method = {name!r} is invalid; valid: {listed}"


def test_unknown_method__lists_a_newly_registered_backend(registry):
    registry.register_backend("spy", _Spy("spy"))
    with pytest.raises(ValueError, match="'fast', 'reference'.*'spy'"):
        tbi_env.simulate(method="magic", **KW)


def test_register_backend__simulate_dispatches_to_it(registry):
    spy = _Spy("spy")
    registry.register_backend("spy", spy)
    assert "spy" in registry.backend_names() and registry.get_backend("spy") is spy
    res = tbi_env.simulate(method="spy", **KW)
    assert len(spy.calls) == 1
    call = spy.calls[0]
    assert call["asm"] is solver.assembled(api.load_model("small"), 0.002)
    assert call["speed"] == 300.0 / 3.6 and call["contact_loss"] is True
    _assert_same(res, tbi_env.simulate(**KW))
    registry.register_backend("spy", spy)  # the same object again: no-op
    with pytest.raises(ValueError, match="already registered"):
        registry.register_backend("spy", _Spy("spy"))
    other = _Spy("spy")
    registry.register_backend("spy", other, replace=True)
    assert registry.get_backend("spy") is other


def test_register_backend__rejects_bad_names_and_objects(registry):
    with pytest.raises(ValueError, match="name"):
        registry.register_backend("", _Spy(""))
    with pytest.raises(TypeError, match="PassageBackend"):
        registry.register_backend("x", object())
    assert "x" not in registry.backend_names()


def test_fast_backend__calls_run_passage(monkeypatch):
    calls = []
    real = solver.run_passage

    def spy(asm, **kw):
        calls.append(kw)
        return real(asm, **kw)

    monkeypatch.setattr(solver, "run_passage", spy)
    res = tbi_env.simulate(method="fast", record_every=2, **KW)
    assert len(calls) == 1 and calls[0]["record_every"] == 2 and calls[0]["contact_loss"] is True
    assert res.time.shape[0] == calls[0]["n_steps"] // 2 + 1


def test_reference_backend__calls_reference_passage_with_the_model_and_dt(monkeypatch):
    calls = []

    def spy(model, *, dt, speed, x0w, n_steps, r, contact_loss, record_every):
        calls.append(dict(model=model, dt=dt, contact_loss=contact_loss, record_every=record_every))
        asm = solver.assembled(model, dt)  # the fast kernel stands in (the baseline is slow)
        return solver.run_passage(
            asm,
            speed=speed,
            x0w=x0w,
            n_steps=n_steps,
            r=r,
            contact_loss=contact_loss,
            record_every=record_every,
        )

    monkeypatch.setattr(reference, "reference_passage", spy)
    res = tbi_env.simulate(method="reference", contact_loss=False, **KW)
    assert calls == [dict(model=api.load_model("small"), dt=0.002, contact_loss=False, record_every=1)]
    _assert_same(res, tbi_env.simulate(contact_loss=False, **KW))


@pytest.mark.parametrize("contact_loss", [True, False])
def test_simulate__is_prepare_then_backend_run_then_finish(contact_loss):
    kw = dict(KW, contact_loss=contact_loss, record_every=3)
    inp = api.prepare_passage(**kw)
    asm = solver.assembled(inp.model, inp.dt)
    out = backends.get_backend("fast").run(asm, **inp.backend_kwargs())
    assert isinstance(out, KernelOutput)
    _assert_same(api.finish_passage(inp, out, asm), tbi_env.simulate(**kw))
    # the prepared inputs: shapes and units
    nw = inp.model.train.n_wheelsets
    assert inp.speed == 300.0 / 3.6 and inp.dt == 0.002 and inp.record_every == 3 and inp.lam_min == 1.0
    assert inp.x0w.shape == (nw,) and inp.r.shape == inp.wheel_x.shape == (inp.n_steps + 1, nw)
    np.testing.assert_array_equal(inp.wheel_x[0], inp.x0w)
    assert inp.contact_loss is contact_loss
    with pytest.raises(dataclasses.FrozenInstanceError):
        inp.dt = 1.0


def test_prepare_passage__validates_like_simulate_and_warns_at_the_caller():
    with pytest.raises(ValueError, match="speed_kmh"):
        api.prepare_passage(speed_kmh=-1.0)
    with pytest.raises(ValueError, match="neither seed nor rng"):
        api.prepare_passage(band=(1.0, 30.0), model="small")
    smooth = api.prepare_passage(model="small", dt=0.002)
    assert smooth.lam_min is None and not smooth.r.any()
    kw = dict(KW, band=(0.1, 30.0))
    for fn in (api.prepare_passage, tbi_env.simulate):
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            fn(**kw)
        ws = [x for x in w if issubclass(x.category, UnderResolvedWarning)]
        assert len(ws) == 1 and ws[0].filename == __file__, fn
