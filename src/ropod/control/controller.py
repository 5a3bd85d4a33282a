"""The composed compliant controller: encoders -> observer -> compliant law -> body wrench.

Lifecycle: ``configure(config)`` -> ``activate()`` -> ``update(...)`` every period
-> ``deactivate()``. The per-step work is one compiled kernel
(:func:`controller_step`) over plain scalars that serves one robot in real time
and batches of robots in sweeps alike.

Safe state: zero force and torque on every axis. A holonomic base on free
wheels can always be pushed by hand, so "no assistance" is the state that
cannot hurt anyone. The controller enters it, latches it and reports why when
its inputs cannot be trusted (see :data:`FAULT_REASONS`); only ``activate()``
(a deliberate re-start, which re-initialises the observer) leaves it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .._jit import GENERIC, has, njit_inline, njit_kernel
from ..kinematics import OmniGeometry
from ..observer import (
    N_OBSERVER_STATE,
    Q_VEL,
    derivative_gain,
    filter_pole,
    friction_sign,
    observer_axis_step,
    saturate_norm,
)
from ..params import (
    AXES,
    SAMPLE_TIME,
    AxisParams,
    TABLE_III,
    TABLE_IV,
    ObserverParams,
    ParameterError,
    PerAxis,
    RobotParams,
    check_nonnegative,
    check_positive,
    check_update_input,
    per_axis,
)
from .admittance import PositionController, lead_lag_step, reference_model_step
from .allocation import WheelLimits, allocate_wrench
from .assist import fade, faded, faded_force_gain, sustain_factor
from .force_feedback import check_force_feedback_design, force_feedback_force
from .impedance import check_impedance_design, impedance_force
from .wheel_nominal import WheelNominal

# --- compliant laws --------------------------------------------------------
LAW_OFF = 0          # observer runs, output zero (estimation only, Fig. 5 without feedback)
LAW_IMPEDANCE = 1    # eq. (5) on the observer without its feedback loop (Fig. 6)
LAW_REJECTION = 2    # Fig. 5 with its feedback loop: F = -F_hat (disturbance rejection)
LAW_ADMITTANCE = 3   # eq. (6) + lead-lag position loop on the observer with its feedback loop (Fig. 7)
LAW_FORCE_FEEDBACK = 4  # F = K F_hat on the observer without its feedback loop (Fig. 8)
LAW_HOLD = 5         # an axis that is not compliant: position-controlled, F = K (x_hold - x) - D v
LAWS = {"off": LAW_OFF, "impedance": LAW_IMPEDANCE, "rejection": LAW_REJECTION,
        "admittance": LAW_ADMITTANCE, "force-feedback": LAW_FORCE_FEEDBACK}

# --- faults ------------------------------------------------------------------
FAULT_NONE = 0
FAULT_TIME_NONFINITE = 1
FAULT_TIME_NOT_INCREASING = 2
FAULT_STALE = 3
FAULT_POSITION_NONFINITE = 4
FAULT_ENCODER_JUMP = 5
FAULT_REFERENCE_NONFINITE = 6
FAULT_OUTPUT_NONFINITE = 7
FAULT_INACTIVE = 8
FAULT_INPUT_SHAPE = 9
# raised by the runtime (ropod.runtime.runner) through CompliantController.trip
FAULT_DEADLINE = 10
FAULT_BASE = 11
FAULT_REASONS = {
    FAULT_NONE: "ok",
    FAULT_TIME_NONFINITE: "timestamp is NaN or infinite",
    FAULT_TIME_NOT_INCREASING: "timestamp did not increase (duplicate sample or time going backwards)",
    FAULT_STALE: "time step longer than max_dt (stale or missing encoder samples)",
    FAULT_POSITION_NONFINITE: "encoder position is NaN or infinite",
    FAULT_ENCODER_JUMP: "encoder jumped: implied speed above max_speed (wrap or glitch)",
    FAULT_REFERENCE_NONFINITE: "reference velocity or acceleration is NaN or infinite",
    FAULT_OUTPUT_NONFINITE: "computed force was not finite (overflow)",
    FAULT_INACTIVE: "controller is not active",
    FAULT_INPUT_SHAPE: "time, position or reference is not a number / three numbers",
    FAULT_DEADLINE: "no control period finished on time for longer than the drive timeout",
    FAULT_BASE: "the base did not answer (read failed or timed out)",
}

# a zero friction deadband is a plain sign: the direction's scale then (m/s, rad/s)
MIN_DEADBAND = 1e-9
# the sustain rule judges a motion e' = v - v_ref above this fraction of the friction deadband
# (0.1: 1 mm/s, 5 mrad/s by default; well below the flicker of one count at rest, 5 mm/s filtered)
SUSTAIN_MOTION = 0.1
# the order p of the friction norm (an even integer; control/assist.py)
FRICTION_NORM = 4

# --- kernel layout -----------------------------------------------------------
# parameter row (per axis)
C_MASS_N, C_DAMP_N, C_COUL_N, C_MASS_D, C_DAMP_D, C_COUL_D = 0, 1, 2, 3, 4, 5
C_POLE_Q, C_GAIN_ACC, C_ORDER, C_POLE_V, C_DEADBAND, C_MAX_SPEED = 6, 7, 8, 9, 10, 11
C_LAW, C_DT, C_DT_MAX = 12, 13, 14
C_FORCE_GAIN, C_PC_B0, C_PC_B1, C_PC_A1 = 15, 16, 17, 18
C_FADE_LO, C_FADE_HI, C_ACC_MAX = 19, 20, 21  # x, y rows: translation; phi row: yaw
C_BUMP_DECAY = 22
# per-wheel nominal model (issue 6, control/wheel_nominal.py): row 0 holds the switch; row i
# the off-diagonal damping of axis i; row j (j < 3) the kinematics and friction of wheel j
C_WHEEL_MODEL = 23          # 1: nominal friction and damping per wheel (W1); 0: per axis, eq. (1)
C_DAMP_ROW = 24             # 24..26: row i of the nominal body damping matrix (W1)
C_WHEEL_J, C_WHEEL_COUL, C_WHEEL_DEADBAND = 27, 30, 31  # J_j (3), c_n,j (N), rim deadband (m/s)
C_WHEEL_RELEASE = 32        # row 0: 1 = a wheel at rest gets the sign of its translational rim speed
C_MASS_RATIO = 33           # M_n / M_d of eq. (5) with the whole aid (alpha = 1)
C_SUSTAIN_LO, C_SUSTAIN_HI = 34, 35  # row 0: the sustain rule's ramp (control/assist.py); 0, 0: off
C_TWIST_FRICTION = 36       # row 0: 1 = nominal Coulomb friction along the twist's direction
C_HOLD_K, C_HOLD_D = 37, 38  # a held axis' stiffness (N/m, N m/rad) and damping (N s/m, N m s/rad)
N_CONTROLLER_PARAMS = 39
# state row (per axis)
X_POS_PREV, X_T_PREV, X_INIT, X_VEL, X_VEL_LAW, X_F_HAT, X_ACC, X_F_CMD, X_FAULT = range(9)
X_POS_D, X_VEL_DEV, X_PC_ERR, X_PC_U = 9, 10, 11, 12  # X_POS_D: admittance's x_d, a hold's x_hold
X_REST, X_ALPHA, X_F_UNLIMITED, X_ALLOC_SCALE, X_ALLOC_LIMIT, X_ACC_USED = 13, 14, 15, 16, 17, 18
X_BUMP = 19  # bumpless-transfer offset after a parameter change, decaying
X_OBSERVER = 20
# allocation table (one row per wheel)
A_W2F, A_T2R, A_MAX_FORCE, A_MAX_POWER, A_RIM_SPEED, A_FORCE, A_RIM_PREV, A_MARGIN = 0, 3, 6, 7, 8, 9, 10, 11
N_ALLOC_COLS = 12
N_CONTROLLER_STATE = X_OBSERVER + N_OBSERVER_STATE

# --- kernel structure (ropod._jit.has) ------------------------------------------
# The discrete choices of a configuration (laws, observer order, per-wheel model,
# fades, acceleration limits, allocation). A batch's kernel holds only the code its
# configuration runs: no other laws, no loop over the observer's order, no fade or
# limit it does not have. With the plant's own structure (ropod.plant.decoupled)
# that took a 10^4-robot batch from 39 to 26 ns per axis-step on one thread. Every
# pruned path is a no-op for the configurations without it (an infinite fade or
# limit, an unused law), so the results are the same bit for bit.
K_LAWS = 0  # bit K_LAWS + law: that law acts on some axis (bits 0..5)
K_ORDER = 6  # bits 6..8: the observer's order (1..4)
K_WHEEL_MODEL, K_FADE_T, K_FADE_R, K_ACC_T, K_ACC_R, K_ALLOC = 9, 10, 11, 12, 13, 14


def kernel_structure(P: np.ndarray, A: np.ndarray) -> int:
    """What the controllers of a packed (..., 3, N_CONTROLLER_PARAMS) array and their
    allocation table A may need, as one int: a choice's bit is set when any of them uses it
    (its code is then compiled and the parameters decide at run time, as in GENERIC).
    Read from the packed values the kernel reads, so it cannot disagree with them.
    GENERIC when the observer orders differ (the order is a constant, not a bit).
    """
    P = np.asarray(P)
    orders = np.unique(P[..., C_ORDER])
    if orders.size != 1:
        return GENERIC
    s = int(orders[0]) << K_ORDER
    for law in np.unique(P[..., C_LAW]):
        s |= 1 << (K_LAWS + int(law))
    row_t, row_r = P[..., 0, :], P[..., 2, :]  # translation (x row) and yaw settings
    for bit, used in ((K_WHEEL_MODEL, row_t[..., C_WHEEL_MODEL] != 0.0),
                      (K_FADE_T, np.isfinite(row_t[..., C_FADE_LO])), (K_FADE_R, np.isfinite(row_r[..., C_FADE_LO])),
                      (K_ACC_T, np.isfinite(row_t[..., C_ACC_MAX])), (K_ACC_R, np.isfinite(row_r[..., C_ACC_MAX])),
                      (K_ALLOC, A.shape[0] > 0)):
        s |= int(bool(np.any(used))) << bit
    return s


@njit_inline
def enter_safe_state(S, A, out, code):
    for i in range(3):
        S[i, X_FAULT] = code
        S[i, X_F_CMD] = 0.0
        out[i] = 0.0
    for j in range(A.shape[0]):
        A[j, A_FORCE] = 0.0
    return code


@njit_inline
def nonfinite_sum(v):
    """(v0 - v0) + (v1 - v1) + (v2 - v2): 0 when the three values are finite, NaN otherwise."""
    return (v[0] - v[0]) + (v[1] - v[1]) + (v[2] - v[2])


@njit_inline
def nominal_friction(P, S, i, wheel_model):
    """Nominal Coulomb friction on axis i (N or N m) at the law's velocity S[:, X_VEL_LAW].

    Per axis (eq. 1): F_c,n sgn(v_i), or with ``twist_friction`` F_c,n s_i(nu), s the
    direction of the whole twist (control/assist.py). Per wheel (W1, ``wheel_model``):
    sum_j J_ji c_n,j sgn(J_j nu).
    """
    if not wheel_model and P[0, C_TWIST_FRICTION] == 0.0:
        return P[i, C_COUL_N] * friction_sign(S[i, X_VEL_LAW], P[i, C_DEADBAND])
    if not wheel_model:
        # the Coulomb friction of the whole twist, direction kept (control/assist.py): the
        # gradient of the p-norm of the speeds in deadband units, the plain ramp inside it
        norm_p = 0.0
        for l in range(3):
            norm_p += (S[l, X_VEL_LAW] / max(P[l, C_DEADBAND], MIN_DEADBAND)) ** FRICTION_NORM
        u = S[i, X_VEL_LAW] / max(P[i, C_DEADBAND], MIN_DEADBAND)
        if norm_p <= 1.0:
            return P[i, C_COUL_N] * u
        return P[i, C_COUL_N] * u ** (FRICTION_NORM - 1) / norm_p ** (1.0 - 1.0 / FRICTION_NORM)
    f = 0.0
    for j in range(3):
        translation = P[j, C_WHEEL_J] * S[0, X_VEL_LAW] + P[j, C_WHEEL_J + 1] * S[1, X_VEL_LAW]
        sgn = friction_sign(translation + P[j, C_WHEEL_J + 2] * S[2, X_VEL_LAW], P[j, C_WHEEL_DEADBAND])
        if P[0, C_WHEEL_RELEASE] != 0.0:
            # (W2) a wheel that moves less than the translation would move it (held by
            # stiction while the base pivots) is compensated along its translational rim speed
            release = friction_sign(translation, P[j, C_WHEEL_DEADBAND])
            if abs(release) > abs(sgn):
                sgn = release
        f += P[j, C_WHEEL_J + i] * P[j, C_WHEEL_COUL] * sgn
    return f


@njit_inline
def damping_cross(P, S, i, column, base):
    """Off-diagonal nominal damping of axis i: sum_{l != i} D_il S[l, column + base] (0 per axis)."""
    f = 0.0
    for l in range(3):
        if l != i:
            f += P[i, C_DAMP_ROW + l] * S[l, column + base]
    return f


@njit_inline
def sustain(P, S, v_ref):
    """The sustain rule's factor in [0, 1] from the estimated push S[:, X_F_HAT] (control/assist.py).

    Over the compliant axes, with e' = v - v_ref the motion the push must ask for: the
    power of the estimated push the felt friction sees, (F_hat - M_d a) . e', against the
    power the felt Coulomb friction takes, sum F_c,d |e'|; 1 when e' is below
    SUSTAIN_MOTION of the friction deadband on every axis (nothing to sustain; a
    rounding-level e' has no direction) or without the rule.
    """
    if not P[0, C_SUSTAIN_HI] > 0.0:
        return 1.0
    push_power = 0.0
    felt_power = 0.0
    moving = False
    for i in range(3):
        if P[i, C_LAW] != LAW_OFF and P[i, C_LAW] != LAW_HOLD:
            v = S[i, X_VEL_LAW] - v_ref[i]
            # (2): the push the felt friction sees, F_hat - M_d e'' (a base slowing down as
            # the felt one does is not sustained; one that does not slow down is)
            push_power += (S[i, X_F_HAT] - P[i, C_MASS_D] * S[i, X_ACC_USED]) * v
            felt_power += P[i, C_COUL_D] * abs(v)
            moving = moving or abs(v) > SUSTAIN_MOTION * P[i, C_DEADBAND]
    if not (moving and felt_power > 0.0):
        return 1.0
    return sustain_factor(push_power / felt_power, P[0, C_SUSTAIN_LO], P[0, C_SUSTAIN_HI])


@njit_inline
def law_wrench(P, S, i, structure, wheel_model, alpha, mass_d, damping_d, f_hat, friction_n,
               position, v_ref, a_ref, dt):
    """The compliant law of axis i: (force N or torque N m, d force / d F_hat).

    ``dt`` (s) is the time that really passed since the last sample (one period, or a
    few across a lost period): the admittance reference model integrates over it.

    The law computes a wrench and nothing else: the safety layer (:func:`controller_step`)
    chose the desired dynamics it is given (``mass_d``, ``damping_d`` and the Coulomb level
    faded by ``alpha``, Section IX-A), limited the acceleration inside ``f_hat`` (IX-B),
    and applies the fade's zero, the wheel limits and the faults to what it returns.
    """
    law = int(P[i, C_LAW])
    v_law = S[i, X_VEL_LAW]
    # (each law's test first asks the structure, a constant in a batch, whether it is used)
    if has(structure, K_LAWS + LAW_IMPEDANCE, True) and law == LAW_IMPEDANCE:
        # with the whole aid the mass ratio is a parameter (this division headed the law's chain)
        k = P[i, C_MASS_RATIO] if alpha == 1.0 else P[i, C_MASS_N] / mass_d
        sgn_e = friction_sign(v_law - v_ref, P[i, C_DEADBAND])
        if wheel_model:
            # (5) with the nominal friction and damping of (W1); the fade moves the desired
            # friction towards the nominal one as a force (alpha = 0, x_ref = 0: zero force)
            force = impedance_force(
                P[i, C_MASS_N], P[i, C_DAMP_N], friction_n, k, damping_d,
                faded(friction_n, P[i, C_COUL_D] * sgn_e, alpha), f_hat, v_law, 1.0, 1.0, v_ref, a_ref)
            force += (1.0 - k * (1.0 - alpha)) * damping_cross(P, S, i, X_VEL_LAW, 0)
        else:
            force = impedance_force(
                P[i, C_MASS_N], P[i, C_DAMP_N], friction_n, k, damping_d,
                faded(P[i, C_COUL_N], P[i, C_COUL_D], alpha), f_hat, v_law, 1.0, sgn_e, v_ref, a_ref)
        return force, k - 1.0
    if has(structure, K_LAWS + LAW_ADMITTANCE, True) and law == LAW_ADMITTANCE:
        # (6) with the faded desired dynamics: the reference the position loop holds is the
        # felt base of IX-A (the nominal one at alpha = 0)
        x_d, v_dev = reference_model_step(
            S[i, X_POS_D], S[i, X_VEL_DEV], f_hat, v_ref, mass_d, damping_d,
            faded(P[i, C_COUL_N], P[i, C_COUL_D], alpha),
            friction_sign(S[i, X_VEL_DEV], P[i, C_DEADBAND]), dt)
        err = x_d - position
        u = lead_lag_step(err, S[i, X_PC_ERR], S[i, X_PC_U], P[i, C_PC_B0], P[i, C_PC_B1], P[i, C_PC_A1])
        S[i, X_POS_D] = x_d
        S[i, X_VEL_DEV] = v_dev
        S[i, X_PC_ERR] = err
        S[i, X_PC_U] = u
        # Fig. 7: position loop on the base made nominal by the observer's feedback
        return u - f_hat + friction_n, 0.0
    if has(structure, K_LAWS + LAW_FORCE_FEEDBACK, True) and law == LAW_FORCE_FEEDBACK:
        gain = faded_force_gain(P[i, C_FORCE_GAIN], alpha)
        return force_feedback_force(gain, f_hat), gain
    if has(structure, K_LAWS + LAW_REJECTION, True) and law == LAW_REJECTION:
        return -f_hat, 0.0
    if has(structure, K_LAWS + LAW_HOLD, True) and law == LAW_HOLD:
        # an axis that is not compliant is position-controlled (Section VIII: "x, y compliant,
        # yaw position-controlled"): a PD on the encoder position about x_hold, the position at
        # activation (docs/safety.md, "Heading hold"); no fade or aid acts on it
        return P[i, C_HOLD_K] * (S[i, X_POS_D] - position) - P[i, C_HOLD_D] * v_law, 0.0
    return 0.0, 0.0


@njit_inline
def controller_step(P, S, A, t, position, v_ref, a_ref, out, structure):
    """One control period for one robot; returns a fault code (0 = ok).

    P, S: (3, N_CONTROLLER_PARAMS) parameters and (3, N_CONTROLLER_STATE) state.
    A: (n_wheels, N_ALLOC_COLS) allocation table and wheel outputs (0 rows: none).
    t: sample time (s); position: encoder positions x, y (m), phi (rad);
    v_ref, a_ref: reference velocity and acceleration (zero for x_ref = 0).
    out: applied body force x, y (N) and torque phi (N m), written in place.
    structure: :func:`kernel_structure` of P and A (a compile-time constant), or GENERIC.
    """
    latched = S[0, X_FAULT]
    if latched != 0.0:
        return enter_safe_state(S, A, out, int(latched))
    # x - x is 0 for a finite x and NaN for inf or NaN: one test of the sum on the common path
    # instead of ten branches (a batch's closed loop is instruction-bound); only when it fails
    # are the inputs tested one by one, for the fault code
    if not (t - t + nonfinite_sum(position) + nonfinite_sum(v_ref) + nonfinite_sum(a_ref)) == 0.0:
        if not math.isfinite(t):
            return enter_safe_state(S, A, out, FAULT_TIME_NONFINITE)
        if not nonfinite_sum(position) == 0.0:
            return enter_safe_state(S, A, out, FAULT_POSITION_NONFINITE)
        return enter_safe_state(S, A, out, FAULT_REFERENCE_NONFINITE)
    if S[0, X_INIT] == 0.0:  # first sample: no velocity yet, no assistance
        for i in range(3):
            S[i, X_POS_PREV] = position[i]
            S[i, X_POS_D] = position[i]  # admittance's x_d and a hold's x_hold start where the robot is
            S[i, X_T_PREV] = t
            S[i, X_INIT] = 1.0
            S[i, X_F_CMD] = 0.0
            out[i] = 0.0
        for j in range(A.shape[0]):
            A[j, A_FORCE] = 0.0
        return FAULT_NONE
    # dt: the real time since the last sample. Lost periods up to max_dt (a runtime sets it
    # to its drive timeout) are stepped across with it: the velocity, the encoder-jump test
    # and the admittance reference model use it; the filters (L, Q, c_acc, the position
    # loop) hold their one-period discretisation for the step (a documented hold:
    # docs/runtime.md measures the felt dynamics with lost periods against a clean run)
    dt = t - S[0, X_T_PREV]
    if not dt > 0.0:
        return enter_safe_state(S, A, out, FAULT_TIME_NOT_INCREASING)
    if dt > P[0, C_DT_MAX]:
        return enter_safe_state(S, A, out, FAULT_STALE)
    for i in range(3):
        if abs(position[i] - S[i, X_POS_PREV]) > P[i, C_MAX_SPEED] * dt:
            return enter_safe_state(S, A, out, FAULT_ENCODER_JUMP)
    # observer, per axis: F_hat = M_n acc + rest (acceleration saturated below)
    inv_dt = 1.0 / dt
    wheel_model = has(structure, K_WHEEL_MODEL, P[0, C_WHEEL_MODEL] != 0.0)
    order = int(P[0, C_ORDER]) if structure < 0 else (structure >> K_ORDER) & 7
    for i in range(3):
        velocity = (position[i] - S[i, X_POS_PREV]) * inv_dt
        S[i, X_VEL_LAW] = P[i, C_POLE_V] * S[i, X_VEL_LAW] + (1.0 - P[i, C_POLE_V]) * velocity
        S[i, X_VEL] = velocity
    for i in range(3):
        acc, rest = observer_axis_step(
            S, i, X_OBSERVER, P[i, C_POLE_Q], P[i, C_GAIN_ACC], order, P[i, C_POLE_V],
            P[i, C_DAMP_N], nominal_friction(P, S, i, wheel_model), S[i, X_VEL_LAW], 1.0, S[i, X_F_CMD])
        S[i, X_ACC] = acc
        S[i, X_REST] = rest
    if wheel_model:  # (W1): the coupled damping acts on every axis' Q-filtered velocity
        last_stage = Q_VEL + order - 1
        for i in range(3):
            S[i, X_REST] += damping_cross(P, S, i, X_OBSERVER, last_stage)
    # IX-B: the acceleration the observer uses, planar norm and yaw limited
    # (without a limit, C_ACC_MAX is inf and the generic path's saturation is a no-op)
    acc_x, acc_y = S[0, X_ACC], S[1, X_ACC]
    if has(structure, K_ACC_T, True):
        acc_x, acc_y = saturate_norm(acc_x, acc_y, P[0, C_ACC_MAX])
    acc_phi = S[2, X_ACC]
    if has(structure, K_ACC_R, True):
        acc_phi = min(max(acc_phi, -P[2, C_ACC_MAX]), P[2, C_ACC_MAX])
    # IX-A: aid factor from the planar speed and the yaw rate (without a fade its speeds
    # are inf and alpha is 1; the square root only where the fade acts)
    alpha_t = 1.0
    if has(structure, K_FADE_T, True):
        speed_sq = S[0, X_VEL_LAW] ** 2 + S[1, X_VEL_LAW] ** 2
        if speed_sq > P[0, C_FADE_LO] ** 2:
            alpha_t = fade(math.sqrt(speed_sq), P[0, C_FADE_LO], P[0, C_FADE_HI])
    alpha_r = 1.0
    if has(structure, K_FADE_R, True):
        alpha_r = fade(abs(S[2, X_VEL_LAW]), P[2, C_FADE_LO], P[2, C_FADE_HI])
    # the estimated push of every axis, the limited acceleration inside it (IX-B)
    for i in range(3):
        acc_used = acc_x if i == 0 else (acc_y if i == 1 else acc_phi)
        S[i, X_ACC_USED] = acc_used
        S[i, X_F_HAT] = P[i, C_MASS_N] * acc_used + S[i, X_REST]
    # the layer's aid factors: the yaw-rate fade on every axis (rotation mixes the wheels'
    # rim speeds, where the per-axis model and the aid built on it are wrong); the planar
    # speed fade and the sustain rule on x and y (a yaw axis that keeps its aid while the
    # translation's fades keeps predicting the torque of uneven wheels, (W1): docs/safety.md)
    alpha_t *= alpha_r
    faded_t = alpha_t  # the fades' factor of x and y, recorded (X_ALPHA); the sustain rule's is not
    alpha_t *= sustain(P, S, v_ref)
    for i in range(3):
        alpha = alpha_t if i < 2 else alpha_r
        v_law = S[i, X_VEL_LAW]
        friction_n = nominal_friction(P, S, i, wheel_model)
        f_hat = S[i, X_F_HAT]
        # what the unsaturated acceleration would add to F_hat (for the F_hat gain below)
        hidden = P[i, C_MASS_N] * (S[i, X_ACC] - S[i, X_ACC_USED])
        # IX-A: the desired dynamics the layer hands the law, moved towards the nominal ones
        mass_d = faded(P[i, C_MASS_N], P[i, C_MASS_D], alpha)
        damping_d = faded(P[i, C_DAMP_N], P[i, C_DAMP_D], alpha)
        force, gain = law_wrench(P, S, i, structure, wheel_model, alpha, mass_d, damping_d, f_hat,
                                 friction_n, position[i], v_ref[i], a_ref[i], dt)
        if alpha == 0.0 and P[i, C_LAW] != LAW_HOLD:
            # no aid at all: zero wrench whatever the law (a hold is no aid: it stays), and a position loop's reference
            # re-anchored on the measured state (it holds nothing, resumes without a jump)
            force, gain = 0.0, 0.0
            S[i, X_POS_D] = position[i]
            S[i, X_VEL_DEV] = v_law - v_ref[i]
            S[i, X_PC_ERR] = 0.0
            S[i, X_PC_U] = 0.0
        S[i, X_POS_PREV] = position[i]
        S[i, X_T_PREV] = t
        S[i, X_ALPHA] = faded_t if i < 2 else alpha_r
        S[i, X_F_UNLIMITED] = force + gain * hidden
        # bumpless change of parameters: the offset to the old law's output decays
        out[i] = force + S[i, X_BUMP]
        S[i, X_BUMP] *= P[i, C_BUMP_DECAY]
    # allocation: wheel forces within force and power limits, one common scale
    if has(structure, K_ALLOC, True) and A.shape[0] > 0:
        # rim speed for the power limit, judged for the coming period: the encoder speed
        # is the mean of the last one (half a period old) and the wheel keeps
        # accelerating for one more, so take |s| + 2 |s - s_prev| (>= 1.5 a dt ahead),
        # or the filtered speed if larger (it lags, but has no one-count flicker),
        # plus a margin for the encoder's quantisation (a count per period)
        for j in range(A.shape[0]):
            raw = A[j, A_T2R] * S[0, X_VEL] + A[j, A_T2R + 1] * S[1, X_VEL] + A[j, A_T2R + 2] * S[2, X_VEL]
            filt = (A[j, A_T2R] * S[0, X_VEL_LAW] + A[j, A_T2R + 1] * S[1, X_VEL_LAW]
                    + A[j, A_T2R + 2] * S[2, X_VEL_LAW])
            ahead = abs(raw) + 2.0 * abs(raw - A[j, A_RIM_PREV])
            A[j, A_RIM_PREV] = raw
            A[j, A_RIM_SPEED] = (ahead if ahead > abs(filt) else abs(filt)) + A[j, A_MARGIN]
        scale, limit, wheel = allocate_wrench(A[:, A_W2F:A_W2F + 3], A[0, A_MAX_FORCE], A[0, A_MAX_POWER],
                                              out, A[:, A_RIM_SPEED], A[:, A_FORCE])
        S[0, X_ALLOC_SCALE] = scale
        S[0, X_ALLOC_LIMIT] = limit
        for i in range(3):
            out[i] *= scale  # the applied wrench J^T f = scale * commanded (linear allocation)
    for i in range(3):
        if not math.isfinite(out[i]):
            return enter_safe_state(S, A, out, FAULT_OUTPUT_NONFINITE)
        S[i, X_F_CMD] = out[i]  # the observer's F_in next period: what the motors really apply
    return FAULT_NONE


@njit_kernel
def controller_update(P, S, A, t, position, io):
    """controller_step for a caller outside numba: io rows are v_ref, a_ref, out.

    Fewer arguments: numba's dispatcher costs about 1.2 us a call from Python
    plus about 0.08 us per array argument, most of the real-time update's cost.
    """
    return controller_step(P, S, A, t, position, io[0], io[1], io[2], GENERIC)


def inner_loop_poles(mass_nominal: float, mass_desired: float, observer: ObserverParams,
                     dt: float) -> np.ndarray:
    """Poles of the discrete loop F -> F_hat -> F closed by (5) through F_in.

    The observer subtracts Q F_in with F_in the force of the previous period,
    and (5) multiplies F_hat by (k - 1), k = M_n / M_d, so
    F = -(k - 1) Q_1(z)^n z^-1 F with Q_1 = (1 - a) z / (z - a):
    characteristic polynomial (z - a)^n + (k - 1) (1 - a)^n z^(n - 1) = 0.
    A very small desired mass (large k) pushes a pole out of the unit circle
    at 1 kHz; the ideal analysis (Q = 1, continuous time) cannot see this.
    """
    a = filter_pole(observer, dt)
    n = observer.order
    k = mass_nominal / mass_desired
    poly = np.poly(np.full(n, a))  # (z - a)^n
    tail = np.zeros(n + 1)
    tail[1] = (k - 1.0) * (1.0 - a) ** n  # z^(n-1) term
    return np.roots(poly + tail)


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the controller needs, validated where it enters.

    nominal: model of the base used by observer and law (Table III by default).
    desired: felt dynamics (Table IV by default).
    observer: Q filter (1 Hz, first order by default).
    dt: control period (s), 1 ms on the TURTLE.
    law: "impedance" (eq. 5), "admittance" (eq. 6 + position loop), "force-feedback"
        (F = K F_hat), "rejection" (observer with its feedback loop) or "off".
    compliant_axes: axes on which the law acts; the others are position-controlled
        (held where they were at activation) unless ``hold_bandwidth_hz`` is None or the
        law is "off", then they output zero.
    hold_bandwidth_hz: natural frequency (Hz) of a held (non-compliant) axis on the
        nominal model: stiffness K = M_n (2 pi f)^2 and damping D = 2 sqrt(K M_n)
        (critically damped on the nominal mass or inertia; :attr:`hold_stiffness`,
        :attr:`hold_damping`). 3.5 Hz: K = 324 N m/rad, D = 29 N m s/rad on the Table III
        yaw inertia, above the 285 N m/rad that keeps the heading within the y friction
        deadband's angle (0.0125 rad) against a 30 % stickier wheel's 3.56 N m at 0.8 m/s
        (docs/safety.md, "Heading hold"). None: no hold.
    velocity_cutoff_hz: first-order low-pass L on the encoder velocity used by
        observer, law and friction sign, and on the observer's force path so
        the estimate stays unbiased (``inf``: raw backward difference).
    friction_deadband: speed (m/s, m/s, rad/s) below which sign(v) is a ramp.
    max_speed: encoder steps implying more than this speed (m/s, m/s, rad/s)
        are glitches and trip the safe state.
    max_dt: longest accepted time between samples (s); longer is stale.
    real: the real base, if known, to check eqs. (20)/(34) exactly; otherwise
        the conservative rule real >= nominal is applied.
    force_gain: K of force feedback (> 0).
    position_controller: admittance's inner lead-lag per axis (x, y, phi); by
        default the thesis's (300 N/m, 0.01 Hz, 20 Hz) on x and y, and on phi
        the same scaled by nominal inertia / mass (same bandwidth).
    speed_fade, yaw_rate_fade: (lower, upper) speed (m/s of the planar speed,
        rad/s of |yaw rate|) between which the aid fades out along a half cosine
        (Section IX-A; 0.75/1.25 m/s as in its experiment; 0.3/0.8 rad/s so that
        no aid is left where the per-axis model fails on a turning base, see
        docs/safety.md); every law; the speed fade on x and y, the yaw-rate fade on
        every axis; None: no fade.
    sustain: (lower, upper) of the sustain rule (control/assist.py): the aid fades
        out on x and y as the power of the estimated push the felt friction sees
        falls from ``upper`` to ``lower`` times the felt Coulomb friction's; None: no rule.
    twist_friction: the nominal Coulomb friction acts along the direction of the
        whole twist (the 4-norm's gradient, control/assist.py) instead of per axis
        (eq. 1); identical along each axis; False: per axis, as in the thesis.
    accel_limit, yaw_accel_limit: largest planar acceleration norm (m/s^2) and
        yaw acceleration (rad/s^2) the observer uses (Section IX-B); None: none.
    geometry, wheel_limits: omni-wheel layout and per-wheel force/power
        limits; the wrench is scaled down (direction kept) to respect them and
        the observer is fed what is applied. geometry None: no allocation.
    rim_speed_margin: m/s added to each wheel's estimated rim speed for the
        power limit, so that quantisation cannot hide power: one encoder count
        per period (4.6e-5 m / 1 ms = 0.046 m/s with the default encoders) plus
        1.5 periods of a 20 m/s^2 acceleration (0.03 m/s), rounded up.
    bumpless_time: time constant (s) over which the force offset left by a
        change of nominal parameters while active decays (``set_nominal``).
    wheel_nominal: nominal friction and damping per wheel
        (:class:`~ropod.control.wheel_nominal.WheelNominal`, eq. W1), used by
        observer and law in place of ``nominal``'s per-axis damping and
        Coulomb friction (its masses stay); None: per axis, the thesis's eq. (1).
    """

    nominal: RobotParams = TABLE_III
    desired: RobotParams = TABLE_IV
    observer: ObserverParams = field(default_factory=ObserverParams)
    dt: float = SAMPLE_TIME
    law: str = "impedance"
    compliant_axes: tuple[str, ...] = AXES
    velocity_cutoff_hz: float = 20.0
    friction_deadband: PerAxis | tuple | float = (0.01, 0.01, 0.05)
    max_speed: PerAxis | tuple | float = (5.0, 5.0, 15.0)
    max_dt: float | None = None
    real: RobotParams | None = None
    force_gain: float = 1.0
    position_controller: tuple[PositionController, ...] | PositionController | None = None
    speed_fade: tuple[float, float] | None = (0.75, 1.25)
    yaw_rate_fade: tuple[float, float] | None = (0.3, 0.8)
    sustain: tuple[float, float] | None = (0.5, 0.9)
    twist_friction: bool = True
    hold_bandwidth_hz: float | None = 3.5
    accel_limit: float | None = 0.5
    yaw_accel_limit: float | None = 1.5
    geometry: OmniGeometry | None = field(default_factory=OmniGeometry)
    wheel_limits: WheelLimits = field(default_factory=WheelLimits)
    rim_speed_margin: float = 0.1
    bumpless_time: float = 0.5
    wheel_nominal: WheelNominal | None = None

    def __post_init__(self) -> None:
        check_positive("dt", self.dt)
        if self.law not in LAWS:
            raise ParameterError(f"law = {self.law!r}: must be one of {sorted(LAWS)}")
        for axis in self.compliant_axes:
            if axis not in AXES:
                raise ParameterError(f"compliant_axes: {axis!r} is not one of {AXES}")
        if not self.velocity_cutoff_hz > 0.0:
            raise ParameterError(f"velocity_cutoff_hz = {self.velocity_cutoff_hz!r}: must be > 0 (inf: off)")
        object.__setattr__(self, "friction_deadband", per_axis("friction_deadband", self.friction_deadband))
        object.__setattr__(self, "max_speed", per_axis("max_speed", self.max_speed, check_positive))
        max_dt = 5.0 * self.dt if self.max_dt is None else self.max_dt
        check_positive("max_dt", max_dt)
        if max_dt < self.dt:
            raise ParameterError(f"max_dt = {max_dt!r}: must be >= dt = {self.dt!r}")
        object.__setattr__(self, "max_dt", float(max_dt))
        check_positive("force_gain", self.force_gain)
        pc = self.position_controller
        if pc is None:
            base = PositionController()
            pc = (base, base, base.scaled(self.nominal.phi.mass / self.nominal.y.mass))
        elif isinstance(pc, PositionController):
            pc = (pc, pc, pc)
        pc = tuple(pc)
        if len(pc) != 3 or not all(isinstance(c, PositionController) for c in pc):
            raise ParameterError(f"position_controller = {pc!r}: must be one or three PositionController")
        object.__setattr__(self, "position_controller", pc)
        for name in ("speed_fade", "yaw_rate_fade", "sustain"):
            pair = getattr(self, name)
            if pair is not None:
                lo, hi = (check_nonnegative(f"{name}[0]", pair[0]), check_positive(f"{name}[1]", pair[1]))
                if not lo < hi:
                    raise ParameterError(f"{name} = {pair!r}: must satisfy lower < upper")
                object.__setattr__(self, name, (lo, hi))
        for name in ("accel_limit", "yaw_accel_limit"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        if self.geometry is not None and not isinstance(self.geometry, OmniGeometry):
            raise ParameterError(f"geometry = {self.geometry!r}: must be an OmniGeometry or None")
        if not isinstance(self.twist_friction, (bool, np.bool_)):
            raise ParameterError(f"twist_friction = {self.twist_friction!r}: must be True or False")
        if self.hold_bandwidth_hz is not None:
            object.__setattr__(self, "hold_bandwidth_hz", check_positive("hold_bandwidth_hz", self.hold_bandwidth_hz))
        check_nonnegative("rim_speed_margin", self.rim_speed_margin)
        check_positive("bumpless_time", self.bumpless_time)
        if self.wheel_nominal is not None and not isinstance(self.wheel_nominal, WheelNominal):
            raise ParameterError(f"wheel_nominal = {self.wheel_nominal!r}: must be a WheelNominal or None")
        if not isinstance(self.wheel_limits, WheelLimits):
            raise ParameterError(f"wheel_limits = {self.wheel_limits!r}: must be WheelLimits")
        if self.law == "force-feedback":
            for axis in self.compliant_axes:
                check_force_feedback_design(axis, self.nominal_axes.axis(axis), self.force_gain,
                                            None if self.real is None else self.real.axis(axis))
        if self.law in ("impedance", "admittance"):  # same criteria, Section VI-B
            for axis in self.compliant_axes:
                nominal, desired = self.nominal_axes.axis(axis), self.desired.axis(axis)
                check_impedance_design(axis, nominal, desired,
                                       None if self.real is None else self.real.axis(axis))
                poles = inner_loop_poles(nominal.mass, desired.mass, self.observer, self.dt)
                if self.law == "impedance" and np.max(np.abs(poles)) >= 1.0:
                    raise ParameterError(
                        f"{axis}: desired mass = {desired.mass!r}: the discrete loop through the "
                        f"observer's F_in needs |z| < 1, has |z| = {np.max(np.abs(poles)):.6g} "
                        f"(M_n/M_d = {nominal.mass / desired.mass:.4g} too large at dt = {self.dt!r} s)")

    @property
    def nominal_axes(self) -> RobotParams:
        """The per-axis nominal of the design checks (eqs. 20, 34) and the per-axis terms of (5).

        ``nominal`` itself, or with ``wheel_nominal`` its masses with (W1)'s
        diagonal damping and power-equivalent Coulomb levels per axis.
        """
        if self.wheel_nominal is None:
            return self.nominal
        damping = np.diag(self.wheel_nominal.body_damping)
        coulomb = self.wheel_nominal.equivalent_coulomb
        return RobotParams(*(AxisParams(self.nominal.axis(a).mass, float(damping[i]), float(coulomb[i]))
                             for i, a in enumerate(AXES)))

    @property
    def held_axes(self) -> tuple[str, ...]:
        """The axes that are position-controlled: not compliant, with a hold and a law other than "off"."""
        if self.hold_bandwidth_hz is None or self.law == "off":
            return ()
        return tuple(a for a in AXES if a not in self.compliant_axes)

    @property
    def hold_stiffness(self) -> PerAxis:
        """K = M_n (2 pi f_hold)^2 per axis (N/m, N/m, N m/rad) of a held axis; 0 without a hold."""
        omega = 0.0 if self.hold_bandwidth_hz is None else 2.0 * math.pi * self.hold_bandwidth_hz
        return PerAxis(*(self.nominal.axis(a).mass * omega ** 2 for a in AXES))

    @property
    def hold_damping(self) -> PerAxis:
        """D = 2 sqrt(K M_n) per axis (N s/m, N s/m, N m s/rad): critical damping on the nominal model."""
        return PerAxis(*(2.0 * math.sqrt(k * self.nominal.axis(a).mass)
                         for k, a in zip(self.hold_stiffness, AXES)))

    def kernel_params(self) -> np.ndarray:
        """Pack into the kernel's (3, N_CONTROLLER_PARAMS) array."""
        P = np.zeros((3, N_CONTROLLER_PARAMS))
        a_q = filter_pole(self.observer, self.dt)
        c_acc = derivative_gain(self.observer, self.dt)
        a_v = 0.0 if math.isinf(self.velocity_cutoff_hz) else math.exp(
            -2.0 * math.pi * self.velocity_cutoff_hz * self.dt)
        nominal = self.nominal_axes
        for i, axis in enumerate(AXES):
            n, d = nominal.axis(axis), self.desired.axis(axis)
            law = (LAWS[self.law] if axis in self.compliant_axes
                   else LAW_HOLD if axis in self.held_axes else LAW_OFF)
            fade_pair = self.speed_fade if i < 2 else self.yaw_rate_fade
            acc_max = self.accel_limit if i < 2 else self.yaw_accel_limit
            P[i] = (n.mass, n.damping, n.coulomb, d.mass, d.damping, d.coulomb,
                    a_q, c_acc, self.observer.order, a_v,
                    tuple(self.friction_deadband)[i], tuple(self.max_speed)[i],
                    law, self.dt, self.max_dt,
                    self.force_gain, *self.position_controller[i].tustin(self.dt),
                    *(fade_pair if fade_pair is not None else (math.inf, math.inf)),
                    acc_max if acc_max is not None else math.inf,
                    math.exp(-self.dt / self.bumpless_time),
                    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                    n.mass / faded(n.mass, d.mass, 1.0),  # as the kernel's alpha < 1 branch computes it
                    *(self.sustain if self.sustain is not None else (0.0, 0.0)),
                    1.0 if self.twist_friction else 0.0,
                    tuple(self.hold_stiffness)[i], tuple(self.hold_damping)[i])
        w = self.wheel_nominal
        if w is not None:
            P[0, C_WHEEL_MODEL] = 1.0
            P[0, C_WHEEL_RELEASE] = 1.0 if w.release else 0.0
            body = w.body_damping
            J = np.asarray(w.geometry.twist_to_rim)
            for i in range(3):
                P[i, C_DAMP_ROW:C_DAMP_ROW + 3] = body[i]
                P[i, C_WHEEL_J:C_WHEEL_J + 3] = J[i]  # row i also holds wheel i (three wheels)
                P[i, C_WHEEL_COUL] = w.coulomb[i]
                P[i, C_WHEEL_DEADBAND] = w.deadband
        return P

    def allocation_table(self) -> np.ndarray:
        """(n_wheels, N_ALLOC_COLS): least-norm map, twist -> rim speed, limits; outputs zero."""
        if self.geometry is None:
            return np.zeros((0, N_ALLOC_COLS))
        g = self.geometry
        A = np.zeros((g.n_wheels, N_ALLOC_COLS))
        A[:, A_W2F:A_W2F + 3] = g.wrench_to_force
        A[:, A_T2R:A_T2R + 3] = g.twist_to_rim
        A[:, A_MAX_FORCE] = self.wheel_limits.max_force
        A[:, A_MAX_POWER] = self.wheel_limits.max_power
        A[:, A_MARGIN] = self.rim_speed_margin
        return A

    def without_safety(self) -> "ControllerConfig":
        """The same controller without the safety layer's fades (speed, yaw rate, sustain
        rule), acceleration limit, wheel limits and twist-direction friction: the thesis's
        per-axis controller of its Section VIII experiments."""
        return dataclasses.replace(self, speed_fade=None, yaw_rate_fade=None, sustain=None, twist_friction=False,
                                   accel_limit=None, yaw_accel_limit=None, geometry=None)


class CompliantController:
    """Force-sensorless compliant controller for one holonomic base.

    Inputs per period: time t (s), encoder positions (x, y in m, phi in rad),
    optional reference velocity/acceleration (default x_ref = 0).
    Output: body force x, y (N) and torque phi (N m), finite always; zeros in
    the safe state. State: observer filters, last position, last commanded
    force, fault code. ``f_ext_hat`` is the estimated push (N, N, N m).
    """

    def __init__(self, config: ControllerConfig | None = None):
        self.config: ControllerConfig | None = None
        self.active = False
        self._io = np.zeros((3, 3))  # v_ref, a_ref, output (see controller_update)
        self._out = self._io[2]
        self._refs_set = False
        self._old_params = None
        self.fault = FAULT_INACTIVE
        if config is not None:
            self.configure(config)

    def configure(self, config: ControllerConfig) -> None:
        if not isinstance(config, ControllerConfig):
            raise ParameterError(f"config = {config!r}: must be a ControllerConfig")
        self.config = config
        self.params = config.kernel_params()
        self.alloc = config.allocation_table()
        self.state = np.zeros((3, N_CONTROLLER_STATE))
        self.active = False
        self.fault = FAULT_INACTIVE

    def activate(self) -> None:
        """Start (or re-start after a fault): clear state; the next sample initialises."""
        if self.config is None:
            raise RuntimeError("configure() the controller before activate()")
        self.reset()
        self.active = True
        self.fault = FAULT_NONE

    def set_nominal(self, nominal: RobotParams) -> None:
        """New nominal parameters (e.g. after identifying a load), bumpless while active.

        The new configuration is validated first. While active, the next update
        computes the force with the old and with the new parameters from the
        same state, applies the old one, and lets the difference decay with
        ``bumpless_time``: no jump in commanded force.
        """
        new = dataclasses.replace(self.config, nominal=nominal)
        if not self.active:
            self.config, self.params = new, new.kernel_params()
            return
        self._old_params = self.params
        self.config, self.params = new, new.kernel_params()

    def trip(self, code: int) -> None:
        """Enter the safe state from outside (a runtime's verdict), latched like any fault.

        code: one of :data:`FAULT_REASONS` other than ``FAULT_NONE``. The
        output buffer becomes zero now; updates return zero until ``activate()``.
        """
        if code not in FAULT_REASONS or code == FAULT_NONE:
            raise ParameterError(f"code = {code!r}: must be a fault code of FAULT_REASONS other than 0")
        self.fault = int(enter_safe_state(self.state, self.alloc, self._out, code))

    def deactivate(self) -> None:
        self.active = False
        self.fault = FAULT_INACTIVE
        self._out[:] = 0.0

    def reset(self) -> None:
        self.state[:] = 0.0
        self.alloc[:, [A_RIM_SPEED, A_FORCE, A_RIM_PREV]] = 0.0
        self._io[:] = 0.0
        self._refs_set = False

    def update(self, t: float, position, v_ref=None, a_ref=None) -> np.ndarray:
        """One period: the body wrench (3,) to apply until the next call.

        The returned array is the controller's own output buffer, overwritten
        by the next update (a real-time update allocates nothing): copy it to
        keep it. A bool, string or complex time or position raises ParameterError.
        """
        check_update_input(t, position)
        if not self.active:
            self._out[:] = 0.0
            return self._out
        try:
            t = float(t)
            if position.__class__ is not np.ndarray or position.dtype != np.float64:
                position = np.asarray(position, dtype=np.float64)
            if position.shape != (3,):
                raise ValueError("position must be three numbers")
            if v_ref is not None or a_ref is not None or self._refs_set:
                self._io[0] = 0.0 if v_ref is None else v_ref
                self._io[1] = 0.0 if a_ref is None else a_ref
                self._refs_set = v_ref is not None or a_ref is not None
        except (TypeError, ValueError):
            self.fault = int(enter_safe_state(self.state, self.alloc, self._out, FAULT_INPUT_SHAPE))
            return self._out
        if self._old_params is not None:  # bumpless switch (set_nominal)
            state, alloc = self.state.copy(), self.alloc.copy()
            controller_update(self._old_params, state, alloc, t, position, self._io)
            old = self._out.copy()
            self.fault = controller_update(self.params, self.state, self.alloc, t, position, self._io)
            self._old_params = None
            if self.fault == FAULT_NONE:
                self.state[:, X_BUMP] += old - self._out
                self.state[:, X_F_CMD] = old
                self.alloc[:] = alloc
                self._out[:] = old
            return self._out
        self.fault = controller_update(self.params, self.state, self.alloc, t, position, self._io)
        return self._out

    @property
    def output(self) -> np.ndarray:
        """The wrench of the last update (N, N, N m; zero in the safe state): the live buffer."""
        return self._out

    @property
    def reason(self) -> str:
        return FAULT_REASONS[self.fault]

    @property
    def in_safe_state(self) -> bool:
        return self.fault != FAULT_NONE

    @property
    def f_ext_hat(self) -> np.ndarray:
        return self.state[:, X_F_HAT].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.state[:, X_VEL].copy()

    @property
    def wheel_forces(self) -> np.ndarray:
        """Wheel forces (N along each drive direction) of the last update."""
        return self.alloc[:, A_FORCE].copy()

    @property
    def aid_factor(self) -> np.ndarray:
        """The fades' factor alpha per axis of the last update (Section IX-A: speed and
        yaw rate); the aid applied is this times the sustain rule's factor on x and y."""
        return self.state[:, X_ALPHA].copy()
