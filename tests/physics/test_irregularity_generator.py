"""Random irregularity generator: normalisation, band limits, sub-interval principle, determinism,
spectral scaling, per-band RMS, interpolation and input validation."""

import math

import numpy as np
import pytest
from scipy import signal

from tbi_env.irregularity import (
    Profile,
    SpectralSample,
    band_rms,
    generate,
    generate_bands,
    grid_points,
    sample_spectrum,
    spectrum,
)

S = spectrum("german-low")
KW = dict(length=240.0, dx=0.05)
PAPER_BANDS = [(0.1, 30.0), (30.0, 60.0), (60.0, 90.0), (90.0, 150.0)]


def rng(seed):
    return np.random.default_rng(seed)


def edge_bound(spec, band):
    """Largest midpoint-rule error of Σ_k S_f(f_k) Δf against ∫_band: lines belong to the band by their
    centre, so each edge may gain or lose up to half a line width Δf of spectrum (independent of the
    library: uses only the spectrum and Δf)."""
    df = spec.df
    total = 0.0
    for f in (1.0 / band[1], 1.0 / band[0]):
        fs = np.linspace(max(f - df / 2, 1e-12), f + df / 2, 21)
        total += df / 2 * S.psd_cycles(fs).max()
    return total


# ---- grid -----------------------------------------------------------------------------------
def test_grid__rule_power_of_two_and_band_independent_below_150m():
    n = grid_points(240.0, 0.05, 30.0)
    assert n == 2**15 and n * 0.05 >= 10 * 150.0  # 1638.4 m
    assert grid_points(240.0, 0.05, 150.0) == n  # same grid (hence phases) for every λmax <= 150 m
    assert grid_points(240.0, 0.05, 300.0) == 2**16  # 10 λmax = 3000 m
    assert grid_points(5000.0, 0.05, 30.0) == 2**18  # >= 2 x length
    assert grid_points(240.0, 0.05, 30.0, grid_length=300.0) == 2**13
    spec = sample_spectrum(S, band=(70.0, 150.0), rng=rng(0), **KW)
    assert spec.n_lines >= 10  # the long grid gives D3 enough lines (a 240 m grid: 2)


# ---- variance / normalisation ---------------------------------------------------------------
@pytest.mark.parametrize(
    "band", [(0.1, 30.0), (1.0, 5.0), (3.0, 25.0), (30.0, 60.0), (70.0, 150.0), (0.1, 150.0)]
)
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_variance_over_long_grid__equals_line_sum_and_integral(band, seed):
    spec = sample_spectrum(S, band=band, rng=rng(seed), **KW)
    g = spec.profile(full_grid=True)
    # one-sided normalisation: mean square over the periodic grid = Σ S_f(f_k) Δf, independently recomputed
    f_k = spec.k / (spec.n_grid * spec.dx)
    line_sum = np.sum(S.psd_cycles(f_k)) / (spec.n_grid * spec.dx)
    assert np.mean(g.r**2) == pytest.approx(line_sum, rel=1e-11)  # a factor-2 error would show here
    assert spec.variance == pytest.approx(line_sum, rel=1e-12)
    # ... and the line sum approximates ∫ S dΩ within the edge discretisation bound
    theory = S.variance(band)
    assert abs(line_sum - theory) <= edge_bound(spec, band) + 1e-3 * theory


def test_german_low__sample_sigma_3_25_m_is_0_984_mm():
    spec = sample_spectrum(S, band=(3.0, 25.0), rng=rng(11), **KW)
    assert 1e3 * math.sqrt(spec.variance) == pytest.approx(0.984, abs=0.002)  # 481 lines
    assert 1e3 * float(np.sqrt(np.mean(spec.profile(full_grid=True).r ** 2))) == pytest.approx(
        0.984, abs=0.002
    )


