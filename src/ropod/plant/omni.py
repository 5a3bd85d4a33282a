"""Omni-wheel base: one rigid body, friction and damping per wheel, exact stick-slip.

The thesis models the base as three independent axes (eq. 1, Appendix A-A);
Section VIII reports that this breaks down when all three axes are compliant:
"uneven friction in the omni-wheels can create a net torque" during a
translation. This plant puts the friction where it lives, in the wheels.

Model (body frame ``base_link``, REP-103; twist ``nu = (vx, vy, wz)``):

    M_b dnu/dt = W - J^T (D s + lambda) - L^T D_r l + M_cor(nu)           (O1)

* ``M_b = diag(M, M, I)``: mass (kg) and yaw inertia (kg m^2) about the origin;
* ``W``: applied body wrench (N, N, N m): motor wrench ``J^T f_motor`` plus the
  push, held constant over each period (zero-order hold);
* ``s = J nu``: rim speed of each wheel along its drive direction (m/s), rows
  ``J_j`` of :attr:`OmniGeometry.twist_to_rim`;
* ``D = diag(d_j)``: viscous damping per wheel along its drive (N s/m);
* ``lambda_j``: Coulomb friction of wheel j along its drive (N): while the
  wheel slides ``lambda_j = c_j sign(s_j)``; while it sticks (``s_j = 0``)
  ``lambda_j`` is whatever keeps it stuck, as long as ``|lambda_j| <= s^static_j``
  (static >= Coulomb, a jump Stribeck curve: no decay velocity);
* ``l = L nu``: roller (lateral) speed of each wheel across its drive,
  ``L_j = (-sin b_j, cos b_j, d_j cos(b_j - a_j))``, with viscous roller
  damping ``D_r = diag(d_r,j)`` (N s/m). Roller *Coulomb* friction is not
  modelled (see "Not modelled" below);
* ``M_cor = M wz (vy, -vx, 0)``: the rotating-frame (Coriolis) term of a body
  frame that turns at ``wz``, optional. Eq. (1) has none; the controller's
  "positions" are integrals of the body twist either way.

Wheel coordinates. With three wheels J is invertible, so the rim speeds are
coordinates of the body twist (``nu = J^-1 s``). Multiplying (O1) by J^-T:

    M_w ds/dt = f - D_w s - lambda,   M_w = J^-T M_b J^-1,   f = J^-T W,   (O2)
    D_w = D + J^-T L^T D_r L J^-1

M_w is the wheel-space mass matrix (SPD, full: the wheels are coupled through
the body), D_w the wheel-space damping. Friction is diagonal in these
coordinates, which is what makes stick-slip tractable.

Integration (exact between events). Per sub-step ``h = dt / substeps``:

1. *Mode.* Wheels with ``s_j != 0`` slide with ``sigma_j = sign(s_j)``. For the
   wheels at rest (``s_j == 0.0`` exactly) the kernel picks which stick and in
   which direction the others break away, by enumerating the (at most
   3^3 = 27) candidates, the largest stuck set first, and taking the first
   consistent one: every stuck wheel holds (``|lambda_j| <= static_j``) and
   every wheel that starts from rest accelerates in its sliding direction
   (``sigma_j a_j > 0``). With ``static == coulomb`` the consistent candidate
   is unique: it is the minimiser of the strictly convex
   ``a^T M_w a / 2 - (f - D_w s)^T a + sum_j c_j |a_j|`` over the rest wheels'
   accelerations. With ``static > coulomb`` one always exists (that minimiser
   is still consistent) and the rule prefers sticking.
2. *Motion in the mode.* Stuck wheels keep ``s_j = 0`` exactly; the free set F
   obeys ``M_FF ds_F/dt = f_F - sigma c_F - D_FF s_F``, a linear system with
   constant forcing. Its generalised eigenvectors ``V`` (``V^T M_FF V = 1``,
   ``V^T D_FF V = diag(mu)``, precomputed for all 8 modes) turn it into scalar
   modes ``dq_k/dt = g_k - mu_k q_k`` solved in closed form,

       q_k(t) = q_k e^{-mu_k t} + g_k t phi1(mu_k t),
       int q_k = q_k t phi1(mu_k t) + g_k t^2 phi2(mu_k t),

   so a sub-step without events is exact up to rounding, like the decoupled
   plant; positions integrate the body twist ``J^-1 V q`` in closed form too.
3. *Events.* If a sliding wheel's speed changes sign before the sub-step
   ends, its stop time is found by bisection on the closed form (to a relative
   2^-60 of the sub-step), the state is advanced to it, that wheel's speed set
   to exactly 0, and step 1 decides again. A wheel that stops and holds
   stays at 0.0 exactly: no creep, no chattering.
4. *Coriolis* (optional) by splitting: after each sub-step the translational
   twist is rotated by the sub-step's yaw increment (``-dphi``), the exact flow
   of ``dv/dt = wz (vy, -vx)``, which keeps the kinetic energy; wheels at rest
   are then held at rest by the M_w-orthogonal projection (an inelastic holding
   impulse), which can only lower it. So the split never creates energy, and
   a stuck wheel stays at 0.0 exactly.

Accuracy. Between events the step is exact; stop events are located to
rounding. Approximations, all bounded by one sub-step:
* break-away of a stuck wheel is decided at sub-step starts and events only,
  so a stuck wheel whose holding force crosses its static level because the
  *other* wheels' motion changes it mid-sub-step breaks free up to ``h`` late
  (with a constant wrench and all wheels at rest nothing changes: exact);
* a sign change that goes and comes back within one sub-step (possible only
  through mode coupling, at most 3 zeros of a 3-mode exponential sum) is missed;
* the Coriolis split is first order in ``h`` (only with ``coriolis``), and its
  holding impulse on wheels at rest is not checked against their static level;
* after 12 events in one sub-step the rest of it runs in the current mode
  without event detection (counted in ``S[0, S_DIAG]``; never seen in tests).

Reduction to eq. (1) (equal wheels, the symmetric layout of
:class:`OmniGeometry`, tangential wheels at centre distance R): the body
damping ``J^T diag(d) J + L^T diag(d_r) L = diag(3(d + d_r)/2, 3(d + d_r)/2,
3 d R^2)`` (cos/sin sums over 120 degree spacing; a tangential wheel's roller
has no lever arm), so viscous damping reduces *exactly* on all three axes
(``D_x = D_y = 3 (d + d_r)/2``, ``D_phi = 3 d R^2``). Coulomb friction does
not: the per-wheel sum ``J^T (c sign(J nu))`` is not ``F_c sign(nu)`` axis by
axis. It is exactly per-axis friction along directions in which the
friction wrench of the sliding wheels is parallel to the motion:

* pure x: wheel 1 (rear, drive along -y) has rim speed 0 and stays stuck with
  ``lambda_1 = 0`` by symmetry, wheels 0 and 2 slide in opposite senses:
  friction ``sqrt(3) c`` along x, no y force, no torque; break-away at
  ``|F_x| = sqrt(3) s`` (wheel forces ``(-F_x, 0, F_x)/sqrt(3)``);
* pure yaw: all three slide the same way: ``3 R c``, break-away ``3 R s``;
* pure y is *not* exact: the friction wrench of sliding (+, -, +) is
  ``c (0, 2, R)``: a y motion drags a torque ``c R`` (and stick breaks at
  ``1.5 s``, below the sliding level ``2 c``). This is the coupling the
  thesis describes, present even for even wheels along y.

:meth:`OmniParams.equivalent_decoupled` returns the per-axis parameters of
that mapping (damping from the diagonal of the body damping, Coulomb as the
power-equivalent level ``sum_j c_j |J_j e|`` along each axis e), and the tests
check the reduction exactly where it holds: viscous on all axes (without the
Coriolis term, which eq. (1) lacks), Coulomb along x and yaw.

State (rows i of ``S``, shape (3, N_OMNI_STATE)):
``S[i, S_POS]`` body-axis position x, y, phi (m, m, rad; integrals of the
body twist, as eq. (1) and the controller assume), ``S[i, S_VEL]`` body twist
(m/s, m/s, rad/s; derived, ``J^-1 s``), ``S[j, S_RIM]`` rim speed of wheel j
(m/s; *authoritative*: set both through :func:`omni_set_velocity`),
``S[i, S_WORLD]`` world pose X, Y, yaw (m, m, rad; SE(2) exponential of each
sub-step's body increment, exact for a constant twist), ``S[:, S_DIAG]``
counters: event cap reached, no consistent mode found (fell back to all rest
wheels stuck), stop events.

Pre-sliding (optional, ``WheelFriction.bristles``). Each wheel's drive friction
is then the LuGre bristle model of :mod:`ropod.plant.presliding` instead of the
set-valued contact above: smooth, so there are no stuck sets, modes or events.
Per sub-step the rim speeds solve ``(M_w + h D_w + diag(I1)) s1 = M_w s0 + h f - I0``
(O2, implicit; ``I0 + I1 s1`` the bristle impulses), the body moves by
``J^-1 h s1``; sub-steps keep the backward-Euler damping of the base's
stiffest bristle mode (``K v = omega^2 M_w v``, ``K = diag(sigma0_j)``) below
:data:`ropod.plant.presliding.NUMERICAL_DAMPING_RATIO`. At steady sliding the
friction is ``c_j sign(s_j)`` again (a wheel at ``s_j = 0`` carries none), and
at rest under a wrench W the deflections are ``z = K^-1 J^-T W``. All three
wheels have bristles or none; with bristles ``static == coulomb``.
``S[j, S_BRISTLE]`` holds the deflection of wheel j (m).

Not modelled: roller Coulomb friction (it would add three more set-valued
contacts on a 3-DOF body, so stuck sets could be redundant), wheel inertia,
a Stribeck decay (static acts at rest only, Coulomb as soon as a wheel slides),
more than three wheels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize

from .._jit import njit_inline, njit_kernel
from ..kinematics import OmniGeometry, se2_step
from ..params import (
    AxisParams,
    ParameterError,
    RobotParams,
    check_finite,
    check_nonnegative,
    check_positive,
)
from .exponential import phi1, phi2
from .presliding import MAX_SUBSTEPS, NUMERICAL_DAMPING_RATIO, Bristles, bristle_step, check_level

N_WHEELS = 3
# packed parameter layout (1-D)
O_MASS, O_INERTIA, O_NSUB, O_CORIOLIS = 0, 1, 2, 3
O_J = 4            # J (3x3, row-major): body twist -> rim speeds
O_JINV = 13        # J^-1: rim speeds -> body twist
O_MW = 22          # M_w = J^-T M_b J^-1 (kg)
O_DW = 31          # D_w = diag(d) + J^-T L^T D_r L J^-1 (N s/m)
O_COULOMB = 40     # c_j (N)
O_STATIC = 43      # static_j (N)
O_MODES = 46       # per mode m (bitmask of free wheels): V (3x3, rows = wheels), mu (3)
MODE_SIZE = 12
O_SIGMA0 = O_MODES + 8 * MODE_SIZE  # bristle stiffness per wheel (N/m); 0: rigid wheels
O_SIGMA1 = O_SIGMA0 + 3             # bristle damping per wheel (N s/m)
O_BRISTLE_OMEGA = O_SIGMA1 + 3      # highest bristle mode of the base (rad/s): sets the sub-steps
N_OMNI_PARAMS = O_BRISTLE_OMEGA + 1
# state layout (columns)
S_POS, S_VEL, S_RIM, S_WORLD, S_DIAG = 0, 1, 2, 3, 4
S_BRISTLE = 5  # bristle deflection of wheel j (m), with pre-sliding
N_OMNI_STATE = 6
D_EVENT_CAP, D_NO_MODE, D_EVENTS = 0, 1, 2  # rows of the S_DIAG column
MAX_EVENTS = 12
BISECTION_STEPS = 60


# --------------------------------------------------------------------------
# kernel helpers (scalar arithmetic over the packed array, no allocation)
# --------------------------------------------------------------------------

@njit_inline
def _V(P, m, j, k):
    return P[O_MODES + m * MODE_SIZE + 3 * j + k]


@njit_inline
def _mu(P, m, k):
    return P[O_MODES + m * MODE_SIZE + 9 + k]


@njit_inline
def _modal_start(P, S, m, f, sig):
    """Modal coordinates of mode m: q = V^T M_w s, g = V^T (f - sigma c) (free wheels)."""
    q0 = 0.0
    q1 = 0.0
    q2 = 0.0
    g0 = 0.0
    g1 = 0.0
    g2 = 0.0
    for j in range(N_WHEELS):
        if (m >> j) & 1 == 0:
            continue
        ms = 0.0
        for l in range(N_WHEELS):
            ms += P[O_MW + 3 * j + l] * S[l, S_RIM]
        force = f[j] - sig[j] * P[O_COULOMB + j]
        q0 += _V(P, m, j, 0) * ms
        q1 += _V(P, m, j, 1) * ms
        q2 += _V(P, m, j, 2) * ms
        g0 += _V(P, m, j, 0) * force
        g1 += _V(P, m, j, 1) * force
        g2 += _V(P, m, j, 2) * force
    return q0, q1, q2, g0, g1, g2


@njit_inline
def _q_at(q, g, mu, t):
    """q(t) and int_0^t q of dq/dt = g - mu q (exact)."""
    z = mu * t
    p1 = phi1(z)
    return q * math.exp(-z) + g * t * p1, q * t * p1 + g * t * t * phi2(z)


@njit_inline
def _rim_at(P, m, j, q0, q1, q2, g0, g1, g2, t):
    """Rim speed of free wheel j at time t in mode m (closed form)."""
    a, _ = _q_at(q0, g0, _mu(P, m, 0), t)
    b, _ = _q_at(q1, g1, _mu(P, m, 1), t)
    c, _ = _q_at(q2, g2, _mu(P, m, 2), t)
    return _V(P, m, j, 0) * a + _V(P, m, j, 1) * b + _V(P, m, j, 2) * c


@njit_inline
def _consistent(P, S, f, m, sig, static_tol):
    """Whether mode m (free bitmask) with signs sig is consistent at the current state.

    Free wheels at rest must accelerate along sig; stuck wheels need a holding
    force |lambda_j| <= static_j, lambda_j = f_j - D_w[j] s - M_w[j] a  (row j of O2).
    """
    q0, q1, q2, g0, g1, g2 = _modal_start(P, S, m, f, sig)
    # free accelerations a_j = sum_k V[j,k] (g_k - mu_k q_k); stored in locals
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for j in range(N_WHEELS):
        if (m >> j) & 1 == 0:
            continue
        aj = (_V(P, m, j, 0) * (g0 - _mu(P, m, 0) * q0)
              + _V(P, m, j, 1) * (g1 - _mu(P, m, 1) * q1)
              + _V(P, m, j, 2) * (g2 - _mu(P, m, 2) * q2))
        if S[j, S_RIM] == 0.0 and not sig[j] * aj > 0.0:
            return False
        if j == 0:
            a0 = aj
        elif j == 1:
            a1 = aj
        else:
            a2 = aj
    for j in range(N_WHEELS):
        if (m >> j) & 1 == 1:
            continue
        lam = f[j]
        for l in range(N_WHEELS):
            lam -= P[O_DW + 3 * j + l] * S[l, S_RIM]
        lam -= P[O_MW + 3 * j] * a0 + P[O_MW + 3 * j + 1] * a1 + P[O_MW + 3 * j + 2] * a2
        if abs(lam) > P[O_STATIC + j] * static_tol:
            return False
    return True


@njit_inline
def _sign_of(P, S, j, rest, breaking, back):
    """sigma_j of a candidate: sign(s_j) when sliding, -1/+1 when breaking away, 0 when stuck."""
    if (rest >> j) & 1 == 0:
        return 1.0 if S[j, S_RIM] > 0.0 else -1.0
    if (breaking >> j) & 1 == 0:
        return 0.0
    return -1.0 if (back >> j) & 1 else 1.0


@njit_inline
def _mode(P, S, f):
    """Free-wheel bitmask m and signs (sigma_0, sigma_1, sigma_2) for the current state.

    Enumerates stuck subsets of the wheels at rest, largest first, then the
    break-away directions of the others; m = -1 if no candidate is consistent.
    """
    rest = 0
    for j in range(N_WHEELS):
        if S[j, S_RIM] == 0.0:
            rest |= 1 << j
    for n_stuck in range(3, -1, -1):
        for stuck in range(8):
            if stuck & rest != stuck:
                continue
            if (stuck & 1) + ((stuck >> 1) & 1) + ((stuck >> 2) & 1) != n_stuck:
                continue
            breaking = rest & ~stuck
            m = 7 & ~stuck
            for back in range(8):
                if back & ~breaking:
                    continue
                sig = (_sign_of(P, S, 0, rest, breaking, back), _sign_of(P, S, 1, rest, breaking, back),
                       _sign_of(P, S, 2, rest, breaking, back))
                if rest == 0 or _consistent(P, S, f, m, sig, 1.0):
                    return m, sig[0], sig[1], sig[2]
    return -1, 0.0, 0.0, 0.0


@njit_inline
def _advance(P, S, m, q0, q1, q2, g0, g1, g2, t):
    """Move the state by t in mode m: rim speeds and body positions (closed form).

    Returns the body increment (dx, dy, dphi) = J^-1 int s dt.
    """
    a, ia = _q_at(q0, g0, _mu(P, m, 0), t)
    b, ib = _q_at(q1, g1, _mu(P, m, 1), t)
    c, ic = _q_at(q2, g2, _mu(P, m, 2), t)
    i0 = 0.0
    i1 = 0.0
    i2 = 0.0
    for j in range(N_WHEELS):
        if (m >> j) & 1 == 0:
            continue  # stuck: s_j stays exactly 0
        s = _V(P, m, j, 0) * a + _V(P, m, j, 1) * b + _V(P, m, j, 2) * c
        integral = _V(P, m, j, 0) * ia + _V(P, m, j, 1) * ib + _V(P, m, j, 2) * ic
        S[j, S_RIM] = s
        if j == 0:
            i0 = integral
        elif j == 1:
            i1 = integral
        else:
            i2 = integral
    dx = P[O_JINV + 0] * i0 + P[O_JINV + 1] * i1 + P[O_JINV + 2] * i2
    dy = P[O_JINV + 3] * i0 + P[O_JINV + 4] * i1 + P[O_JINV + 5] * i2
    dphi = P[O_JINV + 6] * i0 + P[O_JINV + 7] * i1 + P[O_JINV + 8] * i2
    S[0, S_POS] += dx
    S[1, S_POS] += dy
    S[2, S_POS] += dphi
    return dx, dy, dphi


@njit_inline
def _world_update(S, dx, dy, dphi):
    """World pose += SE(2) exponential of the body increment (exact for a constant twist)."""
    S[0, S_WORLD], S[1, S_WORLD], S[2, S_WORLD] = se2_step(S[0, S_WORLD], S[1, S_WORLD], S[2, S_WORLD],
                                                           dx, dy, dphi)


@njit_inline
def _twist_from_rim(P, S):
    # nu = J^-1 s  (O2)
    for i in range(3):
        S[i, S_VEL] = (P[O_JINV + 3 * i] * S[0, S_RIM] + P[O_JINV + 3 * i + 1] * S[1, S_RIM]
                       + P[O_JINV + 3 * i + 2] * S[2, S_RIM])


@njit_inline
def _coriolis(P, S, dphi, hold_rest=True):
    """Coriolis split: rotate the translational twist by -dphi, keep wheels at rest at rest.

    The rotation is the exact flow of dv/dt = wz (vy, -vx) (it keeps the kinetic
    energy). The wheels at rest (s_j == 0) are then held there by the
    M_w-orthogonal projection s_F += M_FF^-1 M_FZ s_Z, s_Z = 0 (an inelastic
    holding impulse, M_FF^-1 = V V^T of the mode of the moving wheels F): a
    projection never raises the energy, so the split never creates any.
    ``hold_rest`` False (wheels with bristles, never set-valued stuck): the rotation only.
    """
    zero = 0
    for j in range(N_WHEELS):
        if hold_rest and S[j, S_RIM] == 0.0:
            zero |= 1 << j
    c = math.cos(dphi)
    s = math.sin(dphi)
    vx = S[0, S_VEL]
    vy = S[1, S_VEL]
    vx, vy = c * vx + s * vy, -s * vx + c * vy
    wz = S[2, S_VEL]
    r0 = P[O_J + 0] * vx + P[O_J + 1] * vy + P[O_J + 2] * wz
    r1 = P[O_J + 3] * vx + P[O_J + 4] * vy + P[O_J + 5] * wz
    r2 = P[O_J + 6] * vx + P[O_J + 7] * vy + P[O_J + 8] * wz
    m = 7 & ~zero
    if zero != 0 and m != 0:
        # y = M_FZ s_Z on the free rows; then s_F += V (V^T y)
        rz0 = r0 if zero & 1 else 0.0
        rz1 = r1 if zero & 2 else 0.0
        rz2 = r2 if zero & 4 else 0.0
        y0 = P[O_MW + 0] * rz0 + P[O_MW + 1] * rz1 + P[O_MW + 2] * rz2
        y1 = P[O_MW + 3] * rz0 + P[O_MW + 4] * rz1 + P[O_MW + 5] * rz2
        y2 = P[O_MW + 6] * rz0 + P[O_MW + 7] * rz1 + P[O_MW + 8] * rz2
        w0 = _V(P, m, 0, 0) * y0 + _V(P, m, 1, 0) * y1 + _V(P, m, 2, 0) * y2
        w1 = _V(P, m, 0, 1) * y0 + _V(P, m, 1, 1) * y1 + _V(P, m, 2, 1) * y2
        w2 = _V(P, m, 0, 2) * y0 + _V(P, m, 1, 2) * y1 + _V(P, m, 2, 2) * y2
        r0 += _V(P, m, 0, 0) * w0 + _V(P, m, 0, 1) * w1 + _V(P, m, 0, 2) * w2
        r1 += _V(P, m, 1, 0) * w0 + _V(P, m, 1, 1) * w1 + _V(P, m, 1, 2) * w2
        r2 += _V(P, m, 2, 0) * w0 + _V(P, m, 2, 1) * w1 + _V(P, m, 2, 2) * w2
    if zero & 1:
        r0 = 0.0
    if zero & 2:
        r1 = 0.0
    if zero & 4:
        r2 = 0.0
    S[0, S_RIM] = r0
    S[1, S_RIM] = r1
    S[2, S_RIM] = r2
    _twist_from_rim(P, S)


@njit_inline
def omni_step(P, S, wrench, dt):
    """Advance the base by ``dt`` s under the body wrench ``wrench[3]`` (N, N, N m) held constant.

    P: packed parameters (:func:`omni_params`); S: state (3, N_OMNI_STATE), see the
    module docstring. Allocation-free.
    """
    if P[O_SIGMA0] > 0.0:
        _presliding_step(P, S, wrench, dt)
        return
    nsub = int(P[O_NSUB])
    h = dt / nsub
    # f = J^-T W (O2), the wheel-space applied force, constant over the period
    f0 = P[O_JINV + 0] * wrench[0] + P[O_JINV + 3] * wrench[1] + P[O_JINV + 6] * wrench[2]
    f1 = P[O_JINV + 1] * wrench[0] + P[O_JINV + 4] * wrench[1] + P[O_JINV + 7] * wrench[2]
    f2 = P[O_JINV + 2] * wrench[0] + P[O_JINV + 5] * wrench[1] + P[O_JINV + 8] * wrench[2]
    f = (f0, f1, f2)
    for _ in range(nsub):
        t_left = h
        n_events = 0
        bx = 0.0
        by = 0.0
        bphi = 0.0
        while t_left > 0.0:
            m, s0, s1, s2 = _mode(P, S, f)
            if m < 0:
                S[D_NO_MODE, S_DIAG] += 1.0
                break
            if m == 0:
                break  # all wheels stuck: the body is at rest for the rest of the sub-step
            sg = (s0, s1, s2)
            q0, q1, q2, g0, g1, g2 = _modal_start(P, S, m, f, sg)
            t_event = t_left
            wheel = -1
            if n_events < MAX_EVENTS:
                for j in range(N_WHEELS):
                    if (m >> j) & 1 == 0:
                        continue
                    sj = sg[j]
                    if sj * _rim_at(P, m, j, q0, q1, q2, g0, g1, g2, t_event) > 0.0:
                        continue
                    # sign change in (0, t_event]: bisection on the closed form
                    lo = 0.0
                    hi = t_event
                    for _ in range(BISECTION_STEPS):
                        mid = 0.5 * (lo + hi)
                        if sj * _rim_at(P, m, j, q0, q1, q2, g0, g1, g2, mid) > 0.0:
                            lo = mid
                        else:
                            hi = mid
                    t_event = hi
                    wheel = j
            else:
                S[D_EVENT_CAP, S_DIAG] += 1.0
            dx, dy, dphi = _advance(P, S, m, q0, q1, q2, g0, g1, g2, t_event)
            bx += dx
            by += dy
            bphi += dphi
            if wheel >= 0:
                S[wheel, S_RIM] = 0.0
                S[D_EVENTS, S_DIAG] += 1.0
                n_events += 1
            t_left -= t_event
            if wheel < 0:
                t_left = 0.0
        _world_update(S, bx, by, bphi)
        _twist_from_rim(P, S)
        if P[O_CORIOLIS] != 0.0 and bphi != 0.0:
            _coriolis(P, S, bphi)

@njit_inline
def _solve3(a00, a01, a02, a11, a12, a22, b0, b1, b2):
    """x of the symmetric 3x3 system A x = b (Cramer's rule; A SPD here)."""
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    inv_det = 1.0 / (a00 * c00 + a01 * c01 + a02 * c02)
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    return ((c00 * b0 + c01 * b1 + c02 * b2) * inv_det, (c01 * b0 + c11 * b1 + c12 * b2) * inv_det,
            (c02 * b0 + c12 * b1 + c22 * b2) * inv_det)


@njit_inline
def _presliding_step(P, S, wrench, dt):
    """The base with LuGre bristles on every wheel (:mod:`ropod.plant.presliding`) over ``dt``.

    No stuck sets: each wheel's friction is its bristles' impulse ``I0_j + I1_j s1_j`` (L3),
    and per sub-step h (O2) implicit in the rim speeds s1 is the 3x3 system
    (M_w + h D_w + diag(I1)) s1 = M_w s0 + h f - I0; the body moves by J^-1 h s1.
    """
    nsub = max(int(P[O_NSUB]), min(MAX_SUBSTEPS, math.ceil(
        P[O_BRISTLE_OMEGA] * dt / (2.0 * NUMERICAL_DAMPING_RATIO))))
    h = dt / nsub
    # f = J^-T W (O2)
    f0 = P[O_JINV + 0] * wrench[0] + P[O_JINV + 3] * wrench[1] + P[O_JINV + 6] * wrench[2]
    f1 = P[O_JINV + 1] * wrench[0] + P[O_JINV + 4] * wrench[1] + P[O_JINV + 7] * wrench[2]
    f2 = P[O_JINV + 2] * wrench[0] + P[O_JINV + 5] * wrench[1] + P[O_JINV + 8] * wrench[2]
    for _ in range(nsub):
        s0 = (S[0, S_RIM], S[1, S_RIM], S[2, S_RIM])
        z0 = (S[0, S_BRISTLE], S[1, S_BRISTLE], S[2, S_BRISTLE])
        # M_w s0 + h f, the momentum side that does not depend on the bristles
        m0 = P[O_MW + 0] * s0[0] + P[O_MW + 1] * s0[1] + P[O_MW + 2] * s0[2] + h * f0
        m1 = P[O_MW + 3] * s0[0] + P[O_MW + 4] * s0[1] + P[O_MW + 5] * s0[2] + h * f1
        m2 = P[O_MW + 6] * s0[0] + P[O_MW + 7] * s0[1] + P[O_MW + 8] * s0[2] + h * f2
        speed = (abs(s0[0]), abs(s0[1]), abs(s0[2]))
        s1 = s0
        z1 = z0
        for _ in range(2):  # predictor, corrector
            c0, d0, i00, i10 = bristle_step(P[O_SIGMA0], P[O_SIGMA1], P[O_COULOMB], z0[0], speed[0], h)
            c1, d1, i01, i11 = bristle_step(P[O_SIGMA0 + 1], P[O_SIGMA1 + 1], P[O_COULOMB + 1], z0[1],
                                            speed[1], h)
            c2, d2, i02, i12 = bristle_step(P[O_SIGMA0 + 2], P[O_SIGMA1 + 2], P[O_COULOMB + 2], z0[2],
                                            speed[2], h)
            s1 = _solve3(P[O_MW + 0] + h * P[O_DW + 0] + i10, P[O_MW + 1] + h * P[O_DW + 1],
                         P[O_MW + 2] + h * P[O_DW + 2], P[O_MW + 4] + h * P[O_DW + 4] + i11,
                         P[O_MW + 5] + h * P[O_DW + 5], P[O_MW + 8] + h * P[O_DW + 8] + i12,
                         m0 - i00, m1 - i01, m2 - i02)
            z1 = (c0 + d0 * s1[0], c1 + d1 * s1[1], c2 + d2 * s1[2])
            speed = (0.5 * (abs(s0[0]) + abs(s1[0])), 0.5 * (abs(s0[1]) + abs(s1[1])),
                     0.5 * (abs(s0[2]) + abs(s1[2])))
        for j in range(N_WHEELS):
            S[j, S_RIM] = s1[j]
            S[j, S_BRISTLE] = z1[j]
        # body increment J^-1 (h s1)
        dx = h * (P[O_JINV + 0] * s1[0] + P[O_JINV + 1] * s1[1] + P[O_JINV + 2] * s1[2])
        dy = h * (P[O_JINV + 3] * s1[0] + P[O_JINV + 4] * s1[1] + P[O_JINV + 5] * s1[2])
        dphi = h * (P[O_JINV + 6] * s1[0] + P[O_JINV + 7] * s1[1] + P[O_JINV + 8] * s1[2])
        S[0, S_POS] += dx
        S[1, S_POS] += dy
        S[2, S_POS] += dphi
        _world_update(S, dx, dy, dphi)
        _twist_from_rim(P, S)
        if P[O_CORIOLIS] != 0.0 and dphi != 0.0:
            _coriolis(P, S, dphi, False)


@njit_kernel
def omni_set_velocity(P, S, vx, vy, wz):
    """Set the body twist (m/s, m/s, rad/s) and the rim speeds s = J nu consistently."""
    S[0, S_VEL] = vx
    S[1, S_VEL] = vy
    S[2, S_VEL] = wz
    for j in range(N_WHEELS):
        S[j, S_RIM] = P[O_J + 3 * j] * vx + P[O_J + 3 * j + 1] * vy + P[O_J + 3 * j + 2] * wz


# --------------------------------------------------------------------------
# parameters
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class WheelFriction:
    """Friction of one omni wheel (at its contact point, along / across its drive).

    damping: viscous damping along the drive direction, N s/m, >= 0.
    coulomb: Coulomb friction level along the drive direction while the wheel
        slides (its rim moves), N, >= 0.
    static: largest holding force while the wheel is at rest, N, >= coulomb;
        ``None``: equal to ``coulomb``.
    roller_damping: viscous damping across the drive (the free rollers), N s/m, >= 0.
    bristles: pre-sliding along the drive (:class:`ropod.plant.presliding.Bristles`,
        LuGre, steady sliding at ``coulomb``); ``None``: rigid, exact stick-slip.
        A base has bristles on all its wheels or on none.
    """

    damping: float = 0.0
    coulomb: float = 0.0
    static: float | None = None
    roller_damping: float = 0.0
    bristles: Bristles | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "damping", check_nonnegative("damping", self.damping))
        object.__setattr__(self, "coulomb", check_nonnegative("coulomb", self.coulomb))
        object.__setattr__(self, "roller_damping",
                           check_nonnegative("roller_damping", self.roller_damping))
        static = self.coulomb if self.static is None else check_finite("static", self.static)
        if not static >= self.coulomb:
            raise ParameterError(f"static = {static!r}: must be >= coulomb ({self.coulomb!r})")
        object.__setattr__(self, "static", static)
        if self.bristles is not None:
            if not isinstance(self.bristles, Bristles):
                raise ParameterError(f"bristles = {self.bristles!r}: must be a Bristles or None")
            check_level("coulomb", self.coulomb)
            if static != self.coulomb:
                # the rigid wheel's static level is a jump at zero speed; a bristle model has
                # no jump to follow (it needs a Stribeck curve, which this plant does not model)
                raise ParameterError(f"static = {static!r}: with bristles must equal coulomb "
                                     f"({self.coulomb!r})")

    def scaled(self, factor: float) -> "WheelFriction":
        """Drive damping, Coulomb and static levels times ``factor`` (rollers, bristles unchanged)."""
        return WheelFriction(self.damping * factor, self.coulomb * factor, self.static * factor,
                             self.roller_damping, self.bristles)


