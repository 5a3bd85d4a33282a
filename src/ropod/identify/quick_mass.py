"""The quick mass procedure (Section VII-A): breakaway ramps, a sine with friction feed-forward, a DFT.

Per axis, through the base's encoders and force only (:mod:`ropod.interface`):

1. **Static friction.** A fast *scout* ramp (``scout_rate``) finds the
   breakaway level roughly; then ``n_ramps`` slow ramps, in alternating
   directions (so the robot returns), jump to ``preload_fraction`` of it
   (below breakaway) and rise slowly (``ramp_rate`` x the scouted level per
   second) until the encoder leaves its rest band. The force at detection is
   one breakaway level -- at least the static friction, because the force
   kept rising while the robot moved the detection threshold. Their maximum
   is ``F_s_hat >= F_s``.
2. **Sine with friction feed-forward.** The force makes a pure mass follow the
   ideal displacement ``xi(t) = (1 - cos w t) w_env(t)`` (the envelope fades in
   and out over ``n_fade`` periods, so the force starts and ends at zero and
   the robot returns to where it started); in the steady part it is
   ``A cos w t``. This shape does not depend on the mass, so the sign of the
   ideal velocity ``s(t) = sign(xi')`` is known in advance and the friction
   compensation ``F_ff s(t)`` is a true feed-forward: no encoder delay in it
   (a compensation lagging the motion acts like extra mass, an overestimate)
   and no positive feedback (an over-compensating ``F_ff sign(v_measured)``
   is a negative friction that lets the robot run away).
3. **Mass from the acceleration at the excitation.** Over ``n_measure`` whole
   periods of the steady part, Hann-windowed single-bin DFTs at ``w`` of the
   encoder acceleration ``a_k = (x_{k+1} - 2 x_k + x_{k-1}) / dt^2`` and of the
   sine force (averaged as ``(u_{k-1} + u_k)/2``, which makes the pair exact
   for a pure mass under zero-order hold) give the thesis's estimate
   ``M_hat = |U| / |a|``: input amplitude over acceleration amplitude. The
   window removes the edge terms a plain DFT of a double difference has (the
   noisy end velocities divided by dt, several per cent at 500 kg).

Why the estimate stays below the mass -- the thesis's claim, made precise.
Eq. (1) during the sine is ``M a = u_sine + r`` with the residual

    r(t) = F_ff s(t) - F_f(|v|) sign(v) - D v.

*Condition:* ``F_ff >= F_f(|v|) + D |v|`` at every speed reached. Fig. 17
makes the static level the largest friction at low speed, so ``F_ff = F_s_hat
>= F_s`` meets it up to the damping term, which the detection overshoot
covers and the certificate below checks. Then ``sign r(t) = s(t)`` always:
while the robot moves along ``s`` the residual is the over-compensation
``(F_ff - F_f - D|v|) s >= 0``, and while it still moves against ``s`` (just
after an ideal reversal) friction and feed-forward both push along ``s``. The
residual is an extra push along the *ideal velocity*, in quadrature with the
sine: its fundamental ``R_perp >= 0`` adds to the acceleration in quadrature,
and its in-phase part ``R_par`` is >= 0 because the residual is largest in
the accelerating quarter right after each ideal reversal (the robot lags).
At the excitation frequency

    |M a|^2 = (|U| + R_par)^2 + R_perp^2 >= |U|^2   =>   M_hat = |U| / |a| <= M,

and the underestimate is about ``R_par / |U| + R_perp^2 / (2 |U|^2)``: it
shrinks with the amplitude and with how tightly ``F_ff`` hugs the real
friction over the cycle. (Measured on 40 randomised plants: ``R_par / |U|``
0.7-2.9 %, ``R_perp / |U|`` 1.7-9.7 %, both >= 0 as argued.)

Certificate (what the ramps cannot see: damping). The in-phase mass
``M_ip = Re((U + C) conj(a)) / |a|^2`` (``C`` the feed-forward's fundamental)
is the exact mass when the residual's fundamental is along the velocity (the
damping always is), so ``1 - M_hat / M_ip`` is the estimate's measured bias.
A pass counts only if that bias is at least ``certify_margin``; if not, the
feed-forward was too small at the fundamental and the next pass *raises* it
(never lowers: the condition above must keep holding) to a predicted bias of
``target_bias``, solving ``|U + s C|^2 = g^2 + |U|^2 / (1 - target)^2`` with
the measured friction fundamental ``g = -Im((U + C) / a) |a|``.

Tightening as far as the guarantee allows (the condition fixes
``F_ff >= F_s_hat``, so what is left is the size of ``F_ff - F_f`` over the
cycle relative to ``A``):

* ``F_s_hat`` close to ``F_s``: slow final ramps from a preload (the
  detection overshoot scales as ``(6 M x_th rate^2)^(1/3)``);
* ``A`` as large as the force limit leaves next to the feed-forward, up to
  ``amplitude_ratio F_s_hat`` (the bias falls with ``F / A``);
* frequency: 4 Hz (below).

Choice of frequency. Well above the mechanical corner ``D/M`` (0.05 /s on
x unloaded, at most 0.2 /s on any axis of the test plants), so the damping's
share ``D / (w M)`` of the response is below 1e-2 and the mass dominates. Higher frequency at the same
force amplitude means lower speeds, ``|v| = A / (M w)``, which keeps the motion
in the Stribeck region of Fig. 17 where the real friction is close to the
static level the feed-forward uses -- the feed-forward's error dominates less
-- and shrinks the space used, ``2 A / (M w^2)`` peak to peak. Measured over
the 200 property-test plants on x and y: largest underestimate 4.0 % and
largest travel 1.4 cm at 4 Hz, against 5.8 % and 5.6 cm at 2 Hz. The upper
end is the encoder: the position amplitude must stay several counts (0.6 mm =
12 counts for 500 kg on x; about 1 mrad = 5 counts for 50 kg m^2 on phi, whose
encoder is coarser and torque limit only 61.8 N m), which the motion check
below verifies. A period must be an integer number of samples (250 at 4 Hz
and 1 kHz) so the DFT bin is exact.

Motion check ("no motion measured"): the fundamental's position amplitude
must be at least ``min_amplitude`` and ``min_snr`` times the floor measured
by the same windowed DFT at 1.5 w (between harmonics: noise, leakage).

State machine (one call per period): CAL (rest band) -> RAMP/REST x
(1 + ``n_ramps``) -> SINE/REST x passes -> DONE, or a failure code, zero force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from ..params import ParameterError, check_nonnegative, check_positive
from .common import (
    DONE,
    FAIL_AMPLITUDE,
    FAIL_FORCE_LIMIT,
    FAIL_MIN,
    FAIL_NO_MOTION,
    FAIL_NO_REST,
    FAIL_NOT_CERTIFIED,
    FAIL_TIMEOUT,
    FAIL_TRAVEL,
    REASONS,
    RUNNING,
    IdentificationError,
    axis_index,
    drive,
    rest_block,
)

MAX_RAMPS = 16
MAX_PASSES = 6

# --- parameter layout ----------------------------------------------------------
(P_DT, P_FMAX, P_RAMP_RATE, P_PRELOAD_FRACTION, P_PRELOAD_STEPS, P_N_RAMPS, P_CAL_STEPS,
 P_REST_STEPS, P_REST_TIMEOUT, P_THRESHOLD, P_PERIOD_STEPS, P_AMP_RATIO, P_FORCE_FRACTION,
 P_MIN_AMP_RATIO, P_MIN_SINE_FORCE, P_N_FADE, P_N_SETTLE, P_N_MEASURE, P_N_PASSES,
 P_TARGET_BIAS, P_MARGIN, P_MIN_SNR, P_MIN_AMPLITUDE, P_MAX_TRAVEL, P_MAX_STEPS,
 P_FF_SCALE, P_SCOUT_RATE) = range(27)
N_QP = 27

# --- state layout ----------------------------------------------------------------
PH_CAL, PH_RAMP, PH_REST, PH_SINE, PH_END = 0.0, 1.0, 2.0, 3.0, 4.0
(S_STATUS, S_PHASE, S_J, S_K, S_NEXT,
 S_CAL_SUM, S_CAL_MIN, S_CAL_MAX, S_SPAN, S_THRESHOLD, S_XREF,
 S_RAMP_I, S_FORCE, S_FS_MAX,
 S_REST_SUM, S_REST_MIN, S_REST_MAX, S_REST_N, S_WAIT,
 S_X_FIRST, S_TRAVEL_MIN, S_TRAVEL_MAX,
 S_PASS, S_AMP, S_FF, S_X1, S_X2, S_U1, S_U2, S_C1, S_C2, S_XSTART,
 S_ACOS, S_ASIN, S_UCOS, S_USIN, S_CCOS, S_CSIN, S_NWIN,
 S_BEST, S_MASS, S_SCOUT, S_NCOS, S_NSIN, S_REST_PREV) = range(45)
S_BREAKAWAY = 45                          # MAX_RAMPS slots: |force| at each detection
S_PASSES = S_BREAKAWAY + MAX_RAMPS        # MAX_PASSES x N_PASS_FIELDS
# per pass: amplitude A, feed-forward F_ff, M_hat, in-phase mass, predicted bias, g, certified,
# position amplitude (m or rad), signal-to-floor ratio
F_AMP, F_FF, F_MHAT, F_MIP, F_BIAS, F_G, F_CERT, F_XAMP, F_SNR = range(9)
N_PASS_FIELDS = 9
N_QS = S_PASSES + MAX_PASSES * N_PASS_FIELDS
# what to do after a REST
NEXT_RAMP, NEXT_SINE = 0.0, 1.0


@njit
def smoothstep(u):
    """3u^2 - 2u^3 clipped to [0, 1], with its first and second derivatives in u."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    return u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u), 6.0 - 12.0 * u


