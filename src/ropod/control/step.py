"""The controller's per-period kernel: measure -> observer -> law -> safety -> allocation -> faults.

:func:`controller_step` is one control period for one robot over the records of
:mod:`ropod.control.records` (parameters ``p``, state ``s``, wheels ``W``), in
plain scalar arithmetic that numba compiles; it serves one robot in real time
(:func:`controller_update`) and batches of robots in sweeps alike. Each block
of the thesis is a function of its own, in the order the period runs them:
the inputs checked (:func:`check_sample`), the encoder velocity
(:func:`measure`), the disturbance observer (:func:`observe`, Section V), the
safety layer's acceleration limit (:func:`limit_acceleration`, Section IX-B),
the standstill aid (:func:`standstill`, control/standstill.py), the aid
factors (:func:`aid_factors`, Section IX-A), the compliant laws (:func:`apply_laws`,
eqs. 5 and 6, Figs. 6-8), the allocation (:func:`allocate`) and the output
check (:func:`commit`).

Safe state: zero force and torque on every axis, latched in ``s.fault``
(:class:`~ropod.control.faults.Fault`) until the state is cleared.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from .._jit import GENERIC, has, njit_inline, njit_kernel, njit_step
from ..observer import friction_sign, observer_axis_step, saturate_norm
from .admittance import lead_lag_step, reference_model_step
from .allocation import allocate_wrench
from .axle_probe import axle_probe
from .assist import fade, faded, faded_force_gain, sustain_factor
from .faults import Fault
from .force_feedback import force_feedback_force
from .impedance import impedance_force
from .records import Law
from .standstill import SHARE_LIMIT, Phase

# a zero friction deadband is a plain sign: the direction's scale then (m/s, rad/s)
MIN_DEADBAND = 1e-9
# the sustain rule judges a motion e' = v - v_ref above this fraction of the friction deadband
# (0.1: 1 mm/s, 5 mrad/s by default; well below the flicker of one count at rest, 5 mm/s filtered)
SUSTAIN_MOTION = 0.1
# the order p of the friction norm (an even integer; control/assist.py)
FRICTION_NORM = 4


class Structure(IntEnum):
    """Bit positions of a kernel's *structure* (``ropod._jit.has``).

    The discrete choices of a configuration (laws, observer order, per-wheel model,
    fades, acceleration limits, allocation). A batch's kernel holds only the code its
    configuration runs: no other laws, no loop over the observer's order, no fade or
    limit it does not have. With the plant's own structure (ropod.plant.decoupled)
    that took a 10^4-robot batch from 39 to 26 ns per axis-step on one thread. Every
    pruned path is a no-op for the configurations without it (an infinite fade or
    limit, an unused law), so the results are the same bit for bit.
    """

    LAWS = 0          # bit LAWS + law: that Law acts on some axis (bits 0..5)
    ORDER = 6         # bits 6..8: the observer's order (1..4), a value, not a flag
    WHEEL_MODEL = 9   # (W1) nominal friction per wheel
    FADE_T = 10       # planar speed fade
    FADE_R = 11       # yaw rate fade
    ACC_T = 12        # planar acceleration limit
    ACC_R = 13        # yaw acceleration limit
    ALLOC = 14        # allocation to the wheels
    STANDSTILL = 15   # the standstill aid (control/standstill.py)
    CONSTRAINED = 16  # a docked cart's fixed axle (control/constraint.py)
    MASS_CHECK = 17   # the online mass check (control/mass_check.py)
    AXLE_PROBE = 18   # the axle probe (control/axle_probe.py)


ORDER_MASK = 7  # the three bits of Structure.ORDER


def kernel_structure(P: np.ndarray) -> int:
    """What the controllers of parameter records P (any shape) may need, as one int: a
    choice's bit is set when any of them uses it (its code is then compiled and the
    parameters decide at run time, as in GENERIC). Read from the values the kernel
    reads, so it cannot disagree with them. GENERIC when the observer orders differ
    (the order is a constant, not a bit).
    """
    P = np.asarray(P)
    orders = np.unique(P["observer_order"])
    if orders.size != 1:
        return GENERIC
    s = int(orders[0]) << Structure.ORDER
    for law in np.unique(P["law"]):
        s |= 1 << (Structure.LAWS + int(law))
    for bit, used in ((Structure.WHEEL_MODEL, P["wheel_model"]),
                      (Structure.FADE_T, np.isfinite(P["speed_fade_lo"])),
                      (Structure.FADE_R, np.isfinite(P["yaw_rate_fade_lo"])),
                      (Structure.ACC_T, np.isfinite(P["accel_limit"])),
                      (Structure.ACC_R, np.isfinite(P["yaw_accel_limit"])),
                      (Structure.ALLOC, P["allocate"]),
                      (Structure.STANDSTILL, P["standstill"]),
                      (Structure.CONSTRAINED, P["constrained"]),
                      (Structure.MASS_CHECK, P["mass_check"]),
                      (Structure.AXLE_PROBE, P["axle_probe"])):
        s |= int(bool(np.any(used))) << bit
    return s


@njit_inline
def enter_safe_state(s, W, out, code):
    s.fault = code
    for i in range(3):
        s.f_cmd[i] = 0.0
        out[i] = 0.0
    for j in range(W.shape[0]):
        W[j].force = 0.0
    return code


@njit_inline
def nonfinite_sum(v):
    """(v0 - v0) + (v1 - v1) + (v2 - v2): 0 when the three values are finite, NaN otherwise."""
    return (v[0] - v[0]) + (v[1] - v[1]) + (v[2] - v[2])


@njit_inline
def wheel_friction(p, s, W, i):
    """(W1) nominal Coulomb friction on axis i at the friction's velocity ``s.vel_fric``."""
    return wheel_coulomb(p, W, i, s.vel_fric[0], s.vel_fric[1], s.vel_fric[2])