def _roller_rows(geometry: OmniGeometry) -> np.ndarray:
    # l_j = n_j . (v + wz x p_j), n_j = (-sin b, cos b):  L_j = (-sin b, cos b, d cos(b - a))
    return np.asarray(geometry.twist_to_roller)


@dataclass(frozen=True)
class OmniParams:
    """A rigid base on three omni wheels with friction per wheel (module docstring, O1).

    mass: M, kg, > 0; inertia: I about the body origin (yaw), kg m^2, > 0.
    wheels: three :class:`WheelFriction`, in the order of ``geometry``'s wheels.
    geometry: the wheel layout (exactly three wheels).
    coriolis: include the rotating-frame term ``M wz (vy, -vx)`` of (O1).
    substeps: sub-steps per control period, integer >= 1 (only break-away
        caused by the other wheels' motion and the Coriolis split depend on it).
    """

    mass: float
    inertia: float
    wheels: tuple[WheelFriction, ...]
    geometry: OmniGeometry = field(default_factory=OmniGeometry)
    coriolis: bool = True
    substeps: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", check_positive("mass", self.mass))
        object.__setattr__(self, "inertia", check_positive("inertia", self.inertia))
        if not isinstance(self.geometry, OmniGeometry):
            raise ParameterError(f"geometry = {self.geometry!r}: must be an OmniGeometry")
        if self.geometry.n_wheels != N_WHEELS:
            raise ParameterError(
                f"geometry.n_wheels = {self.geometry.n_wheels!r}: the omni plant needs exactly "
                f"{N_WHEELS} wheels (J square and invertible)")
        wheels = tuple(self.wheels)
        if len(wheels) != N_WHEELS or not all(isinstance(w, WheelFriction) for w in wheels):
            raise ParameterError(
                f"wheels = {self.wheels!r}: must be {N_WHEELS} WheelFriction, one per wheel")
        object.__setattr__(self, "wheels", wheels)
        if len({w.bristles is None for w in wheels}) > 1:
            raise ParameterError("wheels: bristles on some wheels only; give all three or none")
        if not isinstance(self.coriolis, (bool, np.bool_)):
            raise ParameterError(f"coriolis = {self.coriolis!r}: must be True or False")
        n = self.substeps
        if isinstance(n, bool) or not (isinstance(n, (int, np.integer, float)) and n >= 1
                                       and float(n).is_integer()):
            raise ParameterError(f"substeps = {n!r}: must be an integer >= 1")
        object.__setattr__(self, "substeps", int(n))

    # --- matrices -----------------------------------------------------------
    @property
    def body_mass(self) -> np.ndarray:
        """M_b = diag(M, M, I)."""
        return np.diag([self.mass, self.mass, self.inertia])

    @property
    def body_damping(self) -> np.ndarray:
        """J^T diag(d) J + L^T diag(d_r) L (3x3, N s/m, N s, N m s/rad): viscous wrench = -this @ nu."""
        J = np.asarray(self.geometry.twist_to_rim)
        L = _roller_rows(self.geometry)
        d = np.array([w.damping for w in self.wheels])
        dr = np.array([w.roller_damping for w in self.wheels])
        return J.T @ np.diag(d) @ J + L.T @ np.diag(dr) @ L

    def equivalent_decoupled(self) -> RobotParams:
        """Per-axis parameters of eq. (1) this base maps onto (module docstring, "Reduction").

        mass: M, M, I; damping: the diagonal of :attr:`body_damping` (exact on
        every axis for equal wheels in the symmetric layout, whose body damping
        is diagonal); Coulomb: the power-equivalent level along axis e,
        ``sum_j c_j |J_j e|`` (the friction power at speed 1 along e), exact as
        per-axis friction only where the sliding wheels' friction wrench is
        parallel to e (x and yaw for equal wheels in the symmetric layout).
        """
        J = np.asarray(self.geometry.twist_to_rim)
        c = np.array([w.coulomb for w in self.wheels])
        damping = np.diag(self.body_damping)
        coulomb = np.abs(J).T @ c
        masses = (self.mass, self.mass, self.inertia)
        return RobotParams(*(AxisParams(masses[i], float(damping[i]), float(coulomb[i]))
                             for i in range(3)))

    def stick_threshold(self) -> np.ndarray:
        """Largest |wrench| along x, y, yaw (N, N, N m) that the base holds at rest.

        From rest, wheel forces are f = J^-T W; every wheel holds while
        |f_j| <= static_j, so along axis e the threshold is min_j static_j / |(J^-T e)_j|.
        """
        Jinv_T = np.linalg.inv(np.asarray(self.geometry.twist_to_rim)).T
        static = np.array([w.static for w in self.wheels])
        out = np.empty(3)
        for i in range(3):
            col = np.abs(Jinv_T[:, i])
            with np.errstate(divide="ignore"):
                out[i] = np.min(np.where(col > 0.0, static / np.where(col > 0.0, col, 1.0), np.inf))
        return out

    def kinetic_energy(self, twist) -> float:
        """1/2 nu^T M_b nu (J)."""
        nu = np.asarray(twist, dtype=float)
        return 0.5 * (self.mass * (nu[0] ** 2 + nu[1] ** 2) + self.inertia * nu[2] ** 2)


