"""One configuration of the robot and its controller, from TOML or YAML.

The schema below (pydantic models) is the single place where each field a user
may set is declared with its unit, its bounds and what it means; ``ropod
config --schema`` prints it as JSON Schema, so an editor can complete and check
a file. Every section and field is optional: what a file leaves out keeps the
thesis presets (Tables III and IV, a 1 Hz observer, 1 kHz, the safety features
of Section IX on). A value that breaks a rule is a :class:`ParameterError`
naming the field's path (``nominal.x.mass``), the value and the rule.

Booleans are not numbers and strings are not numbers here (``mass = true`` and
``dt: '0.001'`` are errors). Per-axis settings take one number or three (x, y,
phi); per-wheel ones one number or one per wheel. ``"off"`` (or YAML ``null``)
switches an optional safety feature off. examples/ holds commented files.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, Strict, ValidationError

from .control.admittance import PositionController
from .control.allocation import WheelLimits
from .control import LAWS, ControllerConfig
from .control.constraint import FixedAxle
from .control.gravity import SlopeCompensation
from .control.axle_probe import AxleProbe
from .control.mass_check import MassCheck
from .control.standstill import StandstillAid
from .control.wheel_nominal import WheelNominal
from .kinematics import CastorGeometry, OmniGeometry
from .plant.castor import Cart
from .params import AXES, TABLE_III, TABLE_IV, AxisParams, ObserverParams, ParameterError, RobotParams
from .plant.sensors import Encoders
from .runtime.runner import RunnerConfig

# Bounds on physical sizes: beyond them a value is a typo (or a denormal that
# would overflow a ratio), not a robot: 1 g .. 1000 t, 1 g m^2 .. 1e6 kg m^2.
MASS_BOUNDS = (1e-3, 1e6)
FORCE_MAX = 1e6  # N, N m, N s/m: far above any wheeled base


_DEFAULT = ControllerConfig()


def _default(cls, name: str):
    """The default of a parameter object's field: declared there, shown in the schema here."""
    return next(f.default for f in fields(cls) if f.name == name)


def _real(**bounds):
    """A real number: int or float, never bool or string, finite unless ``allow_inf_nan``."""
    return Annotated[float, Strict(), Field(allow_inf_nan=bounds.pop("allow_inf_nan", False), **bounds)]


