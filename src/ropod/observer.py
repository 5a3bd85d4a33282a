"""Discrete disturbance observer (Section V), fed by encoder positions and the commanded force.

Continuous form (Fig. 5 without its feedback loop, eq. 14, plus the nominal
Coulomb friction of eq. 1):

    F_hat = Q(s) [ (M_n s^2 + D_n s) x + F_c,n sign(v) - F_in ],   Q(s) = (g / (s + g))^n

The encoder velocity first passes a first-order low-pass L(s) (pole
``a_v``; ``a_v = 0`` disables it), which keeps one-count encoder flicker from
being differentiated into force spikes. So that the estimate stays exact, the
same L is applied to the force path: the observer's effective filter is
Q(s) L(s), still of unit DC gain.

Discrete form used here, with the backward difference D(z) = (z - 1) / (T z)
(the velocity an encoder gives, v[k] = (x[k] - x[k-1]) / T) and each filter
stage discretised with its pole matched, ``Q_1(z) = (1 - a) z / (z - a)``,
``a = exp(-g T)`` (unit DC gain, no added delay):

    F_hat = Q_1(z)^n L(z) [ (M_n D(z)^2 + D_n D(z)) x + F_c,n sgn(v) - F_in ]

The inertial term is computed as a filtered derivative without a second
difference: ``Q_1(z) D(z) v = c (v - Q_1(z) v)`` with ``c = (1 - a) / (a T)``
(which tends to g as T -> 0), so the observer state is only the filter
stages. Because the discrete operators have unit gain at z = 1 the estimate is
exact in steady state for constant velocity or constant acceleration.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit_inline
from .params import ObserverParams, check_positive

MAX_ORDER = ObserverParams.MAX_ORDER
# The observer's state, per axis x, y, phi: fields of its owner's state record (the
# controller's, ropod.control.records.STATE), which :func:`observer_axis_step` reads by name.
# Stage j of each chain of up to MAX_ORDER stages of Q; units of the quantity filtered.
OBSERVER_FIELDS = (
    ("q_vel", np.float64, (3, MAX_ORDER)),    # Q_1^(j+1) v (m/s, m/s, rad/s)
    ("q_acc", np.float64, (3, MAX_ORDER)),    # Q_1^(j+1) D v (m/s^2, ...; stage 0 unused: c (v - Q_1 v))
    ("q_force", np.float64, (3, MAX_ORDER)),  # Q_1^(j+1) L (F_c,n sgn(v) - F_in) (N, N, N m)
    ("l_force", np.float64, (3,)),            # L (F_c,n sgn(v) - F_in) (N, N, N m)
)


def filter_pole(observer: ObserverParams, dt: float) -> float:
    """Discrete pole a = exp(-g T) of one stage of Q."""
    check_positive("dt", dt)
    return math.exp(-observer.g * dt)


def derivative_gain(observer: ObserverParams, dt: float) -> float:
    """c = (1 - a) / (a T): Q_1(z) D(z) v = c (v - Q_1(z) v)."""
    a = filter_pole(observer, dt)
    return (1.0 - a) / (a * dt)


@njit_inline
def observer_axis_step(s, i, a, c_acc, order, a_v, damping_n, coulomb_n, velocity, sgn, f_in):
    """One observer update for one axis; returns (filtered acceleration, rest).

    The estimate is ``F_hat = M_n acc + rest``; the caller forms it, so that
    the acceleration can be saturated first (Section IX-B: a push harder than
    the acceleration limit is not observed, hence not assisted).

    s: a state record with the fields of OBSERVER_FIELDS; axis i's stages are updated in place.
    a, c_acc: stage pole and derivative gain; order: number of stages n.
    a_v: pole of the velocity low-pass L (already applied to ``velocity``).
    velocity: L-filtered backward-difference encoder velocity; sgn: friction sign in [-1, 1];
    f_in: force the controller applied during the last period.
    """
    b = 1.0 - a
    # Q_1 v, and the filtered acceleration Q_1 D v = c (v - Q_1 v)
    v_f = a * s.q_vel[i, 0] + b * velocity
    s.q_vel[i, 0] = v_f
    acc = c_acc * (velocity - v_f)
    # the remaining n - 1 stages of Q on both
    for j in range(1, order):
        v_f = a * s.q_vel[i, j] + b * v_f
        s.q_vel[i, j] = v_f
        acc = a * s.q_acc[i, j] + b * acc
        s.q_acc[i, j] = acc
    # Q^n L (F_c,n sgn(v) - F_in)
    r = a_v * s.l_force[i] + (1.0 - a_v) * (coulomb_n * sgn - f_in)
    s.l_force[i] = r
    for j in range(order):
        r = a * s.q_force[i, j] + b * r
        s.q_force[i, j] = r
    # (14) F_hat = Q L (G_n^-1 x - F_in), G_n^-1 = M_n s^2 + D_n s (+ nominal Coulomb):
    # F_hat = M_n acc + rest
    return acc, damping_n * v_f + r


@njit_inline
def saturate_norm(ax, ay, limit):
    """(ax, ay) scaled to a norm of at most ``limit``, direction kept (IX-B for a holonomic base)."""
    n = math.sqrt(ax * ax + ay * ay)
    if n > limit:
        return ax * (limit / n), ay * (limit / n)
    return ax, ay


@njit_inline
def friction_sign(velocity, deadband):
    """sign(v) softened to a linear ramp over |v| < deadband (0: the plain sign).

    At standstill an encoder velocity flickers between 0 and one count per
    period; a hard sign would turn that flicker into full-size friction
    compensation pulses. The ramp keeps the compensation proportional there.
    """
    if deadband > 0.0:
        r = velocity / deadband
        return 1.0 if r > 1.0 else (-1.0 if r < -1.0 else r)
    return 1.0 if velocity > 0.0 else (-1.0 if velocity < 0.0 else 0.0)