@pytest.mark.parametrize("band", [(1.0, 30.0), (0.1, 150.0)])
def test_variance_over_window__unbiased_within_sampling_scatter(band):
    """E[mean over the window of r²] = Σ a_k²/2 exactly (random phases); the window estimate scatters."""
    p = generate(S, band=band, rng=rng(5), size=64, **KW)
    ms = np.mean(p.r**2, axis=1)  # (64,)
    expected = sample_spectrum(S, band=band, rng=rng(0), **KW).variance
    se = ms.std(ddof=1) / math.sqrt(ms.size)
    assert abs(ms.mean() - expected) < 4.0 * se
    assert ms.std() > 0.0  # it does scatter over a 240 m window


def test_welch_psd__within_statistical_band_of_theory():
    band = (0.5, 50.0)
    spec = sample_spectrum(S, band=band, rng=rng(7), size=4, **KW)
    r = spec.profile(full_grid=True).r  # (4, 32768) over 1638.4 m
    f, pxx = signal.welch(r, fs=1.0 / spec.dx, nperseg=4096, axis=-1)  # m²/(cycles/m)
    pxx = pxx.mean(axis=0)
    inner = (f >= 3.0 / band[1]) & (f <= 0.9 / band[0])  # away from the band edges (leakage)
    ratio = pxx[inner] / S.psd_cycles(f[inner])
    # 4 samples x 15 half-overlapping Hann segments: relative std of a bin ~ 0.05-0.13
    assert inner.sum() > 300
    assert ratio.min() > 0.6 and ratio.max() < 1.6
    assert ratio.mean() == pytest.approx(1.0, abs=0.03)
    # the same data as a time series at 300 km/h against Eq. (3)
    v = 300 / 3.6
    ft, pt = signal.welch(r, fs=v / spec.dx, nperseg=4096, axis=-1)
    np.testing.assert_allclose(ft, f * v)
    rt = pt.mean(axis=0)[inner] / S.psd_time(ft[inner], v)
    np.testing.assert_allclose(rt, ratio, rtol=1e-10)


def test_no_energy_outside_the_band():
    band = (1.0, 5.0)
    spec = sample_spectrum(S, band=band, rng=rng(3), **KW)
    r = spec.profile(full_grid=True).r
    X = np.fft.rfft(r)
    f = np.fft.rfftfreq(r.size, spec.dx)
    inside = (f > 1 / band[1]) & (f <= 1 / band[0])
    assert inside.sum() == spec.n_lines
    assert np.max(np.abs(X[~inside])) < 1e-12 * np.max(np.abs(X[inside]))
    # the window sample has no DC and no line outside the band either (lines by construction)
    assert np.all((spec.wavelength >= band[0]) & (spec.wavelength < band[1]))


# ---- sub-interval principle -----------------------------------------------------------------
@pytest.mark.parametrize("seed", [1, 42])
def test_band_samples_sum_to_the_full_sample(seed):
    parts = generate_bands(S, bands=PAPER_BANDS, rng=rng(seed), **KW)
    full = generate(S, band=(0.1, 150.0), rng=rng(seed), **KW)
    assert [p.band for p in parts] == PAPER_BANDS
    total = np.sum([p.r for p in parts], axis=0)
    np.testing.assert_allclose(total, full.r, rtol=0, atol=1e-14 * np.max(np.abs(full.r)))
    assert all(np.array_equal(p.x, full.x) for p in parts)
    # each sub-band is a real, non-trivial component
    assert all(np.std(p.r) > 1e-5 for p in parts)


def test_band_samples_sum__many_samples():
    parts = generate_bands(S, bands=[(1.0, 5.0), (5.0, 25.0)], rng=rng(8), size=3, **KW)
    full = generate(S, band=(1.0, 25.0), rng=rng(8), size=3, **KW)
    np.testing.assert_allclose(parts[0].r + parts[1].r, full.r, rtol=0, atol=1e-14 * np.abs(full.r).max())


def test_phases_do_not_depend_on_the_band():
    a = sample_spectrum(S, band=(0.1, 30.0), rng=rng(9), **KW)
    b = sample_spectrum(S, band=(3.0, 150.0), rng=rng(9), **KW)
    common, ia, ib = np.intersect1d(a.k, b.k, return_indices=True)
    assert common.size > 400
    np.testing.assert_array_equal(a.turns[ia], b.turns[ib])
    np.testing.assert_array_equal(a.amplitude[ia], b.amplitude[ib])
    # so a sample restricted afterwards equals one drawn for the narrower band directly
    c = sample_spectrum(S, band=(3.0, 25.0), rng=rng(9), **KW)
    np.testing.assert_array_equal(a.restricted((3.0, 25.0)).profile().r, c.profile().r)


