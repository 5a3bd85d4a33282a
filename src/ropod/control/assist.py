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
explain. The push's power is first reduced by the friction power the per-axis model
claims beyond :func:`friction_floor`, the least the wheels must dissipate (with nobody
pushing the estimated push can be that large): a base nobody pushes has w <= 0. The
aid of x and y fades out along a half cosine as w falls through the rule's (upper, lower).

Friction along the twist (``ControllerConfig.twist_friction``, in
``control/controller.py`` ``nominal_friction``): the nominal Coulomb friction
F_c,n,i s_i with s the gradient of the 4-norm of u = v / deadband,
s_i = u_i^3 / |u|_4^3 (the ramp u inside), instead of sgn(v_i) per axis. Along
one axis the two agree; off-axis the per-axis sum is the largest convex friction
the axes' levels allow and over-compensates whenever the rim speeds mix.
"""

from __future__ import annotations

import math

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
def _det3(a00, a01, a02, a10, a11, a12, a20, a21, a22):
    return a00 * (a11 * a22 - a12 * a21) - a01 * (a10 * a22 - a12 * a20) + a02 * (a10 * a21 - a11 * a20)


@njit_inline
def _row(twist_to_rim, k, c):
    """Constraint k of the dual below, column c: -lam_k >= ... for k < 3, else wheel k - 3's |J_j|."""
    if k < 3:
        return -1.0 if c == k else 0.0
    return abs(twist_to_rim[k - 3, c])


@njit_inline
def _rhs(twist_to_rim, k, v0, v1, v2):
    if k < 3:
        return 0.0
    j = k - 3
    return abs(twist_to_rim[j, 0] * v0 + twist_to_rim[j, 1] * v1 + twist_to_rim[j, 2] * v2)


@njit_inline
def friction_floor(level0, level1, level2, twist_to_rim, v0, v1, v2):
    """The least Coulomb friction power (W) a base of omni wheels can have at the twist v
    (m/s, m/s, rad/s) when each axis' friction is at least its level (N, N, N m):

        P_min(v) = min { sum_j c_j |J_j v| : c >= 0, sum_j c_j |J_ji| >= level_i (each axis i) }
                 = max { level . lam : lam >= 0, sum_i |J_ji| lam_i <= |J_j v| (each wheel j) }

    (linear-programming duality; the dual's optimum is at a vertex of its n_wheels + 3
    constraints, all searched: 20 3x3 solves for three wheels). Along axis i alone
    P_min = level_i |v_i|, the per-axis model exact; a base pivoting about wheels at
    rest can dissipate nothing in them, and P_min is what the moving wheels must take.
    ``twist_to_rim`` (n_wheels, 3): rows J_j.
    """
    k = twist_to_rim.shape[0] + 3
    best = 0.0  # lam = 0 is feasible
    for a in range(k):
        for b in range(a + 1, k):
            for c in range(b + 1, k):
                a0, a1, a2 = _row(twist_to_rim, a, 0), _row(twist_to_rim, a, 1), _row(twist_to_rim, a, 2)
                b0, b1, b2 = _row(twist_to_rim, b, 0), _row(twist_to_rim, b, 1), _row(twist_to_rim, b, 2)
                c0, c1, c2 = _row(twist_to_rim, c, 0), _row(twist_to_rim, c, 1), _row(twist_to_rim, c, 2)
                det = _det3(a0, a1, a2, b0, b1, b2, c0, c1, c2)
                if abs(det) < 1e-12:
                    continue
                ra, rb, rc = (_rhs(twist_to_rim, a, v0, v1, v2), _rhs(twist_to_rim, b, v0, v1, v2),
                              _rhs(twist_to_rim, c, v0, v1, v2))
                # Cramer's rule: the vertex where constraints a, b, c are active
                lam0 = _det3(ra, a1, a2, rb, b1, b2, rc, c1, c2) / det
                lam1 = _det3(a0, ra, a2, b0, rb, b2, c0, rc, c2) / det
                lam2 = _det3(a0, a1, ra, b0, b1, rb, c0, c1, rc) / det
                feasible = True
                for r in range(k):
                    lhs = (_row(twist_to_rim, r, 0) * lam0 + _row(twist_to_rim, r, 1) * lam1
                           + _row(twist_to_rim, r, 2) * lam2)
                    rr = _rhs(twist_to_rim, r, v0, v1, v2)
                    if lhs > rr + 1e-9 * (1.0 + rr):
                        feasible = False
                        break
                if feasible:
                    best = max(best, level0 * lam0 + level1 * lam1 + level2 * lam2)
    return best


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