@njit_inline
def wheel_coulomb(p, W, i, v0, v1, v2):
    """(W1) Coulomb friction on axis i at the twist (v0, v1, v2): sum_j J_ji c_n,j sgn(J_j nu),
    any number of wheels."""
    f = 0.0
    for j in range(W.shape[0]):
        w = W[j]
        translation = w.twist_to_rim[0] * v0 + w.twist_to_rim[1] * v1
        sgn = friction_sign(translation + w.twist_to_rim[2] * v2, w.deadband)
        if p.wheel_release:
            # (W2) a wheel that moves less than the translation would move it (held by
            # stiction while the base pivots) is compensated along its translational rim speed
            release = friction_sign(translation, w.deadband)
            if abs(release) > abs(sgn):
                sgn = release
        f += w.twist_to_rim[i] * w.coulomb_nominal * sgn
    return f


@njit_inline
def nominal_friction(p, s, W, i, wheel_model):
    """Nominal Coulomb friction on axis i (N or N m) at the velocity ``s.vel_fric``
    (the law's velocity, or at rest the reference's direction: :func:`friction_velocity`).

    Per axis (eq. 1): F_c,n sgn(v_i), or with ``twist_friction`` F_c,n s_i(nu), s the
    direction of the whole twist (control/assist.py). Per wheel (W1, ``wheel_model``):
    :func:`wheel_friction`.
    """
    if wheel_model:
        return wheel_friction(p, s, W, i)
    if not p.twist_friction:
        return p.coulomb_nominal[i] * friction_sign(s.vel_fric[i], p.deadband[i])
    return twist_friction(p, s, i) * wheel_ceiling(p, s, W)


@njit_inline
def twist_friction(p, s, i):
    """F_c,n,i s_i(nu): the Coulomb friction of the whole twist on axis i, direction kept
    (control/assist.py): the gradient of the p-norm of the speeds in deadband units, the
    plain ramp inside it."""
    norm_p = 0.0
    for l in range(3):
        norm_p += (s.vel_fric[l] / max(p.deadband[l], MIN_DEADBAND)) ** FRICTION_NORM
    u = s.vel_fric[i] / max(p.deadband[i], MIN_DEADBAND)
    if norm_p <= 1.0:
        return p.coulomb_nominal[i] * u
    return p.coulomb_nominal[i] * u ** (FRICTION_NORM - 1) / norm_p ** (1.0 - 1.0 / FRICTION_NORM)


@njit_inline
def wheel_ceiling(p, s, W):
    """The wheel ceiling's factor in (0, 1] on the twist friction (control/assist.py).

    The twist friction's power sum_i F_c,n,i s_i v_i is held at or below sum_j c_j |J_j v|,
    at the friction's velocity v = ``s.vel_fric``; c_j the least-norm wheel levels that carry
    every axis' nominal level (``W.coulomb_nominal``,
    :func:`~ropod.control.assist.wheel_ceiling_levels`); 1 without wheels.
    """
    if W.shape[0] == 0:
        return 1.0
    ceiling = 0.0
    for j in range(W.shape[0]):
        w = W[j]
        ceiling += w.coulomb_nominal * abs(w.twist_to_rim[0] * s.vel_fric[0] + w.twist_to_rim[1] * s.vel_fric[1]
                                           + w.twist_to_rim[2] * s.vel_fric[2])
    power = 0.0
    for i in range(3):
        power += twist_friction(p, s, i) * s.vel_fric[i]
    return ceiling / power if power > ceiling else 1.0


@njit_inline
def damping_cross(p, i, v0, v1, v2):
    """Off-diagonal nominal damping of axis i: sum_{l != i} D_il v_l (0 per axis)."""
    v = (v0, v1, v2)
    f = 0.0
    for l in range(3):
        if l != i:
            f += p.damping_cross[i, l] * v[l]
    return f


@njit_inline
def planar_sign(p, s, i):
    """Axis i's (x or y) share of the planar error's direction, ``e_i / |e|`` with e = v - v_ref
    over x, y, the length ramped to zero inside x's friction deadband (``planar_friction``)."""
    e0, e1 = s.vel_law[0] - s.ref_vel[0], s.vel_law[1] - s.ref_vel[1]
    norm = math.hypot(e0, e1)
    if norm == 0.0:
        return 0.0
    return (e0 if i == 0 else e1) / max(norm, p.deadband[0])


@njit_inline
def sustain(p, s, v_ref, a_ref):
    """The sustain rule's factor in [0, 1] from the estimated push ``s.f_hat`` (control/assist.py).

    Over the compliant axes, with e' = v - v_ref the motion the push must ask for (the
    reference's own motion is not the aid's): the
    power of the estimated push the felt friction sees, (F_hat - M_d e'') . e', against the
    power the felt Coulomb friction takes, sum F_c,d |e'|; 1 when e' is below
    SUSTAIN_MOTION of the friction deadband on every axis (nothing to sustain; a
    rounding-level e' has no direction) or without the rule.
    """
    if not p.sustain_hi > 0.0:
        return 1.0
    push_power = 0.0
    felt_power = 0.0
    moving = False
    for i in range(3):
        if p.law[i] != Law.OFF and p.law[i] != Law.HOLD:
            v = s.vel_law[i] - v_ref[i]
            # (2): the push the felt friction sees, F_hat - M_d e'' (a base slowing down as
            # the felt one does is not sustained; one that does not slow down is)
            push_power += (s.f_hat[i] - p.mass_desired[i] * (s.acc_used[i] - a_ref[i])) * v
            if not (p.planar_friction and i < 2):
                felt_power += p.coulomb_desired[i] * abs(v)
            moving = moving or abs(v) > SUSTAIN_MOTION * p.deadband[i]
    if p.planar_friction:  # the felt Coulomb friction's power along the planar error: F_c,d |e|
        felt_power += p.coulomb_desired[0] * math.hypot(s.vel_law[0] - v_ref[0], s.vel_law[1] - v_ref[1])
    if not (moving and felt_power > 0.0):
        return 1.0
    return sustain_factor(push_power / felt_power, p.sustain_lo, p.sustain_hi)


