"""Omni-wheel geometry: body twist <-> wheel speeds, body wrench <-> wheel forces.

Frames (REP-103): the body frame is ``base_link`` at the robot's centre, x
forward, y left, z up; yaw is positive counter-clockwise seen from above.
Every body quantity here is expressed in that *body* frame:

* twist ``(vx, vy, wz)``: m/s, m/s, rad/s, the velocity of the body origin
  and the yaw rate, both resolved in ``base_link`` (not in the world frame);
* wrench ``(Fx, Fy, Mz)``: N, N, N m, about the body origin, in ``base_link``.

These are the axes x, y, phi of eq. (1): the thesis models the base as three
decoupled body axes, so the controller's "positions" are the integrals of the
body twist (see :func:`body_increment`), and only :func:`integrate_pose`
turns them into a pose in the world frame.

Wheel i sits at ``p_i = d_i (cos a_i, sin a_i)`` (``a_i`` its mounting angle,
``d_i`` its centre distance) and drives along the unit vector
``u_i = (cos b_i, sin b_i)`` (``b_i`` its drive angle; an omni wheel rolls
freely across it). Its rim speed is the body velocity at ``p_i`` along
``u_i``:

    s_i = u_i . (v + wz x p_i) = cos b_i vx + sin b_i vy + d_i sin(b_i - a_i) wz

so ``s = J twist`` with the rows ``J_i = (cos b_i, sin b_i, d_i sin(b_i - a_i))``
(units: 1, 1, m). The wheel turns at ``s_i / r`` rad/s, positive when the rim
moves along ``+u_i``. By virtual work (``f . s = w . twist`` for all twists)
wheel forces ``f`` along ``u_i`` make the body wrench ``w = J^T f``; the
least-norm forces for a wrench are ``f = J (J^T J)^-1 w`` (``= J^-T w`` for
three wheels), the split that minimises the sum of squared wheel forces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ._jit import njit, njit_inline
from .params import ParameterError, check_finite

# Assumed TURTLE-like layout (the thesis shows the base in Fig. 1b but prints
# no dimensions): three wheels 120 degrees apart, one at the rear (180 deg),
# two at the front corners (+-60 deg), driving tangentially (counter-clockwise).
DEFAULT_MOUNTING_ANGLES = tuple(math.radians(a) for a in (60.0, 180.0, 300.0))
DEFAULT_WHEEL_RADIUS = 0.06   # m, assumed
DEFAULT_CENTRE_DISTANCE = 0.2  # m, assumed
# J must have rank 3: smallest / largest singular value above this
RANK_TOLERANCE = 1e-9


def _as_floats(name: str, value, n: int | None) -> tuple[float, ...]:
    if isinstance(value, (int, float, np.floating, np.integer)):
        if n is None:
            raise ParameterError(f"{name} = {value!r}: must be one value per wheel")
        value = (value,) * n
    try:
        values = tuple(value)
    except TypeError:
        raise ParameterError(f"{name} = {value!r}: must be a number or one number per wheel") from None
    if n is not None and len(values) != n:
        raise ParameterError(
            f"{name} = {value!r}: must have one value per wheel ({n}), has {len(values)}")
    return tuple(check_finite(f"{name}[{i}]", v) for i, v in enumerate(values))


def _read_only(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.setflags(write=False)
    return a


class _WheelMatrices:
    """The matrices and maps of a wheel layout, from its Jacobian ``J = _jacobian()`` (n, 3):
    rim speeds (m/s) per body twist, which each layout defines. Read-only numpy arrays; the
    layout is frozen."""

    @property
    def n_wheels(self) -> int:
        return self.twist_to_rim.shape[0]

    @cached_property
    def twist_to_rim(self) -> np.ndarray:
        """J (n, 3): body twist (m/s, m/s, rad/s) -> wheel rim speeds (m/s)."""
        return _read_only(self._jacobian())

    @cached_property
    def twist_to_wheel(self) -> np.ndarray:
        """J / r (n, 3): body twist -> wheel angular speeds (rad/s)."""
        return _read_only(self._jacobian() / self.wheel_radius)

    @cached_property
    def force_to_wrench(self) -> np.ndarray:
        """J^T (3, n): wheel forces along the drive directions (N) -> body wrench (N, N, N m)."""
        return _read_only(self._jacobian().T)

    @cached_property
    def wrench_to_force(self) -> np.ndarray:
        """J (J^T J)^-1 (n, 3): body wrench -> least-norm wheel forces (N); J^-T for 3 wheels."""
        J = self._jacobian()
        return _read_only(np.linalg.solve(J.T @ J, J.T).T)

    @cached_property
    def rim_to_twist(self) -> np.ndarray:
        """(J^T J)^-1 J^T (3, n): rim speeds -> body twist (least squares for > 3 wheels)."""
        J = self._jacobian()
        return _read_only(np.linalg.solve(J.T @ J, J.T))

    # --- convenience wrappers (numpy, any leading batch axes) -------------
    def rim_speeds(self, twist) -> np.ndarray:
        """Wheel rim speeds (m/s) for body twists (..., 3)."""
        return np.asarray(twist, dtype=float) @ self.twist_to_rim.T

    def wheel_speeds(self, twist) -> np.ndarray:
        """Wheel angular speeds (rad/s) for body twists (..., 3)."""
        return np.asarray(twist, dtype=float) @ self.twist_to_wheel.T

    def twist(self, rim_speed) -> np.ndarray:
        """Body twist (..., 3) from rim speeds (..., n), least squares for > 3 wheels."""
        return np.asarray(rim_speed, dtype=float) @ self.rim_to_twist.T

    def wrench(self, wheel_force) -> np.ndarray:
        """Body wrench (..., 3) produced by wheel forces (..., n) along the drive directions."""
        return np.asarray(wheel_force, dtype=float) @ self.force_to_wrench.T

    def wheel_forces(self, wrench) -> np.ndarray:
        """Least-norm wheel forces (..., n) that produce the body wrench (..., 3)."""
        return np.asarray(wrench, dtype=float) @ self.wrench_to_force.T

    def wheel_torques(self, wrench) -> np.ndarray:
        """Motor-side wheel torques (N m, at the wheel axle) for a body wrench: r f."""
        return self.wheel_radius * self.wheel_forces(wrench)

    def body_increment(self, wheel_angle_delta) -> np.ndarray:
        """Body-frame displacement (dx, dy, dphi) for wheel angle increments (rad)."""
        delta = np.asarray(wheel_angle_delta, dtype=float)
        return (self.wheel_radius * delta) @ self.rim_to_twist.T


@dataclass(frozen=True)
class OmniGeometry(_WheelMatrices):
    """Layout of n >= 3 omni wheels on a holonomic base (body frame, REP-103).

    wheel_radius: r, m, > 0 (one radius for all wheels).
    centre_distance: d_i, m, >= 0: distance of each wheel's contact point from
        the body origin; one number (all wheels) or one per wheel.
    mounting_angle: a_i, rad: angle of each wheel's position around the
        centre, from +x towards +y. Their count is the number of wheels.
    drive_angle: b_i, rad: direction in which each wheel drives (its rolling,
        "longitudinal" direction), from +x towards +y; ``None`` means
        tangential, ``a_i + pi/2`` (positive wheel speed turns the base
        counter-clockwise).

    Defaults are a TURTLE-*like* base: three wheels 120 degrees apart at
    60, 180 and 300 degrees, driving tangentially, r = 0.06 m, d = 0.2 m.
    These numbers are assumed, not taken from the thesis (which gives no
    dimensions of the base); only the triangular three-wheel layout is its.

    Matrices (read-only numpy arrays, n = number of wheels):
    ``twist_to_rim`` J (n, 3), ``twist_to_roller`` L (n, 3), ``twist_to_wheel`` J / r (n, 3),
    ``force_to_wrench`` J^T (3, n), ``wrench_to_force`` J (J^T J)^-1 (n, 3),
    ``rim_to_twist`` (J^T J)^-1 J^T (3, n).

    Raises :class:`ParameterError` for fewer than three wheels, non-finite or
    non-positive sizes, mismatched lengths, or a layout whose drive
    directions cannot produce every planar twist (rank of J below 3).
    """

    wheel_radius: float = DEFAULT_WHEEL_RADIUS
    centre_distance: float | tuple[float, ...] = DEFAULT_CENTRE_DISTANCE
    mounting_angle: tuple[float, ...] = DEFAULT_MOUNTING_ANGLES
    drive_angle: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        radius = check_finite("wheel_radius", self.wheel_radius)
        if radius <= 0.0:
            raise ParameterError(f"wheel_radius = {radius!r}: must be > 0")
        object.__setattr__(self, "wheel_radius", radius)
        mounting = _as_floats("mounting_angle", self.mounting_angle, None)
        n = len(mounting)
        if n < 3:
            raise ParameterError(
                f"mounting_angle = {self.mounting_angle!r}: a holonomic base needs >= 3 wheels, has {n}")
        object.__setattr__(self, "mounting_angle", mounting)
        distance = _as_floats("centre_distance", self.centre_distance, n)
        for i, d in enumerate(distance):
            if d < 0.0:
                raise ParameterError(f"centre_distance[{i}] = {d!r}: must be >= 0")
        object.__setattr__(self, "centre_distance", distance)
        if self.drive_angle is None:
            drive = tuple(a + 0.5 * math.pi for a in mounting)
        else:
            drive = _as_floats("drive_angle", self.drive_angle, n)
        object.__setattr__(self, "drive_angle", drive)
        sv = np.linalg.svd(self._jacobian(), compute_uv=False)
        if not sv[-1] > RANK_TOLERANCE * sv[0]:
            raise ParameterError(
                f"drive_angle = {drive!r} with mounting_angle = {mounting!r}, "
                f"centre_distance = {distance!r}: the wheels must be able to produce every planar "
                f"twist (J of rank 3); singular values {sv.tolist()!r}, the smallest must exceed "
                f"{RANK_TOLERANCE:g} x the largest")

    def _jacobian(self) -> np.ndarray:
        # s_i = cos b_i vx + sin b_i vy + d_i sin(b_i - a_i) wz
        return np.array([[math.cos(b), math.sin(b), d * math.sin(b - a)]
                         for a, b, d in zip(self.mounting_angle, self.drive_angle,
                                            self.centre_distance)])

    @cached_property
    def twist_to_roller(self) -> np.ndarray:
        """L (n, 3): body twist -> roller (lateral) speed of each wheel across its drive (m/s).

        l_i = n_i . (v + wz x p_i) with n_i = (-sin b_i, cos b_i):
        L_i = (-sin b_i, cos b_i, d_i cos(b_i - a_i)).
        """
        return _read_only(np.array([[-math.sin(b), math.cos(b), d * math.cos(b - a)]
                                    for a, b, d in zip(self.mounting_angle, self.drive_angle,
                                                       self.centre_distance)]))


@njit
def matvec(M, x, out):
    """out = M x for a small dense matrix (no allocation)."""
    for i in range(M.shape[0]):
        acc = 0.0
        for j in range(M.shape[1]):
            acc += M[i, j] * x[j]
        out[i] = acc


@njit
def body_increment(rim_to_twist, wheel_radius, wheel_angle_delta, out):
    """Body-frame displacement over one period from the wheel encoder increments.

    ``out = (J^T J)^-1 J^T (r dtheta)``: (dx, dy) in m along the body axes as
    they were at the start of the period, dphi in rad. This is exactly
    ``twist * dt`` for a twist that is constant over the period (the wheel
    rim speeds are then constant too, ``s = J twist``), so summing these
    increments gives the body-axis "positions" x, y, phi of eq. (1) whose
    backward difference is the body twist. It is *not* a world-frame
    displacement once the base turns: use :func:`integrate_pose` for that.
    """
    n = wheel_angle_delta.shape[0]
    for i in range(3):
        acc = 0.0
        for j in range(n):
            acc += rim_to_twist[i, j] * (wheel_radius * wheel_angle_delta[j])
        out[i] = acc


@njit
def integrate_pose(pose, increment):
    """Advance a world-frame pose (x, y, yaw) in place by a body-frame increment.

    Exact for a twist constant over the period (the SE(2) exponential): with
    ``dphi`` the yaw increment the body moves along a circular arc,

        [dX, dY] = R(yaw) V(dphi) [dx, dy],
        V = [[sin(dphi)/dphi, -(1 - cos(dphi))/dphi], [(1 - cos(dphi))/dphi, sin(dphi)/dphi]]

    with ``1 - cos(dphi) = 2 sin(dphi/2)^2`` (no cancellation) and the series of V
    for |dphi| < 1e-4 (truncation error below 1e-26).
    """
    x, y, yaw = se2_step(pose[0], pose[1], pose[2], increment[0], increment[1], increment[2])
    pose[0] = x
    pose[1] = y
    pose[2] = yaw


@njit_inline
def se2_step(x, y, yaw, dx, dy, dphi):
    """(x, y, yaw) advanced by the body-frame increment (dx, dy, dphi), see :func:`integrate_pose`."""
    if abs(dphi) < 1e-4:
        z2 = dphi * dphi
        s = 1.0 - z2 / 6.0 + z2 * z2 / 120.0          # sin(z)/z
        c = dphi * (0.5 - z2 / 24.0 + z2 * z2 / 720.0)  # (1 - cos z)/z
    else:
        s = math.sin(dphi) / dphi
        half = math.sin(0.5 * dphi)
        c = 2.0 * half * half / dphi
    lx = s * dx - c * dy
    ly = c * dx + s * dy
    cy = math.cos(yaw)
    sy = math.sin(yaw)
    return x + cy * lx - sy * ly, y + sy * lx + cy * ly, yaw + dphi


# --- a base on smart-wheel castor drives (ropod.plant.castor) ---
# Kinematics of a base on smart-wheel castor drives: wheel speeds and forces <-> body twist and wrench.
#
# The geometry is :mod:`ropod.plant.castor`'s: drive j at pivot ``r_j`` (body
# frame), pivot angle ``beta_j``, rolling direction ``u = (cos beta, sin beta)``,
# ``n = (-sin beta, cos beta)``, wheels ``s/2 = h`` either side of an axle that
# trails the pivot by ``e``. The tyres do not slip sideways, ``n . v_c = 0``, so
# a drive turns at ``w + beta' = n . v_p / e`` (``v_p = v + w z x r_j``, the
# pivot's velocity): the pivot follows the body twist. The wheels then roll at
#
#     left, right = (u -+ (h/e) n) . v_p
#
# linear in the body twist ``nu = (vx, vy, w)`` for the current pivot angles:
# ``q' = J(beta) nu``, ``J`` of shape (2N, 3), one row per wheel,
#
#     J_row = (a_x, a_y, r_x a_y - r_y a_x),   a = u -+ (h/e) n.
#
# By virtual work (``f . q' = W . nu`` for every twist the constraints allow)
# the body wrench of wheel forces ``f`` (N, forward) is ``W = J^T f``. A
# differential pair of forces on one drive swivels it; through the tyres'
# lateral constraint on the offset the swivel pushes the base sideways: 1 N of
# difference per wheel is ``2h/e`` = 7.75 N across (the ``h/e`` term), which is
# how a drive with no steering motor makes a force in any planar direction.
#
# Odometry: the twist from the wheel speeds is the least-squares
# ``nu = (J^T J)^-1 J^T q'`` (``J`` has full column rank unless all pivots
# coincide), exact when the wheels roll without slip.
#
# ``J^T`` maps wheel forces to the body wrench, but the base does not answer it
# with its own mass alone: a drive that must swivel carries its inertia about
# the pivot into the motion, ``J_p / e^2`` of mass sideways per drive
# (docs/theory.md, "The castor base").


@njit
def castor_rows(positions, angles, distance, offset, out):
    """``J(beta)`` into ``out`` (2N, 3), without allocation: :func:`castor_jacobian`'s rows."""
    lever = 0.5 * distance / offset
    for j in range(positions.shape[0]):
        c, s = math.cos(angles[j]), math.sin(angles[j])
        rx, ry = positions[j, 0], positions[j, 1]
        for side in range(2):
            sign = -1.0 if side == 0 else 1.0  # left, right
            ax, ay = c - sign * lever * s, s + sign * lever * c
            out[2 * j + side, 0] = ax
            out[2 * j + side, 1] = ay
            out[2 * j + side, 2] = rx * ay - ry * ax


