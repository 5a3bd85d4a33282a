"""The configuration schema as ROS 2 parameters: declared, described, bounded and validated once.

Every field of a ropod configuration file (:class:`ropod.config.ConfigFile`)
is one ROS parameter, named by its path in the file (``nominal.x.mass``,
``observer.bandwidth_hz``, ``runtime.drive_timeout``), plus the node's own
section ``ros.*`` (:class:`NodeSettings`: publishing rates, the ``cmd_vel``
timeout, frames). :func:`declarations` reads the JSON Schema of that one
schema, so each parameter's description, unit and range are the file's:
a ``FloatingPointRange`` / ``IntegerRange`` from its bounds (ROS ranges are
closed; an open bound, ``> 0``, is the closed one and the validation below
rejects the bound itself, with the reason).

Values: a field the file may switch ``off`` (``speed_fade``, ``accel_limit``,
...) takes the string ``"off"``; a field without a default (the real base,
``wheel_nominal.coulomb``, ...) starts not set. So does every field of a
section that switches a feature on by being there (``castor``, ``slope``,
``axle_probe``, ...: :data:`FEATURE_SECTIONS`): one of its fields given, even at
its default, gives the section, the others at their defaults; none given, no
section (a file's section with every field at its default is still given: its
fields are set). The parameters that differ
from their declared default, nested back into a mapping (:func:`nested`),
go through :func:`ropod.config.parse_setup`, the validation of every TOML or
YAML config, so a ROS parameter and a file field obey the same rule and name
the same field when they break it.

:func:`read_parameter_file` reads a ROS 2 parameter file
(``/**: ros__parameters: ...``, or the node's name in place of ``/**``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import yaml
from pydantic import Field, Strict, ValidationError
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

from ..config import ConfigFile, Setup, parameter_error, ConfigSection, parse_setup, read_config_text
from ..control import ControllerConfig
from ..params import AXES, TABLE_III, TABLE_IV, ParameterError

INT64_MAX = 2 ** 63 - 1
# fields whose schema default is not what leaving them out means: the yaw position loop's
# default is the x loop's scaled by the nominal inertia / mass (ControllerConfig)
NOT_SET = ("position_controller.phi.",)
# sections of a file that describe the simulator's world, not the robot the node runs: no parameters
SIMULATOR_ONLY = ("cart",)
# what a feature section's field takes, said in its description (it is declared not set)
TYPE_WORDS = {ParameterType.PARAMETER_DOUBLE: "a number", ParameterType.PARAMETER_INTEGER: "an integer",
              ParameterType.PARAMETER_BOOL: "true or false", ParameterType.PARAMETER_STRING: "a string",
              ParameterType.PARAMETER_DOUBLE_ARRAY: "numbers", ParameterType.PARAMETER_STRING_ARRAY: "strings"}
# optional sections whose absence means their defaults (the omni base of Table I for the geometry);
# every other optional section of the
# file switches something on by being there (FEATURE_SECTIONS): its fields start not set
DEFAULTS_WHEN_ABSENT = ("observer", "position_controller", "geometry")


class NodeSettings(ConfigSection):
    """The node's own settings (not the controller's): rates, input timeout, frames (REP-105)."""

    publish_rate_hz: Annotated[float, Strict(), Field(gt=0.0, le=1000.0)] = Field(
        100.0, description="rate of wrench_estimate, wrench_command, odom and joint_states, Hz (rounded to "
                           "a whole number of control periods)")
    diagnostics_rate_hz: Annotated[float, Strict(), Field(gt=0.0, le=100.0)] = Field(
        1.0, description="rate of /diagnostics, Hz")
    cmd_vel_timeout: Annotated[float, Strict(), Field(gt=0.0, le=10.0)] = Field(
        0.5, description="s without a cmd_vel message after which the reference is zero")
    base_frame: Annotated[str, Strict(), Field(min_length=1)] = Field("base_link", description="body frame (REP-105)")
    odom_frame: Annotated[str, Strict(), Field(min_length=1)] = Field("odom", description="odometry frame (REP-105)")
    queue_rows: Annotated[int, Strict(), Field(ge=2, le=65536)] = Field(
        256, description="rows of the queue between the control loop and the executor (the oldest are "
                         "dropped, and counted, when the executor falls behind)")


class NodeConfig(ConfigFile):
    """A configuration file plus the node's section: the schema the parameters are declared from."""

    ros: NodeSettings = NodeSettings()


# what a field left out of a file means, for the fields whose schema default is "not given"
def _presets() -> dict[str, object]:
    c = ControllerConfig()
    values: dict[str, object] = {
        "law": c.law, "dt": c.dt, "force_gain": c.force_gain, "velocity_cutoff_hz": c.velocity_cutoff_hz,
        "compliant_axes": list(c.compliant_axes), "friction_deadband": list(c.friction_deadband),
        "max_speed": list(c.max_speed), "rim_speed_margin": c.rim_speed_margin,
        "bumpless_time": c.bumpless_time}
    for section, preset in (("nominal", TABLE_III), ("desired", TABLE_IV)):
        for a in AXES:
            p = preset.axis(a)
            for name in ("mass", "damping", "coulomb"):
                values[f"{section}.{a}.{name}"] = float(getattr(p, name))
    return values


