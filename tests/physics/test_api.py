"""Public API: inputs are validated, models load, irregularity coverage, caching, decimation."""

import math

import numpy as np
import pytest

import tbi_env
from tbi_env.irregularity import generate
from tbi_env.physics import api, solver
from tbi_env.physics.config import ModelConfig


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"speed_kmh": 0.0}, "speed_kmh"),
        ({"speed_kmh": -100.0}, "speed_kmh"),
        ({"speed_kmh": math.nan}, "speed_kmh"),
        ({"speed_kmh": 300.0, "dt": -0.001}, "dt"),
        ({"speed_kmh": 300.0, "dt": math.nan}, "dt"),
        ({"speed_kmh": 300.0, "dt": 0.5}, "dt"),
        ({"speed_kmh": 300.0, "dt": "fast"}, "dt"),
        ({"speed_kmh": 300.0, "band": (30.0, 1.0), "seed": 1}, "band"),
        ({"speed_kmh": 300.0, "band": (0.0, 30.0), "seed": 1}, "band"),
        ({"speed_kmh": 300.0, "band": (1.0, 30.0)}, "seed"),
        ({"speed_kmh": 300.0, "model": "nonexistent"}, "model"),
        ({"speed_kmh": 300.0, "method": "magic"}, "method"),
        ({"speed_kmh": 300.0, "record_every": 0}, "record_every"),
    ],
)
def test_bad_input__raises_valueerror_naming_it(kwargs, name):
    kwargs = {"model": "small", **kwargs}
    with pytest.raises(ValueError, match=name):
        tbi_env.simulate(**kwargs)


def test_user_irregularity__must_cover_the_wheel_path():
    p = generate("german-low", length=50.0, dx=0.05, band=(1.0, 30.0), rng=np.random.default_rng(1), x0=0.0)
    with pytest.raises(ValueError, match="wheel path needs"):
        tbi_env.simulate(speed_kmh=300.0, irregularity=p, model="small")


def test_user_irregularity__covering_the_published_range_runs():
    for model in ("small", "paper"):
        for v, dt in ((200.0, 1e-3), (400.0, 5e-4), (1000.0, 0.01)):
            lo, hi = api.irregularity_range(model, v, dt)
            glo, ghi = tbi_env.model_info(model)["irregularity_x_range_m"]
            assert glo <= lo and hi <= ghi, (model, v, dt)
    lo, hi = api.irregularity_range("small", 300.0, 0.002)
    p = generate(
        "german-low",
        length=hi - lo + 2.0,
        dx=0.05,
        band=(2.0, 30.0),
        rng=np.random.default_rng(4),
        x0=lo - 1.0,
    )
    res = tbi_env.simulate(speed_kmh=300.0, irregularity=p, model="small", dt=0.002)
    assert (
        res.summary()["carbody_acceleration_max"]
        > tbi_env.simulate(speed_kmh=300.0, model="small", dt=0.002).summary()["carbody_acceleration_max"]
    )


def test_summary__keys_types_and_meanings():
    res = tbi_env.simulate(speed_kmh=300.0, band=(2.0, 30.0), seed=1, model="small", dt=0.002)
    s = res.summary()
    for k in (
        "bridge_displacement_max",
        "bridge_acceleration_max",
        "rail_acceleration_max",
        "carbody_acceleration_max",
        "contact_force_max",
        "contact_force_min",
        "unloading_ratio_max",
    ):
        assert isinstance(s[k], float) and math.isfinite(s[k])
    assert isinstance(s["contact_lost"], bool)
    assert s["bridge_displacement_max"] == np.max(np.abs(res.bridge_displacement))
    Fon = res.contact_force[res.on_bridge]
    assert s["contact_force_max"] == Fon.max() and s["contact_force_min"] == Fon.min()
    assert s["unloading_ratio_max"] == pytest.approx((134_764.875 - Fon.min()) / 134_764.875)
    assert s["carbody_acceleration_max"] == np.max(np.abs(res.carbody_acceleration[:, 1]))  # central of 2
    # summarize() on the (superposable) arrays gives the same numbers
    from tbi_env.physics.results import summarize

    s2 = summarize(
        bridge_displacement=res.bridge_displacement,
        bridge_acceleration=res.bridge_acceleration,
        rail_acceleration=res.rail_acceleration,
        carbody_acceleration=res.carbody_acceleration,
        contact_force=res.contact_force,
        on_bridge=res.on_bridge,
        static_wheel_loads=res.static_wheel_loads,
    )
    for k in s2:
        assert s2[k] == s[k]


def test_result__shapes():
    res = tbi_env.simulate(speed_kmh=300.0, model="small", dt=0.002)
    n = len(res.time)
    assert res.bridge_displacement.shape == (n, 2) and res.rail_acceleration.shape == (n, 2)
    assert res.carbody_acceleration.shape == (n, 2) and res.contact_force.shape == (n, 8)
    assert res.on_bridge.dtype == bool and res.wheel_x.shape == (n, 8)
    assert np.allclose(np.diff(res.time), 0.002)


def test_record_every__decimates_the_same_run():
    full = tbi_env.simulate(speed_kmh=300.0, model="small", dt=0.002)
    dec = tbi_env.simulate(speed_kmh=300.0, model="small", dt=0.002, record_every=5)
    assert np.array_equal(dec.contact_force, full.contact_force[::5])


def test_model_info__frequencies_loads_dofs():
    info = tbi_env.model_info()
    assert info["bridge_frequencies_hz"][:3] == pytest.approx([4.61, 18.44, 41.49], rel=2e-3)
    assert info["static_wheelset_load_n"] == pytest.approx(134_764.875)
    assert info["n_dof"] > 3000 and info["n_spans"] == 6 and info["n_wheelsets"] == 20


def test_load_model__names_paths_and_configs(tmp_path):
    assert tbi_env.load_model() == ModelConfig()
    assert tbi_env.load_model("small").name == "small"
    p = tmp_path / "m.toml"
    p.write_text("[train]\nn_vehicles = 2\n")
    assert tbi_env.load_model(str(p)).train.n_vehicles == 2
    m = ModelConfig()
    assert tbi_env.load_model(m) is m


def test_cache__reuses_the_assembled_model():
    m = tbi_env.load_model("small")
    assert solver.assembled(m, 0.002) is solver.assembled(m, 0.002)
