"""The batched backend and simulate_batch: per-passage parity with simulate (bit for bit), a diverging
passage reported in its place, thread-count and process independence, grouping by (model, dt), errors."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import tbi_env
from tbi_env.irregularity import Profile
from tbi_env.physics import batched, solver
from tbi_env.physics.api import irregularity_range, load_model, passage_geometry
from tbi_env.physics.errors import DivergenceError, UnderResolvedWarning
from tbi_env.physics.results import HISTORY_FIELDS

KW = {"model": "small", "dt": 1e-3}


def _passages():
    """Different speeds (so different lengths), bands, seeds, contact models; one wheel-jump case."""
    return [
        {"speed_kmh": 200.0, "band": (1.0, 30.0), "seed": 1},
        {"speed_kmh": 330.0, "band": (0.5, 10.0), "seed": 2, "contact_loss": False},
        {"speed_kmh": 260.0},  # smooth rail
        {"speed_kmh": 300.0, "irregularity": _rough(0.002, 300.0)},  # wheels jump
        {"speed_kmh": 360.0, "band": (1.0, 30.0), "seed": 4},
    ]


def _rough(amp: float, speed_kmh: float = 250.0) -> Profile:
    """A 2 m sine of amplitude ``amp`` [m] covering the wheel path (1 m: the integration diverges)."""
    lo, hi = irregularity_range("small", speed_kmh, KW["dt"])
    x = np.arange(lo - 2.0, hi + 2.0, 0.05)
    return Profile(x=x, r=amp * np.sin(2 * np.pi * x / 2.0), band=(2.0, 2.0 + 1e-9))


def _assert_same(a, b):
    for f in (*HISTORY_FIELDS, "time", "wheel_x", "on_bridge"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert a.summary() == b.summary()


def _digest(results) -> str:
    h = hashlib.sha256()
    for r in results:
        for f in HISTORY_FIELDS:
            h.update(np.ascontiguousarray(getattr(r, f)).tobytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def singles():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnderResolvedWarning)
        return [tbi_env.simulate(**p, **KW) for p in _passages()]


@pytest.mark.parametrize("grouping", ["lanes", "single", "auto"])
def test_simulate_batch__every_passage_bit_for_bit_its_simulate(singles, grouping):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnderResolvedWarning)
        runs = tbi_env.simulate_batch(_passages(), n_threads=2, grouping=grouping, **KW)
    assert len(runs) == len(singles)
    for r, s in zip(runs, singles, strict=True):
        _assert_same(r, s)
    # the wheel-jump case really loses contact, and the passages really differ in length
    assert runs[3].summary()["contact_lost"]
    assert len({r.time.size for r in runs}) == len(runs)


def test_simulate_batch__independent_of_thread_count_and_order(singles):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnderResolvedWarning)
        one = tbi_env.simulate_batch(_passages(), n_threads=1, grouping="lanes", **KW)
        three = tbi_env.simulate_batch(_passages(), n_threads=3, grouping="lanes", **KW)
        rev = tbi_env.simulate_batch(_passages()[::-1], n_threads=2, grouping="lanes", **KW)[::-1]
        spread = tbi_env.simulate_batch(_passages()[::-1], n_threads=3, grouping="single", **KW)[::-1]
    assert _digest(one) == _digest(three) == _digest(rev) == _digest(spread) == _digest(singles)


def test_simulate_batch__same_bits_in_a_fresh_process(singles):
    here = str(Path(__file__).parent)
    code = (
        f"import json, sys, warnings; sys.path.insert(0, {here!r}); import test_batched as t, tbi_env;"
        "warnings.simplefilter('ignore');"
        "print(json.dumps(t._digest(tbi_env.simulate_batch(t._passages(), n_threads=2, grouping='lanes',"
        " **t.KW))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == _digest(singles)


@pytest.mark.parametrize("grouping", ["lanes", "single"])
def test_simulate_batch__a_diverging_passage_is_reported_in_its_place(singles, grouping):
    ps = _passages()
    ps.insert(2, {"speed_kmh": 250.0, "irregularity": _rough(1.0)})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnderResolvedWarning)
        with pytest.raises(DivergenceError):
            tbi_env.simulate(**ps[2], **KW)
        runs = tbi_env.simulate_batch(ps, n_threads=2, grouping=grouping, **KW)
        assert isinstance(runs[2], DivergenceError) and runs[2].step > 0
        others = runs[:2] + runs[3:]
        for r, s in zip(others, singles, strict=True):
            _assert_same(r, s)
        with pytest.raises(DivergenceError):
            tbi_env.simulate_batch(ps, errors="raise", grouping=grouping, **KW)


def test_simulate_batch__groups_by_model_and_dt():
    ps = [
        {"speed_kmh": 250.0, "dt": 1e-3},
        {"speed_kmh": 250.0, "dt": 5e-4},
        {"speed_kmh": 300.0, "dt": 1e-3, "model": "paper"},
        {"speed_kmh": 200.0, "dt": 5e-4, "record_every": 3},
    ]
    runs = tbi_env.simulate_batch(ps, model="small")
    for p, r in zip(ps, runs, strict=True):
        _assert_same(r, tbi_env.simulate(**{"model": "small", **p}))


def test_simulate_batch__other_backends_run_one_by_one(singles):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnderResolvedWarning)
        fast = tbi_env.simulate_batch(_passages()[:2], method="fast", **KW)
    for r, s in zip(fast, singles[:2], strict=True):
        _assert_same(r, s)
    assert isinstance(tbi_env.simulate(speed_kmh=260.0, method="batched", **KW), type(singles[0]))
    _assert_same(tbi_env.simulate(speed_kmh=260.0, method="batched", **KW), singles[2])


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        (([{"speed_kmh": 250.0}, {"speed_kmh": -1.0}],), {}, r"passages\[1\]: speed_kmh"),
        (([{"speed_kmh": 250.0, "band": (1.0, 5.0)}],), {}, r"passages\[0\]: band is set"),
        (([{"speed_kmh": 250.0}],), {"errors": "ignore"}, "errors"),
        (([{"speed_kmh": 250.0}],), {"method": "gpu"}, "method"),
        (([{"speed_kmh": 250.0}],), {"n_threads": 0}, "n_threads"),
        (([{"speed_kmh": 250.0}],), {"grouping": "gpu"}, "grouping = 'gpu' is invalid"),
    ],
)
def test_simulate_batch__bad_input_is_a_valueerror_before_any_work(monkeypatch, args, kwargs, match):
    def boom(*a, **k):  # pragma: no cover - must not be reached
        raise AssertionError("a passage ran before the input was checked")

    monkeypatch.setattr(batched, "run_batch", boom)
    with pytest.raises(ValueError, match=match):
        tbi_env.simulate_batch(*args, **KW, **kwargs)


@pytest.mark.parametrize(
    ("passages", "kwargs", "match"),
    [
        ({"speed_kmh": 250.0}, {}, "sequence of dicts"),
        ([250.0], {}, r"passages\[0\] must be a dict"),
        ([{"speed": 250.0}], {}, r"unknown simulate\(\) argument"),
        ([{"speed_kmh": 250.0}], {"seeds": 3}, "unknown keyword"),
        ([{"speed_kmh": 250.0}], {"grouping": 8}, "grouping must be a string"),
    ],
)
def test_simulate_batch__wrong_types_are_typeerrors(passages, kwargs, match):
    with pytest.raises(TypeError, match=match):
        tbi_env.simulate_batch(passages, **KW, **kwargs)


def test_simulate_batch__empty_batch():
    assert tbi_env.simulate_batch([], **KW) == []


def test_run_batch__window_false_is_the_full_sweep_reference():
    m = load_model("small")
    asm = solver.assembled(m, 1e-3)
    lanes = []
    for v in (60.0, 95.0):
        x0w, n = passage_geometry(m, v, 1e-3)
        r = np.zeros((n + 1, len(x0w)))
        lanes.append(batched.LaneInput(speed=v, x0w=x0w, n_steps=n, r=r, contact_loss=True))
    outs = batched.run_batch(asm, lanes, window=False, n_threads=2)
    for ln, o in zip(lanes, outs, strict=True):
        ref = solver.run_passage(
            asm, speed=ln.speed, x0w=ln.x0w, n_steps=ln.n_steps, r=ln.r, contact_loss=True, window=False
        )
        np.testing.assert_array_equal(o.contact_force, ref.contact_force)
    with pytest.raises(TypeError, match="LaneInput"):
        batched.run_batch(asm, [{"speed": 1.0}])
    with pytest.raises(ValueError, match="record_every"):
        batched.run_batch(asm, lanes, record_every=0)


def test_simulate_batch__several_lane_groups_over_threads_bit_for_bit():
    """More passages than LANES, spread over threads, in any order: a full lane group and (fewer than
    MIN_LANES left) single passages; then a full and a partial lane group."""
    for extra in (batched.MIN_LANES - 1, batched.MIN_LANES + 1):
        _check_groups(batched.LANES + extra)


def _check_groups(n: int):
    ps = [{"speed_kmh": 200.0 + 15.0 * k, "band": (1.0, 30.0), "seed": 10 + k} for k in range(n)]
    ps[3] = {"speed_kmh": 300.0, "irregularity": _rough(0.002, 300.0)}  # wheels jump in the first group
    ps[n - 2] = {"speed_kmh": 250.0, "irregularity": _rough(1.0)}  # diverges in the second group
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnderResolvedWarning)
        runs = tbi_env.simulate_batch(ps, n_threads=2, grouping="lanes", **KW)
        runs1 = tbi_env.simulate_batch(ps[::-1], n_threads=1, **KW)[::-1]  # auto: lanes on one thread
        for k, p in enumerate(ps):
            try:
                ref = tbi_env.simulate(**p, **KW)
            except DivergenceError as exc:
                assert isinstance(runs[k], DivergenceError) and runs[k].step == exc.step
                assert isinstance(runs1[k], DivergenceError) and runs1[k].step == exc.step
                continue
            _assert_same(runs[k], ref)
            _assert_same(runs1[k], ref)
    assert runs[3].summary()["contact_lost"]


def test_plan_grouping__lane_groups_only_where_every_thread_gets_a_full_one():
    L = batched.LANES
    assert batched.plan_grouping(L - 1, 1) == "single"
    assert batched.plan_grouping(L, 1) == "lanes"
    assert batched.plan_grouping(2 * L - 1, 2) == "single"
    assert batched.plan_grouping(2 * L, 2) == "lanes"
    assert batched.plan_grouping(1, 4, "lanes") == "lanes"
    assert batched.plan_grouping(10 * L, 1, "single") == "single"


def test_run_batch__the_plan_decides_which_kernel_runs(monkeypatch):
    """ "auto" with fewer than LANES passages per thread never calls the lane kernel; "lanes" does."""
    m = load_model("small")
    asm = solver.assembled(m, 1e-3)
    lanes = []
    for v in (60.0, 70.0, 80.0, 90.0):
        x0w, n = passage_geometry(m, v, 1e-3)
        lanes.append(
            batched.LaneInput(speed=v, x0w=x0w, n_steps=n, r=np.zeros((n + 1, len(x0w))), contact_loss=True)
        )
    calls = []
    real = batched._run_group
    monkeypatch.setattr(batched, "_run_group", lambda asm, g, *a: calls.append(len(g)) or real(asm, g, *a))
    auto = batched.run_batch(asm, lanes, n_threads=2)
    assert calls == []
    grouped = batched.run_batch(asm, lanes, n_threads=2, grouping="lanes")
    assert calls == [4]
    for a, g in zip(auto, grouped, strict=True):
        np.testing.assert_array_equal(a.contact_force, g.contact_force)


def test_passage_pool__bit_for_bit_simulate_in_input_order(singles):
    from tbi_env.physics.batch import PassagePool

    ps = _passages()
    ps.insert(1, {"speed_kmh": 250.0, "irregularity": _rough(1.0)})  # diverges
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnderResolvedWarning)
        with PassagePool(2) as pool:
            runs = list(pool.imap({**p, **KW} for p in ps))
            again = list(pool.imap([{**p, **KW} for p in ps[::-1]]))[::-1]  # the pool is reusable
        one = list(PassagePool(1).imap({**p, **KW} for p in ps))
    assert isinstance(runs[1], DivergenceError) and runs[1].step > 0
    for res in (runs, again, one):
        assert isinstance(res[1], DivergenceError) and res[1].step == runs[1].step
        for r, s in zip(res[:1] + res[2:], singles, strict=True):
            _assert_same(r, s)


def test_passage_pool__errors_and_bad_entries():
    from tbi_env.physics.batch import PassagePool

    bad = [{"speed_kmh": 250.0, **KW}, {"speed_kmh": -5.0, **KW}]
    with PassagePool(2) as pool:
        with pytest.raises(ValueError, match="speed_kmh"):
            list(pool.imap(bad))
        out = list(pool.imap(bad, errors="return"))
        assert out[0].summary() == tbi_env.simulate(**bad[0]).summary()
        assert isinstance(out[1], ValueError) and "speed_kmh" in str(out[1])
        with pytest.raises(TypeError, match=r"passages\[1\] must be a dict"):
            list(pool.imap([bad[0], 250.0]))
        with pytest.raises(ValueError, match="errors = 'ignore'"):
            pool.imap(bad, errors="ignore")
        with pytest.raises(ValueError, match="n_threads"):
            PassagePool(0)


def test_generated_lanes__module_is_exactly_the_generator_output():
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, str(root / "scripts" / "generate_lanes.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stderr


def test_lane_entries__rows_in_column_order_without_double_zeros():
    m = load_model("small")
    sm = solver.static_model(m)
    NZ, nzr = batched.lane_entries(sm.TM, sm.TC)
    for t in range(sm.TM.shape[0]):
        for i in range(4):
            part = NZ[nzr[t, i, 0] : nzr[t, i, 1]]
            cols = part[:, 0].astype(int)
            assert np.all(np.diff(cols) > 0)
            np.testing.assert_array_equal(part[:, 1], sm.TM[t, cols, i])
            np.testing.assert_array_equal(part[:, 2], sm.TC[t, cols, i])
            rest = np.setdiff1d(np.arange(sm.TM.shape[1]), cols)
            assert not np.any(sm.TM[t, rest, i]) and not np.any(sm.TC[t, rest, i])