@njit_inline
def impedance_wrench(p, s, W, i, wheel_model, alpha, mass_d, damping_d, f_hat, friction_n, v_ref, a_ref):
    """(5) on axis i with the faded desired dynamics: (force N or torque N m, d force / d F_hat)."""
    v_law = s.vel_law[i]
    # with the whole aid the mass ratio is a parameter (this division headed the law's chain)
    k = p.mass_ratio[i] if alpha == 1.0 else p.mass_nominal[i] / mass_d
    sgn_e = planar_sign(p, s, i) if p.planar_friction and i < 2 else friction_sign(v_law - v_ref, p.deadband[i])
    if wheel_model:
        # (5) with the nominal friction and damping of (W1); the fade moves the desired
        # friction and cross damping towards the nominal ones on the error e' = nu - nu_ref,
        # a twist: (W1) at e' (with x_ref = 0 that is the friction at the law's velocity, and at
        # alpha = 0 the force is zero; with a reference the unaided base follows it on its
        # nominal dynamics, as per axis)
        # (the reference of the axes whose laws take one: a held heading's twist is its own)
        r0, r1, r2 = reference_velocity(p, s, 0), reference_velocity(p, s, 1), reference_velocity(p, s, 2)
        friction_e = friction_n
        cross_ref = 0.0
        if not (r0 == 0.0 and r1 == 0.0 and r2 == 0.0):
            friction_e = wheel_coulomb(p, W, i, s.vel_law[0] - r0, s.vel_law[1] - r1, s.vel_law[2] - r2)
            cross_ref = damping_cross(p, i, r0, r1, r2)
        force = impedance_force(
            p.mass_nominal[i], p.damping_nominal[i], friction_n, k, damping_d,
            faded(friction_e, p.coulomb_desired[i] * sgn_e, alpha), f_hat, v_law, 1.0, 1.0, v_ref, a_ref)
        force += ((1.0 - k * (1.0 - alpha)) * damping_cross(p, i, s.vel_law[0], s.vel_law[1], s.vel_law[2])
                  + k * (1.0 - alpha) * cross_ref)
    else:
        force = impedance_force(
            p.mass_nominal[i], p.damping_nominal[i], friction_n, k, damping_d,
            faded(p.coulomb_nominal[i], p.coulomb_desired[i], alpha), f_hat, v_law, 1.0, sgn_e, v_ref, a_ref)
    return force, k - 1.0


@njit_inline
def admittance_wrench(p, s, i, alpha, mass_d, damping_d, f_hat, friction_n, position, v_ref, dt):
    """(6) and the position loop of Fig. 7 on axis i: (force N or torque N m, 0)."""
    # (6) with the faded desired dynamics: the reference the position loop holds is the
    # felt base of IX-A (the nominal one at alpha = 0). IX-B: the acceleration the limit kept
    # out of F_hat moves the reference unaided, M_d x_d'' = F_hat + M_d (a - a_used), so the aid
    # stays what it was at the limit; without it the position loop held the base to a reference
    # that never saw the extra push (M_n (a - a_lim) more to push: M_r + M_d felt, docs/safety.md)
    x_d, v_dev = reference_model_step(
        s.pos_d[i], s.vel_dev[i], f_hat + mass_d * (s.acc[i] - s.acc_used[i]), v_ref, mass_d, damping_d,
        faded(p.coulomb_nominal[i], p.coulomb_desired[i], alpha),
        friction_sign(s.vel_dev[i], p.deadband[i]),
        abs(s.vel_law[i]) > SUSTAIN_MOTION * p.deadband[i], dt)  # the base moves on this axis
    err = x_d - position
    u = lead_lag_step(err, s.pc_err[i], s.pc_u[i], p.pc_b0[i], p.pc_b1[i], p.pc_a1[i])
    s.pos_d[i] = x_d
    s.vel_dev[i] = v_dev
    s.pc_err[i] = err
    s.pc_u[i] = u
    # Fig. 7: position loop on the base made nominal by the observer's feedback
    return u - f_hat + friction_n, 0.0


@njit_inline
def law_wrench(p, s, W, i, structure, wheel_model, alpha, mass_d, damping_d, f_hat, friction_n,
               position, v_ref, a_ref, dt):
    """The compliant law of axis i: (force N or torque N m, d force / d F_hat).

    ``dt`` (s) is the time that really passed since the last sample (one period, or a
    few across a lost period): the admittance reference model integrates over it.

    The law computes a wrench and nothing else: the safety layer (:func:`apply_laws`)
    chose the desired dynamics it is given (``mass_d``, ``damping_d`` and the Coulomb level
    faded by ``alpha``, Section IX-A), limited the acceleration inside ``f_hat`` (IX-B),
    and applies the fade's zero, the wheel limits and the faults to what it returns.
    """
    law = p.law[i]
    # (each law's test first asks the structure, a constant in a batch, whether it is used)
    if has(structure, Structure.LAWS + Law.IMPEDANCE, True) and law == Law.IMPEDANCE:
        return impedance_wrench(p, s, W, i, wheel_model, alpha, mass_d, damping_d, f_hat, friction_n,
                                v_ref, a_ref)
    if has(structure, Structure.LAWS + Law.ADMITTANCE, True) and law == Law.ADMITTANCE:
        return admittance_wrench(p, s, i, alpha, mass_d, damping_d, f_hat, friction_n, position, v_ref, dt)
    if has(structure, Structure.LAWS + Law.FORCE_FEEDBACK, True) and law == Law.FORCE_FEEDBACK:
        gain = faded_force_gain(p.force_gain, alpha)
        return force_feedback_force(gain, f_hat), gain
    if has(structure, Structure.LAWS + Law.REJECTION, True) and law == Law.REJECTION:
        return -f_hat, 0.0
    if has(structure, Structure.LAWS + Law.HOLD, True) and law == Law.HOLD:
        # an axis that is not compliant is position-controlled (Section VIII: "x, y compliant,
        # yaw position-controlled"): a PD on the encoder position about x_hold, the position at
        # activation (docs/safety.md, "Heading hold"); no fade or aid acts on it
        return p.hold_stiffness[i] * (s.pos_d[i] - position) - p.hold_damping[i] * s.vel_law[i], 0.0
    return 0.0, 0.0


