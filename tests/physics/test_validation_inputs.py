"""Bad physical input is refused with a ValueError that names the parameter, and a run that blows up
is reported (DivergenceError), never returned as NaN. (Config-field coverage is in the solver's own tests;
these are the physics-level cases of the validation brief.)"""

import dataclasses
import math

import numpy as np
import pytest

import tbi_env
from tbi_env.irregularity import Profile
from tbi_env.physics.config import (
    BridgeConfig,
    ContactConfig,
    RailBedConfig,
    RailConfig,
    SpanConfig,
    SprungMassVehicle,
    TenDofVehicle,
)
from tbi_env.physics.errors import DivergenceError


@pytest.mark.parametrize(
    ("build", "name"),
    [
        (lambda: TenDofVehicle(body_mass=-41_750.0), "body_mass"),
        (lambda: TenDofVehicle(wheelset_mass=math.nan), "wheelset_mass"),
        (lambda: SprungMassVehicle(mass=0.0), "mass"),
        (lambda: SpanConfig(length=0.0), "length"),
        (lambda: SpanConfig(bending_stiffness=-1.0), "bending_stiffness"),
        (lambda: SpanConfig(mass_per_length=math.inf), "mass_per_length"),
        (lambda: SpanConfig(damping_ratio=-0.01), "damping_ratio"),
        (lambda: RailConfig(mass_per_length=-60.0), "mass_per_length"),
        (lambda: RailBedConfig(bridge_stiffness=0.0), "bridge_stiffness"),
        (lambda: ContactConfig(hertz_stiffness=math.nan), "hertz_stiffness"),
        (lambda: BridgeConfig(spans=()), "spans"),
    ],
)
def test_bad_model_parameter__value_error_names_it(build, name):
    with pytest.raises(ValueError, match=name):
        build()


@pytest.mark.parametrize("speed", [0.0, -300.0, math.nan, math.inf, 5000.0])
def test_bad_speed__value_error(speed):
    with pytest.raises(ValueError, match="speed"):
        tbi_env.simulate(speed_kmh=speed, model="small")


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, 1.0, 1e-12, "fast"])
def test_absurd_dt__value_error(dt):
    with pytest.raises(ValueError, match="dt"):
        tbi_env.simulate(speed_kmh=300.0, model="small", dt=dt)


@pytest.mark.parametrize("band", [(30.0, 0.1), (0.0, 30.0), (math.nan, 30.0), (-1.0, 5.0)])
def test_bad_band__value_error(band):
    with pytest.raises(ValueError, match="band"):
        tbi_env.simulate(speed_kmh=300.0, band=band, seed=1, model="small")


def test_irregularity_not_covering_the_wheel_path__value_error():
    short = Profile(x=np.arange(0.0, 10.0, 0.05), r=np.zeros(200))
    with pytest.raises(ValueError, match="irregularity"):
        tbi_env.simulate(speed_kmh=300.0, irregularity=short, model="small")


def test_irregularity_with_nan__refused():
    x = np.arange(-100.0, 200.0, 0.05)
    r = np.zeros_like(x)
    r[3000] = np.nan
    with pytest.raises((ValueError, DivergenceError)):
        tbi_env.simulate(speed_kmh=300.0, irregularity=Profile(x=x, r=r), model="small")


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_absurd_irregularity__divergence_reported_not_nan():
    # a 50 m bump: the (linear-contact) response exceeds any physical state; it must be reported
    x = np.arange(-100.0, 200.0, 0.05)
    r = 50.0 * np.exp(-(((x - 10.0) / 2.0) ** 2))
    with pytest.raises(DivergenceError) as info:
        tbi_env.simulate(
            speed_kmh=300.0, irregularity=Profile(x=x, r=r), model="small", contact_loss=False, dt=1e-3
        )
    assert info.value.time > 0.0


def test_band_without_randomness__value_error():
    with pytest.raises(ValueError, match="seed"):
        tbi_env.simulate(speed_kmh=300.0, band=(1.0, 30.0), model="small")


def test_vehicle_geometry_inconsistent__value_error():
    with pytest.raises(ValueError, match="wheelbase_half|bogie_half_spacing"):
        TenDofVehicle(bogie_half_spacing=1.0, wheelbase_half=1.25)
    with pytest.raises(ValueError, match="bogie_half_spacing"):
        TenDofVehicle(length=10.0)
    m = tbi_env.load_model("small")
    with pytest.raises(ValueError):
        dataclasses.replace(m, train=dataclasses.replace(m.train, n_vehicles=0))
