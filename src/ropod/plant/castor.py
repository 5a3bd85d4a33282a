"""A base on smart-wheel castor drives: N drives, each two hub wheels on a free, offset pivot.

Each drive (a KELO-type "smart wheel") is a differential pair of wheels of
radius ``R`` a distance ``s`` apart, on a pivot that turns freely about a
vertical axis at the drive's position ``r_j`` on the base; the wheels' axle
trails the pivot axis by the castor offset ``e``. Published constants of such a
drive: wheel diameter 0.104 m, wheel distance 0.0775 m, castor offset 0.01 m.

Geometry of drive j (body frame ``base_link``, REP-103), pivot angle ``beta``
(rad, relative to the base; 0: rolling along +x):

    u = (cos beta, sin beta)    rolling direction      n = (-sin beta, cos beta)
    axle centre  c = r_j - e u  (trails the pivot)     wheels at c + s/2 n (left), c - s/2 n (right)

The drive's world orientation is ``phi + beta``, so it turns at ``w + beta'``.
The axle centre's velocity is ``v_c = v + w z x r_j - e (w + beta') n`` and
the wheels' rolling speeds are ``u . v_c -+ s/2 (w + beta')`` (left, right).

Forces at the floor, per drive: along ``u`` at each wheel the motor force
minus the wheel's rolling friction (Coulomb + viscous per wheel); along ``n``
at the axle centre the tyres' lateral force, an elastic tyre that slides at its
grip: ``F_lat = -(k d + c n . v_c)`` on the deflection ``d' = n . v_c``, ``d``
held to ``|k d| <= mu m g / N`` (sliding beyond). A steady lateral force is a
steady deflection, not a creep, so a drive can hold a sideways force without
turning. Their torque about the pivot,

    tau_j = s/2 (F_right - F_left) - e F_lat - tau_bearing(beta'),

turns the drive (inertia ``J_p`` about its pivot) against the bearing's
friction: opposite wheel forces swivel it, the lateral force on a trailing
offset aligns it behind the motion (a shopping trolley's castor). With
coordinates (X, Y, phi, beta_1..N) Lagrange's equations are

    m (v' + w z x v) = sum F                          (body frame)
    I w' = sum (p x F) - sum tau_j                    (p: where each force acts)
    J_p (w' + beta_j'') = tau_j

the drives' masses being part of the base's ``m``; wheels' spin inertia is
lumped into ``m`` as well (neglected: 0.1 kg of hub rim per wheel).

A docked cart (:class:`Cart`) makes the base and the cart one rigid body (its
mass, centre of mass and inertia combined) with more contacts: the cart's
fixed wheels (no pivot: their tyres hold sideways until they slide) and its
swivel castors (a pivot and an offset, no motor, one wheel). The equations
are then those above about the pair's centre of mass ``c``:
``m (v' + w' z x c + w z x v - w^2 c) = sum F``, ``I_c w' = M_O - c x F - sum tau_j``.

The bearing's friction acts between base and drive: it brakes the drive's
swivel and drags the base round with it (``I w' = ... - sum tau_j`` carries it).
A rolling wheel's Coulomb force does not resist a swivel (both wheels roll
forward and keep their friction level; only the viscous part differs), so what
stops a castor short of trailing is the bearing: a castor at ``a`` to the motion
stops turning where ``e F_lat`` (at most ``e`` times its lateral share of the
push) no longer exceeds ``tau_c``.

Stepping: the force is held over the period (zero-order hold), the period is
cut into ``substeps`` semi-implicit Euler steps (velocities from the forces,
then positions from the new velocities). The regularisations make explicit
steps stable; their rates by default: a drive on its tyres about the pivot
``sqrt(e^2 k / J_p)`` = 45 rad/s (damped by ``c e^2 / J_p`` = 40 1/s), the base
sideways on its tyres ``sqrt(N k / m)`` = 105 rad/s, the rolling friction's
ramp ``8 F_c / (ramp m)`` = 740 1/s; ``h = dt / substeps`` = 0.1 ms keeps all
far inside explicit Euler's ``h lambda < 2`` (and a coasting base loses energy
every step: tests/test_castor.py). Coulomb friction is regularised by a
ramp of ``friction_ramp`` (m/s; rad/s for the bearing), so this plant creeps
where the decoupled one sticks exactly: a held 1 N push moves the default
base at 0.04 mm/s, and a castor held by its bearing creeps on towards trailing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .._jit import njit_inline, njit_kernel
from ..kinematics import CastorGeometry, OmniGeometry, drive_positions
from ..params import (
    STANDARD_GRAVITY,
    AxisParams,
    TABLE_I,
    ParameterError,
    check_finite,
    check_nonnegative,
    check_positive,
)
from .omni import WheelFriction, fit_wheels

WHEEL_RADIUS = 0.052     # m, half of the published 0.104 m wheel diameter
WHEEL_DISTANCE = 0.0775  # m, between the two wheels of a drive
CASTOR_OFFSET = 0.01     # m, pivot axis to wheel axle

PARAMS = np.dtype([
    ("mass", np.float64),              # the rigid body: base, drives, load, a docked cart (kg)
    ("com", np.float64, (2,)),         # its centre of mass, body frame (m)
    ("inertia", np.float64),           # about the centre of mass, drives' own turning excluded (kg m^2)
    ("friction_ramp", np.float64),     # speed of the Coulomb ramp (m/s; rad/s for the bearings)
    ("n_drives", np.int64),            # contacts with the floor: drives, a cart's fixed wheels and castors
    ("substeps", np.int64),
], align=True)

DRIVE = np.dtype([
    ("position", np.float64, (2,)),    # pivot axis on the base, body frame (m)
    ("fixed", np.int64),               # 1: no pivot (a cart's fixed wheel), beta stays as set
    ("offset", np.float64),            # e, pivot axis to axle (m); 0 for a fixed wheel
    ("half_distance", np.float64),     # s/2 (m); 0 for a single wheel
    ("radius", np.float64),            # R, wheel radius (m)
    ("pivot_inertia", np.float64),     # J_p, the drive about its pivot axis (kg m^2)
    ("grip", np.float64),              # mu times the contact's normal load: where its tyres slide (N)
    ("lateral_stiffness", np.float64), # the tyres sideways (N/m); 0: no tyre (an omni wheel's free rollers)
    ("lateral_damping", np.float64),   # the tyres' (or rollers') damping sideways (N s/m)
    ("coulomb", np.float64, (2,)),     # rolling friction of the left, right wheel (N)
    ("damping", np.float64, (2,)),     # viscous rolling friction of the left, right wheel (N s/m)
    ("bearing_coulomb", np.float64),   # pivot bearing (N m)
    ("bearing_damping", np.float64),   # pivot bearing (N m s/rad)
    # state
    ("angle", np.float64),             # beta, the pivot angle (rad, relative to the base)
    ("rate", np.float64),              # beta' (rad/s)
    ("wheel_angle", np.float64, (2,)), # left, right wheel's rotation (rad), forward positive
    ("deflection", np.float64),        # the tyres' lateral deflection (m)
    ("slip", np.float64),              # lateral velocity of the axle centre, n . v_c (m/s)
    ("lateral_force", np.float64),     # F_lat of the last sub-step (N), for inspection
], align=True)

STATE = np.dtype([
    ("pose", np.float64, (3,)),        # world X (m), Y (m), yaw (rad) (odom frame)
    ("twist", np.float64, (3,)),       # body vx (m/s), vy (m/s), w (rad/s)
], align=True)


@njit_inline
def _ramp(speed, level, ramp):
    """Coulomb friction of ``level`` against ``speed``, a ramp of width ``ramp`` through zero."""
    x = speed / ramp
    if x > 1.0:
        x = 1.0
    elif x < -1.0:
        x = -1.0
    return -level * x


@njit_inline
def _drive_forces(p, d, vx, vy, w, f_left, f_right, out):
    """Drive ``d``'s force on the base (added to out[0:2], body frame) and its torque about the
    base's centre (added to out[2]), from the motors' forces (N); returns its torque about its
    own pivot (N m; 0 for a fixed wheel, whose torque is the base's)."""
    cb, sb = math.cos(d.angle), math.sin(d.angle)
    e, h = d.offset, d.half_distance
    turn = w + d.rate
    # the axle centre's velocity, v + w z x r - e (w + beta') n, in (u, n) components
    px, py = d.position[0], d.position[1]
    vpx, vpy = vx - w * py, vy + w * px
    along = cb * vpx + sb * vpy
    lateral = -sb * vpx + cb * vpy - e * turn
    left = f_left + _ramp(along - h * turn, d.coulomb[0], p.friction_ramp) - d.damping[0] * (along - h * turn)
    right = f_right + _ramp(along + h * turn, d.coulomb[1], p.friction_ramp) - d.damping[1] * (along + h * turn)
    d.slip = lateral
    lat = -d.lateral_stiffness * d.deflection - d.lateral_damping * lateral
    if lat > d.grip:
        lat = d.grip
    elif lat < -d.grip:
        lat = -d.grip
    d.lateral_force = lat
    fx = cb * (left + right) - sb * lat
    fy = sb * (left + right) + cb * lat
    # torque about the base's centre: the axle centre's forces plus the pair's couple
    cx, cy = px - e * cb, py - e * sb
    couple = h * (right - left)
    out[0] += fx
    out[1] += fy
    out[2] += cx * fy - cy * fx + couple
    if d.fixed:  # no pivot: its torque is the base's (already in out[2])
        return 0.0
    bearing = _ramp(d.rate, d.bearing_coulomb, p.friction_ramp) - d.bearing_damping * d.rate
    return couple - e * lat + bearing


@njit_inline
def _advance(p, S, D, scratch, h):
    """Semi-implicit Euler over ``h``: accelerations from the sums in ``scratch``, then positions."""
    s = S[0]
    n = p.n_drives
    pivots = 0.0
    for j in range(n):
        pivots += scratch[3 + j]
    vx, vy, w = s.twist[0], s.twist[1], s.twist[2]
    # Newton for the centre of mass c, Euler about it; the body frame's reference is the base's
    # centre: a_c = v' + w' z x c + w z x v - w^2 c (body components)
    cx, cy = p.com[0], p.com[1]
    fx, fy = scratch[0], scratch[1]
    w_dot = (scratch[2] - pivots - (cx * fy - cy * fx)) / p.inertia
    s.twist[0] = vx + h * (fx / p.mass + w_dot * cy + w * vy + w * w * cx)
    s.twist[1] = vy + h * (fy / p.mass - w_dot * cx - w * vx + w * w * cy)
    s.twist[2] = w + h * w_dot
    vx, vy, w = s.twist[0], s.twist[1], s.twist[2]
    c, sn = math.cos(s.pose[2]), math.sin(s.pose[2])
    s.pose[0] += h * (c * vx - sn * vy)
    s.pose[1] += h * (sn * vx + c * vy)
    s.pose[2] += h * w
    for j in range(n):
        d = D[j]
        if not d.fixed:
            d.rate += h * (scratch[3 + j] / d.pivot_inertia - w_dot)
            d.angle += h * d.rate
        # the tyres deflect while their axle moves sideways, up to the deflection of their grip (sliding)
        if d.lateral_stiffness > 0.0:
            limit = d.grip / d.lateral_stiffness
            d.deflection = min(max(d.deflection + h * d.slip, -limit), limit)
        cb, sb = math.cos(d.angle), math.sin(d.angle)
        along = cb * (vx - w * d.position[1]) + sb * (vy + w * d.position[0])
        turn = d.half_distance * (w + d.rate)
        d.wheel_angle[0] += h * (along - turn) / d.radius
        d.wheel_angle[1] += h * (along + turn) / d.radius


@njit_kernel
def castor_step(P, D, S, wheel_force, push, dt, scratch):
    """One period: motor forces ``wheel_force`` (N, (n_drives, 2): left, right, forward positive) and
    the body wrench ``push`` (N, N, N m, at the centre) held over ``dt`` s; ``scratch``: (3 + n_drives,)."""
    p, s = P[0], S[0]
    h = dt / p.substeps
    for _ in range(p.substeps):
        scratch[0], scratch[1], scratch[2] = push[0], push[1], push[2]
        for j in range(p.n_drives):
            scratch[3 + j] = _drive_forces(p, D[j], s.twist[0], s.twist[1], s.twist[2],
                                           wheel_force[j, 0], wheel_force[j, 1], scratch)
        _advance(p, S, D, scratch, h)


@njit_kernel
def castor_run(P, D, S, wheel_force, push, dt, n_steps, scratch, twist, angles):
    """``n_steps`` periods under rows of ``wheel_force`` (n, n_drives, 2) and ``push`` (n, 3) (one row:
    held throughout); records the body twist (n_steps + 1, 3) and pivot angles (n_steps + 1, n_drives)."""
    s = S[0]
    for i in range(3):
        twist[0, i] = s.twist[i]
    for j in range(P[0].n_drives):
        angles[0, j] = D[j].angle
    for k in range(n_steps):
        castor_step(P, D, S, wheel_force[k if wheel_force.shape[0] > 1 else 0],
                    push[k if push.shape[0] > 1 else 0], dt, scratch)
        for i in range(3):
            twist[k + 1, i] = s.twist[i]
        for j in range(P[0].n_drives):
            angles[k + 1, j] = D[j].angle


def _square(side: float) -> tuple:
    half = side / 2
    return ((half, half), (-half, half), (-half, -half), (half, -half))


def _check_substeps(substeps) -> None:
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ParameterError(field="substeps", value=substeps, rule="must be an integer >= 1")


class Contact(NamedTuple):
    """One contact's row of :data:`DRIVE` (its parameters and initial angle; see there for units)."""

    position: tuple
    offset: float
    half_distance: float
    radius: float
    pivot_inertia: float
    grip: float
    lateral_stiffness: float
    lateral_damping: float
    coulomb: tuple
    damping: tuple
    bearing_coulomb: float = 0.0
    bearing_damping: float = 0.0
    fixed: int = 0
    angle: float = 0.0


@dataclass(frozen=True)
class CastorDrive:
    """One drive's friction: rolling friction per wheel (left, right: N, N s/m) and its pivot bearing
    (N m, N m s/rad)."""

    coulomb: tuple = (26.87 / 8, 26.87 / 8)
    damping: tuple = (1.852 / 8, 1.852 / 8)
    bearing_coulomb: float = 0.05
    bearing_damping: float = 0.01

    def __post_init__(self) -> None:
        for name in ("coulomb", "damping"):
            value = getattr(self, name)
            if len(tuple(value)) != 2:
                raise ParameterError(field=name, value=value, rule="must be two values (left, right wheel)")
            for k, x in enumerate(value):
                check_nonnegative(f"{name}[{k}]", x)
        check_nonnegative("bearing_coulomb", self.bearing_coulomb)
        check_nonnegative("bearing_damping", self.bearing_damping)

    def scaled(self, factor: float) -> "CastorDrive":
        """Both wheels' rolling friction times ``factor`` (an uneven drive)."""
        return CastorDrive(tuple(factor * c for c in self.coulomb), tuple(factor * d for d in self.damping),
                           self.bearing_coulomb, self.bearing_damping)


@dataclass(frozen=True)
class CastorBase:
    """A rigid base on ``len(positions)`` smart-wheel drives.

    positions: pivot axes on the base, body frame (m); default the corners of a
    0.5 m x 0.5 m square. drives: one :class:`CastorDrive` per position (default
    even: the Table I base's rolling friction shared by its 8 wheels).
    mass (kg), inertia (kg m^2, about the centre): Table I's base by default.
    pivot_inertia: a drive about its pivot, 0.005 kg m^2 (about 2.5 kg at a 4.5 cm
    radius of gyration: an assumption, not a published figure).
    lateral_stiffness (N/m), lateral_damping (N s/m): the tyres sideways, per
    drive (a small rubber-tyred pair: 0.15 mm of deflection under 15 N); grip:
    the tyres' friction coefficient sideways. friction_ramp: the Coulomb ramp's
    width (m/s and rad/s). substeps per period.
    """

    positions: tuple = field(default_factory=lambda: _square(0.5))
    drives: tuple = ()
    mass: float = 36.5
    inertia: float = 0.73
    pivot_inertia: float = 0.005
    radius: float = WHEEL_RADIUS
    distance: float = WHEEL_DISTANCE
    offset: float = CASTOR_OFFSET
    lateral_stiffness: float = 1e5
    lateral_damping: float = 2000.0
    grip: float = 0.8
    friction_ramp: float = 1e-3
    substeps: int = 10

    def __post_init__(self) -> None:
        positions = drive_positions(self.positions)
        drives = tuple(self.drives) or (CastorDrive(),) * len(positions)
        if len(drives) != len(positions) or not all(isinstance(d, CastorDrive) for d in drives):
            raise ParameterError(field="drives", value=self.drives,
                                 rule=f"must be {len(positions)} CastorDrive, one per position")
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "drives", drives)
        for name in ("mass", "inertia", "pivot_inertia", "radius", "distance", "offset", "lateral_stiffness",
                     "lateral_damping",
                     "grip", "friction_ramp"):
            check_positive(name, getattr(self, name))
        _check_substeps(self.substeps)

    @classmethod
    def on(cls, geometry: CastorGeometry, **kwargs) -> "CastorBase":
        """A base on the drives of ``geometry`` (positions, wheel radius and distance, offset);
        kwargs as the constructor's (drives, mass, ...)."""
        if not isinstance(geometry, CastorGeometry):
            raise ParameterError(field="geometry", value=geometry, rule="must be a CastorGeometry")
        return cls(positions=geometry.positions, radius=geometry.wheel_radius, distance=geometry.distance,
                   offset=geometry.offset, **kwargs)

    def along_castors(self) -> AxisParams:
        """The base pushed along its castors, as one axis: its mass, its wheels' summed viscous and
        Coulomb rolling friction (kg, N s/m, N): what eq. (1) describes when every wheel rolls."""
        return AxisParams(self.mass, sum(sum(d.damping) for d in self.drives),
                          sum(sum(d.coulomb) for d in self.drives))

    @property
    def geometry(self) -> CastorGeometry:
        """The drives' layout as the controller knows it (pivot angles 0)."""
        return CastorGeometry(self.positions, self.distance, self.offset, self.radius)

    def contacts(self) -> list[Contact]:
        """The drives as contacts: pivots at ``positions``, the base's weight shared equally."""
        grip = self.grip * self.mass * STANDARD_GRAVITY / len(self.positions)
        return [Contact(position, self.offset, self.distance / 2, self.radius, self.pivot_inertia, grip,
                        self.lateral_stiffness, self.lateral_damping, drive.coulomb, drive.damping,
                        drive.bearing_coulomb, drive.bearing_damping)
                for position, drive in zip(self.positions, self.drives)]