@njit_inline
def check_sample(p, s, W, t, position, v_ref, a_ref, out):
    """The inputs judged before anything is computed: (Fault, dt s; 0 on a first sample).

    A latched fault stays; non-finite inputs, time not increasing, a stale sample or an
    encoder jump enter the safe state; the first sample initialises (no velocity yet,
    no assistance).
    """
    if s.fault != 0:
        return enter_safe_state(s, W, out, s.fault), 0.0
    # x - x is 0 for a finite x and NaN for inf or NaN: one test of the sum on the common path
    # instead of ten branches (a batch's closed loop is instruction-bound); only when it fails
    # are the inputs tested one by one, for the fault code
    if not (t - t + nonfinite_sum(position) + nonfinite_sum(v_ref) + nonfinite_sum(a_ref)) == 0.0:
        if not math.isfinite(t):
            return enter_safe_state(s, W, out, Fault.TIME_NONFINITE), 0.0
        if not nonfinite_sum(position) == 0.0:
            return enter_safe_state(s, W, out, Fault.POSITION_NONFINITE), 0.0
        return enter_safe_state(s, W, out, Fault.REFERENCE_NONFINITE), 0.0
    if not s.initialised:
        for i in range(3):
            s.position[i] = position[i]
            s.pos_d[i] = position[i]  # admittance's x_d and a hold's x_hold start where the robot is
            s.f_cmd[i] = 0.0
            out[i] = 0.0
        s.t_prev = t
        s.initialised = True
        for j in range(W.shape[0]):
            W[j].force = 0.0
        return Fault.NONE, 0.0
    # dt: the real time since the last sample. Lost periods up to max_dt (a runtime sets it
    # to its drive timeout) are stepped across with it: the velocity, the encoder-jump test
    # and the admittance reference model use it; the filters (L, Q, c_acc, the position
    # loop) hold their one-period discretisation for the step (a documented hold:
    # docs/runtime.md measures the felt dynamics with lost periods against a clean run)
    code, dt = step_fault(p, s, t, position)
    if code != Fault.NONE:
        return enter_safe_state(s, W, out, code), dt
    return Fault.NONE, dt


@njit_inline
def step_fault(p, s, t, position):
    """What is wrong with the time step and the move of a finite sample after the first:
    (Fault, dt s); NONE if nothing. Shared with the slope estimate (control/gravity.py),
    which steps on exactly the samples the controller takes.

    An encoder jump is a reading farther from the last position the laws used than the
    largest speed allows over dt; that position is the reading through the play
    (:func:`measure`), up to half the play's width behind it, so the bound carries that half.
    """
    dt = t - s.t_prev
    if not dt > 0.0:
        return Fault.TIME_NOT_INCREASING, dt
    if dt > p.max_dt:
        return Fault.STALE, dt
    for i in range(3):
        if abs(position[i] - s.position[i]) > p.max_speed[i] * dt + p.encoder_play[i]:
            return Fault.ENCODER_JUMP, dt
    return Fault.NONE, dt


@njit_inline
def measure(p, s, position, dt):
    """The encoder position through the play, its backward difference v and v through L, per axis.

    The play (a backlash of width 2 ``p.encoder_play``) moves the position the laws see only
    once the encoder reading left it by more than half the width: a count flickering at an
    edge changes nothing, and a moving base's reading passes unchanged, half the width behind.
    """
    inv_dt = 1.0 / dt
    for i in range(3):
        x = min(max(s.position[i], position[i] - p.encoder_play[i]), position[i] + p.encoder_play[i])
        velocity = (x - s.position[i]) * inv_dt
        s.position[i] = x
        s.vel_law[i] = p.velocity_pole * s.vel_law[i] + (1.0 - p.velocity_pole) * velocity
        s.vel[i] = velocity


@njit_inline
def observe(p, s, W, wheel_model, order, standstill_aid):
    """Section V, per axis: F_hat = M_n acc + rest (the acceleration is saturated later).

    The known forces F_in are the motors' last wrench and, on a slope, the estimated gravity
    (``s.gravity``, zero on the level): the estimate is the person's push alone.

    With the standstill aid, at rest and, after a slide from rest, while the speed is within
    the friction deadband until the start is over, the base's friction is its bristle force
    (S1) instead of the nominal friction (S4, control/standstill.py).
    """
    for i in range(3):
        friction = nominal_friction(p, s, W, i, wheel_model)
        if standstill_aid:
            friction += s.standstill_static[i] * (s.standstill_friction[i] - friction)
        acc, rest = observer_axis_step(
            s, i, p.observer_pole, p.derivative_gain, order, p.velocity_pole,
            p.damping_nominal[i], friction, s.vel_law[i], 1.0, s.f_cmd[i] + s.gravity[i])
        s.acc[i] = acc
        s.rest[i] = rest
    if wheel_model:  # (W1): the coupled damping acts on every axis' Q-filtered velocity
        last = order - 1
        for i in range(3):
            s.rest[i] += damping_cross(p, i, s.q_vel[0, last], s.q_vel[1, last], s.q_vel[2, last])


@njit_inline
def limit_acceleration(p, s, structure):
    """IX-B: the acceleration the observer uses, planar norm and yaw limited, and F_hat with it.

    (Without a limit, the limit is inf and the generic path's saturation is a no-op.)
    """
    acc_x, acc_y = s.acc[0], s.acc[1]
    if has(structure, Structure.ACC_T, True):
        acc_x, acc_y = saturate_norm(acc_x, acc_y, p.accel_limit)
    acc_phi = s.acc[2]
    if has(structure, Structure.ACC_R, True):
        acc_phi = min(max(acc_phi, -p.yaw_accel_limit), p.yaw_accel_limit)
    for i in range(3):
        acc_used = acc_x if i == 0 else (acc_y if i == 1 else acc_phi)
        s.acc_used[i] = acc_used
        s.f_hat[i] = p.mass_nominal[i] * acc_used + s.rest[i]


