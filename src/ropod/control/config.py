"""The controller's configuration: everything it needs, validated where it enters.

:class:`ControllerConfig` is immutable; it fills the kernel's records
(:mod:`ropod.control.records`): :meth:`ControllerConfig.kernel_params` the
parameter record, :meth:`ControllerConfig.wheel_table` the wheel records of the
per-wheel nominal model and the allocation.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..kinematics import CastorGeometry, OmniGeometry, same_base
from ..observer import derivative_gain, filter_pole
from ..params import (
    AXES,
    SAMPLE_TIME,
    AxisParams,
    TABLE_III,
    TABLE_IV,
    ObserverParams,
    ParameterError,
    PerAxis,
    RobotParams,
    check_nonnegative,
    check_positive,
    per_axis,
)
from .admittance import PositionController
from .allocation import WheelLimits
from .assist import faded, wheel_ceiling_levels
from .constraint import FixedAxle
from .axle_probe import AxleProbe
from .mass_check import MassCheck
from .force_feedback import check_force_feedback_design
from .gravity import SlopeCompensation
from .impedance import check_impedance_design
from .records import LAWS, WHEEL, Law, params_record, records
from .standstill import StandstillAid
from .wheel_nominal import WheelNominal

# The default encoder play: 4 counts of the default encoders (8192 counts per wheel turn,
# ropod.plant.sensors.DEFAULT_RESOLUTION: 4.6e-5 m, 4.6e-5 m, 2.3e-4 rad per count), m, m, rad.
# A reading flickering by up to +-2 counts at rest moves nothing (docs/safety.md).
DEFAULT_ENCODER_PLAY = (4 * 4.6e-5, 4 * 4.6e-5, 4 * 2.3e-4)


def inner_loop_poles(mass_nominal: float, mass_desired: float, observer: ObserverParams,
                     dt: float) -> np.ndarray:
    """Poles of the discrete loop F -> F_hat -> F closed by (5) through F_in.

    The observer subtracts Q F_in with F_in the force of the previous period,
    and (5) multiplies F_hat by (k - 1), k = M_n / M_d, so
    F = -(k - 1) Q_1(z)^n z^-1 F with Q_1 = (1 - a) z / (z - a):
    characteristic polynomial (z - a)^n + (k - 1) (1 - a)^n z^(n - 1) = 0.
    A very small desired mass (large k) pushes a pole out of the unit circle
    at 1 kHz; the ideal analysis (Q = 1, continuous time) cannot see this.
    """
    a = filter_pole(observer, dt)
    n = observer.order
    k = mass_nominal / mass_desired
    poly = np.poly(np.full(n, a))  # (z - a)^n
    tail = np.zeros(n + 1)
    tail[1] = (k - 1.0) * (1.0 - a) ** n  # z^(n-1) term
    return np.roots(poly + tail)


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the controller needs, validated where it enters.

    nominal: model of the base used by observer and law (Table III by default).
    desired: felt dynamics (Table IV by default).
    observer: Q filter (1 Hz, first order by default).
    dt: control period (s), 1 ms on the TURTLE.
    law: "impedance" (eq. 5), "admittance" (eq. 6 + position loop), "force-feedback"
        (F = K F_hat), "rejection" (observer with its feedback loop) or "off".
    compliant_axes: axes on which the law acts; the others are position-controlled
        (held where they were at activation) unless ``hold_bandwidth_hz`` is None or the
        law is "off", then they output zero.
    hold_bandwidth_hz: natural frequency (Hz) of a held (non-compliant) axis on the
        nominal model: stiffness K = M_n (2 pi f)^2 and damping D = 2 sqrt(K M_n)
        (critically damped on the nominal mass or inertia; :attr:`hold_stiffness`,
        :attr:`hold_damping`). 3.5 Hz: K = 324 N m/rad, D = 29 N m s/rad on the Table III
        yaw inertia, above the 285 N m/rad that keeps the heading within the y friction
        deadband's angle (0.0125 rad) against a 30 % stickier wheel's 3.56 N m at 0.8 m/s
        (docs/safety.md, "Heading hold"). None: no hold.
    velocity_cutoff_hz: first-order low-pass L on the encoder velocity used by
        observer, law and friction sign, and on the observer's force path so
        the estimate stays unbiased (``inf``: raw backward difference).
    friction_deadband: speed (m/s, m/s, rad/s) below which sign(v) is a ramp.
    max_speed: encoder steps implying more than this speed (m/s, m/s, rad/s)
        are glitches and trip the safe state.
    encoder_play: width (m, m, rad) of the play (backlash) the encoder position passes
        through before the laws and the observer see it: the position moves only once the
        reading left it by more than half the width, so a count that flickers at an edge
        at rest moves nothing, and a moving base's reading passes unchanged, half the width
        behind. Default: 4 counts of the default encoders (:data:`DEFAULT_ENCODER_PLAY`),
        which quiet every law at rest under half a count of encoder noise (docs/safety.md,
        "The encoder play"); 0: none (the thesis's controller, and the one the linear
        analyses of ``ropod.analysis`` describe exactly).
    max_dt: longest accepted time between samples (s); longer is stale.
    real: the real base, if known, to check eqs. (20)/(34) exactly; otherwise
        the conservative rule real >= nominal is applied.
    force_gain: K of force feedback (> 0).
    position_controller: admittance's inner lead-lag per axis (x, y, phi); by
        default the thesis's (300 N/m, 0.01 Hz, 20 Hz) on x and y, and on phi
        the same scaled by nominal inertia / mass (same bandwidth).
    speed_fade, yaw_rate_fade: (lower, upper) speed (m/s of the planar speed,
        rad/s of |yaw rate|) between which the aid fades out along a half cosine
        (Section IX-A; 0.75/1.25 m/s as in its experiment; 0.3/0.8 rad/s so that
        no aid is left where the per-axis model fails on a turning base, see
        docs/safety.md); every law; the speed fade on x and y, the yaw-rate fade on
        every axis; None: no fade.
    sustain: (lower, upper) of the sustain rule (control/assist.py): the aid fades
        out on x and y as the power of the estimated push the felt friction sees
        falls from ``upper`` to ``lower`` times the felt Coulomb friction's; None: no rule.
    twist_friction: the nominal Coulomb friction acts along the direction of the
        whole twist (the 4-norm's gradient, control/assist.py) instead of per axis
        (eq. 1); identical along each axis; False: per axis, as in the thesis.
    planar_friction: the desired Coulomb friction of x and y acts along the planar
        error's direction, ``F_c,d (e_x, e_y) / |e|`` (a ramp inside the deadband), so the felt
        friction is the same in every push direction; False: per axis, ``F_c,d sgn(e_i)`` (the
        thesis's eq. 2: ``sqrt(2)`` times as much on a diagonal). Needs one desired level on x and y.
        With the standstill aid the felt breakaway then follows the push's direction too (S5 of
        control/standstill.py).
    accel_limit, yaw_accel_limit: largest planar acceleration norm (m/s^2) and
        yaw acceleration (rad/s^2) the observer uses (Section IX-B); None: none.
    geometry, wheel_limits: omni-wheel layout and per-wheel force/power
        limits; the wrench is scaled down (direction kept) to respect them and
        the observer is fed what is applied. geometry None: no allocation. A
        :class:`~ropod.kinematics.CastorGeometry` (smart-wheel castor drives): the wheels'
        rows follow the pivot angles each update reads (``CompliantController.update``'s
        ``pivots``), and ``wheel_nominal`` is required (the friction is per wheel).
    rim_speed_margin: m/s added to each wheel's estimated rim speed for the
        power limit, so that quantisation cannot hide power: one encoder count
        per period (4.6e-5 m / 1 ms = 0.046 m/s with the default encoders) plus
        1.5 periods of a 20 m/s^2 acceleration (0.03 m/s), rounded up.
    bumpless_time: time constant (s) over which the force offset left by a
        change of nominal parameters while active decays (``set_nominal``).
    wheel_nominal: nominal friction and damping per wheel
        (:class:`~ropod.control.wheel_nominal.WheelNominal`, eq. W1), used by
        observer and law in place of ``nominal``'s per-axis damping and
        Coulomb friction (its masses stay); None: per axis, the thesis's eq. (1).
    standstill: the standstill aid (:class:`~ropod.control.standstill.StandstillAid`:
        a push on a standing base read from the drive train's pre-sliding deflection,
        with the bristle stiffness and breakaway identified by the slow force ramp) on
        the compliant axes; None (the default): none. Off by default because it needs
        those identified parameters of the base it runs on, and the base's own
        pre-sliding: on the rigid base of the thesis's model no encoder reading
        changes before the base slides (docs/theory.md, "The standstill aid").
    slope: gravity compensation on a slope (:class:`~ropod.control.gravity.SlopeCompensation`:
        the IMU's slope estimate times the nominal mass, a known input of the observer and
        held against by the motors); every update then takes an IMU reading. None (the
        default): a base without an IMU, gravity on a ramp is felt as a push (the thesis's
        controller; docs/theory.md, "Gravity on a slope").
    axle: a docked cart's fixed-wheel axle (:class:`~ropod.control.constraint.FixedAxle`): the
        observer's estimate and the laws' wrench are projected onto the motions it allows
        (C1, on the nominal masses), so the controller renders the felt dynamics along them
        and commands no force the axle's tyres would have to hold. ``nominal`` is then the
        docked pair's. None (the default): no cart, or one without fixed wheels.
    mass_check: the online mass check (:class:`~ropod.control.mass_check.MassCheck`, C2):
        the base's acceleration under the motors' fast wrench against the nominal mass; a
        base much lighter than its nominal (a cart lost from under a docked model) falls
        back to ``mass_check.fallback`` or enters the safe state. None (the default): none.
    axle_probe: the axle probe (:class:`~ropod.control.axle_probe.AxleProbe`, C3), without a
        declared ``axle``: while the base moves, small sinusoids in its wrench and the response
        they get find a cart's fixed axle that nobody declared; the controller then takes the
        axle found as declared (:class:`~ropod.control.CompliantController`). Needs the base's
        ``geometry`` (it judges only while every wheel turns), omni wheels: on castor drives it
        reads the base itself as held (docs/theory.md, C3). None (the default): none.
    """

    nominal: RobotParams = TABLE_III
    desired: RobotParams = TABLE_IV
    observer: ObserverParams = field(default_factory=ObserverParams)
    dt: float = SAMPLE_TIME
    law: str = "impedance"
    compliant_axes: tuple[str, ...] = AXES
    velocity_cutoff_hz: float = 20.0
    friction_deadband: PerAxis | tuple | float = (0.01, 0.01, 0.05)
    max_speed: PerAxis | tuple | float = (5.0, 5.0, 15.0)
    encoder_play: PerAxis | tuple | float = DEFAULT_ENCODER_PLAY
    max_dt: float | None = None
    real: RobotParams | None = None
    force_gain: float = 1.0
    position_controller: tuple[PositionController, ...] | PositionController | None = None
    speed_fade: tuple[float, float] | None = (0.75, 1.25)
    yaw_rate_fade: tuple[float, float] | None = (0.3, 0.8)
    sustain: tuple[float, float] | None = (0.6, 1.0)
    twist_friction: bool = True
    planar_friction: bool = False
    hold_bandwidth_hz: float | None = 3.5
    accel_limit: float | None = 0.5
    yaw_accel_limit: float | None = 1.5
    geometry: OmniGeometry | CastorGeometry | None = field(default_factory=OmniGeometry)
    wheel_limits: WheelLimits = field(default_factory=WheelLimits)
    rim_speed_margin: float = 0.1
    bumpless_time: float = 0.5
    wheel_nominal: WheelNominal | None = None
    standstill: StandstillAid | None = None
    slope: SlopeCompensation | None = None
    axle: FixedAxle | None = None
    mass_check: MassCheck | None = None
    axle_probe: AxleProbe | None = None

    def __post_init__(self) -> None:
        check_positive("dt", self.dt)
        if self.law not in LAWS:
            raise ParameterError(f"law = {self.law!r}: must be one of {sorted(LAWS)}")
        for axis in self.compliant_axes:
            if axis not in AXES:
                raise ParameterError(f"compliant_axes: {axis!r} is not one of {AXES}")
        if not self.velocity_cutoff_hz > 0.0:
            raise ParameterError(f"velocity_cutoff_hz = {self.velocity_cutoff_hz!r}: must be > 0 (inf: off)")
        object.__setattr__(self, "friction_deadband", per_axis("friction_deadband", self.friction_deadband))
        object.__setattr__(self, "max_speed", per_axis("max_speed", self.max_speed, check_positive))
        object.__setattr__(self, "encoder_play", per_axis("encoder_play", self.encoder_play))
        max_dt = 5.0 * self.dt if self.max_dt is None else self.max_dt
        check_positive("max_dt", max_dt)
        if max_dt < self.dt:
            raise ParameterError(f"max_dt = {max_dt!r}: must be >= dt = {self.dt!r}")
        object.__setattr__(self, "max_dt", float(max_dt))
        check_positive("force_gain", self.force_gain)
        pc = self.position_controller
        if pc is None:
            base = PositionController()
            pc = (base, base, base.scaled(self.nominal.phi.mass / self.nominal.y.mass))
        elif isinstance(pc, PositionController):
            pc = (pc, pc, pc)
        pc = tuple(pc)
        if len(pc) != 3 or not all(isinstance(c, PositionController) for c in pc):
            raise ParameterError(f"position_controller = {pc!r}: must be one or three PositionController")
        object.__setattr__(self, "position_controller", pc)
        for name in ("speed_fade", "yaw_rate_fade", "sustain"):
            pair = getattr(self, name)
            if pair is not None:
                lo, hi = (check_nonnegative(f"{name}[0]", pair[0]), check_positive(f"{name}[1]", pair[1]))
                if not lo < hi:
                    raise ParameterError(f"{name} = {pair!r}: must satisfy lower < upper")
                object.__setattr__(self, name, (lo, hi))
        for name in ("accel_limit", "yaw_accel_limit"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        if self.geometry is not None and not isinstance(self.geometry, (OmniGeometry, CastorGeometry)):
            raise ParameterError(f"geometry = {self.geometry!r}: must be an OmniGeometry, a CastorGeometry or None")
        if isinstance(self.geometry, CastorGeometry) and self.wheel_nominal is None:
            # a castor base's friction turns with its castors: per axis it has no one level
            raise ParameterError(field="wheel_nominal", value=None,
                                 rule="must be given on a castor base (its friction is per wheel, along the "
                                      "castors' current rolling directions)")
        if not isinstance(self.twist_friction, (bool, np.bool_)):
            raise ParameterError(f"twist_friction = {self.twist_friction!r}: must be True or False")
        if not isinstance(self.planar_friction, (bool, np.bool_)):
            raise ParameterError(field="planar_friction", value=self.planar_friction, rule="must be True or False")
        if self.planar_friction and (self.law != "impedance" or not {"x", "y"} <= set(self.compliant_axes)):
            raise ParameterError(field="planar_friction", value=True,
                                 rule="is the impedance law's, with x and y compliant")
        if self.planar_friction and self.desired.x.coulomb != self.desired.y.coulomb:
            raise ParameterError(field="planar_friction", value=True,
                                 rule=f"needs one desired Coulomb level on x and y (desired x "
                                      f"{self.desired.x.coulomb!r} N, y {self.desired.y.coulomb!r} N)")
        if self.hold_bandwidth_hz is not None:
            object.__setattr__(self, "hold_bandwidth_hz", check_positive("hold_bandwidth_hz", self.hold_bandwidth_hz))
        check_nonnegative("rim_speed_margin", self.rim_speed_margin)
        check_positive("bumpless_time", self.bumpless_time)
        if self.wheel_nominal is not None and not isinstance(self.wheel_nominal, WheelNominal):
            raise ParameterError(f"wheel_nominal = {self.wheel_nominal!r}: must be a WheelNominal or None")
        if (self.wheel_nominal is not None and self.geometry is not None
                and not same_base(self.wheel_nominal.geometry, self.geometry)):
            # one base: its wheels carry both the per-wheel friction and the allocated forces
            raise ParameterError(f"wheel_nominal.geometry = {self.wheel_nominal.geometry!r}: must be the "
                                 f"controller's geometry = {self.geometry!r} (one base), or geometry None")
        if self.standstill is not None:
            if not isinstance(self.standstill, StandstillAid):
                raise ParameterError(f"standstill = {self.standstill!r}: must be a StandstillAid or None")
            self.standstill.check_for(tuple(self.desired.axis(a).coulomb for a in AXES))
        if self.slope is not None and not isinstance(self.slope, SlopeCompensation):
            raise ParameterError(f"slope = {self.slope!r}: must be a SlopeCompensation or None")
        if self.axle is not None and not isinstance(self.axle, FixedAxle):
            raise ParameterError(f"axle = {self.axle!r}: must be a FixedAxle or None")
        if self.mass_check is not None and not isinstance(self.mass_check, MassCheck):
            raise ParameterError(f"mass_check = {self.mass_check!r}: must be a MassCheck or None")
        if self.axle_probe is not None:
            if not isinstance(self.axle_probe, AxleProbe):
                raise ParameterError(f"axle_probe = {self.axle_probe!r}: must be an AxleProbe or None")
            if self.axle is not None:
                raise ParameterError(field="axle_probe", value="given",
                                     rule="must be None with a declared axle (there is no axle to find)")
            if self.geometry is None:
                raise ParameterError(field="axle_probe", value="given",
                                     rule="needs the base's geometry (it judges while the wheels turn)")
            if isinstance(self.geometry, CastorGeometry):
                raise ParameterError(field="axle_probe", value="given",
                                     rule="is for omni wheels: on castor drives it reads the base itself as "
                                          "held by an axle (it found one on the castor base alone in each of "
                                          "three walks); declare the cart's [axle] instead")
            self.axle_probe.check_for(self.dt)
        if not isinstance(self.wheel_limits, WheelLimits):
            raise ParameterError(f"wheel_limits = {self.wheel_limits!r}: must be WheelLimits")
        if self.law == "force-feedback":
            for axis in self.compliant_axes:
                check_force_feedback_design(axis, self.nominal_axes.axis(axis), self.force_gain,
                                            None if self.real is None else self.real.axis(axis))
        if self.law in ("impedance", "admittance"):  # same criteria, Section VI-B
            for axis in self.compliant_axes:
                nominal, desired = self.nominal_axes.axis(axis), self.desired.axis(axis)
                check_impedance_design(axis, nominal, desired,
                                       None if self.real is None else self.real.axis(axis))
                poles = inner_loop_poles(nominal.mass, desired.mass, self.observer, self.dt)
                if self.law == "impedance" and np.max(np.abs(poles)) >= 1.0:
                    raise ParameterError(
                        f"{axis}: desired mass = {desired.mass!r}: the discrete loop through the "
                        f"observer's F_in needs |z| < 1, has |z| = {np.max(np.abs(poles)):.6g} "
                        f"(M_n/M_d = {nominal.mass / desired.mass:.4g} too large at dt = {self.dt!r} s)")

    @property
    def nominal_axes(self) -> RobotParams:
        """The per-axis nominal of the design checks (eqs. 20, 34) and the per-axis terms of (5).

        ``nominal`` itself, or with ``wheel_nominal`` its masses with (W1)'s
        diagonal damping and power-equivalent Coulomb levels per axis.
        """
        if self.wheel_nominal is None:
            return self.nominal
        damping = np.diag(self.wheel_nominal.body_damping)
        coulomb = self.wheel_nominal.equivalent_coulomb
        return RobotParams(*(AxisParams(self.nominal.axis(a).mass, float(damping[i]), float(coulomb[i]))
                             for i, a in enumerate(AXES)))

    @property
    def held_axes(self) -> tuple[str, ...]:
        """The axes that are position-controlled: not compliant, with a hold and a law other than "off"."""
        if self.hold_bandwidth_hz is None or self.law == "off":
            return ()
        return tuple(a for a in AXES if a not in self.compliant_axes)

    @property
    def hold_stiffness(self) -> PerAxis:
        """K = M_n (2 pi f_hold)^2 per axis (N/m, N/m, N m/rad) of a held axis; 0 without a hold."""
        omega = 0.0 if self.hold_bandwidth_hz is None else 2.0 * math.pi * self.hold_bandwidth_hz
        return PerAxis(*(self.nominal.axis(a).mass * omega ** 2 for a in AXES))

    @property
    def hold_damping(self) -> PerAxis:
        """D = 2 sqrt(K M_n) per axis (N s/m, N s/m, N m s/rad): critical damping on the nominal model."""
        return PerAxis(*(2.0 * math.sqrt(k * self.nominal.axis(a).mass)
                         for k, a in zip(self.hold_stiffness, AXES)))


    def kernel_params(self) -> np.ndarray:
        """The kernel's parameter record (records.PARAMS), as a (1,) array."""
        P = params_record()
        p = P[0]
        nominal = self.nominal_axes
        for i, axis in enumerate(AXES):
            n, d = nominal.axis(axis), self.desired.axis(axis)
            p["law"][i] = (LAWS[self.law] if axis in self.compliant_axes
                           else Law.HOLD if axis in self.held_axes else Law.OFF)
            p["mass_nominal"][i], p["damping_nominal"][i], p["coulomb_nominal"][i] = n.mass, n.damping, n.coulomb
            p["mass_desired"][i], p["damping_desired"][i], p["coulomb_desired"][i] = d.mass, d.damping, d.coulomb
            p["mass_ratio"][i] = n.mass / faded(n.mass, d.mass, 1.0)  # as the kernel's alpha < 1 branch computes it
            p["pc_b0"][i], p["pc_b1"][i], p["pc_a1"][i] = self.position_controller[i].tustin(self.dt)
        p["deadband"] = tuple(self.friction_deadband)
        p["max_speed"] = tuple(self.max_speed)
        p["encoder_play"] = tuple(0.5 * w for w in self.encoder_play)
        p["hold_stiffness"] = tuple(self.hold_stiffness)
        p["hold_damping"] = tuple(self.hold_damping)
        p["observer_pole"] = filter_pole(self.observer, self.dt)
        p["derivative_gain"] = derivative_gain(self.observer, self.dt)
        p["observer_order"] = self.observer.order
        p["velocity_pole"] = 0.0 if math.isinf(self.velocity_cutoff_hz) else math.exp(
            -2.0 * math.pi * self.velocity_cutoff_hz * self.dt)
        p["max_dt"] = self.max_dt
        p["bump_decay"] = math.exp(-self.dt / self.bumpless_time)
        p["force_gain"] = self.force_gain
        p["twist_friction"] = self.twist_friction
        p["planar_friction"] = self.planar_friction
        for name in ("speed_fade", "yaw_rate_fade"):  # None: no fade, its speeds inf
            p[f"{name}_lo"], p[f"{name}_hi"] = getattr(self, name) or (math.inf, math.inf)
        p["accel_limit"] = math.inf if self.accel_limit is None else self.accel_limit
        p["yaw_accel_limit"] = math.inf if self.yaw_accel_limit is None else self.yaw_accel_limit
        p["sustain_lo"], p["sustain_hi"] = self.sustain or (0.0, 0.0)
        p["allocate"] = self.geometry is not None
        w = self.wheel_nominal
        if w is not None:
            p["wheel_model"] = True
            p["wheel_release"] = w.release
            p["damping_cross"] = w.body_damping
        if self.standstill is not None:
            self._standstill_params(p)
        if self.axle is not None:
            p["constrained"] = True
            p["projection"] = self.axle.projection(self.nominal)
        if self.mass_check is not None:
            check = self.mass_check
            matrix = (self.axle.mass_matrix(self.nominal) if self.axle is not None
                      else np.diag([a.mass for a in self.nominal]))
            p["mass_check"] = True
            p["mass_inverse"] = np.linalg.inv(matrix)
            p["mass_check_pole"], p["mass_check_forget"] = check.pole(self.dt), check.forget(self.dt)
            p["mass_check_period"] = self.dt
            p["mass_check_ratio"], p["mass_check_excitation"] = check.ratio, check.excitation
            p["mass_check_warmup"] = max(1, round(check.warmup / self.dt))
            p["mass_check_speed"] = check.speed
            p["mass_check_persist"] = max(1, round(check.persist / self.dt))
            p["mass_check_moving"] = max(1, round(check.moving / self.dt))
        if self.axle_probe is not None:
            probe = self.axle_probe
            p["axle_probe"] = True
            p["probe_amplitude"] = probe.amplitude
            p["probe_omega"] = 2.0 * math.pi * np.array(probe.frequencies_hz)
            p["probe_hp"] = probe.highpass(self.dt)
            p["probe_forget"] = math.exp(-self.dt / probe.forget_time)
            p["probe_ramp"] = min(1.0, self.dt / probe.ramp_time)
            p["probe_speed"], p["probe_rim_speed"] = probe.speed, probe.rim_speed
            p["probe_vel_pole"] = math.exp(-self.dt / probe.mean_time)
            p["probe_settle"] = max(1, round(probe.settle / self.dt))
            p["probe_threshold"] = probe.ratio
            p["probe_persist"] = max(1, round(probe.persist / self.dt))
            p["probe_alignment"] = math.cos(probe.wander)
            p["mass_sqrt"] = np.sqrt([a.mass for a in self.nominal_axes])
        return P

    def _standstill_params(self, p) -> None:
        """The standstill aid's fields of the parameter record (control/standstill.py, S1-S3, S5)."""
        aid = self.standstill
        for i, axis in enumerate(AXES):
            p["standstill_axis"][i] = int(axis in self.compliant_axes and self.law != "off")
            p["standstill_stiffness"][i], p["standstill_breakaway"][i] = tuple(aid.stiffness)[i], tuple(aid.breakaway)[i]
            p["standstill_share"][i] = aid.share(self.desired.axis(axis).coulomb, i)
            p["standstill_felt"][i] = aid.felt_ratio * self.desired.axis(axis).coulomb / tuple(aid.breakaway)[i]
            p["standstill_engage"][i] = aid.engage(i, self.dt)
            p["standstill_slide"][i] = aid.slide(i)
            p["standstill_stop_band"][i] = aid.stop_band(i)
            p["standstill_rate"][i] = aid.rate * tuple(aid.breakaway)[i] * self.dt
        p["standstill"] = bool(np.any(p["standstill_axis"]))
        # with the felt friction along the motion, the felt breakaway along the push (S5)
        p["standstill_planar"] = bool(self.planar_friction and p["standstill_axis"][0] and p["standstill_axis"][1])
        p["standstill_filter_pole"] = aid.filter_pole(self.dt)
        p["standstill_forget"] = math.exp(-self.dt / aid.forget_time)
        p["standstill_handover"] = self.dt / aid.handover_time
        p["standstill_stop_periods"] = max(1, round(aid.stop_time / self.dt))
        p["standstill_settle_periods"] = max(1, round(aid.settle_time / self.dt))

    @property
    def wheel_geometry(self) -> OmniGeometry | CastorGeometry | None:
        """The base's wheels the kernel knows: ``geometry``, or the per-wheel model's without allocation."""
        if self.geometry is not None:
            return self.geometry
        return None if self.wheel_nominal is None else self.wheel_nominal.geometry

    def wheel_table(self) -> np.ndarray:
        """(n_wheels,) records.WHEEL: each wheel's place, limits and (W1) friction; outputs zero.

        No rows without a geometry and without a per-wheel model.
        """
        g = self.wheel_geometry
        W = records(WHEEL, 0 if g is None else g.n_wheels)
        if g is None:
            return W
        W["twist_to_rim"] = g.twist_to_rim
        W["wrench_to_force"] = g.wrench_to_force
        W["max_force"] = self.wheel_limits.max_force
        W["max_power"] = self.wheel_limits.max_power
        W["rim_speed_margin"] = self.rim_speed_margin
        if self.wheel_nominal is not None:
            W["coulomb_nominal"] = self.wheel_nominal.coulomb
            W["deadband"] = self.wheel_nominal.deadband
        elif self.twist_friction:  # the twist friction's wheel ceiling (control/assist.py)
            W["coulomb_nominal"] = wheel_ceiling_levels(g.twist_to_rim, [a.coulomb for a in self.nominal])
        return W

    def without_safety(self) -> "ControllerConfig":
        """The same controller without the safety layer's fades (speed, yaw rate, sustain
        rule), acceleration limit, wheel limits and twist-direction friction: the thesis's
        per-axis controller of its Section VIII experiments."""
        return dataclasses.replace(self, speed_fade=None, yaw_rate_fade=None, sustain=None, twist_friction=False,
                                   accel_limit=None, yaw_accel_limit=None, geometry=None)

