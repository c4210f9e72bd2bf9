"""ModelConfig: defaults, presets, TOML round trip and merge, validation messages."""

import dataclasses
import math

import pytest

from tbi_env.physics.config import (
    BridgeConfig,
    LineConfig,
    ModelConfig,
    MovingForceVehicle,
    RailConfig,
    SolverConfig,
    SpanConfig,
    SprungMassVehicle,
    TenDofVehicle,
    TrainConfig,
    vehicle_preset,
)


def test_paper_preset__equals_dataclass_defaults():
    assert ModelConfig.preset("paper") == ModelConfig()


def test_default_model__has_the_issue_values():
    m = ModelConfig()
    assert m.train.n_vehicles == 5 and m.train.vehicle.name == "sks"
    assert m.bridge.n_spans == 6 and m.bridge.length == 240.0
    assert m.bridge.spans[0].frequency_hz(1) == pytest.approx(4.61, abs=0.01)
    assert m.contact.hertz_stiffness == 2.8e9
    assert m.rail.bending_stiffness == pytest.approx(2 * 6.63e6)


def test_toml__round_trips(tmp_path):
    for name in ("paper", "small"):
        m = ModelConfig.preset(name)
        p = tmp_path / f"{name}.toml"
        p.write_text(m.to_toml())
        assert ModelConfig.from_toml(p) == m


def test_partial_toml__merges_onto_defaults(tmp_path):
    p = tmp_path / "over.toml"
    p.write_text(
        '[meta]\nsource = "test"\n\n[train]\nn_vehicles = 3\n\n[rail_bed]\nbridge_stiffness = 2.0e8\n'
    )
    m = ModelConfig.from_toml(p)
    assert m.train.n_vehicles == 3 and m.rail_bed.bridge_stiffness == 2.0e8
    assert m.bridge == ModelConfig().bridge and m.train.vehicle == TenDofVehicle()


def test_partial_toml__base_and_vehicle_kind(tmp_path):
    p = tmp_path / "v.toml"
    p.write_text(
        'base = "small"\n\n[train]\nn_vehicles = 1\n\n[train.vehicle]\nkind = "sprung_mass"\nmass = 1000.0\n'
    )
    m = ModelConfig.from_toml(p)
    assert isinstance(m.train.vehicle, SprungMassVehicle) and m.train.vehicle.mass == 1000.0
    assert m.bridge == ModelConfig.preset("small").bridge


def test_vehicle_presets__load():
    assert vehicle_preset("sks") == TenDofVehicle()
    assert vehicle_preset("ice3").body_mass == 47_800.0
    assert isinstance(vehicle_preset("sprung-mass"), SprungMassVehicle)
    assert isinstance(vehicle_preset("moving-force"), MovingForceVehicle)


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: TenDofVehicle(body_mass=-1.0), "body_mass"),
        (lambda: TenDofVehicle(wheelset_mass=math.nan), "wheelset_mass"),
        (lambda: SpanConfig(length=0.0), "length"),
        (lambda: SpanConfig(bending_stiffness=-5.0), "bending_stiffness"),
        (lambda: SpanConfig(damping_ratio=1.5), "damping_ratio"),
        (lambda: RailConfig(mass_per_length=0.0), "mass_per_length"),
        (lambda: SprungMassVehicle(stiffness=-1.0), "stiffness"),
        (lambda: TrainConfig(n_vehicles=0), "n_vehicles"),
        (lambda: BridgeConfig(spans=()), "spans"),
        (lambda: LineConfig(embankment_before=-3.0), "embankment_before"),
        (lambda: SolverConfig(dt_max=1.0), "dt_max"),
        (lambda: SolverConfig(element_length=math.inf), "element_length"),
    ],
)
def test_bad_values__raise_valueerror_naming_the_field(build, field):
    with pytest.raises(ValueError, match=field):
        build()


def test_unknown_toml_key__raises(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[rail]\nstiffness = 1.0\n")
    with pytest.raises(ValueError, match="stiffness"):
        ModelConfig.from_toml(p)


def test_replace__custom_single_span_model():
    m = dataclasses.replace(ModelConfig(), bridge=BridgeConfig(spans=(SpanConfig(length=25.0),)))
    assert m.bridge.n_spans == 1 and m.bridge.length == 25.0


def test_wheel_offsets__sks_geometry():
    offs = ModelConfig().wheel_offsets
    assert len(offs) == 20
    assert offs[:4] == pytest.approx((0.0, -2.5, -17.5, -20.0))
    assert offs[4] == pytest.approx(-25.0)
    assert ModelConfig().train_wheel_span == pytest.approx(120.0)