@njit_inline
def limit_reference(p, s, v_ref, a_ref, dt):
    """The reference the laws follow, ``s.ref_vel`` and ``s.ref_acc``: the caller's within the limits.

    (docs/safety.md, "A commanded reference".) Its planar speed at most the speed fade's
    lower end and its yaw rate at most the yaw-rate fade's (a commanded motion never asks
    for a speed where the aid would fade), each component first within ``max_speed``; its
    change per period within ``accel_limit`` dt (planar norm, direction kept) and
    ``yaw_accel_limit`` dt. A reference within the limits passes unchanged with its own
    acceleration (limited alike); a limited one takes the rate of its limited change. Zero in,
    zero out, exactly.
    """
    target = (min(max(v_ref[0], -p.max_speed[0]), p.max_speed[0]),
              min(max(v_ref[1], -p.max_speed[1]), p.max_speed[1]))
    tx, ty = saturate_norm(target[0], target[1], p.speed_fade_lo)
    dx, dy = saturate_norm(tx - s.ref_vel[0], ty - s.ref_vel[1], p.accel_limit * dt)
    ax, ay = saturate_norm(a_ref[0], a_ref[1], p.accel_limit)
    if not (tx == v_ref[0] and ty == v_ref[1] and dx == tx - s.ref_vel[0] and dy == ty - s.ref_vel[1]):
        ax, ay = dx / dt, dy / dt
    tr = min(max(v_ref[2], -p.yaw_rate_fade_lo), p.yaw_rate_fade_lo)
    tr = min(max(tr, -p.max_speed[2]), p.max_speed[2])
    dr = min(max(tr - s.ref_vel[2], -p.yaw_accel_limit * dt), p.yaw_accel_limit * dt)
    ar = min(max(a_ref[2], -p.yaw_accel_limit), p.yaw_accel_limit)
    if not (tr == v_ref[2] and dr == tr - s.ref_vel[2]):
        ar = dr / dt
    s.ref_vel[0] += dx
    s.ref_vel[1] += dy
    s.ref_vel[2] += dr
    s.ref_acc[0], s.ref_acc[1], s.ref_acc[2] = ax, ay, ar


@njit_inline
def friction_velocity(p, s):
    """The velocity the nominal Coulomb friction's sign is taken from, ``s.vel_fric``.

    The law's velocity; with a reference, a base at rest (within the friction deadband on every
    axis) is taken as starting along the reference: its friction is that of the reference's
    velocity, blended out as the base leaves the deadband. At rest the observer otherwise
    reads the static friction holding the base against the law's force as a push, and the law
    yields to it (eq. 5 settles at F = D_d v_ref + F_c,d there, below the breakaway force:
    docs/safety.md, "A commanded reference"). Without a reference: the law's velocity exactly.
    """
    if s.ref_vel[0] == 0.0 and s.ref_vel[1] == 0.0 and s.ref_vel[2] == 0.0:
        for i in range(3):
            s.vel_fric[i] = s.vel_law[i]
        return
    moving = 0.0  # how far the base is out of the deadband: 0 at rest, 1 once moving
    for i in range(3):
        moving = max(moving, abs(s.vel_law[i]) / max(p.deadband[i], MIN_DEADBAND))
    rest = 1.0 - min(moving, 1.0)
    for i in range(3):
        s.vel_fric[i] = s.vel_law[i] + rest * s.ref_vel[i]


@njit_inline
def takes_reference(p, i):
    """Whether axis i's law has a reference term: impedance (5) and admittance (6) take x_ref;
    force feedback, rejection, a hold and an axis that is off do not."""
    return p.law[i] == Law.IMPEDANCE or p.law[i] == Law.ADMITTANCE


@njit_inline
def reference_velocity(p, s, i):
    """The reference velocity axis i's law follows: ``s.ref_vel[i]``, 0 where it takes none."""
    return s.ref_vel[i] if takes_reference(p, i) else 0.0


@njit_inline
def follows_reference(p, s, i, wheel_model):
    """Whether axis i's law renders a non-zero reference with no aid (alpha = 0): on the unaided
    base impedance (5) and admittance (6) follow it with the nominal dynamics. Per wheel (W1) the
    nominal friction couples the axes, so a reference on any axis that takes one is followed on
    every such axis (a reference along y alone asks x for the wheels' share)."""
    if not takes_reference(p, i):
        return False
    for l in range(3):
        referenced = not (s.ref_vel[l] == 0.0 and s.ref_acc[l] == 0.0)
        if (l == i or wheel_model) and takes_reference(p, l) and referenced:
            return True
    return False


@njit_inline
def standstill_window(p, s, i, x_f, band, periods):
    """Whether x_f stayed within ``band`` of the window's reference for ``periods`` periods
    (the reference restarts where x_f left the band)."""
    if abs(x_f - s.standstill_ref[i]) > band:
        s.standstill_ref[i] = x_f
        s.standstill_count[i] = 0
    else:
        s.standstill_count[i] += 1
    return s.standstill_count[i] >= periods


@njit_inline
def standstill_phase(p, s, i, x_f):
    """The standstill aid's Phase of axis i after this period's filtered position x_f."""
    phase = s.standstill_phase[i]
    deflection = x_f - s.standstill_anchor[i]
    if phase == Phase.MOVING:
        s.standstill_anchor[i] = x_f
        # stopped: within the stop band for stop_time, with no estimated push that asks for motion
        if (standstill_window(p, s, i, x_f, p.standstill_stop_band[i], p.standstill_stop_periods)
                and abs(s.f_hat[i]) < p.coulomb_desired[i]):
            phase = Phase.SETTLING
            s.standstill_ref[i] = x_f
            s.standstill_count[i] = 0
    elif abs(deflection) > p.standstill_slide[i]:
        phase = Phase.MOVING  # beyond the pre-sliding range: the base slides
        s.standstill_peak[i] = s.standstill_force[i]
    elif phase == Phase.SETTLING:
        if standstill_window(p, s, i, x_f, p.standstill_engage[i], p.standstill_settle_periods):
            phase = Phase.REST
            s.standstill_anchor[i] = x_f
    else:
        # at rest: a constant deflection is forgotten (a push already there when the base stopped)
        s.standstill_anchor[i] = x_f + p.standstill_forget * (s.standstill_anchor[i] - x_f)
    s.standstill_phase[i] = phase
    return phase