@njit
def sine_shape(tau, omega, t_fade, t_end):
    """Ideal displacement xi = (1 - cos w tau) w_env(tau): returns (xi'' / w^2, xi').

    ``xi''/w^2`` times the amplitude is the sine force (``A cos w tau`` in the
    steady part); ``sign(xi')`` is the sign of the ideal velocity. The
    envelope rises over [0, t_fade] and falls over [t_end - t_fade, t_end].
    """
    g0 = 1.0 - math.cos(omega * tau)
    g1 = omega * math.sin(omega * tau)
    g2 = omega * omega * math.cos(omega * tau)
    if tau < t_fade:
        w0, w1, w2 = smoothstep(tau / t_fade)
        w1 /= t_fade
        w2 /= t_fade * t_fade
    elif tau > t_end - t_fade:
        w0, w1, w2 = smoothstep((t_end - tau) / t_fade)
        w1 = -w1 / t_fade
        w2 /= t_fade * t_fade
    else:
        w0, w1, w2 = 1.0, 0.0, 0.0
    # xi'' = g'' w + 2 g' w' + g w'';  xi' = g' w + g w'
    return (g2 * w0 + 2.0 * g1 * w1 + g0 * w2) / (omega * omega), g1 * w0 + g0 * w1


@njit
def clip(value, limit):
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value