def omni_params(params: OmniParams) -> np.ndarray:
    """Pack :class:`OmniParams` into the kernel's parameter array (N_OMNI_PARAMS,).

    Precomputes, for each of the 8 modes (bitmask of free wheels), the
    generalised eigenvectors V (``V^T M_FF V = 1``, ``V^T D_FF V = diag(mu)``)
    of the free wheels' block of (O2), embedded in 3x3 with zero rows for the
    stuck wheels and zero columns beyond the free count.
    """
    if not isinstance(params, OmniParams):
        raise ParameterError(f"params = {params!r}: must be an OmniParams")
    J = np.asarray(params.geometry.twist_to_rim)
    Jinv = np.linalg.inv(J)
    L = _roller_rows(params.geometry)
    dr = np.diag([w.roller_damping for w in params.wheels])
    # (O2) M_w = J^-T M_b J^-1, D_w = diag(d) + J^-T L^T D_r L J^-1
    Mw = Jinv.T @ params.body_mass @ Jinv
    Mw = 0.5 * (Mw + Mw.T)
    Dw = np.diag([w.damping for w in params.wheels]) + Jinv.T @ L.T @ dr @ L @ Jinv
    Dw = 0.5 * (Dw + Dw.T)
    P = np.zeros(N_OMNI_PARAMS)
    P[O_MASS] = params.mass
    P[O_INERTIA] = params.inertia
    P[O_NSUB] = params.substeps
    P[O_CORIOLIS] = 1.0 if params.coriolis else 0.0
    P[O_J:O_J + 9] = J.ravel()
    P[O_JINV:O_JINV + 9] = Jinv.ravel()
    P[O_MW:O_MW + 9] = Mw.ravel()
    P[O_DW:O_DW + 9] = Dw.ravel()
    P[O_COULOMB:O_COULOMB + 3] = [w.coulomb for w in params.wheels]
    P[O_STATIC:O_STATIC + 3] = [w.static for w in params.wheels]
    for m in range(1, 8):
        free = [j for j in range(N_WHEELS) if (m >> j) & 1]
        mu, V = scipy.linalg.eigh(Dw[np.ix_(free, free)], Mw[np.ix_(free, free)])
        mu = np.maximum(mu, 0.0)  # D_w is PSD; clip rounding below 0
        block = np.zeros((3, 3))
        block[free, :len(free)] = V
        base = O_MODES + m * MODE_SIZE
        P[base:base + 9] = block.ravel()
        P[base + 9:base + 9 + len(free)] = mu
    if params.wheels[0].bristles is not None:
        stiffness = np.array([w.bristles.stiffness for w in params.wheels])
        P[O_SIGMA0:O_SIGMA0 + 3] = stiffness
        P[O_SIGMA1:O_SIGMA1 + 3] = [w.bristles.damping for w in params.wheels]
        # the base's bristle modes on the wheel-space mass: K v = omega^2 M_w v
        P[O_BRISTLE_OMEGA] = math.sqrt(float(scipy.linalg.eigh(np.diag(stiffness), Mw, eigvals_only=True)[-1]))
    return P


