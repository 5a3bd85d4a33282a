"""The controller kernel's records: its parameters, its state and its wheels.

Each is a NumPy structured dtype that numba reads by field (``p.mass_nominal[i]``,
``s.fault``, ``w.force``): one parameter record and one state record per
controller, one wheel record per wheel. Per-axis fields have shape (3,) in the
order x, y, phi (``base_link``, REP-103); units are in the field comments
(m, kg and N on x and y; rad, kg m^2 and N m on phi); aligned, so that numba
loads every float from an aligned address. The records are declared
once, here; :class:`~ropod.control.config.ControllerConfig` fills the
parameters, :mod:`ropod.control.step` reads and writes them.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from ..observer import OBSERVER_FIELDS


class Law(IntEnum):
    """What an axis' output is: the compliant law acting on it, a hold, or nothing."""

    OFF = 0             # observer runs, output zero (estimation only, Fig. 5 without feedback)
    IMPEDANCE = 1       # eq. (5) on the observer without its feedback loop (Fig. 6)
    REJECTION = 2       # Fig. 5 with its feedback loop: F = -F_hat (disturbance rejection)
    ADMITTANCE = 3      # eq. (6) + lead-lag position loop on the observer with its feedback loop (Fig. 7)
    FORCE_FEEDBACK = 4  # F = K F_hat on the observer without its feedback loop (Fig. 8)
    HOLD = 5            # an axis that is not compliant: position-controlled, F = K (x_hold - x) - D v


# the laws a configuration names (ControllerConfig.law; HOLD is chosen per axis, not named)
LAWS = {"off": Law.OFF, "impedance": Law.IMPEDANCE, "rejection": Law.REJECTION,
        "admittance": Law.ADMITTANCE, "force-feedback": Law.FORCE_FEEDBACK}

_AXES = (3,)

