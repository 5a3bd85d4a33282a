"""The controller's nominal base with friction and damping per wheel (issue 6).

The thesis's nominal model is eq. (1) axis by axis: ``D_n v + F_c,n sgn(v)``
on x, y and phi separately. On an omni-wheel base the friction lives in the
wheels, along each wheel's drive direction, and reaches the body through the
kinematics (rows ``J_j`` of :attr:`OmniGeometry.twist_to_rim`):

    Phi_n(nu) = J^T (D_n,w J nu + c_n sgn_eps(J nu)) + L^T D_r,n L nu        (W1)

with ``c_n`` and ``D_n,w = diag(d_n)`` per wheel, ``D_r,n`` the rollers'
viscous damping across the drives and ``sgn_eps`` the sign softened to a
ramp over a rim-speed deadband (:func:`ropod.observer.friction_sign`). Used
in the observer's nominal model *and* in the law's compensation, (W1) makes
a torque that uneven wheels give a translation part of the prediction rather
than of the estimated push, and its friction power ``sum_j c_n,j |s_j|``
never exceeds the real one when ``c_n,j <= c_r,j`` on every wheel (the
per-axis model's ``sum_i F_c,n,i |v_i|`` exceeds it whenever the base
translates and turns at once: see docs/theory.md).

Inputs: the wheel layout (any number n >= 3 of wheels) and per-wheel levels.
Output: the controller kernel's wheel records
(:meth:`ControllerConfig.wheel_table`) and body damping matrix
(:meth:`ControllerConfig.kernel_params`), and the per-axis equivalent levels
for the design checks of eqs. (20)/(34). No state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..kinematics import CastorGeometry, OmniGeometry
from ..params import ParameterError, check_nonnegative, check_positive


def _per_wheel(name: str, value, n_wheels: int) -> tuple[float, ...]:
    if isinstance(value, (int, float, np.integer, np.floating)):
        value = (value,) * n_wheels
    try:
        values = tuple(value)
    except TypeError:
        raise ParameterError(f"{name} = {value!r}: must be a number or {n_wheels} numbers") from None
    if len(values) != n_wheels:
        raise ParameterError(f"{name} = {value!r}: must have {n_wheels} values, one per wheel")
    return tuple(check_nonnegative(f"{name}[{j}]", v) for j, v in enumerate(values))


@dataclass(frozen=True)
class WheelNominal:
    """Nominal friction and damping per wheel, eq. (W1) of the module docstring.

    coulomb: c_n,j, Coulomb friction along wheel j's drive (N), >= 0; one
        number for all wheels or one per wheel.
    damping: d_n,j, viscous damping along the drive (N s/m), >= 0.
    roller_damping: d_r,n,j, viscous damping across the drive (N s/m), >= 0.
    geometry: the wheel layout (any number of wheels; the values per wheel follow it). On
        a castor base (:class:`~ropod.kinematics.CastorGeometry`) the rows ``J_j`` are the
        castor Jacobian's at the current pivot angles (the controller refreshes them).
    deadband: rim speed (m/s) below which sgn(s_j) is a linear ramp, > 0:
        0.01 m/s, the controller's translational friction deadband (one
        encoder count per period is 0.046 m/s of rim speed; the ramp keeps
        a flickering wheel's compensation proportional, as per axis).
    release: a wheel at rest (|s_j| below the deadband) while the base
        translates is compensated along the sign of its translational rim
        speed, (W2); False: only moving wheels are compensated.
    """

    coulomb: float | tuple[float, ...]
    damping: float | tuple[float, ...] = 0.0
    roller_damping: float | tuple[float, ...] = 0.0
    geometry: OmniGeometry | CastorGeometry = field(default_factory=OmniGeometry)
    deadband: float = 0.01
    release: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.geometry, (OmniGeometry, CastorGeometry)):
            raise ParameterError(f"geometry = {self.geometry!r}: must be an OmniGeometry or a CastorGeometry")
        for name in ("coulomb", "damping", "roller_damping"):
            object.__setattr__(self, name, _per_wheel(name, getattr(self, name), self.geometry.n_wheels))
        object.__setattr__(self, "deadband", check_positive("deadband", self.deadband))
        if not isinstance(self.release, (bool, np.bool_)):
            raise ParameterError(f"release = {self.release!r}: must be True or False")
        object.__setattr__(self, "release", bool(self.release))

    @property
    def body_damping(self) -> np.ndarray:
        """J^T diag(d_n) J + L^T diag(d_r,n) L (3x3): the viscous part of (W1), wrench = this @ nu."""
        J = np.asarray(self.geometry.twist_to_rim)
        L = np.asarray(self.geometry.twist_to_roller)
        return J.T @ np.diag(self.damping) @ J + L.T @ np.diag(self.roller_damping) @ L

    @property
    def equivalent_coulomb(self) -> np.ndarray:
        """Per-axis power-equivalent levels sum_j c_n,j |J_j e_i| (N, N, N m).

        (W1)'s friction power at unit speed along axis i: what a per-axis model
        would need on that axis to dissipate the same, used for the design
        checks of eq. (34) and the speed fade.
        """
        return np.abs(np.asarray(self.geometry.twist_to_rim)).T @ np.asarray(self.coulomb)

    def friction_wrench(self, twist) -> np.ndarray:
        """(W1) for body twists (..., 3): the nominal friction and damping wrench (N, N, N m)."""
        nu = np.asarray(twist, dtype=float)
        J = np.asarray(self.geometry.twist_to_rim)
        s = nu @ J.T
        sgn = np.clip(s / self.deadband, -1.0, 1.0)
        return (sgn * np.asarray(self.coulomb)) @ J + nu @ self.body_damping.T


__all__ = ["WheelNominal"]