@dataclass(frozen=True)
class Declaration:
    """One ROS parameter: its name, default (None: not set) and descriptor; off: may be ``"off"``
    (which YAML reads as false)."""

    name: str
    default: object
    descriptor: ParameterDescriptor
    off: bool
    given: object = None  # a feature section's field: its value when the section is given without it


def _bounds(s: dict) -> tuple[float, float, str]:
    lo = s.get("minimum", s.get("exclusiveMinimum", -math.inf))
    hi = s.get("maximum", s.get("exclusiveMaximum", math.inf))
    rule = []
    if "minimum" in s:
        rule.append(f">= {s['minimum']:g}")
    if "exclusiveMinimum" in s:
        rule.append(f"> {s['exclusiveMinimum']:g}")
    if "maximum" in s:
        rule.append(f"<= {s['maximum']:g}")
    if "exclusiveMaximum" in s:
        rule.append(f"< {s['exclusiveMaximum']:g}")
    return lo, hi, " and ".join(rule)


def _leaf(name: str, prop: dict, default, presets: dict) -> Declaration:
    variants = prop.get("anyOf", [prop])
    value = [v for v in variants if v.get("type") != "null"][0]
    nullable = len(variants) > 1
    off = nullable and default is not None  # None switches a feature off (Fade, Limit)
    if default is None and name in presets:
        default = presets[name]
    if name.startswith(NOT_SET):
        default = None
    kind = value.get("type")
    text = prop.get("description", "")
    d = ParameterDescriptor(name=name, description=text)
    if kind == "number":
        d.type = ParameterType.PARAMETER_DOUBLE
        lo, hi, rule = _bounds(value)
        d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        d.additional_constraints = rule
        default = None if default is None else float(default)
    elif kind == "integer":
        d.type = ParameterType.PARAMETER_INTEGER
        lo, hi, rule = _bounds(value)
        d.integer_range = [IntegerRange(from_value=int(max(lo, -INT64_MAX)), to_value=int(min(hi, INT64_MAX)),
                                        step=1)]
        d.additional_constraints = rule
    elif kind == "boolean":
        d.type = ParameterType.PARAMETER_BOOL
    elif kind == "string":
        d.type = ParameterType.PARAMETER_STRING
        if "enum" in value:
            d.additional_constraints = "one of " + ", ".join(value["enum"])
            # ROS reads a command line's or a parameter file's off as YAML's false: taken as "off"
            off = "off" in value["enum"]
    elif kind == "array":
        items = value.get("prefixItems") or [value.get("items", {})]
        if items[0].get("type") == "string":
            d.type = ParameterType.PARAMETER_STRING_ARRAY
            if "enum" in items[0]:
                d.additional_constraints = "each one of " + ", ".join(items[0]["enum"])
        else:
            d.type = ParameterType.PARAMETER_DOUBLE_ARRAY
            default = None if default is None else [float(v) for v in default]
            rules = [_bounds(i)[2] for i in items if _bounds(i)[2]]
            size = f"{value['minItems']} numbers" if value.get("minItems") == value.get("maxItems") and \
                "minItems" in value else "numbers"
            d.additional_constraints = size + (f", each {rules[0]}" if rules and len(set(rules)) == 1
                                               else (", " + "; ".join(rules) if rules else ""))
    else:
        raise TypeError(f"{name}: no ROS parameter type for the schema {value!r}")  # a new kind of field
    if off:  # the same parameter takes "off" (or YAML's false): its type may change (dynamic typing)
        d.dynamic_typing = True
        if kind != "string":
            d.additional_constraints = (d.additional_constraints + "; " if d.additional_constraints else "") + \
                '"off": switched off'
    if default is None:  # not set until given: any type, judged by the validation
        d.dynamic_typing = True
    return Declaration(name, default, d, off)


def declarations() -> list[Declaration]:
    """Every parameter of :class:`NodeConfig`, in the schema's order."""
    schema = NodeConfig.model_json_schema()
    defs = schema.get("$defs", {})
    presets = _presets()
    out: list[Declaration] = []

    def section(ref_or_obj: dict) -> dict | None:
        for v in ref_or_obj.get("anyOf", [ref_or_obj]):
            if "$ref" in v:
                return defs[v["$ref"].split("/")[-1]]
        return None

    def walk(obj: dict, prefix: str, defaults: dict | None, feature: bool) -> None:
        for key, prop in obj["properties"].items():
            name = prefix + key
            if name in SIMULATOR_ONLY:
                continue
            default = (defaults or {}).get(key, prop.get("default"))
            sub = section(prop)
            if sub is not None:
                walk(sub, name + ".", default if isinstance(default, dict) else None,
                     feature or name in FEATURE_SECTIONS)
            elif feature:  # not set until given: a value, even the default, gives its section
                d = _leaf(name, prop, default, presets)
                d.descriptor.dynamic_typing = True  # (rclpy then describes it by its value: not set)
                kind = TYPE_WORDS.get(d.descriptor.type, "a value")
                d.descriptor.description += f" ({kind}" + (f"; default {d.default!r} once the section is given)"
                                                           if d.default is not None else ")")
                out.append(dataclasses.replace(d, default=None, given=d.default))
            else:
                out.append(_leaf(name, prop, default, presets))

    walk(schema, "", None, False)
    return out