@dataclass(frozen=True)
class Cart:
    """A cart docked on the base, in the base's body frame at the docking pose.

    mass (kg), inertia about its own centre of mass (kg m^2), com: that centre (m).
    fixed: its fixed wheels' contact points (m), rolling along ``heading`` (rad,
    base frame); casters: its swivel castors' pivots (m), trailing by
    ``caster_offset`` (m), ``caster_inertia`` about the pivot (kg m^2), a bearing of
    ``bearing`` (N m, N m s/rad). rolling: each wheel's rolling friction (N, N s/m).
    wheel_radius (m). grip: the tyres' friction coefficient sideways. The cart's
    weight is shared equally by its wheels, the base's by its drives (a rigid pair
    on four or more contacts is statically indeterminate; equal shares are the
    assumption).
    """

    mass: float = 100.0
    inertia: float = 10.0
    com: tuple = (0.0, 0.0)
    fixed: tuple = ((-0.4, 0.25), (-0.4, -0.25))
    casters: tuple = ((0.4, 0.25), (0.4, -0.25))
    heading: float = 0.0
    wheel_radius: float = 0.0625
    caster_offset: float = 0.04
    caster_inertia: float = 2e-4
    bearing: tuple = (0.02, 0.005)
    rolling: tuple = (2.0, 0.5)
    grip: float = 0.8
    lateral_stiffness: float = 1e5
    lateral_damping: float = 2000.0

    def __post_init__(self) -> None:
        for name in ("mass", "inertia", "wheel_radius", "caster_offset", "caster_inertia", "grip",
                     "lateral_stiffness", "lateral_damping"):
            check_positive(name, getattr(self, name))
        check_finite("heading", self.heading)
        for name in ("com", "bearing", "rolling"):
            value = getattr(self, name)
            if len(tuple(value)) != 2:
                raise ParameterError(field=name, value=value, rule="must be two values")
            for k, x in enumerate(value):
                (check_finite if name == "com" else check_nonnegative)(f"{name}[{k}]", x)
        for name in ("fixed", "casters"):
            try:
                points = tuple((float(x), float(y)) for x, y in getattr(self, name))
            except (TypeError, ValueError):
                raise ParameterError(field=name, value=getattr(self, name),
                                     rule="must be pairs (x, y) in m") from None
            object.__setattr__(self, name, points)
        if not self.fixed and not self.casters:
            raise ParameterError(field="fixed, casters", value=(), rule="a cart has at least one wheel")

    def contacts(self) -> list[Contact]:
        """The fixed wheels, then the castors, as contacts (one wheel: a pair of halves at 0 m)."""
        grip = self.grip * self.mass * STANDARD_GRAVITY / (len(self.fixed) + len(self.casters))
        rolling = ((self.rolling[0] / 2,) * 2, (self.rolling[1] / 2,) * 2)
        rows = [Contact(position, 0.0, 0.0, self.wheel_radius, self.caster_inertia, grip, self.lateral_stiffness,
                        self.lateral_damping, *rolling, fixed=1, angle=self.heading) for position in self.fixed]
        return rows + [Contact(position, self.caster_offset, 0.0, self.wheel_radius, self.caster_inertia, grip,
                               self.lateral_stiffness, self.lateral_damping, *rolling, *self.bearing,
                               angle=self.heading) for position in self.casters]

    @property
    def axle(self) -> tuple[tuple[float, float], float]:
        """The fixed wheels' axle: its centre (m, base frame) and the wheels' rolling heading (rad).
        Raises ParameterError for a cart without fixed wheels (no axle)."""
        if not self.fixed:
            raise ParameterError(field="fixed", value=(), rule="a cart without fixed wheels has no axle")
        centre = np.mean(np.asarray(self.fixed, float), axis=0)
        return (float(centre[0]), float(centre[1])), self.heading