@njit_inline
def bristle_force(p, s, i, size, direction):
    """(S1) F_br = F_b (1 - exp(-sigma0 d / F_b)) sgn(x_f - x_0) of a deflection of size d >= 0
    along ``direction``: the quasi-static pre-sliding curve (P1 of ropod.identify.presliding)
    read backwards, N (N m)."""
    breakaway = p.standstill_breakaway[i]
    return math.copysign(breakaway * -math.expm1(-p.standstill_stiffness[i] * size / breakaway), direction)


@njit_inline
def standstill_read(p, s, position):
    """Each aided axis' filtered position ``x_f``, its Phase, and (S1) the bristles' force at
    rest (none while settling; kept while moving: S4's start)."""
    a = p.standstill_filter_pole
    for i in range(3):
        if p.standstill_axis[i] != 0:
            x_f = a * s.standstill_position[i] + (1.0 - a) * position[i]
            s.standstill_position[i] = x_f
            phase = standstill_phase(p, s, i, x_f)
            if phase == Phase.REST:
                deflection = x_f - s.standstill_anchor[i]
                s.standstill_friction[i] = bristle_force(p, s, i, abs(deflection), deflection)
            elif phase == Phase.SETTLING:
                s.standstill_friction[i] = 0.0


@njit_inline
def planar_shares(p, s):
    """(S5) the shares (c_x, c_y) that put the felt breakaway along the push in the plane: each axis'
    ``1 - r F_c,d u_i / F_b`` with ``u`` the push's direction, the bristle force less the aid's own
    (control/standstill.py), clipped to [0, SHARE_LIMIT]. Both axes at rest: their bristle force
    ``s.standstill_friction`` is this period's."""
    push_x = s.standstill_friction[0] - s.standstill_force[0]
    push_y = s.standstill_friction[1] - s.standstill_force[1]
    size = math.hypot(push_x, push_y)
    u_x, u_y = (abs(push_x) / size, abs(push_y) / size) if size > 0.0 else (1.0, 1.0)
    return (min(max(1.0 - p.standstill_felt[0] * u_x, 0.0), SHARE_LIMIT),
            min(max(1.0 - p.standstill_felt[1] * u_y, 0.0), SHARE_LIMIT))


@njit_inline
def standstill(p, s, position):
    """The standstill aid (control/standstill.py, S1-S2, S5) on each axis that has it.

    Writes the aid ``s.standstill_force`` (added to the laws' wrench), how far the laws are
    held off ``s.standstill_hold`` and the bristle force estimate ``s.standstill_friction``.
    """
    if not s.standstill_started:
        for i in range(3):
            s.standstill_position[i] = position[i]
            s.standstill_anchor[i] = position[i]
            s.standstill_ref[i] = position[i]
            s.standstill_sliding[i] = p.standstill_stop_periods  # no start to hand over
        s.standstill_started = True
    standstill_read(p, s, position)
    share_x, share_y = p.standstill_share[0], p.standstill_share[1]
    if p.standstill_planar and s.standstill_phase[0] == Phase.REST and s.standstill_phase[1] == Phase.REST:
        share_x, share_y = planar_shares(p, s)
    for i in range(3):
        if p.standstill_axis[i] == 0:
            continue
        x_f = s.standstill_position[i]
        phase = s.standstill_phase[i]
        target, hold = 0.0, 1.0
        if phase == Phase.MOVING:
            # (S4) the handover after a slide out of REST: while the speed is within the friction
            # deadband the base's friction is still the static level the bristles reached (the
            # observer's), and the aid gives way to the laws' friction compensation as it ramps up,
            # F_aid = peak (1 - |sgn(v)|); the start is over once the speed stayed out of the
            # deadband for stop_time (noise leaves it for a few periods)
            hold = 0.0
            static = 1.0 - abs(friction_sign(s.vel_law[i], p.deadband[i]))
            if s.standstill_sliding[i] < p.standstill_stop_periods:
                s.standstill_sliding[i] = s.standstill_sliding[i] + 1 if static == 0.0 else 0
            started = s.standstill_sliding[i] >= p.standstill_stop_periods
            s.standstill_static[i] = 0.0 if started or static == 0.0 else 1.0
            target = 0.0 if started else s.standstill_peak[i] * static
        else:
            s.standstill_static[i] = 1.0
            # only a slide out of REST is a start to hand over (out of SETTLING the bristles' force
            # is not read: the laws take the base with the nominal friction at once)
            s.standstill_sliding[i] = 0 if phase == Phase.REST else p.standstill_stop_periods
            if phase == Phase.REST:
                deflection = x_f - s.standstill_anchor[i]
                # (S2) F_aid -> c F_br on the deflection less x_engage (the least the reading allows)
                share = share_x if i == 0 else share_y if i == 1 else p.standstill_share[i]
                target = share * bristle_force(p, s, i, max(abs(deflection) - p.standstill_engage[i], 0.0),
                                               deflection)
        step = p.standstill_rate[i]
        s.standstill_force[i] += min(max(target - s.standstill_force[i], -step), step)
        change = p.standstill_handover
        s.standstill_hold[i] += min(max(hold - s.standstill_hold[i], -change), change)


@njit_inline
def aid_factors(p, s, structure):
    """IX-A: the fades' aid factors (translation, yaw) from the planar speed and the yaw rate.

    Without a fade its speeds are inf and its factor is 1; the square root only where the
    fade acts. The yaw-rate fade acts on every axis (rotation mixes the wheels' rim speeds,
    where the per-axis model and the aid built on it are wrong), the planar speed fade on
    x and y (docs/safety.md).
    """
    alpha_t = 1.0
    if has(structure, Structure.FADE_T, True):
        speed_sq = s.vel_law[0] ** 2 + s.vel_law[1] ** 2
        if speed_sq > p.speed_fade_lo ** 2:
            alpha_t = fade(math.sqrt(speed_sq), p.speed_fade_lo, p.speed_fade_hi)
    alpha_r = 1.0
    if has(structure, Structure.FADE_R, True):
        alpha_r = fade(abs(s.vel_law[2]), p.yaw_rate_fade_lo, p.yaw_rate_fade_hi)
    return alpha_t * alpha_r, alpha_r