@njit
def least_norm_rows(J, out):
    """``out = J (J^T J)^-1`` (n, 3), the least-norm wheel forces per body wrench, without
    allocation (the symmetric 3x3 ``J^T J`` inverted by its cofactors)."""
    g00 = g01 = g02 = g11 = g12 = g22 = 0.0
    for k in range(J.shape[0]):
        g00 += J[k, 0] * J[k, 0]
        g01 += J[k, 0] * J[k, 1]
        g02 += J[k, 0] * J[k, 2]
        g11 += J[k, 1] * J[k, 1]
        g12 += J[k, 1] * J[k, 2]
        g22 += J[k, 2] * J[k, 2]
    c00, c01, c02 = g11 * g22 - g12 * g12, g02 * g12 - g01 * g22, g01 * g12 - g02 * g11
    c11, c12, c22 = g00 * g22 - g02 * g02, g01 * g02 - g00 * g12, g00 * g11 - g01 * g01
    det = g00 * c00 + g01 * c01 + g02 * c02
    for k in range(J.shape[0]):
        a, b, c = J[k, 0], J[k, 1], J[k, 2]
        out[k, 0] = (a * c00 + b * c01 + c * c02) / det
        out[k, 1] = (a * c01 + b * c11 + c * c12) / det
        out[k, 2] = (a * c02 + b * c12 + c * c22) / det