@njit
def _fail(S, code):
    S[S_STATUS] = code
    S[S_PHASE] = PH_END
    return 0.0


@njit
def _start_rest(S, next_action):
    S[S_PHASE] = PH_REST
    S[S_NEXT] = next_action
    S[S_J] = 0.0
    S[S_WAIT] = 0.0
    S[S_REST_N] = 0.0
    S[S_REST_PREV] = np.nan


@njit
def _start_ramp(S):
    S[S_PHASE] = PH_RAMP
    S[S_J] = 0.0
    S[S_FORCE] = 0.0


@njit
def _start_sine(P, S, amplitude, feedforward, x):
    S[S_PHASE] = PH_SINE
    S[S_J] = 0.0
    S[S_AMP] = amplitude
    S[S_FF] = feedforward
    S[S_X1] = x
    S[S_X2] = x
    S[S_XSTART] = x
    for idx in (S_U1, S_U2, S_C1, S_C2, S_ACOS, S_ASIN, S_UCOS, S_USIN, S_CCOS, S_CSIN, S_NWIN,
                S_NCOS, S_NSIN):
        S[idx] = 0.0


@njit
def quick_mass_init(S):
    S[:] = 0.0
    S[S_STATUS] = RUNNING
    S[S_PHASE] = PH_CAL
    S[S_CAL_MIN] = np.inf
    S[S_CAL_MAX] = -np.inf
    S[S_BEST] = -1.0


@njit
def _finish_pass(P, S):
    """Evaluate the pass's DFTs (module docstring) and store its row."""
    p = int(S[S_PASS])
    row = S_PASSES + p * N_PASS_FIELDS
    # X = sum x_k exp(-i theta_k)
    a_re, a_im = S[S_ACOS], -S[S_ASIN]
    u_re, u_im = S[S_UCOS], -S[S_USIN]
    c_re, c_im = S[S_CCOS], -S[S_CSIN]
    a2 = a_re * a_re + a_im * a_im
    n = S[S_NWIN]
    omega = 2.0 * math.pi / (P[P_PERIOD_STEPS] * P[P_DT])
    # amplitude: the Hann window's coherent gain is 1/2, so |sum| = amplitude n / 4
    x_amp = 4.0 * math.sqrt(a2) / n / (omega * omega)
    floor = math.sqrt(S[S_NCOS] * S[S_NCOS] + S[S_NSIN] * S[S_NSIN])
    snr = math.sqrt(a2) / floor if floor > 0.0 else np.inf
    S[row + F_AMP] = S[S_AMP]
    S[row + F_FF] = S[S_FF]
    S[row + F_XAMP] = x_amp
    S[row + F_SNR] = snr
    if not (x_amp >= P[P_MIN_AMPLITUDE] and snr >= P[P_MIN_SNR]):
        return False
    m_hat = math.sqrt(u_re * u_re + u_im * u_im) / math.sqrt(a2)
    # W = (U + C) / a = M (1 - i kappa):  M_ip = Re W,  g = kappa M |a| = -Im W |a|
    f_re, f_im = u_re + c_re, u_im + c_im
    w_re = (f_re * a_re + f_im * a_im) / a2
    w_im = (f_im * a_re - f_re * a_im) / a2
    bias = 1.0 - m_hat / w_re if w_re > 0.0 else -np.inf
    S[row + F_MHAT] = m_hat
    S[row + F_MIP] = w_re
    S[row + F_BIAS] = bias
    S[row + F_G] = -w_im * math.sqrt(a2)
    certified = bias >= P[P_MARGIN]
    S[row + F_CERT] = 1.0 if certified else 0.0
    if certified and (S[S_BEST] < 0.0 or m_hat > S[S_MASS]):
        S[S_BEST] = p
        S[S_MASS] = m_hat
    return True


