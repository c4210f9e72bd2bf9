"""Sub-interval principle end to end: with the linear contact (``contact_loss=False``) the solver is
linear in the irregularity, so the response to a band sum equals the sum of the band responses minus
the repeated smooth (irregularity-free) part, to rounding.

The band profiles come from ONE spectral sample (``generate_bands``: one shared phase series), so the
union profile is their sum; this is the decomposition the paper's §4 rests on.
"""

import numpy as np
import pytest

import tbi_env
from tbi_env.irregularity import generate, generate_bands
from tbi_env.physics.results import HISTORY_FIELDS as KEYS

# coarse steps (12 per 0.5 m wave) on purpose: linearity, not resolution, is under test here
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

BANDS = [(0.5, 5.0), (5.0, 20.0), (20.0, 60.0)]
# Relative rounding tolerance (of max |response|). Measured on this case: ~1e-12 for displacements and
# forces, 5e-11 bridge acceleration, 1.8e-10 car body acceleration (the train is integrated relative to its
# static equilibrium; before that the ~0.5 m suspension sag times a0 = 4/dt² gave 5e-8).
ROUNDING: dict[str, float] = {}


def _profiles(seed: int):
    model = tbi_env.load_model("small")
    ln = model.line
    x0 = -ln.start_distance - model.train_wheel_span - 2.0
    length = model.bridge.length + 2 * model.train_wheel_span + ln.start_distance + ln.end_distance + 10.0
    kw = dict(length=length, dx=0.05, x0=x0)
    parts = generate_bands("german-high", bands=BANDS, rng=np.random.default_rng(seed), **kw)
    union = generate("german-high", band=(BANDS[0][0], BANDS[-1][1]), rng=np.random.default_rng(seed), **kw)
    return parts, union


def test_band_profiles_sum_to_the_union_profile():
    parts, union = _profiles(3)
    total = sum(p.r for p in parts)
    assert np.abs(total - union.r).max() < 1e-12 * np.abs(union.r).max()


def test_linear_contact__response_to_band_sum_is_sum_of_band_responses():
    parts, union = _profiles(3)
    kw = dict(speed_kmh=300.0, model="small", dt=5e-4, contact_loss=False)
    r0 = tbi_env.simulate(irregularity=None, **kw)
    ru = tbi_env.simulate(irregularity=union, **kw)
    rb = [tbi_env.simulate(irregularity=p, **kw) for p in parts]
    for key in KEYS:
        smooth = getattr(r0, key)
        full = getattr(ru, key)
        superposed = sum(getattr(r, key) for r in rb) - (len(rb) - 1) * smooth
        assert np.abs(full - smooth).max() > 0.0, key
        assert np.abs(full - superposed).max() < ROUNDING.get(key, 1e-9) * np.abs(full).max(), key
    # and the irregularity matters: the rough response differs clearly from the smooth one
    assert np.abs(ru.contact_force - r0.contact_force).max() > 0.05 * r0.static_wheel_loads[0]


def test_linear_contact__response_scales_with_the_irregularity_amplitude():
    parts, _ = _profiles(4)
    p = parts[0]
    kw = dict(speed_kmh=250.0, model="small", dt=5e-4, contact_loss=False)
    r0 = tbi_env.simulate(irregularity=None, **kw)
    r1 = tbi_env.simulate(irregularity=p, **kw)
    doubled = type(p)(x=p.x, r=2.0 * p.r, band=p.band, spectrum=p.spectrum)
    r2 = tbi_env.simulate(irregularity=doubled, **kw)
    d1 = r1.contact_force - r0.contact_force
    d2 = r2.contact_force - r0.contact_force
    assert np.abs(d2 - 2.0 * d1).max() < 1e-9 * np.abs(d1).max()


@pytest.mark.parametrize("band", [(1.0, 30.0)])
def test_contact_loss_on_without_separation__equals_linear_contact(band):
    """Where no wheel separates, the contact-loss model must give the linear model's histories."""
    kw = dict(speed_kmh=250.0, band=band, seed=5, model="small", dt=5e-4, spectrum="german-low")
    a = tbi_env.simulate(contact_loss=True, **kw)
    b = tbi_env.simulate(contact_loss=False, **kw)
    assert b.contact_force.min() > 0.0  # this case never goes into tension
    for key in KEYS:
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
