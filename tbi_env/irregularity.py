"""Public API of the rail random irregularity generator (re-exported from
:mod:`tbi_env.physics.irregularity`; see that module for the method and conventions).

Example::

    import numpy as np
    from tbi_env.irregularity import spectrum, generate, generate_bands, band_rms
    S = spectrum("german-low")
    p = generate(S, length=240.0, dx=0.05, band=(0.1, 30.0), rng=np.random.default_rng(1))
    p.x, p.r, p(12.345)
"""

from tbi_env.physics.irregularity import (
    GRID_FACTOR,
    LAMBDA_FLOOR,
    FRASpectrum,
    GermanSpectrum,
    PiecewisePowerSpectrum,
    Profile,
    SpectralSample,
    Spectrum,
    band_rms,
    generate,
    generate_bands,
    grid_points,
    sample_spectrum,
    spectrum,
    spectrum_names,
)

__all__ = [
    "GRID_FACTOR",
    "LAMBDA_FLOOR",
    "FRASpectrum",
    "GermanSpectrum",
    "PiecewisePowerSpectrum",
    "Profile",
    "SpectralSample",
    "Spectrum",
    "band_rms",
    "generate",
    "generate_bands",
    "grid_points",
    "sample_spectrum",
    "spectrum",
    "spectrum_names",
]
