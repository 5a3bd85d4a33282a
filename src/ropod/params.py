"""Validated, immutable parameters and the thesis presets.

Units are SI: translational axes x, y in kg, N s/m, N; the rotational axis phi
(yaw about z, REP-103) in kg m^2, N m s/rad, N m. Every constructor checks its
values where they enter and raises :class:`ParameterError` naming the
parameter, the value and the rule it broke.
"""

from __future__ import annotations

import math
import numbers
import re
from dataclasses import dataclass, fields

import numpy as np

AXES = ("x", "y", "phi")


STANDARD_GRAVITY = 9.80665  # m/s^2 (CGPM 1901): gravity on a floor, for every plant and estimator

# "name = value: rule", the form every message of a ParameterError takes
_MESSAGE = re.compile(r"^(?P<field>[^\s=:]+) = (?P<value>.+?): (?P<rule>.+)$", re.S)


class ParameterError(ValueError):
    """A parameter broke a rule: the message names parameter, value and rule.

    Raise it as ``ParameterError(field=..., value=..., rule=...)`` (the message
    becomes ``"field = value!r: rule"``) or with a message of that form;
    :meth:`as_dict` gives the three parts for machine-readable output.
    """

    def __init__(self, message: str | None = None, *, field: str | None = None, value=None,
                 rule: str | None = None):
        if message is None:
            message = f"{field} = {value!r}: {rule}"
        elif field is None:
            match = _MESSAGE.match(message)
            if match:
                field, value, rule = match["field"], match["value"], match["rule"]
        super().__init__(message)
        self.field, self.value, self.rule = field, value, rule if rule is not None else message

    def as_dict(self) -> dict:
        """``{"field", "value", "rule"}``; the value as given if JSON can hold it, else its repr."""
        value = self.value
        if not (value is None or isinstance(value, (bool, int, float, str))):
            value = repr(value)
        return {"field": self.field, "value": value, "rule": self.rule}


def _not_real(value) -> bool:
    """bool, str/bytes and complex are not real numbers, whatever float() makes of them."""
    if isinstance(value, (bool, np.bool_, str, bytes, complex, np.complexfloating)):
        return True
    return isinstance(value, np.ndarray) and value.dtype.kind in "bcSUO"


def check_finite(name: str, value: float) -> float:
    try:
        if _not_real(value):
            raise TypeError
        value = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r}: must be a real number") from None
    if not math.isfinite(value):
        raise ParameterError(f"{name} = {value!r}: must be finite")
    return value


def check_positive(name: str, value: float) -> float:
    value = check_finite(name, value)
    if value <= 0.0:
        raise ParameterError(f"{name} = {value!r}: must be > 0")
    return value


def check_nonnegative(name: str, value: float) -> float:
    value = check_finite(name, value)
    if value < 0.0:
        raise ParameterError(f"{name} = {value!r}: must be >= 0")
    return value


@dataclass(frozen=True)
class AxisParams:
    """One axis of eq. (1): ``mass * a + damping * v + coulomb * sign(v) = F``.

    mass: kg (x, y) or kg m^2 (phi), > 0.
    damping: viscous damping, N s/m or N m s/rad, >= 0.
    coulomb: Coulomb friction level, N or N m, >= 0.
    """

    mass: float
    damping: float
    coulomb: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", check_positive("mass", self.mass))
        object.__setattr__(self, "damping", check_nonnegative("damping", self.damping))
        object.__setattr__(self, "coulomb", check_nonnegative("coulomb", self.coulomb))

    def scaled(self, factor: float) -> "AxisParams":
        """All three parameters multiplied by ``factor`` (e.g. 0.75 nominal)."""
        return AxisParams(self.mass * factor, self.damping * factor, self.coulomb * factor)


@dataclass(frozen=True)
class RobotParams:
    """The three decoupled axes x, y, phi of the base (Section III)."""

    x: AxisParams
    y: AxisParams
    phi: AxisParams

    def __post_init__(self) -> None:
        for name in AXES:
            if not isinstance(getattr(self, name), AxisParams):
                raise ParameterError(f"{name} = {getattr(self, name)!r}: must be an AxisParams")

    def axis(self, name: str) -> AxisParams:
        if name not in AXES:
            raise ParameterError(f"axis = {name!r}: must be one of {AXES}")
        return getattr(self, name)

    def __iter__(self):
        return iter((self.x, self.y, self.phi))

    def replace_axis(self, name: str, value: AxisParams) -> "RobotParams":
        values = {n: getattr(self, n) for n in AXES}
        values[name] = value
        return RobotParams(**values)


@dataclass(frozen=True)
class IdentifiedRobot:
    """Identified parameters with their 95 % confidence intervals (Table I).

    ``value`` holds the estimates, ``lower`` and ``upper`` the interval ends;
    a parameter that was measured without an interval (the weighed mass) has
    ``lower == value == upper``.
    """

    value: RobotParams
    lower: RobotParams
    upper: RobotParams

    def __post_init__(self) -> None:
        for axis in AXES:
            for f in fields(AxisParams):
                lo = getattr(self.lower.axis(axis), f.name)
                mid = getattr(self.value.axis(axis), f.name)
                hi = getattr(self.upper.axis(axis), f.name)
                if not lo <= mid <= hi:
                    raise ParameterError(
                        f"{axis}.{f.name} = {mid!r} with bounds [{lo!r}, {hi!r}]: "
                        "must satisfy lower <= value <= upper"
                    )


def _interval(value: float, half_width: float) -> tuple[float, float, float]:
    return value - half_width, value, value + half_width


