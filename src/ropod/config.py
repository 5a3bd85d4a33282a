"""Controller configuration files (TOML or YAML) with the parameter objects' own fields.

Layout (every section optional; missing ones keep the thesis presets):

    law = "impedance"            # impedance | admittance | force-feedback | rejection | off
    dt = 0.001                   # s
    force_gain = 1.0             # K of force feedback
    velocity_cutoff_hz = 20.0
    compliant_axes = ["x", "y", "phi"]
    friction_deadband = [0.01, 0.01, 0.05]
    max_speed = [5.0, 5.0, 15.0]
    max_dt = 0.005
    [observer]     bandwidth_hz = 1.0, order = 1
    [nominal.x]    mass = 33.0, damping = 1.3795, coulomb = 26.3055      (also y, phi)
    [desired.x]    mass = 18.0, damping = 1.5, coulomb = 5.0             (also y, phi)
    [real.x]       the real base, if known, for ``ropod check``          (also y, phi)
    [position_controller.x]  gain = 300.0, zero_hz = 0.01, pole_hz = 20.0 (also y, phi)

Unknown fields and bad values are errors naming the field.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import yaml

from .control.admittance import PositionController
from .control.controller import ControllerConfig
from .params import (
    AXES,
    TABLE_III,
    TABLE_IV,
    AxisParams,
    ObserverParams,
    ParameterError,
    RobotParams,
)

_SCALARS = {"law", "dt", "force_gain", "velocity_cutoff_hz", "compliant_axes", "friction_deadband",
            "max_speed", "max_dt"}
_SECTIONS = {"observer", "nominal", "desired", "real", "position_controller"}


def _fields(cls) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


def _check_keys(data: dict, allowed: set[str], where: str) -> None:
    if not isinstance(data, dict):
        raise ParameterError(f"{where or 'config'}: must be a table/mapping, got {data!r}")
    for key in data:
        if key not in allowed:
            raise ParameterError(f"unknown field '{where + '.' if where else ''}{key}' "
                                 f"(allowed: {', '.join(sorted(allowed))})")


def _build(cls, data: dict, where: str, defaults=None):
    _check_keys(data, _fields(cls), where)
    values = dataclasses.asdict(defaults) if defaults is not None else {}
    values.update(data)
    try:
        return cls(**values)
    except (ParameterError, TypeError) as err:
        raise ParameterError(f"{where}: {err}") from None


def _robot(data: dict, where: str, defaults: RobotParams | None) -> RobotParams:
    _check_keys(data, set(AXES), where)
    axes = {}
    for axis in AXES:
        base = defaults.axis(axis) if defaults is not None else None
        if axis not in data and base is None:
            raise ParameterError(f"{where}.{axis}: missing (give mass, damping, coulomb)")
        axes[axis] = _build(AxisParams, data.get(axis, {}), f"{where}.{axis}", base)
    return RobotParams(**axes)


def parse_config(data: dict) -> tuple[ControllerConfig, RobotParams | None]:
    """Build the controller configuration and the real base (if given) from a mapping."""
    _check_keys(data, _SCALARS | _SECTIONS, "")
    kwargs = {k: data[k] for k in _SCALARS if k in data}
    if "compliant_axes" in kwargs:
        kwargs["compliant_axes"] = tuple(kwargs["compliant_axes"])
    if "observer" in data:
        kwargs["observer"] = _build(ObserverParams, data["observer"], "observer")
    kwargs["nominal"] = _robot(data.get("nominal", {}), "nominal", TABLE_III)
    kwargs["desired"] = _robot(data.get("desired", {}), "desired", TABLE_IV)
    if "position_controller" in data:
        pcs = data["position_controller"]
        _check_keys(pcs, set(AXES), "position_controller")
        default = ControllerConfig(nominal=kwargs["nominal"], desired=kwargs["desired"],
                                   law="off").position_controller
        kwargs["position_controller"] = tuple(
            _build(PositionController, pcs.get(axis, {}), f"position_controller.{axis}", default[i])
            for i, axis in enumerate(AXES))
    real = _robot(data["real"], "real", None) if "real" in data else None
    try:
        config = ControllerConfig(**kwargs)
    except TypeError as err:
        raise ParameterError(f"config: {err}") from None
    return config, real


SUFFIXES = (".toml", ".yaml", ".yml")


def read_config_text(path: Path, field: str = "config") -> str:
    """The text of a config file; ParameterError naming ``field`` if it cannot be one."""
    path = Path(path)
    if path.is_dir():
        raise ParameterError(field=field, value=str(path), rule="must be a file, not a directory")
    if path.suffix not in SUFFIXES:
        raise ParameterError(field=field, value=str(path), rule="must be a .toml, .yaml or .yml file")
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ParameterError(field=field, value=str(path), rule="must be an existing file") from None
    except OSError as err:
        raise ParameterError(field=field, value=str(path), rule=f"must be readable ({err.strerror})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise ParameterError(field=field, value=str(path), rule="must be UTF-8 text") from None


def load_config(path: Path) -> tuple[ControllerConfig, RobotParams | None]:
    """Read a .toml, .yaml or .yml file (see the module docstring)."""
    path = Path(path)
    text = read_config_text(path)
    if path.suffix == ".toml":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise ParameterError(field="config", value=str(path), rule=f"must be valid TOML ({err})") from None
    else:
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as err:
            raise ParameterError(field="config", value=str(path),
                                 rule=f"must be valid YAML ({' '.join(str(err).split())})") from None
        data = {} if data is None else data
    return parse_config(data)