def _one_or_many(value):
    """One number for every axis/wheel, or a list of them."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return [value] * 3
    return value


def _off(value):
    """``"off"``, ``false`` or ``null``: the feature is switched off (None)."""
    return None if value is False or (isinstance(value, str) and value == "off") else value


Mass = Annotated[_real(ge=MASS_BOUNDS[0], le=MASS_BOUNDS[1]) | None,
                 Field(description="mass, kg (x, y) or moment of inertia, kg m^2 (phi)")]
Damping = Annotated[_real(ge=0.0, le=FORCE_MAX) | None,
                    Field(description="viscous damping, N s/m (x, y) or N m s/rad (phi)")]
Coulomb = Annotated[_real(ge=0.0, le=FORCE_MAX) | None,
                    Field(description="Coulomb friction level, N (x, y) or N m (phi)")]
NonNegative3 = Annotated[tuple[_real(ge=0.0), _real(ge=0.0), _real(ge=0.0)], BeforeValidator(_one_or_many)]


def _listed(value):
    """One number (for every wheel) as a list of one."""
    return [value] if isinstance(value, (int, float)) and not isinstance(value, bool) else value


# one number for every wheel, or one per wheel (the count is the layout's: WheelNominal checks it)
PerWheel = Annotated[list[_real(ge=0.0, le=FORCE_MAX)], Field(min_length=1, max_length=24), BeforeValidator(_listed)]
Positive3 = Annotated[tuple[_real(gt=0.0), _real(gt=0.0), _real(gt=0.0)], BeforeValidator(_one_or_many)]
Finite3 = Annotated[tuple[_real(), _real(), _real()], BeforeValidator(_one_or_many)]
Fade = Annotated[tuple[_real(ge=0.0), _real(gt=0.0)] | None, BeforeValidator(_off)]
Limit = Annotated[_real(gt=0.0) | None, BeforeValidator(_off)]


class ConfigSection(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Axis(ConfigSection):
    """One axis of eq. (1): mass * a + damping * v + coulomb * sign(v) = F; a field left out keeps the preset."""

    mass: Mass = None
    damping: Damping = None
    coulomb: Coulomb = None

    def over(self, preset: AxisParams | None, where: str) -> AxisParams:
        values = {k: v for k, v in self.model_dump().items() if v is not None}
        if preset is None:
            missing = [k for k in ("mass", "damping", "coulomb") if k not in values]
            if missing:
                raise ParameterError(field=f"{where}.{missing[0]}", value=None,
                                     rule="must be given (the real base has no preset)")
            return AxisParams(**values)
        return replace(preset, **values)


class Robot(ConfigSection):
    """The three body axes x, y (translation) and phi (yaw, REP-103)."""

    x: Axis = Axis()
    y: Axis = Axis()
    phi: Axis = Axis()

    def over(self, preset: RobotParams | None, where: str) -> RobotParams:
        return RobotParams(**{a: getattr(self, a).over(None if preset is None else preset.axis(a),
                                                       f"{where}.{a}") for a in AXES})


class Observer(ConfigSection):
    """Disturbance-observer filter Q(s) = (g / (s + g))^order, g = 2 pi bandwidth_hz (Section IV)."""

    bandwidth_hz: _real(gt=0.0, le=1e3) = Field(_default(ObserverParams, "bandwidth_hz"), description="corner of Q, Hz (thesis: 1 Hz)")
    order: Annotated[int, Strict(), Field(ge=1, le=ObserverParams.MAX_ORDER, description="order of Q")] = _default(ObserverParams, "order")


class PositionLoop(ConfigSection):
    """Admittance's inner lead-lag position controller on one axis (Section V)."""

    gain: _real(gt=0.0) = Field(_default(PositionController, "gain"), description="N/m (x, y) or N m/rad (phi)")
    zero_hz: _real(gt=0.0) = Field(_default(PositionController, "zero_hz"), description="lead-lag zero, Hz")
    pole_hz: _real(gt=0.0) = Field(_default(PositionController, "pole_hz"), description="lead-lag pole, Hz")


class PositionLoops(ConfigSection):
    x: PositionLoop | None = None
    y: PositionLoop | None = None
    phi: PositionLoop | None = None