@njit_inline
def apply_laws(p, s, W, structure, wheel_model, alpha_t, faded_t, alpha_r, t, position, v_ref, a_ref, out, dt):
    """Each axis' law on the desired dynamics the safety layer moved towards the nominal ones (IX-A).

    alpha_t: aid factor of x and y (fades and sustain rule), faded_t: the fades' part of it
    (recorded), alpha_r: the yaw axis' (the yaw-rate fade). Writes the wrench to ``out``.
    """
    for i in range(3):
        # the standstill aid holds the laws off at rest (its factor 1 - hold; 1 without it)
        alpha = (alpha_t if i < 2 else alpha_r) * (1.0 - s.standstill_hold[i])
        friction_n = nominal_friction(p, s, W, i, wheel_model)
        f_hat = s.f_hat[i]
        # what the unsaturated acceleration would add to F_hat (for the F_hat gain below)
        hidden = p.mass_nominal[i] * (s.acc[i] - s.acc_used[i])
        mass_d = faded(p.mass_nominal[i], p.mass_desired[i], alpha)
        damping_d = faded(p.damping_nominal[i], p.damping_desired[i], alpha)
        force, gain = law_wrench(p, s, W, i, structure, wheel_model, alpha, mass_d, damping_d, f_hat,
                                 friction_n, position[i], v_ref[i], a_ref[i], dt)
        if alpha == 0.0 and p.law[i] != Law.HOLD and not follows_reference(p, s, i, wheel_model):
            # no aid at all: zero wrench whatever the law (a hold is no aid: it stays; nor is a
            # reference's rendering on the unaided base), and a position loop's reference
            # re-anchored on the measured state (it holds nothing, resumes without a jump)
            force, gain = 0.0, 0.0
            s.pos_d[i] = position[i]
            s.vel_dev[i] = s.vel_law[i] - v_ref[i]
            s.pc_err[i] = 0.0
            s.pc_u[i] = 0.0
        s.alpha[i] = faded_t if i < 2 else alpha_r
        s.f_unlimited[i] = force + gain * hidden
        # gravity on a slope (control/gravity.py) is held against whatever the aid: it is no push
        out[i] = force + s.standstill_force[i] - s.gravity[i]
    s.t_prev = t


@njit_inline
def low_pass3(stages, i, pole, u):
    """Three first-order low-pass stages of ``stages[:, i]`` on ``u``; returns the last."""
    for k in range(3):
        stages[k, i] = pole * stages[k, i] + (1.0 - pole) * u
        u = stages[k, i]
    return u


@njit_inline
def mass_check(p, s, position, dt):
    """(C2) mu = sum lambda^k y1' M_n^-1 y1 / sum lambda^k y1' y2, y1 = Delta L^3 F, y2 = Delta^3 L^3 x.

    F is the wrench the motors applied over the last period (``s.f_cmd``), x the raw encoder
    position (before the play: the check wants the motion, the laws' play would hide it).
    Judged once warm, moving and excited; a mu below the ratio latches ``s.mass_mismatch``.
    """
    if s.mc_periods == 0:  # the first difference needs a last sample
        for i in range(3):
            s.mc_x[0, i] = position[i]
            s.mc_f[i] = s.f_cmd[i]
        s.mc_ratio = math.nan
    s.mc_periods += 1
    # lost periods: the differences and filters are for one period, so the gap is stepped
    # period by period, the position interpolated and the motors' wrench the one they held
    # (third differences across a longer step read the base's acceleration as a jerk: 2 %
    # of the periods lost made a docked pair fall back in 2 of 3 walks); the sums take the
    # sample the gap ends on
    steps = max(1, int(dt / p.mass_check_period + 0.5))
    inv_dt = steps / dt
    for j in range(1, steps + 1):
        for i in range(3):
            u = position[i]
            if j < steps:  # a lost period's: the rest of the way, evenly
                u = s.mc_x[0, i] + (u - s.mc_x[0, i]) / (steps + 1 - j)
            for k in range(3):  # Delta^3 x
                difference = (u - s.mc_x[k, i]) * inv_dt
                s.mc_x[k, i] = u
                u = difference
            low_pass3(s.mc_x_low, i, p.mass_check_pole, u)
            low_pass3(s.mc_f_low, i, p.mass_check_pole, (s.f_cmd[i] - s.mc_f[i]) * inv_dt)
            s.mc_f[i] = s.f_cmd[i]
    # judged once the base has moved for ``mass_check_moving`` periods (a start's friction and the
    # person's first shove change as fast as the motors' wrench) and below the speed and yaw-rate
    # fades (a fading aid moves the motors' wrench with the speed, as fast as the person's
    # braking hand changes it); a mu below the ratio counts on while not judged
    moving = s.vel_law[0] ** 2 + s.vel_law[1] ** 2 >= p.mass_check_speed ** 2
    s.mc_moving = s.mc_moving + 1 if moving else 0
    if s.mc_low > 0:
        s.mc_low += 1
    if s.mc_periods <= p.mass_check_warmup or s.mc_moving < p.mass_check_moving or s.alpha[0] < 0.9:
        s.mass_mismatch = s.mass_mismatch or s.mc_low > p.mass_check_persist
        return
    y1, y2 = s.mc_f_low[2], s.mc_x_low[2]  # the last stages: Delta L^3 F, Delta^3 L^3 x
    q11 = 0.0
    q12 = 0.0
    for i in range(3):
        q11 += y1[i] * (p.mass_inverse[i, 0] * y1[0] + p.mass_inverse[i, 1] * y1[1] + p.mass_inverse[i, 2] * y1[2])
        q12 += y1[i] * y2[i]
    lam = p.mass_check_forget
    s.mc_excitation = lam * s.mc_excitation + (1.0 - lam) * q11
    s.mc_response = lam * s.mc_response + (1.0 - lam) * q12
    if s.mc_excitation >= p.mass_check_excitation and s.mc_response > 0.0:
        s.mc_ratio = s.mc_excitation / s.mc_response
        if s.mc_ratio >= p.mass_check_ratio:
            s.mc_low = 0
        elif s.mc_low == 0:
            s.mc_low = 1
    s.mass_mismatch = s.mass_mismatch or s.mc_low > p.mass_check_persist