def _feature_sections() -> tuple[str, ...]:
    """The top-level optional sections that switch something on by being there."""
    schema = NodeConfig.model_json_schema()
    return tuple(k for k, p in schema["properties"].items()
                 if any("$ref" in v for v in p.get("anyOf", ())) and any(v.get("type") == "null"
                                                                          for v in p.get("anyOf", ()))
                 and k not in DEFAULTS_WHEN_ABSENT and k not in SIMULATOR_ONLY)


FEATURE_SECTIONS = _feature_sections()


def nested(values: dict[str, object], declared: dict[str, Declaration]) -> dict:
    """The file mapping of the parameters that differ from their default (``a.b.c`` -> nested)."""
    data: dict = {}
    for name, value in values.items():
        if hasattr(value, "tolist"):  # array.array or numpy from rclpy
            value = value.tolist()
        elif value is not None and not isinstance(value, (str, bool, int, float)):
            value = list(value)
        if value is None or value == declared[name].default:
            continue
        if value is False and declared[name].off:
            value = "off"  # YAML's reading of off (ropod.config takes false for "off" where it means none)
        node = data
        *parents, leaf = name.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return data


def validate(values: dict[str, object], declared: dict[str, Declaration]) -> tuple[Setup, NodeSettings]:
    """The controller setup and node settings of these parameter values; ParameterError naming the field."""
    data = nested(values, declared)
    ros = data.pop("ros", {})
    setup = parse_setup(data)
    try:
        settings = NodeSettings.model_validate(ros)
    except ValidationError as err:
        e = parameter_error(err)
        raise ParameterError(field=f"ros.{e.field}", value=e.value, rule=e.rule) from None
    return setup, settings


def flatten(data: dict, prefix: str = "") -> dict[str, object]:
    """A file's mapping as parameter values (``{"nominal": {"x": {"mass": 40}}}`` -> ``nominal.x.mass``)."""
    out: dict[str, object] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def file_values(data: dict) -> dict[str, object]:
    """A ropod config file's mapping as parameter values (:func:`flatten`); a feature section given
    with no fields (``[slope]`` alone: every field at its default) as its fields at their
    defaults, so that the section is given. The simulator's world (``cart``) is no parameter:
    the node takes it from the file itself."""
    out = flatten({k: v for k, v in data.items() if k not in SIMULATOR_ONLY})
    for key in FEATURE_SECTIONS:
        if isinstance(data.get(key), dict) and not any(name.startswith(key + ".") for name in out):
            out.update({d.name: d.given for d in declarations()
                        if d.name.startswith(key + ".") and d.given is not None})
    return out


def read_parameter_file(path: Path, node_name: str) -> dict[str, object]:
    """The parameters a ROS 2 parameter file gives this node: ``/**`` (every node) and then the
    node's own name (``ropod`` or ``/ropod``), flattened; ParameterError naming the file if it is not one."""
    path = Path(path)
    text = read_config_text(path, field="--config")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ParameterError(field="--config", value=str(path),
                             rule=f"must be valid YAML ({' '.join(str(err).split())})") from None
    if not is_parameter_file(data):
        raise ParameterError(field="--config", value=str(path),
                             rule="must be a ROS 2 parameter file (/**: ros__parameters: ...)")
    out: dict[str, object] = {}
    for key in ("/**", node_name, "/" + node_name.lstrip("/")):
        block = data.get(key)
        if isinstance(block, dict) and isinstance(block.get("ros__parameters"), dict):
            if any(key in block["ros__parameters"] for key in SIMULATOR_ONLY):
                raise ParameterError(field="cart", value=str(path), rule="a simulated cart is a ropod config file's "
                                     "[cart] (--config FILE.toml), not a ROS parameter")
            out.update(file_values(block["ros__parameters"]))
    return out


def is_parameter_file(data) -> bool:
    """Whether a parsed YAML document is a ROS 2 parameter file (a node key holding ``ros__parameters``)."""
    return isinstance(data, dict) and bool(data) and all(
        isinstance(v, dict) and "ros__parameters" in v for v in data.values())


__all__ = ["DEFAULTS_WHEN_ABSENT", "Declaration", "FEATURE_SECTIONS", "NodeConfig", "NodeSettings", "declarations",
           "file_values", "flatten", "is_parameter_file", "nested", "read_parameter_file", "validate"]