def castor_jacobian(positions, angles, distance: float, offset: float) -> np.ndarray:
    """``J(beta)`` (2N, 3): wheel rolling speeds (m/s; left, right per drive) per body twist
    (m/s, m/s, rad/s) of drives at pivots ``positions`` ((N, 2), m, body frame), pivot
    angles ``angles`` (rad, N), wheels ``distance`` apart (m), axle ``offset`` behind the pivot (m)."""
    r = np.ascontiguousarray(positions, float)
    beta = np.ascontiguousarray(angles, float)
    if r.ndim != 2 or r.shape[1] != 2 or beta.shape != (len(r),) or not np.isfinite(beta).all():
        raise ParameterError(field="angles", value=angles, rule=f"must be {len(r)} finite pivot angles (rad)")
    rows = np.empty((2 * len(r), 3))
    castor_rows(r, beta, float(distance), float(offset), rows)
    return rows


def drive_positions(value) -> tuple:
    """``value`` as 1 to 8 finite pivot positions ((x, y) m, body frame), or ParameterError."""
    try:
        positions = tuple((float(x), float(y)) for x, y in value)
    except (TypeError, ValueError):
        raise ParameterError(field="positions", value=value, rule="must be pairs (x, y) in m, one per drive") from None
    if not 1 <= len(positions) <= 8 or not np.isfinite(positions).all():
        raise ParameterError(field="positions", value=value, rule="must be 1 to 8 finite pairs (m)")
    return positions


