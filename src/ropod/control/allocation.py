"""Wrench allocation: body wrench -> wheel forces within the motor force and power limits.

Inputs per period: the commanded body wrench (Fx, Fy, Mz) in N, N, N m
(``base_link``, REP-103) and the current wheel rim speeds (m/s). Output: the
wheel forces (N, along each wheel's drive direction) and a saturation report.
No state.

The unlimited forces are the least-norm split ``f0 = J (J^T J)^-1 w`` (see
:mod:`ropod.kinematics`). Each wheel i may deliver at most ``max_force``
along its drive direction (103 N on the TURTLE, Section VII-B) and at most
``max_power`` of mechanical power ``|f_i s_i|`` at its rim speed ``s_i``
(Section II-B: "the maximum power output should not exceed their maximum
rating"). When a wheel would exceed either, the *whole* wrench is scaled by
one common factor

    scale = min(1, min_i max_force / |f0_i|, min_i max_power / |f0_i s_i|)

so that ``f = scale f0`` and the applied wrench ``J^T f = scale w`` keeps the
commanded direction in wrench space exactly (the allocation is linear).
This is the largest factor in [0, 1] meeting every limit: each bound is
linear in the factor and the binding wheel sits exactly on its limit. A
saturated factor is shrunk by ``SAFETY_ULPS`` units of rounding (about
1.8e-15 relative) so that the limits also hold after the floating-point
products, not only in exact arithmetic.

Safe state: a non-finite wrench or rim speed (or unlimited forces that
overflow) gives zero forces, ``scale = 0`` and ``Limit.NONFINITE``: zero force
is the state of a holonomic base on free wheels that cannot hurt anyone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .._jit import njit, njit_inline
from ..kinematics import OmniGeometry
from ..params import ParameterError

# Section VII-B: "Each omni-directional wheel is capable of delivering a
# maximum of 103N of force in its longitudinal direction."
MAX_WHEEL_FORCE = 103.0
# Assumed: the thesis requires a power limit (Section II-B) but gives no
# rating. 150 W is the smallest round rating that lets every wheel deliver its
# full 103 N up to the 1.4 m/s walking speed of Section II-B (103 N x 1.4 m/s
# = 144.2 W), so the power limit only bites above walking speed, where the aid
# fades out anyway (Section IX-A).
MAX_WHEEL_POWER = 150.0



class Limit(IntEnum):
    """What the allocation did to the commanded wrench (``Allocation.reason``: the name in lower case)."""

    NONE = 0       # commanded wrench passed unchanged (scale = 1)
    FORCE = 1      # scaled: a wheel's force limit binds
    POWER = 2      # scaled: a wheel's power limit binds
    NONFINITE = 3  # non-finite input or overflow: zero forces (safe state)


SAFETY_ULPS = 8.0
_SHRINK = 1.0 - SAFETY_ULPS * 2.0 ** -52


@dataclass(frozen=True)
class WheelLimits:
    """Actuation limits of each wheel motor (the same for every wheel).

    max_force: N, > 0, finite: largest force along the drive direction
        (103 N, Section VII-B).
    max_power: W, > 0 (``math.inf`` disables it): largest mechanical power
        ``|force x rim speed|`` per motor. Default 150 W is an assumption
        (the thesis gives no rating; see ``MAX_WHEEL_POWER``). It is applied
        instantaneously every period, which is conservative for a
        *continuous* (thermal, time-averaged) rating; the copper losses of
        force at standstill are bounded by ``max_force``, not by this.
    """

    max_force: float = MAX_WHEEL_FORCE
    max_power: float = MAX_WHEEL_POWER

    def __post_init__(self) -> None:
        for name in ("max_force", "max_power"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ParameterError(f"{name} = {value!r}: must be a real number") from None
            if math.isnan(value) or not value > 0.0:
                raise ParameterError(f"{name} = {value!r}: must be > 0")
            object.__setattr__(self, name, value)
        if math.isinf(self.max_force):
            raise ParameterError(f"max_force = {self.max_force!r}: must be finite")


@njit_inline
def allocate_wrench(wrench_to_force, max_force, max_power, wrench, rim_speed, forces):
    """Wheel forces for one commanded wrench; returns (scale, limit code, binding wheel).

    wrench_to_force: (n, 3) least-norm map J (J^T J)^-1.
    max_force (N), max_power (W, may be inf): per-wheel limits.
    wrench: (3,) commanded Fx, Fy (N), Mz (N m); rim_speed: (n,) m/s.
    forces: (n,) output, N along the drive directions, written in place.
    The binding wheel is -1 when nothing binds.
    """
    n = wrench_to_force.shape[0]
    ok = math.isfinite(wrench[0]) and math.isfinite(wrench[1]) and math.isfinite(wrench[2])
    for i in range(n):
        ok = ok and math.isfinite(rim_speed[i])
    if not ok:
        for i in range(n):
            forces[i] = 0.0
        return 0.0, Limit.NONFINITE, -1
    scale = 1.0
    code = Limit.NONE
    wheel = -1
    for i in range(n):
        # f0_i = sum_j A_ij w_j  (least-norm allocation)
        f0 = (wrench_to_force[i, 0] * wrench[0] + wrench_to_force[i, 1] * wrench[1]
              + wrench_to_force[i, 2] * wrench[2])
        if not math.isfinite(f0):
            for k in range(n):
                forces[k] = 0.0
            return 0.0, Limit.NONFINITE, -1
        forces[i] = f0
        magnitude = abs(f0)
        # |scale f0_i| <= max_force
        if magnitude * scale > max_force:
            scale = max_force / magnitude
            code = Limit.FORCE
            wheel = i
        # |scale f0_i s_i| <= max_power
        power = magnitude * abs(rim_speed[i])
        if power * scale > max_power:
            scale = max_power / power
            code = Limit.POWER
            wheel = i
    if code != Limit.NONE:
        scale *= _SHRINK
        for i in range(n):
            forces[i] *= scale
    return scale, code, wheel


@njit
def allocate_batch(wrench_to_force, max_force, max_power, wrench, rim_speed,
                   forces, scale, code, wheel):
    """:func:`allocate_wrench` over a batch: wrench (N, 3), rim_speed (N, n) -> forces (N, n), ..."""
    for k in range(wrench.shape[0]):
        s, c, w = allocate_wrench(wrench_to_force, max_force, max_power, wrench[k],
                                  rim_speed[k], forces[k])
        scale[k] = s
        code[k] = c
        wheel[k] = w


@dataclass(frozen=True)
class Allocation:
    """Result of :func:`allocate` (scalars for one wrench, arrays for a batch).

    forces: wheel forces (..., n), N along the drive directions.
    wrench: the wrench they produce (..., 3), ``scale x`` the commanded one.
    scale: common factor in [0, 1] applied to the commanded wrench.
    limit: ``Limit.NONE`` / ``Limit.FORCE`` / ``Limit.POWER`` / ``Limit.NONFINITE``.
    wheel: index of the wheel whose limit binds, -1 if none.
    """

    forces: np.ndarray
    wrench: np.ndarray
    scale: float | np.ndarray
    limit: int | np.ndarray
    wheel: int | np.ndarray

    @property
    def saturated(self):
        """True where the commanded wrench was not passed unchanged."""
        return np.asarray(self.limit) != Limit.NONE if np.ndim(self.limit) else self.limit != Limit.NONE

    @property
    def reason(self) -> str | list[str]:
        if np.ndim(self.limit):
            return [Limit(int(c)).name.lower() for c in np.ravel(self.limit)]
        return Limit(int(self.limit)).name.lower()


def allocate(geometry: OmniGeometry, limits: WheelLimits, wrench, rim_speed=None) -> Allocation:
    """Wheel forces for commanded body wrenches within the wheel limits.

    wrench: (3,) or (N, 3) Fx, Fy (N), Mz (N m) in ``base_link``.
    rim_speed: current wheel rim speeds (n,) or (N, n), m/s
        (``geometry.rim_speeds(twist)``); ``None`` means at rest (no power
        limit binds).
    """
    if not isinstance(geometry, OmniGeometry):
        raise ParameterError(f"geometry = {geometry!r}: must be an OmniGeometry")
    if not isinstance(limits, WheelLimits):
        raise ParameterError(f"limits = {limits!r}: must be a WheelLimits")
    n = geometry.n_wheels
    w = np.asarray(wrench, dtype=np.float64)
    single = w.ndim == 1
    if w.shape[-1:] != (3,) or w.ndim > 2:
        raise ParameterError(f"wrench shape {w.shape}: must be (3,) or (N, 3)")
    w2 = np.ascontiguousarray(np.atleast_2d(w))
    if rim_speed is None:
        s2 = np.zeros((w2.shape[0], n))
    else:
        s = np.asarray(rim_speed, dtype=np.float64)
        if s.shape not in ((n,), (w2.shape[0], n)):
            raise ParameterError(
                f"rim_speed shape {s.shape}: must be ({n},) or ({w2.shape[0]}, {n})")
        s2 = np.ascontiguousarray(np.broadcast_to(s, (w2.shape[0], n)))
    m = w2.shape[0]
    forces = np.empty((m, n))
    scale = np.empty(m)
    code = np.empty(m, dtype=np.int64)
    wheel = np.empty(m, dtype=np.int64)
    allocate_batch(geometry.wrench_to_force, limits.max_force, limits.max_power, w2, s2,
                   forces, scale, code, wheel)
    applied = forces @ geometry.force_to_wrench.T
    if single:
        return Allocation(forces[0], applied[0], float(scale[0]), int(code[0]), int(wheel[0]))
    return Allocation(forces, applied, scale, code, wheel)


__all__ = [
    "Allocation",
    "Limit",
    "MAX_WHEEL_FORCE",
    "MAX_WHEEL_POWER",
    "SAFETY_ULPS",
    "WheelLimits",
    "allocate",
    "allocate_batch",
    "allocate_wrench",
]