class Geometry(ConfigSection):
    """Omni-wheel layout (body frame base_link, REP-103); default: three wheels 120 deg apart."""

    wheel_radius: _real(gt=0.0, le=10.0) = Field(_default(OmniGeometry, "wheel_radius"), description="m")
    centre_distance: _real(ge=0.0, le=100.0) = Field(_default(OmniGeometry, "centre_distance"), description="wheel contact distance from the centre, m")
    mounting_angle: list[_real()] | None = Field(None, description="angle of each wheel around the centre, rad")
    drive_angle: list[_real()] | None = Field(None, description="drive direction of each wheel, rad "
                                                                "(default: tangential)")

    def build(self) -> OmniGeometry:
        values = {k: v for k, v in self.model_dump().items() if v is not None}
        return OmniGeometry(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


class Castor(ConfigSection):
    """Smart-wheel castor drives (body frame base_link, REP-103), in place of the omni-wheel ``geometry``:
    pivots at (positions_x[j], positions_y[j]); default four at the corners of a 0.5 m square."""

    positions_x: list[_real(ge=-100.0, le=100.0)] = Field(
        [p[0] for p in CastorGeometry().positions], min_length=1, max_length=8, description="each pivot's x, m")
    positions_y: list[_real(ge=-100.0, le=100.0)] = Field(
        [p[1] for p in CastorGeometry().positions], min_length=1, max_length=8, description="each pivot's y, m")
    distance: _real(gt=0.0, le=10.0) = Field(_default(CastorGeometry, "distance"),
                                             description="between a drive's two wheels, m")
    offset: _real(gt=0.0, le=10.0) = Field(_default(CastorGeometry, "offset"),
                                           description="the wheels' axle behind the pivot axis, m")
    wheel_radius: _real(gt=0.0, le=10.0) = Field(_default(CastorGeometry, "wheel_radius"), description="m")

    def build(self) -> CastorGeometry:
        if len(self.positions_x) != len(self.positions_y):
            raise ParameterError(field="castor.positions_y", value=self.positions_y,
                                 rule=f"must have one y per x ({len(self.positions_x)})")
        try:
            return CastorGeometry(tuple(zip(self.positions_x, self.positions_y)), self.distance, self.offset,
                                  self.wheel_radius)
        except ParameterError as err:
            field = "positions_x, positions_y" if err.field == "positions" else err.field
            raise ParameterError(field=f"castor.{field}", value=err.value, rule=err.rule) from None


class Wheels(ConfigSection):
    """Actuation limits of each wheel motor (Section VII-B)."""

    max_force: _real(gt=0.0, le=FORCE_MAX) = Field(_default(WheelLimits, "max_force"), description="largest force along the drive, N")
    max_power: _real(gt=0.0, allow_inf_nan=True) = Field(_default(WheelLimits, "max_power"), description="largest |force x rim speed| per "
                                                                           "motor, W (inf: none)")


class WheelModel(ConfigSection):
    """Nominal friction and damping per wheel (docs/theory.md, eq. W1), in place of the per-axis ones."""

    coulomb: PerWheel = Field(description="Coulomb friction along each wheel's drive, N (one, or one per wheel)")
    damping: PerWheel = Field([0.0], description="viscous damping along the drive, N s/m (one, or one per wheel)")
    roller_damping: PerWheel = Field([0.0], description="viscous damping across the drive, N s/m (one, or one "
                                                        "per wheel)")

    def build(self, geometry) -> WheelNominal:
        """The per-wheel nominal on ``geometry``; a count that is not the layout's names this section's field."""
        values = self.model_dump()
        for name in ("coulomb", "damping", "roller_damping"):
            values[name] = values[name][0] if len(values[name]) == 1 else tuple(values[name])
        try:
            return WheelNominal(**values, geometry=geometry)
        except ParameterError as err:
            raise ParameterError(field=f"wheel_nominal.{err.field}", value=err.value, rule=err.rule) from None
    deadband: _real(gt=0.0) = Field(_default(WheelNominal, "deadband"), description="rim speed below which sign() is a ramp, m/s")
    release: Annotated[bool, Strict()] = Field(_default(WheelNominal, "release"), description="compensate a wheel at rest along the "
                                                                 "base's motion")


class Standstill(ConfigSection):
    """The standstill aid (docs/theory.md, "The standstill aid"): a push on a standing base read
    from the drive train's pre-sliding deflection, with the identified bristle stiffness and breakaway."""

    stiffness: Positive3 = Field(description="identified bristle stiffness sigma0, N/m, N/m, N m/rad")
    breakaway: Positive3 = Field(description="identified breakaway force, N, N, N m")
    resolution: Positive3 = Field(description="encoder count per axis, m, m, rad",
                                  default_factory=lambda: tuple(Encoders().resolution))
    noise_std: NonNegative3 = Field((0.0, 0.0, 0.0), description="encoder position noise, m, m, rad")
    felt_ratio: _real(gt=0.0) = Field(_default(StandstillAid, "felt_ratio"),
                                      description="felt breakaway over the felt Coulomb friction")
    rate: _real(gt=0.0) = Field(_default(StandstillAid, "rate"),
                                description="largest change of the aid per second, fraction of the breakaway, 1/s")
    filter_time: _real(gt=0.0) = Field(_default(StandstillAid, "filter_time"), description="position low-pass, s")
    stop_time: _real(gt=0.0) = Field(_default(StandstillAid, "stop_time"), description="still this long: stopped, s")
    settle_time: _real(gt=0.0) = Field(_default(StandstillAid, "settle_time"),
                                       description="settled this long: at rest, s")
    handover_time: _real(gt=0.0) = Field(_default(StandstillAid, "handover_time"),
                                         description="the laws come in or go out over this time, s")
    forget_time: _real(gt=0.0) = Field(_default(StandstillAid, "forget_time"),
                                       description="a constant deflection at rest is forgotten over it, s")


class Slope(ConfigSection):
    """Gravity compensation on a slope (docs/theory.md, "Gravity on a slope"): the IMU's slope
    estimate times the nominal mass, held against by the motors. The offsets come from the level
    calibration at rest on a level floor."""

    tau: _real(gt=0.0) = Field(_default(SlopeCompensation, "tau"),
                               description="time constant of each stage of the estimate's low-pass, s")
    accel_offset: Finite3 = Field((0.0, 0.0, 0.0), description="accelerometer offset, body x, y, z, m/s^2")
    gyro_offset: Finite3 = Field((0.0, 0.0, 0.0), description="gyro zero-rate offset, body x, y, z, rad/s")
    accel_range: _real(gt=0.0) = Field(_default(SlopeCompensation, "accel_range"),
                                       description="accelerometer full scale, m/s^2 (a reading at it is saturated)")
    gyro_range: _real(gt=0.0) = Field(_default(SlopeCompensation, "gyro_range"),
                                      description="gyro full scale, rad/s")
    frozen_periods: Annotated[int, Strict(), Field(ge=2)] = Field(
        _default(SlopeCompensation, "frozen_periods"), description="identical IMU samples in a row that mean frozen")
    brake_slope: _real(gt=0.0) = Field(_default(SlopeCompensation, "brake_slope"),
                                       description="steeper than this, the safe state is braked, rad")
    hold_time: _real(gt=0.0) = Field(_default(SlopeCompensation, "hold_time"),
                                     description="gravity the wheels cannot hold this long: braked, s")


Finite2 = tuple[_real(), _real()]


class Axle(ConfigSection):
    """A docked cart's fixed-wheel axle (docs/theory.md, "Docked carts"): the observer's estimate
    and the laws' wrench are projected onto the motions it allows. ``nominal`` is then the docked
    pair's (its yaw inertia about the base's centre)."""

    centre: Finite2 = Field(_default(FixedAxle, "centre"), description="the axle's centre, base_link x, y, m")
    heading: _real() = Field(_default(FixedAxle, "heading"), description="the fixed wheels' rolling direction, rad")
    com: Finite2 = Field(_default(FixedAxle, "com"), description="the docked pair's centre of mass, base_link, m")


class MassCheckSection(ConfigSection):
    """The online mass check (docs/theory.md, "Docked carts"): a base accelerating under its motors
    as a much lighter one than its nominal (a cart lost from under a docked model) falls back to
    ``fallback`` (the base's own model), or without it enters the safe state."""

    ratio: _real(gt=0.0, lt=1.0) = Field(_default(MassCheck, "ratio"),
                                         description="real over nominal mass below which it falls back, 1")
    bandwidth_hz: _real(gt=0.0) = Field(_default(MassCheck, "bandwidth_hz"), description="of its low-pass, Hz")
    forget_time: _real(gt=0.0) = Field(_default(MassCheck, "forget_time"), description="of its sums, s")
    excitation: _real(gt=0.0) = Field(_default(MassCheck, "excitation"),
                                      description="least fast motor force it judges on, N^2 kg^-1 s^-2")
    warmup: _real(gt=0.0) = Field(_default(MassCheck, "warmup"), description="after activation, s")
    speed: _real(gt=0.0) = Field(_default(MassCheck, "speed"), description="least planar speed it judges at, m/s")
    moving: _real(gt=0.0) = Field(_default(MassCheck, "moving"),
                                  description="moving this long before it judges, s")
    persist: _real(gt=0.0) = Field(_default(MassCheck, "persist"), description="below the ratio this long: "
                                                                               "a mismatch, s")
    fallback: Robot | None = Field(None, description="the base's own model (default: none, the safe state)")


# three positive numbers, each its own (not one for all: a probe per axis at its own frequency)
Positive3Listed = tuple[_real(gt=0.0), _real(gt=0.0), _real(gt=0.0)]


class AxleProbeSection(ConfigSection):
    """The axle probe (docs/theory.md, "Docked carts"): with no ``[axle]`` declared, small sinusoids
    in the wrench while the base moves, and the response they get, find a cart's fixed axle; the
    controller then takes the axle found as declared."""

    amplitude: Positive3Listed = Field(_default(AxleProbe, "amplitude"), description="of the sinusoids on x, y, phi: N, N, N m")
    frequencies_hz: Positive3Listed = Field(_default(AxleProbe, "frequencies_hz"), description="one per axis, distinct, Hz")
    highpass_hz: _real(gt=0.0) = Field(_default(AxleProbe, "highpass_hz"), description="of the lock-in, Hz")
    forget_time: _real(gt=0.0) = Field(_default(AxleProbe, "forget_time"), description="of its averaging, s")
    ratio: _real(gt=0.0, lt=1.0) = Field(_default(AxleProbe, "ratio"),
                                         description="least over largest response below which a direction is "
                                                     "blocked, 1")
    persist: _real(gt=0.0) = Field(_default(AxleProbe, "persist"), description="below the ratio this long, s")
    wander: _real(gt=0.0) = Field(_default(AxleProbe, "wander"),
                                  description="the least responsive direction turning less meanwhile, rad")
    rim_speed: _real(gt=0.0) = Field(_default(AxleProbe, "rim_speed"),
                                     description="a rim's mean speed above its probe dither by this: it rolls, m/s")
    mean_time: _real(gt=0.0) = Field(_default(AxleProbe, "mean_time"), description="low-pass of that mean speed, s")
    settle: _real(gt=0.0) = Field(_default(AxleProbe, "settle"),
                                  description="every rim rolling this long before it judges, s")
    speed: _real(gt=0.0) = Field(_default(AxleProbe, "speed"), description="some rim faster: the probe runs, m/s")
    ramp_time: _real(gt=0.0) = Field(_default(AxleProbe, "ramp_time"), description="its fade in and out, s")

    def build(self) -> AxleProbe:
        try:
            return AxleProbe(**self.model_dump())
        except ParameterError as err:
            raise ParameterError(field=f"axle_probe.{err.field}", value=err.value, rule=err.rule) from None


Points = list[Finite2]


class CartModel(ConfigSection):
    """A cart docked on the simulated base (``ropod simulate --cart``; ropod.plant.castor.Cart): the
    truth the simulator runs, which the controller knows only through its ``axle`` and ``nominal``."""

    mass: _real(ge=MASS_BOUNDS[0], le=MASS_BOUNDS[1]) = Field(_default(Cart, "mass"), description="kg")
    inertia: _real(ge=MASS_BOUNDS[0], le=MASS_BOUNDS[1]) = Field(
        _default(Cart, "inertia"), description="about its own centre of mass, kg m^2")
    com: Finite2 = Field(_default(Cart, "com"), description="its centre of mass, base_link x, y, m")
    fixed: Points = Field(list(_default(Cart, "fixed")), description="fixed wheels' contacts, base_link, m")
    casters: Points = Field(list(_default(Cart, "casters")), description="swivel castors' pivots, base_link, m")
    heading: _real() = Field(_default(Cart, "heading"), description="the fixed wheels' rolling direction, rad")
    wheel_radius: _real(gt=0.0) = Field(_default(Cart, "wheel_radius"), description="m")
    caster_offset: _real(gt=0.0) = Field(_default(Cart, "caster_offset"), description="pivot to axle, m")
    caster_inertia: _real(gt=0.0) = Field(_default(Cart, "caster_inertia"), description="about the pivot, kg m^2")
    bearing: tuple[_real(ge=0.0), _real(ge=0.0)] = Field(
        _default(Cart, "bearing"), description="castor bearing: Coulomb N m, viscous N m s/rad")
    rolling: tuple[_real(ge=0.0), _real(ge=0.0)] = Field(
        _default(Cart, "rolling"), description="each wheel's rolling friction: Coulomb N, viscous N s/m")
    grip: _real(gt=0.0) = Field(_default(Cart, "grip"), description="tyres' friction coefficient sideways, 1")


class EncoderModel(ConfigSection):
    """Encoder model of the simulated base: round((x + noise) / resolution) * resolution."""

    resolution: NonNegative3 = Field(description="count size per axis, m, m, rad (0: ideal)",
                                     default_factory=lambda: tuple(Encoders().resolution))
    noise_std: NonNegative3 = Field((0.0, 0.0, 0.0), description="position noise, standard deviation, m, m, rad")
    seed: Annotated[int, Strict(), Field(ge=0)] = Field(_default(Encoders, "seed"), description="seed of the noise")


class Runtime(ConfigSection):
    """The fixed-rate runner (its rate is 1 / dt)."""

    deadline: _real(gt=0.0, le=1.0) = Field(_default(RunnerConfig, "deadline"), description="fraction of the period by which the write is done")
    drive_timeout: _real(gt=0.0, le=10.0) = Field(_default(RunnerConfig, "drive_timeout"),
                                               description="s without a fresh sample, a good read or an on-time "
                                                           "period before the safe state (a drive's watchdog); "
                                                           "shorter gaps are lost periods, counted")
    realtime: Annotated[bool, Strict()] = Field(_default(RunnerConfig, "realtime"),
                                                description="pin the loop to a CPU at SCHED_FIFO where permitted")
    cpu: Annotated[int, Strict(), Field(ge=0)] | None = Field(_default(RunnerConfig, "cpu"),
                                                             description="CPU to pin to (none: the last one allowed)")
    priority: Annotated[int, Strict(), Field(ge=0, le=99)] = Field(_default(RunnerConfig, "priority"),
                                                                   description="SCHED_FIFO priority 1..99 (0: not raised)")


class ConfigFile(ConfigSection):
    """A ropod configuration file. Every field is optional (the thesis presets otherwise)."""

    law: Literal[tuple(sorted(LAWS))] | None = Field(None, description="compliant law (default impedance)")
    dt: _real(gt=0.0, le=0.1) | None = Field(None, description="control period, s (default 0.001, 1 kHz)")
    force_gain: _real(gt=0.0) | None = Field(None, description="K of force feedback, F = K F_hat")
    velocity_cutoff_hz: _real(gt=0.0, allow_inf_nan=True) | None = Field(
        None, description="low-pass on the encoder velocity, Hz (inf: raw difference)")
    compliant_axes: list[Literal["x", "y", "phi"]] | None = Field(
        None, description="axes the law acts on (default all three)")
    friction_deadband: NonNegative3 | None = Field(None, description="speed below which sign(v) is a ramp, "
                                                                     "m/s, m/s, rad/s")
    max_speed: Positive3 | None = Field(None, description="encoder steps implying more are glitches, "
                                                          "m/s, m/s, rad/s")
    encoder_play: NonNegative3 | None = Field(None, description="width of the play the encoder position passes "
                                                                "through (a count flickering at rest moves "
                                                                "nothing), m, m, rad (default: 4 counts of the default "
                                                                "encoders, 1.84e-4, 1.84e-4, 9.2e-4; 0: none)")
    max_dt: _real(gt=0.0) | None = Field(None, description="longest accepted time between samples, s")
    speed_fade: Fade = Field(_DEFAULT.speed_fade, description="planar speeds between which the aid fades out, m/s "
                                                       "(Section IX-A); off: none")
    yaw_rate_fade: Fade = Field(_DEFAULT.yaw_rate_fade, description="yaw rates between which the aid fades out, rad/s; "
                                                        "off: none")
    sustain: Fade = Field(_DEFAULT.sustain, description="the sustain rule: the x, y aid fades out as the power of "
                                                    "the estimated push falls from the upper to the lower "
                                                    "multiple of the felt friction's (no aid for motion nobody "
                                                    "pushes, docs/safety.md); off: none")
    twist_friction: Annotated[bool, Strict()] = Field(
        _DEFAULT.twist_friction, description="nominal Coulomb friction along the direction of the whole twist "
                                             "(true) or per axis as eq. (1) (false)")
    planar_friction: Annotated[bool, Strict()] = Field(
        _DEFAULT.planar_friction, description="the felt (desired) Coulomb friction of x and y along the planar "
                                              "motion's direction, the same in every push direction (true), or "
                                              "per axis as eq. (2) (false); impedance law only")
    hold_bandwidth_hz: Limit = Field(
        _DEFAULT.hold_bandwidth_hz, description="natural frequency of an axis that is not compliant, held where it "
                                                "was at activation, critically damped on the nominal model, Hz; "
                                                "off: not held (zero output)")
    accel_limit: Limit = Field(_DEFAULT.accel_limit, description="largest planar acceleration the observer uses, m/s^2 "
                                                "(Section IX-B); off: none")
    yaw_accel_limit: Limit = Field(_DEFAULT.yaw_accel_limit, description="largest yaw acceleration the observer uses, rad/s^2; "
                                                    "off: none")
    rim_speed_margin: _real(ge=0.0) | None = Field(None, description="added to each rim speed for the power "
                                                                     "limit, m/s")
    bumpless_time: _real(gt=0.0) | None = Field(None, description="decay of the offset after set_nominal, s")
    observer: Observer | None = None
    nominal: Robot = Field(Robot(), description="model used by observer and law (default Table III)")
    desired: Robot = Field(Robot(), description="felt dynamics (default Table IV)")
    real: Robot | None = Field(None, description="the real base, if known, for ropod check (all fields)")
    position_controller: PositionLoops | None = None
    geometry: Geometry | None = None
    castor: Castor | None = Field(None, description="smart-wheel castor drives, in place of geometry")
    wheel_limits: Wheels | None = None
    wheel_nominal: WheelModel | None = None
    standstill: Standstill | None = None
    slope: Slope | None = None
    axle: Axle | None = None
    mass_check: MassCheckSection | None = None
    axle_probe: AxleProbeSection | None = None
    cart: CartModel | None = Field(None, description="a cart docked on the simulated base (ropod simulate --cart)")
    encoders: EncoderModel = EncoderModel()
    runtime: Runtime = Runtime()


@dataclass(frozen=True)
class Setup:
    """What a configuration file describes: the controller, the real base (if given), the
    simulated base's encoders, the runner and a cart docked on the simulated base (if given)."""

    controller: ControllerConfig
    real: RobotParams | None
    encoders: Encoders
    runner: RunnerConfig
    cart: Cart | None = None


def _path(loc: tuple) -> str:
    """pydantic's location as the file spells it: ``nominal.x.mass``, ``max_speed[2]``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part.isidentifier():
            out += f".{part}" if out else part
    return out


def parameter_error(err: ValidationError) -> ParameterError:
    first = err.errors()[0]
    rule = first["msg"].replace("Input should be", "must be")
    for words, sign in (("greater than or equal to", ">="), ("less than or equal to", "<="),
                        ("greater than", ">"), ("less than", "<")):
        rule = rule.replace(words, sign)
    if first["type"] == "extra_forbidden":
        rule = "unknown field"
    more = len(err.errors()) - 1
    if more:
        rule += f" (and {more} more error{'s' if more > 1 else ''})"
    value = first["input"] if first["type"] != "missing" else None
    return ParameterError(field=_path(first["loc"]) or "config", value=value, rule=rule)


_CONTROLLER_FIELDS = ("law", "dt", "force_gain", "velocity_cutoff_hz", "friction_deadband", "max_speed",
                      "encoder_play", "max_dt", "speed_fade", "yaw_rate_fade", "sustain", "twist_friction",
                      "planar_friction", "hold_bandwidth_hz", "accel_limit", "yaw_accel_limit", "rim_speed_margin", "bumpless_time")


def parse_setup(data: dict) -> Setup:
    """Validate a mapping (a parsed file) and build the objects it describes."""
    if not isinstance(data, dict):
        raise ParameterError(field="config", value=data, rule="must be a table/mapping of fields")
    try:
        file = ConfigFile.model_validate(data)
    except ValidationError as err:
        raise parameter_error(err) from None
    kwargs = {k: getattr(file, k) for k in _CONTROLLER_FIELDS if k in file.model_fields_set}
    if file.compliant_axes is not None:
        kwargs["compliant_axes"] = tuple(file.compliant_axes)
    if file.observer is not None:
        kwargs["observer"] = ObserverParams(**file.observer.model_dump())
    kwargs["nominal"] = file.nominal.over(TABLE_III, "nominal")
    kwargs["desired"] = file.desired.over(TABLE_IV, "desired")
    real = file.real.over(None, "real") if file.real is not None else None
    if file.geometry is not None and file.castor is not None:
        raise ParameterError(field="castor", value="(given)", rule="a base has omni wheels (geometry) or castor "
                                                                   "drives (castor), not both")
    if file.geometry is not None:
        kwargs["geometry"] = file.geometry.build()
    if file.castor is not None:
        kwargs["geometry"] = file.castor.build()
    if file.wheel_limits is not None:
        kwargs["wheel_limits"] = WheelLimits(**file.wheel_limits.model_dump())
    if file.wheel_nominal is not None:
        kwargs["wheel_nominal"] = file.wheel_nominal.build(kwargs.get("geometry", OmniGeometry()))
    if file.standstill is not None:
        kwargs["standstill"] = StandstillAid(**file.standstill.model_dump())
    if file.slope is not None:
        kwargs["slope"] = SlopeCompensation(**file.slope.model_dump())
    if file.axle is not None:
        kwargs["axle"] = FixedAxle(**file.axle.model_dump())
    if file.mass_check is not None:
        check = file.mass_check.model_dump(exclude={"fallback"})
        fallback = file.mass_check.fallback
        kwargs["mass_check"] = MassCheck(**check, fallback=None if fallback is None else
                                         fallback.over(TABLE_III, "mass_check.fallback"))
    if file.axle_probe is not None:
        kwargs["axle_probe"] = file.axle_probe.build()
    if file.position_controller is not None:
        default = ControllerConfig(nominal=kwargs["nominal"], desired=kwargs["desired"],
                                   law="off").position_controller
        kwargs["position_controller"] = tuple(
            PositionController(**loop.model_dump()) if loop is not None else default[i]
            for i, loop in enumerate(getattr(file.position_controller, a) for a in AXES))
    cart = None if file.cart is None else Cart(**file.cart.model_dump())  # (Cart makes the wheel lists tuples)
    return Setup(controller=ControllerConfig(**kwargs), real=real,
                 encoders=Encoders(**file.encoders.model_dump()),
                 runner=RunnerConfig(**file.runtime.model_dump()), cart=cart)


def parse_config(data: dict) -> tuple[ControllerConfig, RobotParams | None]:
    """The controller configuration and the real base (if given) from a mapping."""
    setup = parse_setup(data)
    return setup.controller, setup.real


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


def load_setup(path: Path) -> Setup:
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
    return parse_setup(data)


def load_config(path: Path) -> tuple[ControllerConfig, RobotParams | None]:
    """The controller configuration and the real base (if given) of a file."""
    setup = load_setup(path)
    return setup.controller, setup.real


def schema() -> dict:
    """The JSON Schema of a configuration file (fields, units, bounds, descriptions)."""
    return ConfigFile.model_json_schema()