@dataclass(frozen=True)
class CastorGeometry(_WheelMatrices):
    """Layout of N smart-wheel castor drives (body frame, REP-103), at pivot angles ``angles``.

    positions: each drive's pivot axis ((x, y) m per drive); distance: between a drive's two
    wheels (m); offset: the axle behind the pivot axis (m, > 0); wheel_radius (m); angles: the
    pivots' angles (rad, relative to the base; 0: rolling along +x), where the matrices of
    :class:`_WheelMatrices` are evaluated (``J(beta)`` of :func:`castor_jacobian`, 2N wheels:
    left, right per drive). The layout a controller is configured with is the base's; its
    angles move every period (:meth:`at`, or the controller's pivot readings). No rollers:
    the tyres hold sideways, ``twist_to_roller`` is zero.
    """

    positions: tuple = ((0.25, 0.25), (-0.25, 0.25), (-0.25, -0.25), (0.25, -0.25))
    distance: float = 0.0775
    offset: float = 0.01
    wheel_radius: float = 0.052
    angles: tuple | None = None

    def __post_init__(self) -> None:
        positions = drive_positions(self.positions)
        object.__setattr__(self, "positions", positions)
        for name in ("distance", "offset", "wheel_radius"):
            value = check_finite(name, getattr(self, name))
            if value <= 0.0:
                raise ParameterError(field=name, value=value, rule="must be > 0 (m)")
            object.__setattr__(self, name, value)
        angles = (0.0,) * len(positions) if self.angles is None else _as_floats("angles", self.angles,
                                                                                  len(positions))
        object.__setattr__(self, "angles", angles)
        sv = np.linalg.svd(self._jacobian(), compute_uv=False)
        if not sv[-1] > RANK_TOLERANCE * sv[0]:
            raise ParameterError(field="positions", value=positions,
                                 rule="the drives must be able to produce every planar twist (J of rank 3)")

    def _jacobian(self) -> np.ndarray:
        return castor_jacobian(self.positions, self.angles, self.distance, self.offset)

    @property
    def n_drives(self) -> int:
        return len(self.positions)

    @cached_property
    def twist_to_roller(self) -> np.ndarray:
        """Zero (2N, 3): a castor drive has no rollers, its tyres hold sideways."""
        return _read_only(np.zeros((2 * len(self.positions), 3)))

    def at(self, angles) -> "CastorGeometry":
        """The same drives at pivot angles ``angles`` (rad)."""
        return CastorGeometry(self.positions, self.distance, self.offset, self.wheel_radius, tuple(angles))