# ---- determinism ----------------------------------------------------------------------------
def test_same_seed_identical_different_seed_different():
    p1 = generate(S, band=(0.1, 30.0), rng=rng(1), **KW)
    p2 = generate(S, band=(0.1, 30.0), rng=rng(1), **KW)
    p3 = generate(S, band=(0.1, 30.0), rng=rng(2), **KW)
    np.testing.assert_array_equal(p1.r, p2.r)
    assert not np.allclose(p1.r, p3.r)
    assert abs(np.corrcoef(p1.r, p3.r)[0, 1]) < 0.5


def test_many_samples_equal_successive_single_samples():
    g = rng(4)
    singles = [generate(S, band=(0.1, 30.0), rng=g, **KW).r for _ in range(3)]
    many = generate(S, band=(0.1, 30.0), rng=rng(4), size=3, **KW)
    assert many.r.shape == (3, 4801) and many.size == 3
    np.testing.assert_array_equal(many.r, np.array(singles))
    spec = sample_spectrum(S, band=(0.1, 30.0), rng=rng(4), size=3, **KW)
    np.testing.assert_array_equal(spec.profile().r, many.r)
    np.testing.assert_array_equal(many.sample(1).r, singles[1])


def test_generate_equals_sample_spectrum_profile_and_window():
    p = generate(S, band=(0.1, 30.0), rng=rng(6), x0=-20.0, **KW)
    spec = sample_spectrum(S, band=(0.1, 30.0), rng=rng(6), x0=-20.0, **KW)
    np.testing.assert_array_equal(p.r, spec.profile().r)
    assert p.x[0] == -20.0 and p.x[-1] == pytest.approx(220.0) and p.x.size == 4801
    assert p.x.dtype == np.float64 and p.r.dtype == np.float64 and p.x.shape == p.r.shape
    # x0 relabels the window only: same shape of profile for the same seed
    np.testing.assert_array_equal(generate(S, band=(0.1, 30.0), rng=rng(6), **KW).r, p.r)
    assert isinstance(spec, SpectralSample) and isinstance(p, Profile)
    assert spec.dx == 0.05 and spec.x0 == -20.0 and spec.length == 240.0 and spec.band == (0.1, 30.0)
    np.testing.assert_allclose(spec.omega, 2 * np.pi / spec.wavelength)


# ---- spectral-domain maintenance operations -------------------------------------------------
def test_scaled__changes_only_the_chosen_band():
    spec = sample_spectrum(S, band=(0.1, 150.0), rng=rng(12), **KW)
    sc = spec.scaled({(1.0, 5.0): 0.5})
    np.testing.assert_array_equal(sc.turns, spec.turns)  # phases untouched
    diff = sc.profile().r - spec.profile().r
    np.testing.assert_allclose(diff, -0.5 * spec.restricted((1.0, 5.0)).profile().r, atol=1e-16)
    rms0 = spec.band_rms([(0.1, 1.0), (1.0, 5.0), (5.0, 150.0)])
    rms1 = sc.band_rms([(0.1, 1.0), (1.0, 5.0), (5.0, 150.0)])
    assert rms1[1] == pytest.approx(0.5 * rms0[1], rel=1e-12)
    np.testing.assert_allclose(rms1[[0, 2]], rms0[[0, 2]], rtol=1e-12)
    np.testing.assert_array_equal(spec.scaled({(1.0, 5.0): 1.0}).profile().r, spec.profile().r)