@dataclass(frozen=True)
class OmniWheels:
    """The thesis's omni-wheel base as contacts of :class:`ContactPlant`, so a cart docks to it.

    geometry: the wheels' layout (:class:`ropod.kinematics.OmniGeometry`); each wheel is a
    fixed contact at its contact point rolling along its drive direction, whose free rollers
    carry no sideways force but their damping. wheels: one
    :class:`ropod.plant.omni.WheelFriction` per wheel (damping and Coulomb friction along the
    drive, ``roller_damping`` across); the exact stick-slip of :mod:`ropod.plant.omni` is
    this plant's ramp of ``friction_ramp`` (m/s), so neither a static level above the Coulomb
    one nor bristles are modelled here (refused). Default: ``fit_wheels`` of Table I.
    mass (kg), inertia (kg m^2, about the centre).
    """

    geometry: OmniGeometry = field(default_factory=OmniGeometry)
    wheels: tuple = ()
    mass: float = TABLE_I.value.x.mass
    inertia: float = TABLE_I.value.phi.mass
    friction_ramp: float = 1e-3
    substeps: int = 10

    def __post_init__(self) -> None:
        if not isinstance(self.geometry, OmniGeometry):
            raise ParameterError(field="geometry", value=self.geometry, rule="must be an OmniGeometry")
        wheels = tuple(self.wheels) or fit_wheels(TABLE_I.value, self.geometry).wheels
        if len(wheels) != self.geometry.n_wheels or not all(isinstance(w, WheelFriction) for w in wheels):
            raise ParameterError(field="wheels", value=self.wheels,
                                 rule=f"must be {self.geometry.n_wheels} WheelFriction, one per wheel")
        for j, w in enumerate(wheels):
            if w.bristles is not None or w.static != w.coulomb:
                raise ParameterError(field=f"wheels[{j}]", value=w,
                                     rule="static above coulomb and bristles are not modelled on contacts")
        object.__setattr__(self, "wheels", wheels)
        for name in ("mass", "inertia", "friction_ramp"):
            check_positive(name, getattr(self, name))
        _check_substeps(self.substeps)

    def contacts(self) -> list[Contact]:
        g = self.geometry
        return [Contact((d * math.cos(a), d * math.sin(a)), 0.0, 0.0, g.wheel_radius, 1.0, math.inf, 0.0,
                        w.roller_damping, (w.coulomb / 2,) * 2, (w.damping / 2,) * 2, fixed=1, angle=b)
                for d, a, b, w in zip(g.centre_distance, g.mounting_angle, g.drive_angle, self.wheels)]