@njit_inline
def project(P, v):
    """(C1) v <- P v in place: a body wrench (N, N, N m) without what the fixed axle holds."""
    v0, v1, v2 = v[0], v[1], v[2]
    for i in range(3):
        v[i] = P[i, 0] * v0 + P[i, 1] * v1 + P[i, 2] * v2


@njit_inline
def allocate(s, W, out):
    """Wheel forces within force and power limits, one common scale applied to ``out``.

    Rim speed for the power limit, judged for the coming period: the encoder speed
    is the mean of the last one (half a period old) and the wheel keeps
    accelerating for one more, so take |s| + 2 |s - s_prev| (>= 1.5 a dt ahead),
    or the filtered speed if larger (it lags, but has no one-count flicker),
    plus a margin for the encoder's quantisation (a count per period).
    """
    for j in range(W.shape[0]):
        w = W[j]
        raw = w.twist_to_rim[0] * s.vel[0] + w.twist_to_rim[1] * s.vel[1] + w.twist_to_rim[2] * s.vel[2]
        filt = (w.twist_to_rim[0] * s.vel_law[0] + w.twist_to_rim[1] * s.vel_law[1]
                + w.twist_to_rim[2] * s.vel_law[2])
        ahead = abs(raw) + 2.0 * abs(raw - w.rim_prev)
        w.rim_prev = raw
        w.rim_speed = (ahead if ahead > abs(filt) else abs(filt)) + w.rim_speed_margin
    scale, limit, wheel = allocate_wrench(W.wrench_to_force, W[0].max_force, W[0].max_power,
                                          out, W.rim_speed, W.force)
    s.alloc_scale = scale
    s.alloc_limit = limit
    for i in range(3):
        out[i] *= scale  # the applied wrench J^T f = scale * commanded (linear allocation)


@njit_inline
def commit(s, W, out):
    """A finite wrench becomes the observer's F_in next period: what the motors really apply."""
    for i in range(3):
        if not math.isfinite(out[i]):
            return enter_safe_state(s, W, out, Fault.OUTPUT_NONFINITE)
        s.f_cmd[i] = out[i]
    return Fault.NONE


@njit_step
def controller_step(p, s, W, t, position, v_ref, a_ref, out, structure):
    """One control period for one robot; returns a Fault (0 = ok).

    p, s: the parameter and state records (records.PARAMS, records.STATE).
    W: (n_wheels,) records.WHEEL: the wheels of the per-wheel model and the allocation.
    t: sample time (s); position: encoder positions x, y (m), phi (rad);
    v_ref, a_ref: reference velocity and acceleration (zero for x_ref = 0).
    out: applied body force x, y (N) and torque phi (N m), written in place.
    structure: :func:`kernel_structure` of p (a compile-time constant), or GENERIC.
    """
    code, dt = check_sample(p, s, W, t, position, v_ref, a_ref, out)
    if code != Fault.NONE or dt == 0.0:
        return code
    measure(p, s, position, dt)
    if has(structure, Structure.MASS_CHECK, True) and p.mass_check:
        mass_check(p, s, position, dt)
    limit_reference(p, s, v_ref, a_ref, dt)
    friction_velocity(p, s)
    wheel_model = has(structure, Structure.WHEEL_MODEL, p.wheel_model)
    order = p.observer_order if structure < 0 else (structure >> Structure.ORDER) & ORDER_MASK
    standstill_aid = has(structure, Structure.STANDSTILL, p.standstill)
    observe(p, s, W, wheel_model, order, standstill_aid)
    limit_acceleration(p, s, structure)
    constrained = has(structure, Structure.CONSTRAINED, True) and p.constrained
    if constrained:  # (C1) the push that moves the docked pair: its axle holds the rest
        project(p.projection, s.f_hat)
    if standstill_aid:
        standstill(p, s, position)
    alpha_t, alpha_r = aid_factors(p, s, structure)
    faded_t = alpha_t  # the fades' factor of x and y, recorded (s.alpha); the sustain rule's is not
    alpha_t *= sustain(p, s, s.ref_vel, s.ref_acc)
    apply_laws(p, s, W, structure, wheel_model, alpha_t, faded_t, alpha_r, t, s.position, s.ref_vel, s.ref_acc,
               out, dt)
    if constrained:  # (C1) no wrench the fixed axle would have to hold
        project(p.projection, out)
    if has(structure, Structure.AXLE_PROBE, True) and p.axle_probe:  # (C3) the probe, known to the observer
        axle_probe(p, s, W, position, out, dt)
    for i in range(3):
        # bumpless change of parameters: the offset to the old wrench decays; added after the
        # projection (C1), which a change may bring or take away, so that it applies whole
        out[i] += s.bump[i]
        s.bump[i] *= p.bump_decay
    if has(structure, Structure.ALLOC, True) and p.allocate:
        allocate(s, W, out)
    return commit(s, W, out)


@njit_kernel
def controller_update(P, S, W, t, position, io):
    """controller_step for a caller outside numba: P, S (1,) records; io rows are v_ref, a_ref, out.

    Fewer arguments: numba's dispatcher costs about 1.2 us a call from Python
    plus about 0.08 us per array argument, most of the real-time update's cost.
    """
    # np.int64: GENERIC as a run-time int, not the literal a global constant is typed as, so
    # this and simulate() share controller_step's one generic specialisation
    return controller_step(P[0], S[0], W, t, position, io[0], io[1], io[2], np.int64(GENERIC))


__all__ = ["MIN_DEADBAND", "SUSTAIN_MOTION", "FRICTION_NORM", "Structure", "controller_step", "step_fault",
           "controller_update", "enter_safe_state", "kernel_structure"]