def _identified(rows: dict[str, tuple[tuple[float, float], ...]]) -> IdentifiedRobot:
    parts: dict[str, dict[str, AxisParams]] = {"lower": {}, "value": {}, "upper": {}}
    for axis, row in rows.items():
        triples = [_interval(v, hw) for v, hw in row]
        for i, key in enumerate(("lower", "value", "upper")):
            parts[key][axis] = AxisParams(*(t[i] for t in triples))
    return IdentifiedRobot(**{k: RobotParams(**v) for k, v in parts.items()})


# Table I: identified parameters of the TURTLE, (value, 95 % half width).
# The masses of x and y were weighed (no interval is printed).
TABLE_I = _identified(
    {
        "x": ((36.5, 0.0), (1.852, 0.473), (26.870, 0.5640)),
        "y": ((36.5, 0.0), (1.126, 0.378), (26.167, 0.430)),
        "phi": ((0.73, 0.06), (0.119, 0.024), (4.686, 0.073)),
    }
)

# Table III: nominal parameters used by observer and controller (chosen at the
# lower ends of Table I's intervals, Section VIII; the mass 33 kg is below the
# weighed 36.5 kg).
TABLE_III = RobotParams(
    x=AxisParams(33.0, 1.3795, 26.3055),
    y=AxisParams(33.0, 0.7479, 25.7372),
    phi=AxisParams(0.669, 0.0955, 4.6126),
)

# Table IV: desired (felt) compliant parameters.
TABLE_IV = RobotParams(
    x=AxisParams(18.0, 1.5, 5.0),
    y=AxisParams(18.0, 1.5, 5.0),
    phi=AxisParams(0.3, 0.05, 0.9),
)

# Section VIII: "The filter Q is chosen as a 1 Hz low-pass filter"; the TURTLE
# runs its control loop at 1 kHz.
OBSERVER_BANDWIDTH_HZ = 1.0
SAMPLE_TIME = 1e-3


@dataclass(frozen=True)
class ObserverParams:
    """Disturbance-observer filter Q(s) = (g / (s + g))^order, g = 2 pi bandwidth_hz."""

    bandwidth_hz: float = OBSERVER_BANDWIDTH_HZ
    order: int = 1

    MAX_ORDER = 4

    def __post_init__(self) -> None:
        object.__setattr__(self, "bandwidth_hz", check_positive("bandwidth_hz", self.bandwidth_hz))
        if not (isinstance(self.order, numbers.Real) and 1 <= self.order <= self.MAX_ORDER
                and float(self.order).is_integer()):
            raise ParameterError(f"order = {self.order!r}: must be an integer in 1..{self.MAX_ORDER}")
        object.__setattr__(self, "order", int(self.order))

    @property
    def g(self) -> float:
        """Filter corner in rad/s."""
        return 2.0 * math.pi * self.bandwidth_hz


@dataclass(frozen=True)
class PerAxis:
    """A scalar setting per axis (x, y, phi) with one shared validation rule."""

    x: float
    y: float
    phi: float

    def __iter__(self):
        return iter((self.x, self.y, self.phi))


def per_axis(name: str, value, check=check_nonnegative) -> PerAxis:
    """Normalise a scalar or a 3-sequence to validated :class:`PerAxis`."""
    if isinstance(value, PerAxis):
        values = tuple(value)
    elif isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):  # numpy scalars too
        values = (value,) * 3
    else:
        try:
            values = tuple(value)
        except TypeError:
            raise ParameterError(f"{name} = {value!r}: must be one value or three (x, y, phi)") from None
        if isinstance(value, (str, bytes)) or len(values) != 3:
            raise ParameterError(f"{name} = {value!r}: must be one value or three (x, y, phi)")
    return PerAxis(*(check(f"{name}.{axis}", v) for axis, v in zip(AXES, values)))


def check_real_input(name: str, value) -> None:
    """Refuse what a float conversion would silently accept at a library entry point:
    a bool, a string, or a complex number (its imaginary part would be dropped),
    alone or inside a list/tuple/array. NaN, inf and wrong shapes pass: a controller
    meets them on a real base and answers with its safe state, not an exception."""
    if _not_real(value) or (isinstance(value, (list, tuple)) and any(_not_real(v) for v in value)):
        raise ParameterError(field=name, value=value, rule="must be real numbers (not bool, str or complex)")


_REAL_SCALARS = frozenset({float, int, np.float64, np.float32, np.int64, np.int32})


def check_update_input(t, position) -> None:
    """:meth:`CompliantController.update`'s inputs: time ``t`` (s) and body positions, real.

    Cheap for what real-time callers pass (a float or numpy scalar, a real array)."""
    if t.__class__ not in _REAL_SCALARS:
        check_real_input("t", t)
    if position.__class__ is np.ndarray:
        if position.dtype.kind not in "fiu":
            raise ParameterError(field="position", value=position,
                                 rule="must be real numbers (not bool, str or complex)")
    else:
        check_real_input("position", position)


__all__ = [
    "AXES",
    "AxisParams",
    "IdentifiedRobot",
    "ObserverParams",
    "OBSERVER_BANDWIDTH_HZ",
    "ParameterError",
    "PerAxis",
    "RobotParams",
    "SAMPLE_TIME",
    "STANDARD_GRAVITY",
    "TABLE_I",
    "TABLE_III",
    "TABLE_IV",
    "check_finite",
    "check_nonnegative",
    "check_positive",
    "check_real_input",
    "check_update_input",
    "per_axis",
]