@njit
def _next_feedforward(P, S):
    """Raised feed-forward for the next pass: predicted bias = target (module docstring)."""
    p = int(S[S_PASS])
    row = S_PASSES + p * N_PASS_FIELDS
    u_re, u_im = S[S_UCOS], -S[S_USIN]
    c_re, c_im = S[S_CCOS], -S[S_CSIN]
    g = max(S[row + F_G], 0.0)
    u2 = u_re * u_re + u_im * u_im
    c2 = c_re * c_re + c_im * c_im
    if c2 <= 0.0:
        return S[S_FF]
    uc = u_re * c_re + u_im * c_im
    rhs = g * g + u2 / (1.0 - P[P_TARGET_BIAS]) ** 2
    # |U + s C|^2 = u2 + 2 s uc + s^2 c2 = rhs, positive root
    disc = uc * uc - c2 * (u2 - rhs)
    s = (-uc + math.sqrt(max(disc, 0.0))) / c2
    # raise only: F_ff >= F_s_hat is the guarantee's condition
    return max(s, 1.0) * S[S_FF]


@njit
def quick_mass_step(P, S, x):
    """One period of the quick mass procedure; returns the force (N or N m) to apply.

    x: the encoder position of the identified axis (m or rad) at this sample.
    Progress and result live in ``S`` (``S[S_STATUS]``: RUNNING, DONE or a
    failure code; the force is zero from then on).
    """
    if S[S_STATUS] != RUNNING:
        return 0.0
    k = S[S_K]
    S[S_K] = k + 1.0
    if k == 0.0:
        S[S_X_FIRST] = x
        S[S_TRAVEL_MIN] = x
        S[S_TRAVEL_MAX] = x
    S[S_TRAVEL_MIN] = min(S[S_TRAVEL_MIN], x)
    S[S_TRAVEL_MAX] = max(S[S_TRAVEL_MAX], x)
    if S[S_TRAVEL_MAX] - S[S_TRAVEL_MIN] > P[P_MAX_TRAVEL]:
        return _fail(S, FAIL_TRAVEL)
    if k >= P[P_MAX_STEPS]:
        return _fail(S, FAIL_TIMEOUT)
    phase = S[S_PHASE]
    dt = P[P_DT]
    j = S[S_J]
    S[S_J] = j + 1.0

    if phase == PH_CAL:
        # rest band of the encoder (noise and quantisation) before anything moves
        S[S_CAL_SUM] += x
        S[S_CAL_MIN] = min(S[S_CAL_MIN], x)
        S[S_CAL_MAX] = max(S[S_CAL_MAX], x)
        if j + 1.0 >= P[P_CAL_STEPS]:
            span = S[S_CAL_MAX] - S[S_CAL_MIN]
            S[S_SPAN] = span
            S[S_THRESHOLD] = max(P[P_THRESHOLD], 2.0 * span)
            S[S_XREF] = S[S_CAL_SUM] / P[P_CAL_STEPS]
            _start_ramp(S)
        return 0.0

    if phase == PH_RAMP:
        # ramp 0 scouts (fast, from zero); ramps 1..n_ramps jump to a preload below
        # the scouted level and rise slowly from there: F_s_hat = their maximum
        i = int(S[S_RAMP_I])
        direction = 1.0 if i % 2 == 0 else -1.0
        if abs(x - S[S_XREF]) > S[S_THRESHOLD]:
            # breakaway: the force applied over the last period moved it past the band
            level = abs(S[S_FORCE])
            S[S_BREAKAWAY + i] = level
            if i == 0:
                S[S_SCOUT] = level
            else:
                S[S_FS_MAX] = max(S[S_FS_MAX], level)
            S[S_RAMP_I] = i + 1.0
            S[S_FORCE] = 0.0
            _start_rest(S, NEXT_RAMP if i < P[P_N_RAMPS] else NEXT_SINE)
            return 0.0
        t = (j + 1.0) * dt
        if i == 0:
            level = P[P_SCOUT_RATE] * t
        else:
            preload = P[P_PRELOAD_FRACTION] * S[S_SCOUT]
            n_pre = P[P_PRELOAD_STEPS]
            if j + 1.0 <= n_pre:
                level = preload * (j + 1.0) / n_pre
            else:
                # slow part: ramp_rate is a fraction of the scouted level per second
                level = preload + P[P_RAMP_RATE] * S[S_SCOUT] * (t - n_pre * dt)
        if level > P[P_FMAX]:
            return _fail(S, FAIL_FORCE_LIMIT)
        S[S_FORCE] = direction * level
        return S[S_FORCE]

    if phase == PH_REST:
        # zero force until the mean encoder position of a block stays within a
        # quarter threshold of the previous block's (and no reading strays by more
        # than a threshold): robust to the noise level and to where the rest
        # position sits on the encoder grid
        complete, moved, spread = rest_block(S, S_REST_N, S_REST_SUM, S_REST_MIN, S_REST_MAX,
                                             S_REST_PREV, S_WAIT, x, P[P_REST_STEPS])
        if complete:
            steady = moved <= 0.25 * S[S_THRESHOLD]  # False for NaN
            if steady and spread <= S[S_THRESHOLD]:
                S[S_XREF] = S[S_REST_PREV]  # this block's mean
                if S[S_NEXT] == NEXT_RAMP:
                    _start_ramp(S)
                    return 0.0
                # the next sine pass (or the end)
                fs = S[S_FS_MAX]
                f_avail = P[P_FORCE_FRACTION] * P[P_FMAX]
                if S[S_PASS] == 0.0 and S[S_AMP] == 0.0:
                    amp = min(max(P[P_AMP_RATIO] * fs, P[P_MIN_SINE_FORCE]), f_avail - fs)
                    if not (amp >= P[P_MIN_AMP_RATIO] * fs and amp >= P[P_MIN_SINE_FORCE]):
                        return _fail(S, FAIL_AMPLITUDE)
                    _start_sine(P, S, amp, min(P[P_FF_SCALE] * fs, f_avail - amp), x)
                    return 0.0
                p = int(S[S_PASS])
                row = S_PASSES + p * N_PASS_FIELDS
                # a certified pass ends it: later passes could only raise F_ff (more bias)
                if S[row + F_CERT] == 1.0 or p + 1 >= P[P_N_PASSES]:
                    if S[S_BEST] < 0.0:
                        return _fail(S, FAIL_NOT_CERTIFIED)
                    S[S_STATUS] = DONE
                    S[S_PHASE] = PH_END
                    return 0.0
                amp = S[S_AMP]
                ff = min(_next_feedforward(P, S), f_avail - amp)
                S[S_PASS] = p + 1.0
                _start_sine(P, S, amp, ff, x)
                return 0.0
        if S[S_WAIT] >= P[P_REST_TIMEOUT]:
            return _fail(S, FAIL_NO_REST)
        return 0.0

    if phase == PH_SINE:
        n_period = P[P_PERIOD_STEPS]
        omega = 2.0 * math.pi / (n_period * dt)
        n_fade = P[P_N_FADE] * n_period
        win_start = n_fade + P[P_N_SETTLE] * n_period
        win_end = win_start + P[P_N_MEASURE] * n_period
        n_total = win_end + n_fade
        # sample j-1 is complete now: a_{j-1} = (x_j - 2 x_{j-1} + x_{j-2}) / dt^2
        m = j - 1.0
        if m >= win_start and m < win_end:
            acc = (x - 2.0 * S[S_X1] + S[S_X2]) / (dt * dt)
            u_bar = 0.5 * (S[S_U1] + S[S_U2])
            c_bar = 0.5 * (S[S_C1] + S[S_C2])
            theta = omega * m * dt
            # Hann weight over the window: no edge terms from the double difference
            # (it would otherwise add the noisy end velocities / dt), no leakage
            weight = 0.5 - 0.5 * math.cos(2.0 * math.pi * (m - win_start) / (win_end - win_start))
            cs = weight * math.cos(theta)
            sn = weight * math.sin(theta)
            S[S_ACOS] += acc * cs
            S[S_ASIN] += acc * sn
            S[S_UCOS] += u_bar * cs
            S[S_USIN] += u_bar * sn
            S[S_CCOS] += c_bar * cs
            S[S_CSIN] += c_bar * sn
            S[S_NCOS] += acc * weight * math.cos(1.5 * theta)
            S[S_NSIN] += acc * weight * math.sin(1.5 * theta)
            S[S_NWIN] += 1.0
            if m + 1.0 >= win_end:
                if not _finish_pass(P, S):
                    return _fail(S, FAIL_NO_MOTION)
        S[S_X2] = S[S_X1]
        S[S_X1] = x
        if j >= n_total:
            S[S_U2] = S[S_U1]
            S[S_U1] = 0.0
            _start_rest(S, NEXT_SINE)
            return 0.0
        # force over [t_j, t_j+1), evaluated at the middle of the period
        tau = (j + 0.5) * dt
        shape, velocity = sine_shape(tau, omega, n_fade * dt, n_total * dt)
        u_sine = S[S_AMP] * shape
        u_ff = 0.0
        if velocity > 0.0:
            u_ff = S[S_FF]
        elif velocity < 0.0:
            u_ff = -S[S_FF]
        S[S_U2] = S[S_U1]
        S[S_U1] = u_sine
        S[S_C2] = S[S_C1]
        S[S_C1] = u_ff
        return clip(u_sine + u_ff, P[P_FMAX])
    return 0.0