def _rigid_pair(base: "CastorBase | OmniWheels", cart: "Cart | None") -> tuple[float, np.ndarray, float]:
    """Mass (kg), centre of mass (m, base frame) and inertia about it (kg m^2) of base and cart."""
    if cart is None:
        return base.mass, np.zeros(2), base.inertia
    mass = base.mass + cart.mass
    c_cart = np.asarray(cart.com, float)
    com = cart.mass * c_cart / mass
    inertia = (base.inertia + base.mass * float(com @ com) + cart.inertia
               + cart.mass * float((c_cart - com) @ (c_cart - com)))
    return mass, com, inertia


class ContactPlant:
    """The simulated base on its contacts with the floor, with a docked :class:`Cart` if given.

    base: a :class:`CastorBase` (smart-wheel drives) or :class:`OmniWheels` (the thesis's
    omni-wheel base: each wheel a fixed contact whose free rollers carry no sideways force
    but their damping). Input: motor forces per wheel of the base's contacts (N,
    (n_powered, 2): left, right; an omni wheel is one wheel, its force the pair's sum) and an
    external body wrench about the base's centre (the push, gravity; N, N, N m), held over
    ``dt``. State: world ``pose`` of the base's centre, body ``twist``, per contact (the
    base's, then the cart's fixed wheels and its castors) pivot ``angles`` and ``rates``,
    ``wheel_angles``.
    """

    def __init__(self, base: "CastorBase | OmniWheels" = CastorBase(), dt: float = 1e-3, cart: "Cart | None" = None):
        if not isinstance(base, (CastorBase, OmniWheels)):
            raise ParameterError(field="base", value=base, rule="must be a CastorBase or OmniWheels")
        if cart is not None and not isinstance(cart, Cart):
            raise ParameterError(field="cart", value=cart, rule="must be a Cart or None")
        self.base, self.cart = base, cart
        self.dt = check_positive("dt", dt)
        powered = base.contacts()
        contacts = powered + (cart.contacts() if cart is not None else [])
        self.n_powered = len(powered)
        self.params = np.zeros(1, PARAMS).view(np.recarray)
        p = self.params[0]
        p.mass, p.com, p.inertia = _rigid_pair(base, cart)
        p.friction_ramp, p.n_drives, p.substeps = base.friction_ramp, len(contacts), base.substeps
        self.drives = np.zeros(len(contacts), DRIVE).view(np.recarray)
        for j, contact in enumerate(contacts):
            d = self.drives[j]
            for name, value in contact._asdict().items():
                d[name] = value
        self._initial_angles = np.array(self.drives.angle)
        self.state = np.zeros(1, STATE).view(np.recarray)
        self._scratch = np.zeros(3 + len(contacts))
        self._force = np.zeros((1, len(contacts), 2))

    @property
    def n_drives(self) -> int:
        """Contacts with the floor: the base's drives, then a docked cart's fixed wheels and castors."""
        return len(self.drives)

    def reset(self, pose=(0.0, 0.0, 0.0), twist=(0.0, 0.0, 0.0), angles=None) -> None:
        """World pose (m, m, rad), body twist (m/s, m/s, rad/s), the drives' and the cart's castors'
        pivot angles (rad; default 0 and the cart's heading), at rest; a fixed wheel keeps its heading."""
        self.state[0].pose, self.state[0].twist = pose, twist
        free = np.flatnonzero(self.drives.fixed == 0)
        angles = self._initial_angles[free] if angles is None else np.asarray(angles, float)
        if angles.shape != free.shape or not np.isfinite(angles).all():
            raise ParameterError(field="angles", value=angles, rule=f"must be {len(free)} finite angles (rad)")
        self.drives.angle[free] = angles
        self.drives.rate, self.drives.wheel_angle = 0.0, 0.0
        self.drives.deflection, self.drives.slip, self.drives.lateral_force = 0.0, 0.0, 0.0

    def _forces(self, wheel_force, push):
        f = np.asarray(wheel_force, float).reshape(-1, self.n_powered, 2)
        w = np.asarray(push, float).reshape(-1, 3)
        if not (np.isfinite(f).all() and np.isfinite(w).all()):
            raise ParameterError(field="wheel_force, push", value="non-finite", rule="must be finite")
        if self.n_powered < self.n_drives:  # the cart's wheels are not driven
            if self._force.shape[0] != f.shape[0]:
                self._force = np.zeros((f.shape[0], self.n_drives, 2))
            self._force[:, :self.n_powered] = f
            f = self._force
        return np.ascontiguousarray(f), np.ascontiguousarray(w)

    def step(self, wheel_force, push=(0.0, 0.0, 0.0)) -> None:
        f, w = self._forces(wheel_force, push)
        castor_step(self.params, self.drives, self.state, f[0], w[0], self.dt, self._scratch)

    def run(self, wheel_force, push, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """``n_steps`` periods; rows of forces per period or one row held. Returns body twists
        (n_steps + 1, 3) and every contact's pivot angle (n_steps + 1, n_drives), from the state before."""
        f, w = self._forces(wheel_force, push)
        twist, angles = np.empty((n_steps + 1, 3)), np.empty((n_steps + 1, self.n_drives))
        castor_run(self.params, self.drives, self.state, f, w, self.dt, int(n_steps), self._scratch, twist, angles)
        return twist, angles

    @property
    def pose(self) -> np.ndarray:
        return self.state[0].pose.copy()

    @property
    def twist(self) -> np.ndarray:
        return self.state[0].twist.copy()

    @property
    def angles(self) -> np.ndarray:
        return np.array(self.drives.angle)

    @property
    def rates(self) -> np.ndarray:
        return np.array(self.drives.rate)

    @property
    def wheel_angles(self) -> np.ndarray:
        """(n_drives, 2): left, right (rad)."""
        return np.array(self.drives.wheel_angle)

    @property
    def energy(self) -> float:
        """Energy (J): the body's translation (of its centre of mass) and turning, each pivot's
        turning, the tyres' deflection."""
        p, (vx, vy, w) = self.params[0], self.state[0].twist
        ux, uy = vx - w * p.com[1], vy + w * p.com[0]
        free = self.drives.fixed == 0
        turning = w + np.asarray(self.drives.rate)[free]
        pivots = float(np.asarray(self.drives.pivot_inertia)[free] @ turning ** 2)
        deflection = np.asarray(self.drives.deflection)
        stiffness = np.asarray(self.drives.lateral_stiffness)
        return 0.5 * (p.mass * (ux * ux + uy * uy) + p.inertia * w * w + pivots
                      + float(stiffness @ deflection ** 2))

    @property
    def lateral_forces(self) -> np.ndarray:
        return np.array(self.drives.lateral_force)


__all__ = ["CASTOR_OFFSET", "WHEEL_DISTANCE", "WHEEL_RADIUS", "Cart", "CastorBase", "CastorDrive", "Contact",
           "ContactPlant", "OmniWheels",
           "castor_run", "castor_step"]
