"""Assistance schedule (Section IX): aid fades out above walking speed.

Section IX-A moves the desired mass, damping and friction towards the nominal
ones along a half cosine of the speed, so the aid fades to zero between a
lower and an upper speed:

    alpha(v) = 1                                      v <= v_lo
             = (1 + cos(pi (v - v_lo) / (v_hi - v_lo))) / 2
             = 0                                      v >= v_hi
    X_d(alpha) = X_n + alpha (X_d - X_n)   for X = M, D, F_c

Linear interpolation is what makes the *aid* follow the half cosine: with the
observer in steady state (Q = 1), the force of eq. (5) is eq. (4),
F = (M_n - M_d) a + (D_n - D_d) v + F_c,n - F_c,d, linear in the desired
parameters, so F(alpha) = alpha F(1) exactly. At alpha = 0 every gain of (5)
vanishes ("all the impedance gains go to zero", Section IX-A).

Force feedback has one knob: its steady-state aid K/(1 + K) (F_n v + F_c,n)
fades the same way with K(alpha) = alpha K / (1 + K - alpha K).

Speed on a holonomic base is the norm of the planar velocity (vx, vy), so the
fade does not depend on the heading. The yaw-rate fade (same half cosine of |w|)
acts on every axis: when the base turns, the wheels' rim speeds mix and the
per-axis model the aid is built on over-compensates friction (docs/safety.md).
Section IX-B, the acceleration limit, lives in the observer
(``ropod.observer.saturate_norm``): the planar acceleration the observer uses
is limited in norm, direction kept.

The sustain rule (:func:`sustain_factor`): the aid never sustains a motion the
estimated push does not ask for. On the felt base (2) the push the friction sees,
F_dist - M_d e'', has the power D_d e'^2 + F_c,d |e'| >= F_c,d |e'|; so
w = (F_hat - M_d a) . e' / sum F_c,d |e'| (compliant axes, e' = v - v_ref) is >= 1
whenever the base behaves as the felt one (pushed, held, eased off or coasting),
and below 1 when it keeps moving that the push and its own slowing down do not
explain. The aid of x and y fades out along a half cosine as w falls through the
rule's (upper, lower), (1.0, 0.6) by default: full aid where the felt base's
identity w >= 1 holds.

Friction along the twist (``ControllerConfig.twist_friction``, in
``control/step.py`` ``nominal_friction``): the nominal Coulomb friction
F_c,n,i s_i with s the gradient of the 4-norm of u = v / deadband,
s_i = u_i^3 / |u|_4^3 (the ramp u inside), instead of sgn(v_i) per axis. Along
one axis the two agree; off-axis the per-axis sum is the largest convex friction
the axes' levels allow and over-compensates whenever the rim speeds mix.

The wheel ceiling (:func:`wheel_ceiling_levels`, ``control/step.py``
``wheel_ceiling``): the twist friction never claims more power than wheels at
the least levels that carry every axis' nominal level would dissipate,
sum_j c_j |J_j v| with c the least-norm levels >= 0 with sum_j c_j |J_ji| >=
F_c,n,i. Along each axis the ceiling is at or above the axis' level (nothing
changes there); in a pivot about wheels whose rims are at rest, those wheels
dissipate nothing and the ceiling takes out what the twist claimed for them
(docs/safety.md).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize

from .._jit import njit_inline


@njit_inline
def fade(speed, lower, upper):
    """Half-cosine aid factor in [0, 1] of ``speed`` (>= 0) between ``lower`` and ``upper``."""
    if speed <= lower:
        return 1.0
    if speed >= upper:
        return 0.0
    return 0.5 * (1.0 + math.cos(math.pi * (speed - lower) / (upper - lower)))


@njit_inline
def faded(nominal, desired, alpha):
    """A desired parameter moved towards the nominal one: X_n + alpha (X_d - X_n)."""
    return nominal + alpha * (desired - nominal)


@njit_inline
def faded_force_gain(gain, alpha):
    """K(alpha) with K(alpha)/(1 + K(alpha)) = alpha K/(1 + K): force feedback's steady aid times alpha."""
    return alpha * gain / (1.0 + gain - alpha * gain)


@njit_inline
def sustain_factor(ratio, lower, upper):
    """The sustain rule: 0 at or below ``lower``, 1 at or above ``upper``, a half cosine between.

    ``ratio``: the estimated push's power over the felt Coulomb friction's (dimensionless).
    """
    if ratio >= upper:
        return 1.0
    if ratio <= lower:
        return 0.0
    return 0.5 * (1.0 - math.cos(math.pi * (ratio - lower) / (upper - lower)))


def wheel_ceiling_levels(twist_to_rim, coulomb) -> np.ndarray:
    """The wheel ceiling's levels c (N per wheel): the least-norm c >= 0 whose friction along
    every axis, sum_j c_j |J_ji|, is at least the nominal level ``coulomb`` (N, N, N m).

    twist_to_rim: (n_wheels, 3) rows J_j. The levels are raised by the last rounding so that
    every axis' constraint holds with a margin of 1e-12 (the ceiling then never acts on a motion
    along an axis, whatever the kernel's rounding of the rim speeds).
    """
    A = np.abs(np.asarray(twist_to_rim, dtype=float)).T
    F = np.asarray(coulomb, dtype=float)
    used = A.sum(axis=1) > 0.0
    start = np.full(A.shape[1], F.max() / max(A.sum(axis=0).min(), 1e-12))
    result = minimize(lambda c: c @ c, start, jac=lambda c: 2.0 * c, method="SLSQP",
                      bounds=[(0.0, None)] * A.shape[1],
                      constraints=[{"type": "ineq", "fun": lambda c: A[used] @ c - F[used], "jac": lambda c: A[used]}],
                      options={"ftol": 1e-14, "maxiter": 200})
    c = np.maximum(result.x, 0.0)
    carried = A[used] @ c
    shortfall = np.max(F[used] / np.where(carried > 0.0, carried, np.inf), initial=1.0)
    return c * (max(1.0, shortfall) * (1.0 + 1e-12))