PARAMS = np.dtype([
    # --- per axis x, y, phi ---
    ("law", np.int64, _AXES),                # Law of the axis
    ("mass_nominal", np.float64, _AXES),     # M_n (kg, kg, kg m^2)
    ("damping_nominal", np.float64, _AXES),  # D_n (N s/m, N s/m, N m s/rad); (W1): its diagonal
    ("coulomb_nominal", np.float64, _AXES),  # F_c,n (N, N, N m); per wheel: power-equivalent (unused by W1)
    ("mass_desired", np.float64, _AXES),     # M_d (kg, kg, kg m^2)
    ("damping_desired", np.float64, _AXES),  # D_d (N s/m, N s/m, N m s/rad)
    ("coulomb_desired", np.float64, _AXES),  # F_c,d (N, N, N m)
    ("mass_ratio", np.float64, _AXES),       # M_n / M_d of eq. (5) with the whole aid (alpha = 1)
    ("deadband", np.float64, _AXES),         # friction sign's ramp (m/s, m/s, rad/s)
    ("max_speed", np.float64, _AXES),        # an encoder step implying more is a jump (m/s, m/s, rad/s)
    ("encoder_play", np.float64, _AXES),     # half the play's width the encoder position passes (m, m, rad)
    ("damping_cross", np.float64, (3, 3)),   # (W1) nominal body damping matrix (N s/m ...); 0 per axis
    ("pc_b0", np.float64, _AXES),            # admittance's lead-lag (Tustin): u = b0 e + b1 e' + a1 u'
    ("pc_b1", np.float64, _AXES),            #   (N/m, N/m, N m/rad)
    ("pc_a1", np.float64, _AXES),            #   (1)
    ("hold_stiffness", np.float64, _AXES),   # a held axis' K (N/m, N/m, N m/rad)
    ("hold_damping", np.float64, _AXES),     # a held axis' D (N s/m, N s/m, N m s/rad)
    # --- observer (Section V) ---
    ("observer_pole", np.float64),           # a = exp(-g dt) of one stage of Q
    ("derivative_gain", np.float64),         # c = (1 - a) / (a dt) (1/s)
    ("observer_order", np.int64),            # n, stages of Q (1..4)
    ("velocity_pole", np.float64),           # pole a_v of the velocity low-pass L (0: off)
    # --- the period ---
    ("max_dt", np.float64),                  # longest accepted time between samples (s)
    ("bump_decay", np.float64),              # exp(-dt / bumpless_time): bumpless offset's decay per period
    # --- laws ---
    ("force_gain", np.float64),              # K of force feedback (1)
    ("twist_friction", np.bool_),            # nominal Coulomb friction along the twist's direction
    ("planar_friction", np.bool_),           # desired Coulomb friction along the planar error's direction
    ("wheel_model", np.bool_),               # (W1): nominal friction and damping per wheel (wheel records)
    ("wheel_release", np.bool_),             # (W2): a wheel at rest gets its translational rim speed's sign
    # --- safety layer (Section IX) ---
    ("speed_fade_lo", np.float64),           # planar speed fade (m/s); inf, inf: none
    ("speed_fade_hi", np.float64),
    ("yaw_rate_fade_lo", np.float64),        # yaw rate fade (rad/s); inf, inf: none
    ("yaw_rate_fade_hi", np.float64),
    ("accel_limit", np.float64),             # planar acceleration norm the observer uses (m/s^2); inf: none
    ("yaw_accel_limit", np.float64),         # yaw acceleration the observer uses (rad/s^2); inf: none
    ("sustain_lo", np.float64),              # sustain rule's ramp (control/assist.py, 1); 0, 0: off
    ("sustain_hi", np.float64),
    ("allocate", np.bool_),                  # wrench -> wheel forces within the wheel limits (wheel records)
    # --- a docked cart's fixed axle (control/constraint.py, C1) ---
    ("constrained", np.bool_),               # the push and the wrench are projected onto the allowed motions
    ("projection", np.float64, (3, 3)),      # P = I - A^T (A M^-1 A^T)^-1 A M^-1 (1, m, 1/m: body axes)
    # --- the online mass check (control/mass_check.py, C2) ---
    ("mass_check", np.bool_),                # the check runs
    ("mass_inverse", np.float64, (3, 3)),    # M_n^-1 of the nominal (with an axle: the pair's matrix)
    ("mass_check_pole", np.float64),         # a of its low-pass L (1)
    ("mass_check_period", np.float64),       # the period its differences and filters are for (s)
    ("mass_check_forget", np.float64),       # lambda of its sums (1)
    ("mass_check_ratio", np.float64),        # mu below which the base is lighter than its nominal (1)
    ("mass_check_excitation", np.float64),   # least sum y1' M_n^-1 y1 it judges on (N^2 kg^-1 s^-2)
    ("mass_check_warmup", np.int64),         # periods before it judges
    ("mass_check_speed", np.float64),        # least planar speed it judges at (m/s)
    ("mass_check_persist", np.int64),        # periods from a mu below the ratio (none above since) that latch it
    ("mass_check_moving", np.int64),         # periods above the speed before it judges
    # --- the axle probe (control/axle_probe.py, C3) ---
    ("axle_probe", np.bool_),                # the probe runs while the base moves
    ("probe_amplitude", np.float64, _AXES),  # of its sinusoids (N, N, N m)
    ("probe_omega", np.float64, _AXES),      # their angular frequencies (rad/s)
    ("probe_hp", np.float64, (5,)),          # the lock-in's high-pass b0, b1, b2, a1, a2 (1)
    ("probe_forget", np.float64),            # pole of each of its two averaging stages (1)
    ("probe_ramp", np.float64),              # the probe's envelope change per period (1)
    ("probe_speed", np.float64),             # some rim faster (m/s): the probe runs
    ("probe_rim_speed", np.float64),         # every rim's mean speed above its dither by this (m/s): it judges
    ("probe_vel_pole", np.float64),          # pole of the twist's low-pass the rims' mean speed is taken from (1)
    ("probe_settle", np.int64),              # periods of that before it judges
    ("probe_threshold", np.float64),         # sqrt(eig_min / eig_max) of H below which a direction is blocked (1)
    ("probe_persist", np.int64),             # periods below it that latch
    ("probe_alignment", np.float64),         # cos of the wander: the least responsive direction stays within it (1)
    ("mass_sqrt", np.float64, _AXES),        # M_n^1/2 of the nominal (kg^1/2, kg^1/2, kg^1/2 m)
    # --- standstill aid (control/standstill.py, S1-S3) ---
    ("standstill", np.bool_),                # the aid acts on some axis
    ("standstill_axis", np.int64, _AXES),    # 1: the aid acts on this axis (a compliant one), 0: not
    ("standstill_stiffness", np.float64, _AXES),  # identified sigma0 (N/m, N/m, N m/rad)
    ("standstill_breakaway", np.float64, _AXES),  # identified F_b (N, N, N m)
    ("standstill_share", np.float64, _AXES),      # c of (S2): the share of the bristle force aided (1)
    ("standstill_felt", np.float64, _AXES),       # r F_c,d / F_b: the felt breakaway over F_b (1), (S5)
    ("standstill_planar", np.bool_),              # (S5): x and y share the felt breakaway along the push
    ("standstill_engage", np.float64, _AXES),     # deflection that engages the aid (m, m, rad)
    ("standstill_slide", np.float64, _AXES),      # deflection beyond which the base slides (m, m, rad)
    ("standstill_stop_band", np.float64, _AXES),  # a base staying within it has stopped (m, m, rad)
    ("standstill_rate", np.float64, _AXES),       # the aid's largest change per period (N, N, N m)
    ("standstill_filter_pole", np.float64),  # pole of the position low-pass (1)
    ("standstill_forget", np.float64),       # pole of the anchor's forgetting at rest (1)
    ("standstill_handover", np.float64),     # the laws' factor's largest change per period (1)
    ("standstill_stop_periods", np.int64),   # periods within the stop band: stopped
    ("standstill_settle_periods", np.int64), # periods within the engage deflection: at rest
], align=True)

