"""The controller on a castor base: the wheels' rows follow the pivot angles.

On smart-wheel castor drives (:class:`ropod.kinematics.CastorGeometry`) a wheel's
rolling direction turns with its pivot, so the rows the kernel reads per wheel,
``J_j(beta)`` (rim speed per body twist) and ``J (J^T J)^-1`` (least-norm force per
wrench), and (W1)'s body damping ``J^T diag(d_n) J`` and per-axis levels change every period. Each
update writes them from that period's pivot encoder readings before the kernel
runs: the per-wheel friction (W1) is then the rolling friction of the wheels as
they are turned now (the thesis's open point: friction that depends on the
castors' orientation), and the allocation and its wheel limits act on the wheels
as they are. The pivots' own inertia (``J_p / e^2`` of mass sideways per drive
while it swivels, docs/theory.md "The castor base") is not in the nominal: the
base then feels heavier than nominal while its castors swing round, the stable
side of eq. (20).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit_kernel
from ..kinematics import CastorGeometry, castor_rows, least_norm_rows


@njit_kernel
def castor_wheels(W, P, positions, angles, distance, offset, damping, J, F):
    """Write the wheel records ``W`` (twist_to_rim, wrench_to_force) and (W1)'s body terms of the
    parameters ``P[0]`` (damping matrix ``J^T diag(damping) J``, its diagonal per axis, the per-axis
    power-equivalent Coulomb levels ``sum_j c_n,j |J_ji|``) for pivot ``angles`` (rad);
    ``damping`` (N s/m) per wheel; ``J``, ``F`` (2N, 3) scratch. Allocates nothing. Returns False
    (and writes nothing) if an angle is not finite."""
    for j in range(angles.shape[0]):
        if not math.isfinite(angles[j]):
            return False
    castor_rows(positions, angles, distance, offset, J)
    least_norm_rows(J, F)
    n = J.shape[0]
    for k in range(n):
        for i in range(3):
            W[k].twist_to_rim[i] = J[k, i]
            W[k].wrench_to_force[i] = F[k, i]
    p = P[0]
    for a in range(3):
        level = 0.0
        for k in range(n):
            level += W[k].coulomb_nominal * abs(J[k, a])
        p.coulomb_nominal[a] = level  # (W1)'s power-equivalent level (the fades' target)
        for b in range(3):
            acc = 0.0
            for k in range(n):
                acc += J[k, a] * damping[k] * J[k, b]
            p.damping_cross[a, b] = acc
        p.damping_nominal[a] = p.damping_cross[a, a]  # the law reads the diagonal per axis
    return True


class CastorRows:
    """What :func:`castor_wheels` needs of a castor layout, as the arrays it takes."""

    def __init__(self, geometry: CastorGeometry, damping):
        self.n_drives = geometry.n_drives
        self.positions = np.ascontiguousarray(geometry.positions, dtype=np.float64)
        self.distance, self.offset = float(geometry.distance), float(geometry.offset)
        self.damping = np.ascontiguousarray(damping, dtype=np.float64)
        self.J = np.zeros((2 * self.n_drives, 3))
        self.F = np.zeros((2 * self.n_drives, 3))
        self.angles = np.zeros(self.n_drives)


__all__ = ["CastorRows", "castor_wheels"]
