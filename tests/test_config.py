"""ropod.config: one schema for every field a user sets, from TOML and YAML, errors with the path."""

import dataclasses
import math

import pytest

from ropod.config import ConfigFile, load_setup, parse_setup
from ropod.control import ControllerConfig
from ropod.params import TABLE_III, ParameterError

TOML = """
law = "impedance"
force_gain = 2.0
speed_fade = "off"
yaw_accel_limit = "off"
accel_limit = 0.8
max_speed = 4.0
friction_deadband = [0.02, 0.02, 0.1]
[nominal.y]
mass = 30.0
[wheel_limits]
max_force = 90.0
max_power = inf
[wheel_nominal]
coulomb = [8.0, 9.0, 10.0]
release = false
[encoders]
noise_std = 1e-5
seed = 3
[runtime]
deadline = 0.5
drive_timeout = 0.05
"""

YAML = """
law: impedance
force_gain: 2
speed_fade: null
yaw_accel_limit: off
accel_limit: 0.8
max_speed: 4
friction_deadband: [0.02, 0.02, 0.1]
nominal: {y: {mass: 30}}
wheel_limits: {max_force: 90, max_power: .inf}
wheel_nominal: {coulomb: [8, 9, 10], release: false}
encoders: {noise_std: 1.0e-5, seed: 3}
runtime: {deadline: 0.5, drive_timeout: 0.05}
"""


def test_toml_and_yaml_set_every_section_alike(tmp_path):
    (tmp_path / "c.toml").write_text(TOML)
    (tmp_path / "c.yaml").write_text(YAML)
    toml, yaml = load_setup(tmp_path / "c.toml"), load_setup(tmp_path / "c.yaml")
    assert toml == yaml
    c = toml.controller
    assert c.law == "impedance" and c.force_gain == 2.0
    assert c.speed_fade is None and c.yaw_accel_limit is None and c.accel_limit == 0.8
    assert c.yaw_rate_fade == ControllerConfig().yaw_rate_fade  # left out: the default
    assert tuple(c.max_speed) == (4.0, 4.0, 4.0) and tuple(c.friction_deadband) == (0.02, 0.02, 0.1)
    assert c.nominal.y.mass == 30.0 and c.nominal.y.coulomb == TABLE_III.y.coulomb
    assert c.wheel_limits.max_force == 90.0 and math.isinf(c.wheel_limits.max_power)
    assert c.wheel_nominal.coulomb == (8.0, 9.0, 10.0) and c.wheel_nominal.release is False
    assert tuple(toml.encoders.noise_std) == (1e-5,) * 3 and toml.encoders.seed == 3
    assert toml.runner.deadline == 0.5 and toml.runner.drive_timeout == 0.05


def test_empty_file_is_the_thesis_presets(tmp_path):
    (tmp_path / "empty.yaml").write_text("# nothing\n")
    setup = load_setup(tmp_path / "empty.yaml")
    assert setup.controller == ControllerConfig() and setup.real is None


def test_the_schema_covers_every_controller_field():
    # one config everywhere: each field of ControllerConfig has its entry in the file schema
    assert {f.name for f in dataclasses.fields(ControllerConfig)} <= set(ConfigFile.model_fields)


@pytest.mark.parametrize("data,field,value", [
    ({"nominal": {"x": {"mass": True}}}, "nominal.x.mass", True),          # a bool is not a number
    ({"dt": "0.001"}, "dt", "0.001"),                                      # nor a string
    ({"desired": {"phi": {"mass": 1e-320}}}, "desired.phi.mass", 1e-320),  # denormal: below the bound
    ({"max_speed": [1.0, 2.0, -1.0]}, "max_speed[2]", -1.0),
    ({"observer": {"order": 1.0}}, "observer.order", 1.0),                 # an order is an integer
    ({"observer": {"order": 5}}, "observer.order", 5),
    ({"accel_limit": 0.0}, "accel_limit", 0.0),
    ({"speed_fade": [1.3, 1.0]}, "speed_fade", None),                      # lower < upper (the controller's rule)
    ({"wheel_limits": {"max_force": math.inf}}, "wheel_limits.max_force", math.inf),
    ({"wheel_nominal": {"coulomb": [1.0, 2.0]}}, "wheel_nominal.coulomb", None),      # 3 wheels: 3 values
    ({"castor": {}, "wheel_nominal": {"coulomb": [1.0, 2.0]}}, "wheel_nominal.coulomb", None),  # 8 wheels
    ({"castor": {"positions_x": [0.1]}}, "castor.positions_y", None),
    ({"castor": {"offset": 0.0}, "wheel_nominal": {"coulomb": 1.0}}, "castor.offset", 0.0),
    ({"castor": {}}, "wheel_nominal", None),                               # a castor base's friction is per wheel
    ({"castor": {}, "geometry": {}}, "castor", None),
    ({"encoders": {"seed": -1}}, "encoders.seed", -1),
    ({"runtime": {"deadline": 1.5}}, "runtime.deadline", 1.5),
    ({"compliant_axes": ["x", "z"]}, "compliant_axes[1]", "z"),
    ({"real": {"x": {"mass": 36.5}}}, "real.x.damping", None),
    ({"geometry": {"wheel_radius": -0.1}}, "geometry.wheel_radius", -0.1),
    ({"nominal": {"x": {"mas": 3.0}}}, "nominal.x.mas", 3.0),
    ({"axle_probe": {"ratio": 1.5}}, "axle_probe.ratio", 1.5),
    ({"axle_probe": {"frequencies_hz": [3.0, 3.0, 4.0]}}, "axle_probe.frequencies_hz", None),
    ({"axle": {}, "axle_probe": {}}, "axle_probe", None),                  # a declared axle: nothing to find
])
def test_error_names_the_field_path_value_and_rule(data, field, value):
    with pytest.raises(ParameterError) as err:
        parse_setup(data)
    assert err.value.field == field and err.value.rule
    if value is not None:
        assert err.value.value == value
    assert str(err.value).startswith(f"{field} = ")