@dataclass(frozen=True)
class QuickMassConfig:
    """Settings of the quick mass procedure for one axis (units of that axis: N, m or N m, rad).

    max_force: largest force the procedure commands; breakaway not reached
        below it is a failure (3 x 103 N on x, y: Section VII-B).
    scout_rate: rise of the first, scouting ramp (N/s or N m/s).
    ramp_rate: rise of the slow ramps, as a fraction of the scouted level per s.
    n_ramps: slow breakaway ramps (alternating direction); F_s_hat is their maximum.
    preload_fraction, preload_time: slow ramps first rise to this fraction of
        the scouted level within ``preload_time`` s.
    threshold: encoder travel that counts as motion (at least twice the
        measured rest band of the encoder).
    calibration_time, rest_time, rest_timeout: s of rest-band measurement, of
        the block that must stay in the band to count as rest, and the longest
        wait for rest.
    frequency_hz: excitation; a period must be an integer number of samples.
    amplitude_ratio: sine amplitude / F_s_hat, capped by the force limit.
    force_fraction: share of ``max_force`` the sine plus feed-forward may use.
    min_amplitude_ratio: smallest acceptable amplitude / F_s_hat (below it the
        force limit leaves no excitation that dominates friction: failure).
    min_sine_force: smallest sine amplitude at all.
    n_fade, n_settle, n_measure: periods of envelope fade (each end), of
        settling, and of the DFT window.
    n_passes: sine passes at most; the first uses ``F_ff = feedforward_scale
        F_s_hat``, later ones (only if a pass is not certified) raise it.
    target_bias: predicted underestimate a raised feed-forward aims for.
    certify_margin: smallest measured underestimate a pass must show to count.
    min_snr: fundamental / DFT floor at 1.5 w below which no motion was measured.
    min_amplitude: smallest position amplitude that counts as motion.
    max_travel: peak-to-peak travel that aborts the procedure.
    feedforward_scale: F_ff / F_s_hat of the first pass, >= 1 (the guarantee's
        condition: the feed-forward covers the static friction).
    """

    max_force: float = 309.0
    scout_rate: float = 40.0
    ramp_rate: float = 0.1
    n_ramps: int = 4
    preload_fraction: float = 0.8
    preload_time: float = 0.3
    threshold: float = 1.5e-4
    calibration_time: float = 0.2
    rest_time: float = 0.1
    rest_timeout: float = 3.0
    frequency_hz: float = 4.0
    amplitude_ratio: float = 3.0
    force_fraction: float = 0.95
    min_amplitude_ratio: float = 1.0
    min_sine_force: float = 5.0
    n_fade: int = 2
    n_settle: int = 2
    n_measure: int = 8
    n_passes: int = 3
    target_bias: float = 0.01
    certify_margin: float = 0.002
    min_snr: float = 20.0
    min_amplitude: float = 1.0e-4
    max_travel: float = 0.5
    feedforward_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("max_force", "scout_rate", "ramp_rate", "preload_time", "threshold",
                     "calibration_time", "rest_time", "rest_timeout", "frequency_hz",
                     "amplitude_ratio", "force_fraction", "min_amplitude", "max_travel"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        for name in ("preload_fraction", "min_amplitude_ratio", "min_sine_force",
                     "certify_margin", "min_snr"):
            object.__setattr__(self, name, check_nonnegative(name, getattr(self, name)))
        for name, lo, hi in (("n_ramps", 1, MAX_RAMPS - 1), ("n_fade", 1, 100),
                             ("n_settle", 0, 100), ("n_measure", 1, 1000),
                             ("n_passes", 1, MAX_PASSES)):
            v = getattr(self, name)
            if int(v) != v or not lo <= v <= hi:
                raise ParameterError(f"{name} = {v!r}: must be an integer in {lo}..{hi}")
        if not self.preload_fraction < 1.0:
            raise ParameterError(f"preload_fraction = {self.preload_fraction!r}: must be < 1 "
                                 "(the preload must stay below breakaway)")
        if not self.force_fraction <= 1.0:
            raise ParameterError(f"force_fraction = {self.force_fraction!r}: must be <= 1")
        if not 0.0 <= self.certify_margin < self.target_bias < 1.0:
            raise ParameterError(
                f"target_bias = {self.target_bias!r}: must satisfy certify_margin "
                f"({self.certify_margin!r}) < target_bias < 1")
        scale = check_positive("feedforward_scale", self.feedforward_scale)
        if scale < 1.0:
            raise ParameterError(
                f"feedforward_scale = {scale!r}: must be >= 1 (a feed-forward below the static "
                "friction breaks the guarantee that the estimate stays below the mass)")

    def period_steps(self, dt: float) -> int:
        n = 1.0 / (self.frequency_hz * dt)
        if abs(n - round(n)) > 1e-9 * n:
            raise ParameterError(
                f"frequency_hz = {self.frequency_hz!r}: a period must be an integer number of "
                f"samples at dt = {dt!r} s (got {n:.6g})")
        return int(round(n))

    def sine_periods(self) -> int:
        return 2 * self.n_fade + self.n_settle + self.n_measure

    def max_steps(self, dt: float) -> int:
        """Upper bound of the procedure's periods (its own timeout)."""
        scout = self.max_force / self.scout_rate + self.rest_timeout
        slow = (1.0 - self.preload_fraction) / self.ramp_rate + self.preload_time + self.rest_timeout
        ramps = scout + self.n_ramps * max(slow, scout)
        sines = self.n_passes * (self.sine_periods() / self.frequency_hz + self.rest_timeout)
        return int(math.ceil((self.calibration_time + ramps + sines) / dt)) + 10

    def kernel_params(self, dt: float) -> np.ndarray:
        check_positive("dt", dt)
        P = np.zeros(N_QP)
        P[P_DT] = dt
        P[P_FMAX] = self.max_force
        P[P_RAMP_RATE] = self.ramp_rate
        P[P_PRELOAD_FRACTION] = self.preload_fraction
        P[P_PRELOAD_STEPS] = max(1, round(self.preload_time / dt))
        P[P_N_RAMPS] = self.n_ramps
        P[P_CAL_STEPS] = max(1, round(self.calibration_time / dt))
        P[P_REST_STEPS] = max(2, round(self.rest_time / dt))
        P[P_REST_TIMEOUT] = max(2, round(self.rest_timeout / dt))
        P[P_THRESHOLD] = self.threshold
        P[P_PERIOD_STEPS] = self.period_steps(dt)
        P[P_AMP_RATIO] = self.amplitude_ratio
        P[P_FORCE_FRACTION] = self.force_fraction
        P[P_MIN_AMP_RATIO] = self.min_amplitude_ratio
        P[P_MIN_SINE_FORCE] = self.min_sine_force
        P[P_N_FADE] = self.n_fade
        P[P_N_SETTLE] = self.n_settle
        P[P_N_MEASURE] = self.n_measure
        P[P_N_PASSES] = self.n_passes
        P[P_TARGET_BIAS] = self.target_bias
        P[P_MARGIN] = self.certify_margin
        P[P_MIN_SNR] = self.min_snr
        P[P_MIN_AMPLITUDE] = self.min_amplitude
        P[P_MAX_TRAVEL] = self.max_travel
        P[P_MAX_STEPS] = self.max_steps(dt)
        P[P_FF_SCALE] = self.feedforward_scale
        P[P_SCOUT_RATE] = self.scout_rate
        return P


# Defaults per axis: x and y in N and m; phi in N m and rad, scaled by the
# 0.2 m wheel-to-centre distance (3 x 103 N x 0.2 m = 61.8 N m, scout 8 N m/s,
# lengths in rad: the same wheel travel, e.g. 1.5e-4 m / 0.2 m = 7.5e-4 rad).
DEFAULT_CONFIG = {
    "x": QuickMassConfig(),
    "y": QuickMassConfig(),
    "phi": QuickMassConfig(max_force=61.8, scout_rate=8.0, threshold=7.5e-4, min_sine_force=1.0,
                           min_amplitude=5.0e-4, max_travel=2.5),
}


@dataclass(frozen=True)
class SinePass:
    """One sine pass: amplitude A and feed-forward F_ff (N or N m), its estimates.

    mass: the thesis's estimate |U| / |a|; in_phase_mass: Re((U + C) conj a) / |a|^2
    (exact when the residual is along the velocity; used only to certify);
    predicted_bias: 1 - mass / in_phase_mass, the measured underestimate;
    friction_fundamental: g (N or N m, in DFT units of the window);
    position_amplitude: m or rad; snr: fundamental / floor at 1.5 w;
    certified: predicted_bias >= certify_margin.
    """

    amplitude: float
    feedforward: float
    mass: float
    in_phase_mass: float
    predicted_bias: float
    friction_fundamental: float
    position_amplitude: float
    snr: float
    certified: bool


@dataclass(frozen=True)
class QuickMassResult:
    """Outcome of the quick mass procedure on one axis.

    ok: the estimate is valid (certified); reason: "ok" or why it stopped.
    mass: the estimate (kg or kg m^2), the largest certified pass; NaN if not ok.
    static_friction: F_s_hat, the largest breakaway force (N or N m).
    breakaway: each ramp's breakaway force, the scout first; passes: the sine passes run.
    travel: peak-to-peak encoder travel over the whole procedure (m or rad).
    duration: time taken (s); frequency_hz: the excitation.
    """

    axis: str
    ok: bool
    reason: str
    mass: float
    static_friction: float
    breakaway: tuple[float, ...]
    passes: tuple[SinePass, ...]
    travel: float
    duration: float
    frequency_hz: float
    code: float = DONE

    def as_dict(self) -> dict:
        return {
            "axis": self.axis, "ok": self.ok, "reason": self.reason, "mass": self.mass,
            "static_friction": self.static_friction, "breakaway": list(self.breakaway),
            "travel": self.travel, "duration_s": self.duration, "frequency_hz": self.frequency_hz,
            "passes": [p.__dict__.copy() for p in self.passes],
        }


def result_from_state(axis: str, config: QuickMassConfig, S: np.ndarray, periods: int,
                      dt: float) -> QuickMassResult:
    """Read a finished kernel state into a :class:`QuickMassResult`."""
    status = float(S[S_STATUS])
    n_ramps = int(S[S_RAMP_I])
    n_passes = int(S[S_PASS]) + 1 if S[S_AMP] > 0.0 else 0
    passes = []
    for p in range(n_passes):
        row = S_PASSES + p * N_PASS_FIELDS
        if S[row + F_AMP] == 0.0:
            continue
        passes.append(SinePass(float(S[row + F_AMP]), float(S[row + F_FF]), float(S[row + F_MHAT]),
                               float(S[row + F_MIP]), float(S[row + F_BIAS]), float(S[row + F_G]),
                               float(S[row + F_XAMP]), float(S[row + F_SNR]),
                               bool(S[row + F_CERT] == 1.0)))
    ok = status == DONE
    if ok:
        reason = "ok"
    elif status >= FAIL_MIN:
        reason = REASONS[status]
        if status == FAIL_FORCE_LIMIT:
            direction = "+" if n_ramps % 2 == 0 else "-"
            reason = (f"force limit {config.max_force:g} reached before breakaway in the "
                      f"{direction} direction (ramp {n_ramps + 1} of {config.n_ramps + 1}): "
                      "blocked (e.g. against a wall), or static friction above the limit")
        elif status == FAIL_AMPLITUDE:
            reason = (f"force limit: static friction {S[S_FS_MAX]:.4g} leaves at most "
                      f"{config.force_fraction * config.max_force - S[S_FS_MAX]:.4g} of sine "
                      f"amplitude, below {config.min_amplitude_ratio:g} x static friction")
        elif status == FAIL_NO_MOTION and passes:
            last = passes[-1]
            reason = (f"no motion measured at {config.frequency_hz:g} Hz: position amplitude "
                      f"{last.position_amplitude:.3g} (needs >= {config.min_amplitude:g}), "
                      f"{last.snr:.3g} x the noise floor (needs >= {config.min_snr:g}): "
                      "blocked, or too heavy for the force limit")
        elif status == FAIL_TRAVEL:
            reason = f"travel limit {config.max_travel:g} exceeded (the robot ran away)"
    else:
        reason = "did not finish"
    return QuickMassResult(
        axis=axis, ok=ok, reason=reason, mass=float(S[S_MASS]) if ok else math.nan,
        static_friction=float(S[S_FS_MAX]),
        breakaway=tuple(float(v) for v in S[S_BREAKAWAY:S_BREAKAWAY + n_ramps]),
        passes=tuple(passes), travel=float(S[S_TRAVEL_MAX] - S[S_TRAVEL_MIN]),
        duration=periods * dt, frequency_hz=config.frequency_hz, code=status)


def quick_mass(base, axis: str, config: QuickMassConfig | None = None, *, progress=None,
               raise_on_failure: bool = False) -> QuickMassResult:
    """Run the quick mass procedure on ``axis`` of ``base`` (any :class:`ropod.interface.Base`).

    Returns a :class:`QuickMassResult`; a procedure that cannot succeed stops
    with zero force, disables the base and returns ``ok=False`` with the reason
    (or raises :class:`IdentificationError` with ``raise_on_failure``).
    """
    axis_index(axis)
    config = config or DEFAULT_CONFIG[axis]
    P = config.kernel_params(base.dt)
    S = np.zeros(N_QS)
    quick_mass_init(S)
    periods, _ = drive(base, axis, quick_mass_step, P, S, int(P[P_MAX_STEPS]) + 1, progress)
    result = result_from_state(axis, config, S, periods, base.dt)
    if raise_on_failure and not result.ok:
        raise IdentificationError(axis, result.reason, result.code)
    return result


__all__ = ["DEFAULT_CONFIG", "QuickMassConfig", "QuickMassResult", "SinePass", "quick_mass",
           "quick_mass_init", "quick_mass_step", "result_from_state", "sine_shape"]