def test_scaled__callable_factor_of_wavelength_and_several_bands():
    spec = sample_spectrum(S, band=(0.1, 30.0), rng=rng(13), **KW)
    sc = spec.scaled({(1.0, 5.0): 0.5, (5.0, 12.0): lambda wl: 0.4 + 0.05 * wl})
    wl = spec.wavelength
    m1 = (wl >= 1.0) & (wl < 5.0)
    m2 = (wl >= 5.0) & (wl < 12.0)
    np.testing.assert_allclose(sc.amplitude[m1], 0.5 * spec.amplitude[m1], rtol=1e-15)
    np.testing.assert_allclose(sc.amplitude[m2], (0.4 + 0.05 * wl[m2]) * spec.amplitude[m2], rtol=1e-15)
    np.testing.assert_array_equal(sc.amplitude[~(m1 | m2)], spec.amplitude[~(m1 | m2)])
    assert spec.scaled({(1.0, 5.0): lambda wl: 0.0 * wl}).restricted((1.0, 5.0)).variance == 0.0


@pytest.mark.parametrize(
    ("factors", "match"),
    [
        ({(1.0, 5.0): -0.5}, r"factor for band \(1.0, 5.0\) must be finite and >= 0"),
        ({(1.0, 5.0): np.nan}, r"must be finite and >= 0"),
        ({(1.0, 5.0): "half"}, r"must be a float or a callable"),
        ({(1.0, 5.0): 0.5, (4.0, 8.0): 0.5}, r"must not overlap"),
        ({(5.0, 1.0): 0.5}, r"lambda_min < lambda_max"),
        ([(1.0, 5.0)], r"factors must be a mapping"),
    ],
)
def test_scaled__bad_factors_raise(factors, match):
    spec = sample_spectrum(S, band=(0.1, 30.0), rng=rng(1), **KW)
    with pytest.raises(ValueError, match=match):
        spec.scaled(factors)


# ---- per-band RMS ---------------------------------------------------------------------------
def test_spectral_band_rms__equals_exact_trigonometric_sum_over_window():
    spec = sample_spectrum(S, band=(0.1, 150.0), rng=rng(14), **KW)
    bands = [(70.0, 150.0), (25.0, 70.0)]
    got = spec.band_rms(bands)
    x = spec.x
    for b, g in zip(bands, got, strict=True):
        exact = spec.restricted(b).evaluate(x)  # direct cosine sum (few lines)
        assert g == pytest.approx(float(np.sqrt(np.mean(exact**2))), rel=1e-10)
    many = sample_spectrum(S, band=(0.1, 30.0), rng=rng(14), size=2, **KW)
    assert many.band_rms([(1.0, 5.0), (5.0, 30.0)]).shape == (2, 2)


def test_measured_band_rms__exact_for_a_cosine_record():
    dx, lam, a = 0.05, 4.0, 2e-3
    x = dx * np.arange(4801)  # 240 m = 60 whole periods
    p = Profile(x=x, r=a * np.cos(2 * np.pi * x / lam))
    got = band_rms(p, [(3.0, 5.0), (0.1, 3.0), (5.0, 150.0)])
    assert got[0] == pytest.approx(a / math.sqrt(2), rel=1e-10)
    assert got[1] < 1e-12 and got[2] < 1e-12


def test_measured_band_rms__short_bands_agree_with_true_on_average():
    spec = sample_spectrum(S, band=(0.1, 150.0), rng=rng(15), size=40, **KW)
    bands = [(0.1, 1.0), (1.0, 5.0), (3.0, 25.0)]
    meas = band_rms(spec.profile(), bands)
    true = spec.band_rms(bands)
    assert meas.shape == true.shape == (40, 3)
    np.testing.assert_allclose(np.sqrt(np.mean(meas**2, 0)), np.sqrt(np.mean(true**2, 0)), rtol=0.05)


# ---- interpolation --------------------------------------------------------------------------
def _interp_bound(spec):
    """Σ_k a_k e(λ_k/dx): per-line cubic-spline error ≈ (2π dx/λ)⁴/384 (x4 margin, covers λ/dx ≥ 2)."""
    e = np.minimum(2.0, 4.0 * (2 * np.pi * spec.dx / spec.wavelength) ** 4 / 384.0)
    return float(np.sum(spec.amplitude * e))