STATE = np.dtype([
    # --- per axis x, y, phi ---
    ("position", np.float64, _AXES),         # encoder position through the play, the laws' (m, m, rad)
    ("vel", np.float64, _AXES),              # backward-difference encoder velocity (m/s, m/s, rad/s)
    ("vel_law", np.float64, _AXES),          # the same through L: the law's and the observer's velocity
    ("acc", np.float64, _AXES),              # observer's filtered acceleration (m/s^2, m/s^2, rad/s^2)
    ("acc_used", np.float64, _AXES),         # the same after the acceleration limit (IX-B)
    ("rest", np.float64, _AXES),             # F_hat - M_n acc: the observer's other terms (N, N, N m)
    ("f_hat", np.float64, _AXES),            # estimated push (N, N, N m)
    ("f_cmd", np.float64, _AXES),            # wrench applied this period: the observer's F_in next one
    ("f_unlimited", np.float64, _AXES),      # the law's wrench without the acceleration limit (N, N, N m)
    ("alpha", np.float64, _AXES),            # the fades' aid factor (1), sustain rule not included
    ("pos_d", np.float64, _AXES),            # admittance's x_d, a hold's x_hold (m, m, rad)
    ("vel_dev", np.float64, _AXES),          # admittance's reference model velocity e' (m/s, ...)
    ("pc_err", np.float64, _AXES),           # admittance's position loop: last error (m, m, rad)
    ("pc_u", np.float64, _AXES),             #   and last output (N, N, N m)
    ("bump", np.float64, _AXES),             # bumpless offset after a parameter change (N, N, N m)
    ("ref_vel", np.float64, _AXES),          # the reference the laws follow, within the limits (m/s, ...)
    ("ref_acc", np.float64, _AXES),          #   and its acceleration (m/s^2, m/s^2, rad/s^2)
    ("vel_fric", np.float64, _AXES),         # velocity the nominal friction's sign is taken from (m/s, ...)
    ("gravity", np.float64, _AXES),          # gravity's body wrench as estimated on a slope, a known input (N, N, N m)
    *OBSERVER_FIELDS,                        # the observer's filter stages, per axis (ropod.observer)
    ("t_prev", np.float64),                  # time of the last sample (s)
    ("initialised", np.bool_),               # a first sample was taken
    ("fault", np.int64),                     # Fault; latched until activate()
    ("alloc_scale", np.float64),             # allocation's common scale of the last period (1)
    ("alloc_limit", np.int64),               # allocation's Limit of the last period
    # --- standstill aid (control/standstill.py) ---
    ("standstill_phase", np.int64, _AXES),       # Phase of the axis
    ("standstill_position", np.float64, _AXES),  # x_f: the low-passed encoder position (m, m, rad)
    ("standstill_anchor", np.float64, _AXES),    # x_0: the rest position (m, m, rad)
    ("standstill_ref", np.float64, _AXES),       # where the stop / settle window started (m, m, rad)
    ("standstill_count", np.int64, _AXES),       # periods x_f stayed within the window's band
    ("standstill_force", np.float64, _AXES),     # F_aid (N, N, N m)
    ("standstill_peak", np.float64, _AXES),      # F_aid when the base began to slide (N, N, N m)
    ("standstill_hold", np.float64, _AXES),      # how far the laws are held off: 0 acting, 1 off (1)
    ("standstill_friction", np.float64, _AXES),  # (S1) F_br: the observer's static friction (N, N, N m)
    ("standstill_static", np.float64, _AXES),    # its weight against the nominal friction (1)
    ("standstill_sliding", np.int64, _AXES),     # periods the speed stayed out of the friction deadband
    ("standstill_started", np.bool_),            # x_f and the anchor were initialised
    # --- the online mass check (control/mass_check.py, C2) ---
    ("mc_x", np.float64, (3, 3)),            # last x, Delta x, Delta^2 x per axis (rows: stage)
    ("mc_x_low", np.float64, (3, 3)),        # L^1..3 of Delta^3 x (m/s^3, m/s^3, rad/s^3)
    ("mc_f", np.float64, _AXES),             # last applied wrench (N, N, N m)
    ("mc_f_low", np.float64, (3, 3)),        # L^1..3 of Delta F (N/s, N/s, N m/s)
    ("mc_excitation", np.float64),           # sum lambda^k y1' M_n^-1 y1 (N^2 kg^-1 s^-2)
    ("mc_response", np.float64),             # sum lambda^k y1' y2 (the same units)
    ("mc_ratio", np.float64),                # mu (1), NaN until judged
    ("mc_periods", np.int64),                # periods the check has run
    ("mc_low", np.int64),                    # periods since mu was judged below the ratio (0: not below)
    ("mc_moving", np.int64),                 # periods in a row above the speed
    ("mass_mismatch", np.bool_),             # mu fell below the ratio: latched until reset
    # --- the axle probe (control/axle_probe.py, C3) ---
    ("probe_envelope", np.float64),          # the probe's fade (1)
    ("probe_clock", np.float64),             # time since the probe started (s); 0: not running
    ("probe_force", np.float64, _AXES),      # the probe added this period (N, N, N m)
    ("probe_phase", np.float64, (3, 2)),     # cos, sin of w_j t this period
    ("probe_hp_x", np.float64, (3, 2)),      # the high-pass's states per axis' position
    ("probe_hp_p", np.float64, (3, 2)),      # and per probe
    ("probe_lock_x", np.float64, (2, 3, 3, 2)),  # lock-in stages, probe j, axis i, re/im (m, m, rad)
    ("probe_lock_p", np.float64, (2, 3, 2)),     # lock-in stages of the probes, re/im (N, N, N m)
    ("probe_g", np.float64, (3, 3, 2)),      # G_s of (C3), re/im (1)
    ("probe_h", np.float64, (3, 3)),         # H = Re(G_s G_s^H) (1)
    ("probe_vec", np.float64, _AXES),        # H's least eigenvector (1)
    ("probe_judging", np.int64),             # periods in a row every rim rolled one way
    ("probe_vel", np.float64, _AXES),        # the twist low-passed below the probe (m/s, m/s, rad/s)
    ("probe_low", np.int64),                 # periods in a row the ratio was below its threshold, direction held
    ("probe_anchor", np.float64, _AXES),     # the least responsive direction where that run began (1)
    ("probe_mean", np.float64, _AXES),       # the sum of the run's directions, signed along the anchor (1)
    ("probe_ratio", np.float64),             # the last judged ratio (1), NaN until judged
    ("axle_blocked", np.bool_),              # a blocked direction was found: latched until reset
    ("axle_row", np.float64, _AXES),         # its row A (1, 1, m): A nu = 0 for the pair's twist
], align=True)