class CastorOdometry:
    """Body-axis positions (m, m, rad) of a castor base from its wheel and pivot encoders.

    Per period the increment ``(J^T J)^-1 J^T r dtheta`` on ``J(beta)`` at the period's mid pivot
    angles (the castors turn within it): summed, the integrals of the body twist the controller
    expects (exact for a twist and pivot rates constant over the period). The first reading is
    the origin; pivot readings may wrap at +-pi. Allocates only its own buffers."""

    def __init__(self, geometry: CastorGeometry):
        if not isinstance(geometry, CastorGeometry):
            raise ParameterError(field="geometry", value=geometry, rule="must be a CastorGeometry")
        self.geometry = geometry
        n = geometry.n_drives
        self._positions = np.ascontiguousarray(geometry.positions, dtype=np.float64)
        self._J, self._F = np.zeros((2 * n, 3)), np.zeros((2 * n, 3))
        self._rim, self._pivots, self._mid, self._turn = np.zeros(2 * n), np.zeros(n), np.zeros(n), np.zeros(n)
        self.position = np.zeros(3)
        self._started = False

    def update(self, wheel_angle, pivots) -> np.ndarray:
        """Wheel angles (rad, 2N: left, right per drive) and pivot angles (rad, N) of this period:
        the body-axis positions (the odometry's own (3,) array, updated in place)."""
        g = self.geometry
        rim = g.wheel_radius * np.asarray(wheel_angle, dtype=np.float64)
        if self._started:
            np.add(pivots, self._pivots, out=self._mid)
            self._mid *= 0.5
            # a pivot encoder that wraps at +-pi: the midpoint of the short way round (a period
            # turns a castor far less than pi), pi from the plain mean
            np.subtract(pivots, self._pivots, out=self._turn)
            np.abs(self._turn, out=self._turn)
            if self._turn.max() > math.pi:
                self._mid[self._turn > math.pi] += math.pi
            castor_rows(self._positions, self._mid, g.distance, g.offset, self._J)
            least_norm_rows(self._J, self._F)
            self.position += self._F.T @ (rim - self._rim)  # (J^T J)^-1 J^T: the transpose of J (J^T J)^-1
        self._rim[:] = rim
        self._pivots[:] = pivots
        self._started = True
        return self.position