# --------------------------------------------------------------------------
# fitting the wheels to the per-axis parameters of Table I
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class WheelFit:
    """Result of :func:`fit_wheels`: the wheels and how well they reproduce the axes.

    wheels: the fitted per-wheel friction (before any unevenness).
    equivalent: :meth:`OmniParams.equivalent_decoupled` of the fitted base.
    damping_error, coulomb_error: relative error per axis (x, y, phi) of
        ``equivalent`` against the target (signed, (fit - target) / target).
    """

    wheels: tuple[WheelFriction, ...]
    equivalent: RobotParams
    damping_error: tuple[float, float, float]
    coulomb_error: tuple[float, float, float]


def fit_wheels(real: RobotParams, geometry: OmniGeometry | None = None, *,
               equal_wheels: bool = True, roller: bool = True,
               static_ratio: float = 1.0) -> WheelFit:
    """Per-wheel damping and friction whose per-axis equivalents match ``real``.

    Damping: non-negative least squares of the 6 entries of the symmetric body
    damping ``J^T diag(d) J + L^T diag(d_r) L`` against ``diag(D_x, D_y, D_phi)``,
    each entry relative to ``sqrt(T_aa T_bb)`` (so off-diagonal coupling counts
    against the fit). Unknowns: one (d, d_r) shared by all wheels
    (``equal_wheels``) or one per wheel; ``roller=False`` fixes d_r = 0.
    Coulomb: non-negative least squares of the power-equivalent levels
    ``sum_j c_j |J_j e_a|`` against ``F_c,a``, relative per axis.
    static = static_ratio x coulomb per wheel.

    For the default layout with equal wheels the damping fit is
    ``3 (d + d_r)/2 = D_x, D_y`` and ``3 d R^2 = D_phi`` (exact when D_x = D_y);
    the Coulomb fit has one unknown c for the three levels ``(sqrt(3), 2, 3R) c``,
    so it is exact on no axis in general (see the returned errors).
    """
    geometry = geometry or OmniGeometry()
    if not isinstance(real, RobotParams):
        raise ParameterError(f"real = {real!r}: must be a RobotParams")
    check_positive("static_ratio", static_ratio)
    if static_ratio < 1.0:
        raise ParameterError(f"static_ratio = {static_ratio!r}: must be >= 1 (static >= coulomb)")
    if geometry.n_wheels != N_WHEELS:
        raise ParameterError(f"geometry.n_wheels = {geometry.n_wheels!r}: must be {N_WHEELS}")
    J = np.asarray(geometry.twist_to_rim)
    L = _roller_rows(geometry)
    target_d = np.array([a.damping for a in real])
    target_c = np.array([a.coulomb for a in real])
    for name, t in (("damping", target_d), ("coulomb", target_c)):
        if np.any(t <= 0.0):
            raise ParameterError(f"real.{name} = {t.tolist()!r}: fit_wheels needs every axis > 0")
    iu = np.triu_indices(3)
    scale = np.sqrt(np.outer(target_d, target_d))[iu]
    # columns: each wheel's contribution to the 6 body-damping entries
    cols_d = [np.outer(J[j], J[j])[iu] / scale for j in range(N_WHEELS)]
    cols_r = [np.outer(L[j], L[j])[iu] / scale for j in range(N_WHEELS)] if roller else []
    if equal_wheels:
        cols_d = [sum(cols_d)]
        cols_r = [sum(cols_r)] if roller else []
    A = np.column_stack(cols_d + cols_r)
    b = np.diag(target_d)[iu] / scale
    x, _ = scipy.optimize.nnls(A, b)
    nd = len(cols_d)
    d = np.broadcast_to(x[:nd], (N_WHEELS,)) if equal_wheels else x[:nd]
    dr = (np.broadcast_to(x[nd:], (N_WHEELS,)) if equal_wheels else x[nd:]) if roller else np.zeros(3)
    # Coulomb: power-equivalent levels sum_j c_j |J_j e_a| relative to F_c,a
    Ac = np.abs(J).T / target_c[:, None]
    if equal_wheels:
        Ac = Ac.sum(axis=1, keepdims=True)
    xc, _ = scipy.optimize.nnls(Ac, np.ones(3))
    c = np.broadcast_to(xc, (N_WHEELS,)) if equal_wheels else xc
    wheels = tuple(WheelFriction(float(d[j]), float(c[j]), float(static_ratio * c[j]), float(dr[j]))
                   for j in range(N_WHEELS))
    base = OmniParams(real.x.mass, real.phi.mass, wheels, geometry)
    eq = base.equivalent_decoupled()
    return WheelFit(wheels=wheels, equivalent=eq,
                    damping_error=tuple(float((e.damping - t) / t) for e, t in zip(eq, target_d)),
                    coulomb_error=tuple(float((e.coulomb - t) / t) for e, t in zip(eq, target_c)))