WHEEL = np.dtype([
    # parameters: the wheel's place in the base (ropod.kinematics) and limits
    ("twist_to_rim", np.float64, (3,)),      # J_j: rim speed (m/s) per body twist (m/s, m/s, rad/s)
    ("wrench_to_force", np.float64, (3,)),   # row j of J (J^T J)^-1: least-norm force (N) per wrench
    ("max_force", np.float64),               # N along the drive
    ("max_power", np.float64),               # W (inf: none)
    ("rim_speed_margin", np.float64),        # m/s added to the estimated rim speed (quantisation)
    ("coulomb_nominal", np.float64),         # (W1) c_n,j along the drive (N); else the twist friction's ceiling
    ("deadband", np.float64),                # (W1) rim speed of the friction sign's ramp (m/s)
    # per period, written by the kernel
    ("rim_speed", np.float64),               # |rim speed| judged for the coming period (m/s)
    ("rim_prev", np.float64),                # last period's encoder rim speed (m/s)
    ("force", np.float64),                   # commanded force along the drive (N)
], align=True)


# the online mass check's state fields: zeroed, the check restarts (CompliantController's fallback)
MASS_CHECK_STATE = tuple(name for name in STATE.names if name.startswith("mc_")) + ("mass_mismatch",)


def records(dtype: np.dtype, shape) -> np.recarray:
    """Zeroed records of ``dtype``, as a ``np.recarray``: numba reads it as the plain array it
    is, and the kernels' attribute access (``p.law``, ``W[j].force``) also runs without
    numba (``NUMBA_DISABLE_JIT=1``), where a plain structured array's element has no attributes."""
    return np.zeros(shape, dtype).view(np.recarray)


def params_record() -> np.recarray:
    """One zeroed parameter record, as a (1,) array (the kernel takes ``P[0]``)."""
    return records(PARAMS, 1)


def state_record() -> np.recarray:
    """One zeroed state record, as a (1,) array."""
    return records(STATE, 1)


__all__ = ["LAWS", "PARAMS", "STATE", "WHEEL", "Law", "params_record", "records", "state_record"]