def angle_step(new, old):
    """``new - old`` the short way round (rad, in [-pi, pi)): a pivot encoder reads within +-pi,
    and a castor turns far less than pi between two readings."""
    return np.remainder(np.subtract(new, old) + math.pi, 2.0 * math.pi) - math.pi


def same_base(a, b) -> bool:
    """Whether two layouts are one base's: equal, or the same castor drives at any pivot angles."""
    if isinstance(a, CastorGeometry) and isinstance(b, CastorGeometry):
        return (a.positions, a.distance, a.offset, a.wheel_radius) == (b.positions, b.distance, b.offset,
                                                                        b.wheel_radius)
    return a == b


def castor_body_twist(positions, angles, distance: float, offset: float, wheel_speeds) -> np.ndarray:
    """Body twist (m/s, m/s, rad/s) of wheel rolling speeds (m/s, (N, 2)) by least squares
    (:func:`castor_jacobian`'s arguments)."""
    jac = castor_jacobian(positions, angles, distance, offset)
    q = np.asarray(wheel_speeds, float).reshape(-1)
    if q.shape != (jac.shape[0],) or not np.isfinite(q).all():
        raise ParameterError(field="wheel_speeds", value=wheel_speeds,
                             rule=f"must be {jac.shape[0]} finite speeds (m/s)")
    return np.linalg.lstsq(jac, q, rcond=None)[0]

__all__ = [
    "CastorGeometry",
    "CastorOdometry",
    "angle_step",
    "castor_body_twist",
    "castor_jacobian",
    "castor_rows",
    "drive_positions",
    "least_norm_rows",
    "same_base",
    "DEFAULT_CENTRE_DISTANCE",
    "DEFAULT_MOUNTING_ANGLES",
    "DEFAULT_WHEEL_RADIUS",
    "OmniGeometry",
    "body_increment",
    "integrate_pose",
    "se2_step",
    "matvec",
]