@pytest.mark.parametrize("band", [(0.1, 30.0), (0.5, 30.0)])
def test_profile_call__cubic_interpolation_error_bound(band):
    spec = sample_spectrum(S, band=band, rng=rng(16), **KW)
    p = spec.profile()
    np.testing.assert_allclose(p(p.x[100:110]), p.r[100:110], rtol=1e-12)  # interpolates the samples
    xq = rng(1).uniform(10.0, 230.0, 300)  # interior (the not-a-knot ends are ~10x worse)
    err = np.max(np.abs(p(xq) - spec.evaluate(xq)))
    assert err < _interp_bound(spec)
    rms = float(np.std(p.r))
    assert err < (2e-3 if band[0] == 0.1 else 2e-5) * rms  # docstring: ~1e-3 (0.1 m) and ~5e-6 (0.5 m)


def test_profile_call__fast_path_equals_scipy_spline_and_nonuniform_fallback():
    from scipy.interpolate import make_interp_spline

    p = generate(S, band=(0.1, 30.0), rng=rng(18), **KW)
    xq = rng(2).uniform(0.0, 240.0, 2000)
    ref = make_interp_spline(p.x, p.r, k=3)(xq)
    np.testing.assert_allclose(p(xq), ref, rtol=0, atol=1e-12 * np.abs(p.r).max())
    x = np.cumsum(rng(3).uniform(0.5, 1.5, 50))  # non-uniform positions: generic spline path
    q = Profile(x=x, r=np.sin(x))
    np.testing.assert_allclose(
        q(x[5:10] + 0.1), make_interp_spline(x, np.sin(x), k=3)(x[5:10] + 0.1), rtol=1e-12
    )


def test_profile_call__vectorised_shapes_and_range():
    p = generate(S, band=(1.0, 30.0), rng=rng(17), **KW)
    assert isinstance(p(12.3), float)
    assert p(np.ones((2, 5))).shape == (2, 5)
    assert p(240.0) == pytest.approx(p.r[-1], abs=1e-15)
    for bad in (-0.01, 240.01, np.nan):
        with pytest.raises(ValueError, match=r"x must lie in the profile's range \[0, 240\] m"):
            p(np.array([5.0, bad]))
    many = generate(S, band=(1.0, 30.0), rng=rng(17), size=3, **KW)
    assert many(np.array([1.0, 2.0, 3.0, 4.0])).shape == (3, 4)
    np.testing.assert_allclose(many(np.array([7.77]))[0], p(np.array([7.77])), rtol=1e-12)


# ---- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(band=(30.0, 0.1)), r"band must satisfy lambda_min < lambda_max, got \(30, 0.1\) m"),
        (dict(band=(0.0, 30.0)), r"band lambda_min must be a finite number > 0, got 0.0"),
        (dict(band=(-1.0, 30.0)), r"band lambda_min must be a finite number > 0"),
        (dict(band=(0.1, np.inf)), r"band lambda_max must be a finite number > 0, got inf"),
        (dict(band=(0.1, np.nan)), r"band lambda_max must be a finite number > 0, got nan"),
        (dict(length=0.0), r"length must be a finite number > 0, got 0.0"),
        (dict(length=-240.0), r"length must be a finite number > 0"),
        (dict(length=np.inf), r"length must be a finite number > 0, got inf"),
        (dict(dx=0.0), r"dx must be a finite number > 0, got 0.0"),
        (dict(dx=np.nan), r"dx must be a finite number > 0, got nan"),
        (
            dict(dx=0.06),
            r"dx=0.06 m is too coarse for band lambda_min=0.1 m: need dx <= lambda_min/2 = 0.05 m",
        ),
        (dict(x0=np.nan), r"x0 must be a finite number"),
        (dict(size=0), r"size must be None or an integer >= 1, got 0"),
        (dict(size=2.5), r"size must be None or an integer >= 1"),
        (dict(grid_length=100.0), r"grid_length must be >= length = 240 m, got 100 m"),
        (dict(band=(30.0, 30.001)), r"holds no spectral line of the 1638.4 m grid"),
        (dict(spectrum="german-medium"), r"spectrum must be one of german-low, german-high, chinese-hsr"),
    ],
)
@pytest.mark.parametrize("func", [generate, sample_spectrum])
def test_bad_input_raises_value_error(func, kwargs, match):
    args = dict(spectrum=S, length=240.0, dx=0.05, band=(0.1, 30.0), rng=rng(1))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        func(args.pop("spectrum"), **args)


