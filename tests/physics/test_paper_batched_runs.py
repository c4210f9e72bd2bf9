"""The paper commands' passages run through ``tbi_env.simulate_batch``: the same summaries as one
``tbi_env.simulate`` after the other (small model)."""

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest

import tbi_env
from tbi_env.paper import _common, table1
from tbi_env.paper._common import RunOptions, case_kwargs, run_grid, shared_profiles, simulate_cases

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

OPTS = RunOptions(seed=2, model="small", show_progress=False)
BANDS = ((1.0, 5.0), (5.0, 30.0), None)
SPEEDS = (250.0, 300.0)


def _sequential(kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=UserWarning)
        return tbi_env.simulate(**kw)


def _same_summary(a, b):
    assert a.keys() == b.keys()
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, float) and math.isnan(x):
            assert isinstance(y, float) and math.isnan(y), k
        else:
            assert np.array_equal(x, y), k


def test_run_grid__batched_equals_one_passage_after_the_other(monkeypatch):
    monkeypatch.setattr(_common, "CASES_PER_BATCH", 4)  # several chunks (6 cases)
    got = run_grid(SPEEDS, BANDS, OPTS, desc="test")
    prof = shared_profiles(BANDS, OPTS, SPEEDS)
    assert list(got) == [(v, b) for b in BANDS for v in SPEEDS]
    for (v, b), s in got.items():
        _same_summary(s, _sequential(case_kwargs(v, b, OPTS, prof[b])).summary())


def test_table1_compute__batched_equals_one_passage_after_the_other():
    got = table1.compute(OPTS, speeds=(300.0,), bands=BANDS, n_seeds=2)
    for s in (OPTS.seed, OPTS.seed + 1):
        o = replace(OPTS, seed=s)
        prof = shared_profiles(BANDS, o, (300.0,))
        for b in BANDS:
            ref = _sequential(case_kwargs(300.0, b, o, prof[b])).summary()
            _same_summary(got[(300.0, b)][s - OPTS.seed], ref)


def test_simulate_cases__full_results_and_per_case_options():
    """Mixed contact models and time steps in one call (the jump command's pair, one at another dt)."""
    prof = shared_profiles([(1.0, 5.0)], OPTS, [325.0])[(1.0, 5.0)]
    cases = [case_kwargs(325.0, (1.0, 5.0), replace(OPTS, contact_loss=x), prof) for x in (True, False)]
    cases.append(case_kwargs(325.0, (1.0, 5.0), OPTS, prof, dt=5e-4))
    got = simulate_cases(cases)
    for kw, res in zip(cases, got, strict=True):
        ref = _sequential(kw)
        for name in ("time", "contact_force", "bridge_displacement", "carbody_acceleration", "separation"):
            np.testing.assert_array_equal(getattr(res, name), getattr(ref, name))
    assert simulate_cases([]) == []
