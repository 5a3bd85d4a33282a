"""Kinematics of a base on smart-wheel castor drives: wheel speeds and forces <-> body twist and wrench.

The geometry is :mod:`ropod.plant.castor`'s: drive j at pivot ``r_j`` (body
frame), pivot angle ``beta_j``, rolling direction ``u = (cos beta, sin beta)``,
``n = (-sin beta, cos beta)``, wheels ``s/2 = h`` either side of an axle that
trails the pivot by ``e``. The tyres do not slip sideways, ``n . v_c = 0``, so
a drive turns at ``w + beta' = n . v_p / e`` (``v_p = v + w z x r_j``, the
pivot's velocity): the pivot follows the body twist. The wheels then roll at

    left, right = (u -+ (h/e) n) . v_p

linear in the body twist ``nu = (vx, vy, w)`` for the current pivot angles:
``q' = J(beta) nu``, ``J`` of shape (2N, 3), one row per wheel,

    J_row = (a_x, a_y, r_x a_y - r_y a_x),   a = u -+ (h/e) n.

By virtual work (``f . q' = W . nu`` for every twist the constraints allow)
the body wrench of wheel forces ``f`` (N, forward) is ``W = J^T f``. A
differential pair of forces on one drive swivels it; through the tyres'
lateral constraint on the offset the swivel pushes the base sideways: 1 N of
difference per wheel is ``2h/e`` = 7.75 N across (the ``h/e`` term), which is
how a drive with no steering motor makes a force in any planar direction.

Odometry: the twist from the wheel speeds is the least-squares
``nu = (J^T J)^-1 J^T q'`` (``J`` has full column rank unless all pivots
coincide), exact when the wheels roll without slip.

``J^T`` maps wheel forces to the body wrench, but the base does not answer it
with its own mass alone: a drive that must swivel carries its inertia about
the pivot into the motion, ``J_p / e^2`` of mass sideways per drive
(docs/theory.md, "The castor base").
"""

from __future__ import annotations

import numpy as np

from .params import ParameterError
from .plant.castor import CastorBase


def castor_jacobian(base: CastorBase, angles) -> np.ndarray:
    """``J(beta)`` (2N, 3): wheel rolling speeds (m/s; left, right per drive) per body twist
    (m/s, m/s, rad/s), for pivot angles ``angles`` (rad, N)."""
    beta = np.asarray(angles, float)
    n_drives = len(base.positions)
    if beta.shape != (n_drives,) or not np.isfinite(beta).all():
        raise ParameterError(field="angles", value=angles, rule=f"must be {n_drives} finite pivot angles (rad)")
    r = np.array(base.positions)
    u = np.stack([np.cos(beta), np.sin(beta)], axis=1)
    n = np.stack([-np.sin(beta), np.cos(beta)], axis=1)
    lever = base.distance / 2 / base.offset
    rows = np.empty((2 * n_drives, 3))
    for side, sign in ((0, -1.0), (1, 1.0)):
        a = u + sign * lever * n
        rows[side::2, 0] = a[:, 0]
        rows[side::2, 1] = a[:, 1]
        rows[side::2, 2] = r[:, 0] * a[:, 1] - r[:, 1] * a[:, 0]
    return rows


def body_twist(base: CastorBase, angles, wheel_speeds) -> np.ndarray:
    """Body twist (m/s, m/s, rad/s) of wheel rolling speeds (m/s, (N, 2)) by least squares."""
    jac = castor_jacobian(base, angles)
    q = np.asarray(wheel_speeds, float).reshape(-1)
    if q.shape != (jac.shape[0],) or not np.isfinite(q).all():
        raise ParameterError(field="wheel_speeds", value=wheel_speeds,
                             rule=f"must be {jac.shape[0]} finite speeds (m/s)")
    return np.linalg.lstsq(jac, q, rcond=None)[0]


__all__ = ["body_twist", "castor_jacobian"]