def test_dx_exactly_half_lambda_min_is_allowed():
    p = generate(S, band=(0.1, 30.0), rng=rng(1), length=10.0, dx=0.05)
    assert p.x.size == 201


@pytest.mark.parametrize("bad_rng", [1, None, np.random.RandomState(1), np.random.default_rng])
def test_rng_must_be_a_generator(bad_rng):
    with pytest.raises(TypeError, match=r"rng must be a numpy.random.Generator"):
        generate(S, band=(0.1, 30.0), rng=bad_rng, **KW)
    with pytest.raises(TypeError, match=r"rng must be a numpy.random.Generator"):
        generate(S, band=(0.1, 30.0), rng=bad_rng, size=2, **KW)


@pytest.mark.parametrize(
    ("bands", "match"),
    [
        ([(30.0, 60.0), (0.1, 30.0)], r"bands must be sorted by increasing wavelength"),
        ([(0.1, 30.0), (20.0, 60.0)], r"bands must not overlap: \(0.1, 30.0\) and \(20.0, 60.0\)"),
        ([(0.1, 30.0), (60.0, 30.0)], r"bands\[1\] must satisfy lambda_min < lambda_max"),
        ([], r"bands must hold at least one"),
        (5.0, r"bands must be a sequence"),
    ],
)
def test_generate_bands__bad_bands_raise(bands, match):
    with pytest.raises(ValueError, match=match):
        generate_bands(S, bands=bands, rng=rng(1), **KW)


def test_generate_bands__coarse_dx_for_shortest_band_raises():
    with pytest.raises(ValueError, match=r"Nyquist"):
        generate_bands(S, bands=PAPER_BANDS, rng=rng(1), length=240.0, dx=0.1)


def test_profile__validates_its_arrays():
    with pytest.raises(ValueError, match=r"Profile.r must have shape"):
        Profile(x=np.arange(10.0), r=np.zeros(9))
    with pytest.raises(ValueError, match=r"strictly increasing"):
        Profile(x=np.array([0.0, 1.0, 1.0, 2.0]), r=np.zeros(4))
    with pytest.raises(ValueError, match=r"finite"):
        Profile(x=np.arange(5.0), r=np.array([0.0, np.nan, 0.0, 0.0, 0.0]))
    with pytest.raises(TypeError, match=r"profile must be a Profile"):
        band_rms(np.zeros(10), [(1.0, 5.0)])


@pytest.mark.parametrize("n", [4, 5, 7, 200, 5000])
def test_not_a_knot_uniform__equals_scipy_and_reproduces_cubics(n):
    """The compiled not-a-knot construction against scipy's CubicSpline (independent: banded LAPACK solve),
    and exactness on a cubic (not-a-knot interpolation reproduces every cubic)."""
    from scipy.interpolate import CubicSpline

    from tbi_env.physics.irregularity import _not_a_knot_uniform

    h = 0.37
    x = 2.0 + h * np.arange(n)
    y = rng(40 + n).normal(size=n)
    c = np.empty((4, n - 1))
    _not_a_knot_uniform(y, h, c)
    ref = CubicSpline(x, y, bc_type="not-a-knot").c
    np.testing.assert_allclose(c, ref, rtol=0, atol=1e-11 * np.abs(ref).max())
    xc = (x - x[0]) / (h * n)  # in [0, 1)
    yc = 1.0 - 2.0 * xc + 3.0 * xc**2 - 0.7 * xc**3
    p = Profile(x=x, r=yc)
    xq = rng(41).uniform(x[0], x[-1], 100)
    tq = (xq - x[0]) / (h * n)
    np.testing.assert_allclose(p(xq), 1.0 - 2.0 * tq + 3.0 * tq**2 - 0.7 * tq**3, rtol=0, atol=1e-12)