# --------------------------------------------------------------------------
# the plant object
# --------------------------------------------------------------------------

class OmniPlant:
    """Simulated omni-wheel base with friction per wheel and exact stick-slip.

    Input: applied body wrench (N, N, N m; motor wrench J^T f plus the push),
    held over ``dt`` s. Output/state: ``position`` (body-axis integrals x, y, phi:
    m, m, rad), ``velocity`` (body twist: m/s, m/s, rad/s), ``rim_speed`` (m/s
    per wheel), ``world_pose`` (X, Y, yaw in the world frame: m, m, rad).
    """

    def __init__(self, params: OmniParams, dt: float = 1e-3):
        self.params_obj = params
        self.dt = check_positive("dt", dt)
        self.params = omni_params(params)
        self.state = np.zeros((3, N_OMNI_STATE))

    @classmethod
    def from_decoupled(cls, real: RobotParams, geometry: OmniGeometry | None = None,
                       unevenness=(1.0, 1.0, 1.0), *, static_ratio: float = 1.0,
                       equal_wheels: bool = True, roller: bool = True, coriolis: bool = True,
                       substeps: int = 1, dt: float = 1e-3) -> "OmniPlant":
        """A base whose wheels are fitted to ``real`` (:func:`fit_wheels`), then made uneven.

        real: per-axis parameters (Table I); x and y masses must be equal (one body).
        unevenness: factor per wheel on its drive damping, Coulomb and static
            friction (e.g. (1.3, 1, 1): wheel 0 is 30 % stickier), each > 0.
        The fit is kept as ``plant.fit``.
        """
        if not isinstance(real, RobotParams):
            raise ParameterError(f"real = {real!r}: must be a RobotParams")
        if real.x.mass != real.y.mass:
            raise ParameterError(
                f"real.x.mass = {real.x.mass!r}, real.y.mass = {real.y.mass!r}: one rigid body "
                "has one mass; they must be equal")
        try:
            factors = tuple(unevenness)
        except TypeError:
            raise ParameterError(f"unevenness = {unevenness!r}: must be {N_WHEELS} factors") from None
        if len(factors) != N_WHEELS:
            raise ParameterError(f"unevenness = {unevenness!r}: must be {N_WHEELS} factors, one per wheel")
        factors = tuple(check_positive(f"unevenness[{j}]", u) for j, u in enumerate(factors))
        fit = fit_wheels(real, geometry, equal_wheels=equal_wheels, roller=roller,
                         static_ratio=static_ratio)
        wheels = tuple(w.scaled(u) for w, u in zip(fit.wheels, factors))
        plant = cls(OmniParams(real.x.mass, real.phi.mass, wheels, geometry or OmniGeometry(),
                               coriolis=coriolis, substeps=substeps), dt)
        plant.fit = fit
        return plant

    def reset(self, position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0), world_pose=None) -> None:
        """Body positions, body twist (rim speeds follow), world pose (default: = position)."""
        self.state[:] = 0.0
        self.state[:, S_POS] = position
        self.state[:, S_WORLD] = position if world_pose is None else world_pose
        v = np.asarray(velocity, dtype=float)
        omni_set_velocity(self.params, self.state, float(v[0]), float(v[1]), float(v[2]))

    @property
    def position(self) -> np.ndarray:
        return self.state[:, S_POS].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.state[:, S_VEL].copy()

    @property
    def rim_speed(self) -> np.ndarray:
        return self.state[:, S_RIM].copy()

    @property
    def world_pose(self) -> np.ndarray:
        return self.state[:, S_WORLD].copy()

    @property
    def energy(self) -> float:
        """Kinetic energy 1/2 nu^T M_b nu (J)."""
        return self.params_obj.kinetic_energy(self.state[:, S_VEL])

    @property
    def diagnostics(self) -> dict[str, int]:
        """Counters: event cap reached, no consistent mode, stop events."""
        d = self.state[:, S_DIAG]
        return {"event_cap": int(d[D_EVENT_CAP]), "no_mode": int(d[D_NO_MODE]),
                "stop_events": int(d[D_EVENTS])}

    def step(self, wrench) -> None:
        try:
            w = np.asarray(wrench, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"wrench = {wrench!r}: must be three finite values") from None
        if w.shape != (3,) or not np.all(np.isfinite(w)):
            raise ParameterError(f"wrench = {wrench!r}: must be three finite values")
        omni_step(self.params, self.state, w, self.dt)


@njit_kernel
def omni_run(P, S, wrench, dt, n_steps, pos, vel):
    """Step n_steps periods under wrench rows (n_steps, 3) or (1, 3); records (n_steps + 1, 3)."""
    for i in range(3):
        pos[0, i] = S[i, S_POS]
        vel[0, i] = S[i, S_VEL]
    for k in range(n_steps):
        row = k if wrench.shape[0] > 1 else 0
        omni_step(P, S, wrench[row], dt)
        for i in range(3):
            pos[k + 1, i] = S[i, S_POS]
            vel[k + 1, i] = S[i, S_VEL]


__all__ = [
    "N_OMNI_PARAMS",
    "N_OMNI_STATE",
    "OmniParams",
    "OmniPlant",
    "S_DIAG",
    "S_POS",
    "S_RIM",
    "S_VEL",
    "S_WORLD",
    "WheelFit",
    "WheelFriction",
    "fit_wheels",
    "omni_params",
    "omni_run",
    "omni_set_velocity",
    "omni_step",
]
