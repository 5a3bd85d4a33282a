"""The axle probe: finding an undeclared cart's fixed axle from the base's response to a small probe.

A cart with fixed wheels docked on the base, not declared (no ``axle``): along the axle's
sideways direction the pair does not move, so the observer there reads nothing but the
reaction of the tyres, and nothing the person does excites it (docs/theory.md, "Docked carts").
The probe excites it: while the base moves, the controller adds to its wrench three small
sinusoids, one per body axis at its own frequency (``amplitude`` N, N, N m at
``frequencies_hz``), which the observer knows (they are part of the applied wrench). A
lock-in per frequency (a second-order high-pass of ``highpass_hz``, demodulation, two
first-order stages of ``forget_time``) reads each axis' position response to each probe;
the response's acceleration per unit probe force, scaled by the nominal masses,

    G_ij = -w_j^2 X_i(w_j) / F_j(w_j),   G_s = M_n^1/2 G M_n^1/2,   H = Re(G_s G_s^H)   (C3)

is of full rank on the free base. On a pair held by an axle the twist obeys ``A nu = 0``: no
probe moves it along ``A``, so ``u' G_s = 0`` for ``u = M_n^-1/2 A'`` and ``H`` has an
eigenvalue near zero. The judgement: the square root of the smallest eigenvalue over the
largest (the least responsive direction's response against the most responsive one's) below
``ratio`` for ``persist`` s, its eigenvector ``u`` held within ``wander`` rad of where that
run began, latches a blocked direction; ``A = M_n^1/2 u`` of the run's mean ``u`` (:func:`axle_from_row`).

What it must not read as an axle: an omni wheel at rest. A wheel whose rim the probe reverses
is held by its static friction each time it stops, a constraint as good as a tyre's at the
probe's few newtons. A rim rolls one way through the probe when its mean speed (the twist
low-passed over ``mean_time``) is above the probe's own rim speed amplitude (from the lock-in)
by ``rim_speed``; the probe judges after ``settle`` s in which every rim rolled. (Judging with
one wheel at rest too, and taking a least responsive direction far from that wheel's own row
for an axle, found carts sooner but one of them 0.39 m and 0.51 rad off: with both held, the
direction is a blend of the two.) Walked along a cart's fixed wheels, the base's wheel whose
drive is sideways stands still and the probe does not judge; there the controller hardly
pushes into the axle (nothing excites the blocked direction). The probe runs while some rim moves faster than ``speed`` and
fades in and out over ``ramp_time`` s: at rest the base is quiet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit_inline
from ..params import ParameterError, check_positive, per_axis
from .constraint import FixedAxle


@dataclass(frozen=True)
class AxleProbe:
    """The axle probe (C3): finds an undeclared cart's fixed axle while the base is pushed.

    amplitude: of the sinusoids on x, y (N) and phi (N m); 6 N, 6 N, 0.9 N m: on the Table I
    base about 0.2 mm and 10 mm/s of motion, near the felt Coulomb friction (5 N), a fourth of
    the base's own. frequencies_hz: one
    per axis, distinct (Hz); 3-4 Hz: above the person's hand, whose stiffness looks like a
    constraint at lower ones (at 2.5-3.5 Hz the free base came within 0.05 s of a finding), and
    below a heavy pair's resonance on its tyres (4.7 Hz for 226 kg on 2e5 N/m), near which the
    blocked direction answers. highpass_hz: of the lock-in's second-order high-pass of the
    encoder position and the probe (the walk's own motion removed, Hz). forget_time: of each of
    its two averaging stages (s). ratio: the least responsive direction's response over the most
    responsive one's below which a direction is blocked (1); measured 0.001-0.02 with most carts,
    up to 0.15 with heavy ones on short axles, dips to 0.04 on the free base (to 0.004 with a
    wheel at rest). persist: how long (s) it must stay below it; wander: how far (rad) the least
    responsive direction may turn meanwhile. rim_speed: a rim rolls one way when its mean
    speed exceeds the probe's rim speed amplitude by this (m/s); mean_time: the low-pass (s) of
    that mean speed. settle: how long (s) every rim must have rolled before it judges (the
    lock-in's memory of a rim the probe reversed gone). speed: some rim faster than this (m/s): the probe
    runs. ramp_time: its fade in and out (s).
    """


    amplitude: tuple = (6.0, 6.0, 0.9)
    frequencies_hz: tuple = (3.0, 3.5, 4.0)
    highpass_hz: float = 1.0
    forget_time: float = 0.4
    ratio: float = 0.05
    persist: float = 0.3
    wander: float = 0.2
    rim_speed: float = 0.01
    mean_time: float = 0.1
    settle: float = 0.5
    speed: float = 0.05
    ramp_time: float = 0.2

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", tuple(per_axis("amplitude", self.amplitude, check_positive)))
        frequencies = tuple(per_axis("frequencies_hz", self.frequencies_hz, check_positive))
        if len(set(frequencies)) != 3:
            raise ParameterError(field="frequencies_hz", value=self.frequencies_hz,
                                 rule="must be three distinct frequencies (one lock-in per axis)")
        object.__setattr__(self, "frequencies_hz", frequencies)
        for name in ("highpass_hz", "forget_time", "ratio", "persist", "wander", "rim_speed",
                     "mean_time", "settle", "speed", "ramp_time"):
            check_positive(name, getattr(self, name))
        if not self.ratio < 1.0:
            raise ParameterError(field="ratio", value=self.ratio, rule="must be < 1 (a response below the largest)")
        if not self.highpass_hz < min(frequencies):
            raise ParameterError(field="highpass_hz", value=self.highpass_hz,
                                 rule=f"must be below the probe's frequencies {frequencies} Hz")

    def check_for(self, dt: float) -> None:
        """The probe's frequencies must lie below a quarter of the sampling rate 1/``dt`` (its sine
        is sampled, its lock-in demodulates at them)."""
        nyquist = 0.5 / dt
        for f in self.frequencies_hz:
            if not f < 0.5 * nyquist:
                raise ParameterError(field="axle_probe.frequencies_hz", value=self.frequencies_hz,
                                     rule=f"must be below a quarter of the sampling rate ({0.5 * nyquist:g} Hz)")

    def highpass(self, dt: float) -> np.ndarray:
        """(b0, b1, b2, a1, a2) of the second-order Butterworth high-pass at ``highpass_hz`` (Tustin,
        prewarped), ``y = b0 x + b1 x' + b2 x'' - a1 y' - a2 y''``."""
        k = math.tan(math.pi * self.highpass_hz * dt)
        q = math.sqrt(2.0)
        norm = 1.0 + q * k + k * k
        return np.array([1.0 / norm, -2.0 / norm, 1.0 / norm, 2.0 * (k * k - 1.0) / norm,
                         (1.0 - q * k + k * k) / norm])


def axle_from_row(row) -> FixedAxle:
    """The fixed axle whose blocked twist row is ``row`` (3,): ``A nu = 0``, ``A = (n_x, n_y, r_x n_y
    - r_y n_x)``. The axle's line is known, not its centre along it: the centre returned is the
    line's point nearest the base's centre; the heading is the wheels' rolling direction
    (rad), up to a half turn. The pair's centre of mass is not known: the base's centre."""
    a = np.asarray(row, float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ParameterError(field="row", value=row, rule="must be three finite numbers")
    planar = math.hypot(a[0], a[1])
    if not planar > 0.0:
        raise ParameterError(field="row", value=row, rule="must have a sideways part (a pure turn is no axle)")
    n_x, n_y, lever = a[0] / planar, a[1] / planar, a[2] / planar
    return FixedAxle(centre=(lever * n_y, -lever * n_x), heading=math.atan2(-n_x, n_y), com=(0.0, 0.0))


@njit_inline
def _biquad(coef, z, k, u):
    """One transposed direct-form II biquad step on ``u`` with states ``z[k]`` (2,)."""
    y = coef[0] * u + z[k, 0]
    z[k, 0] = coef[1] * u - coef[3] * y + z[k, 1]
    z[k, 1] = coef[2] * u - coef[4] * y
    return y


@njit_inline
def _smallest_eigen(h, vec):
    """The smallest and largest eigenvalue of the symmetric 3x3 ``h`` (closed form, Smith 1961);
    the smallest's unit eigenvector into ``vec`` (3,)."""
    p1 = h[0, 1] ** 2 + h[0, 2] ** 2 + h[1, 2] ** 2
    q = (h[0, 0] + h[1, 1] + h[2, 2]) / 3.0
    p2 = (h[0, 0] - q) ** 2 + (h[1, 1] - q) ** 2 + (h[2, 2] - q) ** 2 + 2.0 * p1
    p = math.sqrt(p2 / 6.0)
    if p == 0.0:
        vec[0], vec[1], vec[2] = 1.0, 0.0, 0.0
        return q, q
    b00, b11, b22 = (h[0, 0] - q) / p, (h[1, 1] - q) / p, (h[2, 2] - q) / p
    b01, b02, b12 = h[0, 1] / p, h[0, 2] / p, h[1, 2] / p
    r = 0.5 * (b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02))
    r = min(1.0, max(-1.0, r))
    phi = math.acos(r) / 3.0
    largest = q + 2.0 * p * math.cos(phi)
    smallest = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    # the eigenvector: the largest cross product of two rows of h - smallest I
    best = -1.0
    for a, b in ((0, 1), (0, 2), (1, 2)):
        r0, r1, r2 = h[a, 0], h[a, 1], h[a, 2]
        s0, s1, s2 = h[b, 0], h[b, 1], h[b, 2]
        if a == 0:
            r0 -= smallest
        elif a == 1:
            r1 -= smallest
        if b == 1:
            s1 -= smallest
        elif b == 2:
            s2 -= smallest
        c0, c1, c2 = r1 * s2 - r2 * s1, r2 * s0 - r0 * s2, r0 * s1 - r1 * s0
        size = c0 * c0 + c1 * c1 + c2 * c2
        if size > best:
            best = size
            vec[0], vec[1], vec[2] = c0, c1, c2
    size = math.sqrt(best)
    if size > 0.0:
        for i in range(3):
            vec[i] /= size
    return smallest, largest


@njit_inline
def _start_highpass(p, s, position, dt):
    """The position high-pass's states as after the ramp ``x - 2 v dt``, ``x - v dt`` (its output
    zero on a ramp: the second-order high-pass has ``b0 + b1 + b2 = 0`` and ``b0 = b2``), so that
    it starts on the base's motion; from zero states it would see the whole position as a step
    (metres against the probe's 0.2 mm)."""
    for i in range(3):
        last = position[i] - s.vel_law[i] * dt
        s.probe_hp_x[i, 1] = p.probe_hp[2] * last
        s.probe_hp_x[i, 0] = p.probe_hp[1] * last + p.probe_hp[2] * (last - s.vel_law[i] * dt)


@njit_inline
def _restart(s):
    """The probe stopped: its lock-in and judgement start anew when it runs again."""
    s.probe_clock = 0.0
    s.probe_hp_x[:] = 0.0
    s.probe_hp_p[:] = 0.0
    s.probe_lock_x[:] = 0.0
    s.probe_lock_p[:] = 0.0
    s.probe_judging = 0
    s.probe_low = 0
    s.probe_ratio = math.nan
    for i in range(3):
        s.probe_force[i] = 0.0
        s.probe_vel[i] = 0.0


@njit_inline
def axle_probe(p, s, W, position, out, dt):
    """(C3) Add the probe to ``out`` (N, N, N m) and judge the response; latches ``s.axle_blocked``
    with the blocked row in ``s.axle_row``. ``position``: the raw encoder position (m, m, rad)."""
    fastest = 0.0
    for j in range(W.shape[0]):
        rim = abs(W[j].twist_to_rim[0] * s.vel_law[0] + W[j].twist_to_rim[1] * s.vel_law[1]
                  + W[j].twist_to_rim[2] * s.vel_law[2])
        fastest = max(fastest, rim)
    if fastest >= p.probe_speed:
        s.probe_envelope = min(1.0, s.probe_envelope + p.probe_ramp)
    else:
        s.probe_envelope = max(0.0, s.probe_envelope - p.probe_ramp)
    if s.probe_envelope == 0.0:
        if s.probe_clock != 0.0:
            _restart(s)
        s.probe_ratio = math.nan
        return
    if s.probe_clock == 0.0:  # starting: the high-pass as if the base had moved on as it does now
        _start_highpass(p, s, position, dt)
    s.probe_clock += dt
    t = s.probe_clock
    lam = p.probe_forget
    for j in range(3):
        w = p.probe_omega[j]
        c, sn = math.cos(w * t), math.sin(w * t)
        s.probe_phase[j, 0], s.probe_phase[j, 1] = c, sn
        force = s.probe_envelope * p.probe_amplitude[j] * sn
        s.probe_force[j] = force
        out[j] += force
        # the lock-in at w_j: the probe j and every axis' position, high-passed, times e^{-i w t}
        u = _biquad(p.probe_hp, s.probe_hp_p, j, force)
        re, im = u * c, -u * sn
        for k in range(2):
            s.probe_lock_p[k, j, 0] = lam * s.probe_lock_p[k, j, 0] + (1.0 - lam) * re
            s.probe_lock_p[k, j, 1] = lam * s.probe_lock_p[k, j, 1] + (1.0 - lam) * im
            re, im = s.probe_lock_p[k, j, 0], s.probe_lock_p[k, j, 1]
    for i in range(3):
        x = _biquad(p.probe_hp, s.probe_hp_x, i, position[i])
        for j in range(3):
            re, im = x * s.probe_phase[j, 0], -x * s.probe_phase[j, 1]
            for k in range(2):
                s.probe_lock_x[k, j, i, 0] = lam * s.probe_lock_x[k, j, i, 0] + (1.0 - lam) * re
                s.probe_lock_x[k, j, i, 1] = lam * s.probe_lock_x[k, j, i, 1] + (1.0 - lam) * im
                re, im = s.probe_lock_x[k, j, i, 0], s.probe_lock_x[k, j, i, 1]
    # judged while every rim moves (a wheel at rest holds the probe like an axle), once the
    # lock-in's memory of a slow rim has gone
    s.probe_ratio = math.nan  # unless judged this period
    if not rims_roll(p, s, W) or s.probe_envelope < 1.0:
        s.probe_judging = 0
        s.probe_low = 0
        return
    s.probe_judging += 1
    if s.probe_judging < p.probe_settle:
        return
    judge(p, s)


@njit_inline
def rims_roll(p, s, W):
    """Whether every wheel's rim rolls one way through the probe: its mean speed (the body twist
    low-passed below the probe) above the probe's own rim speed amplitude (from the lock-in: the
    sum over the probes of ``w_k 2 |J_j X(w_k)|``) by ``probe_rim_speed`` (m/s). A rim the probe
    reverses is held by its wheel's static friction each time it stops."""
    a = p.probe_vel_pole
    for i in range(3):
        s.probe_vel[i] = a * s.probe_vel[i] + (1.0 - a) * s.vel_law[i]
    for j in range(W.shape[0]):
        row = W[j].twist_to_rim
        mean = abs(row[0] * s.probe_vel[0] + row[1] * s.probe_vel[1] + row[2] * s.probe_vel[2])
        dither = 0.0
        for k in range(3):
            re = row[0] * s.probe_lock_x[1, k, 0, 0] + row[1] * s.probe_lock_x[1, k, 1, 0] \
                + row[2] * s.probe_lock_x[1, k, 2, 0]
            im = row[0] * s.probe_lock_x[1, k, 0, 1] + row[1] * s.probe_lock_x[1, k, 1, 1] \
                + row[2] * s.probe_lock_x[1, k, 2, 1]
            dither += 2.0 * p.probe_omega[k] * math.sqrt(re * re + im * im)
        if mean < dither + p.probe_rim_speed:
            return False
    return True


@njit_inline
def judge(p, s):
    """(C3) G_s from the lock-in's last stages, the ratio of H's extreme eigenvalues, the latch."""
    g = s.probe_g
    for j in range(3):
        pr, pi = s.probe_lock_p[1, j, 0], s.probe_lock_p[1, j, 1]
        size = pr * pr + pi * pi
        if not size > 0.0:
            return
        scale = -p.probe_omega[j] ** 2 * p.mass_sqrt[j] / size
        for i in range(3):
            xr, xi = s.probe_lock_x[1, j, i, 0], s.probe_lock_x[1, j, i, 1]
            # X / F = X conj(F) / |F|^2
            g[i, j, 0] = scale * p.mass_sqrt[i] * (xr * pr + xi * pi)
            g[i, j, 1] = scale * p.mass_sqrt[i] * (xi * pr - xr * pi)
    h = s.probe_h
    for i in range(3):
        for k in range(3):
            total = 0.0
            for j in range(3):
                total += g[i, j, 0] * g[k, j, 0] + g[i, j, 1] * g[k, j, 1]
            h[i, k] = total
    smallest, largest = _smallest_eigen(h, s.probe_vec)
    if not largest > 0.0:
        return
    ratio = math.sqrt(max(smallest, 0.0) / largest)
    s.probe_ratio = ratio
    if ratio >= p.probe_threshold:
        s.probe_low = 0
        return
    # a blocked direction stays put: a run below the threshold counts while its least responsive
    # direction stays within the wander of where the run began; the direction found is the run's
    # mean (each period's sign taken along the first)
    u = s.probe_vec
    along = u[0] * s.probe_anchor[0] + u[1] * s.probe_anchor[1] + u[2] * s.probe_anchor[2]
    if s.probe_low > 0 and abs(along) < p.probe_alignment:
        s.probe_low = 0
    if s.probe_low == 0:
        along = 1.0
        for i in range(3):
            s.probe_anchor[i] = u[i]
            s.probe_mean[i] = 0.0
    sign = 1.0 if along >= 0.0 else -1.0
    for i in range(3):
        s.probe_mean[i] += sign * u[i]
    s.probe_low += 1
    if s.probe_low >= p.probe_persist and not s.axle_blocked:
        s.axle_blocked = True
        for i in range(3):
            s.axle_row[i] = p.mass_sqrt[i] * s.probe_mean[i]  # A = M_n^1/2 u (any scale)


__all__ = ["AxleProbe", "axle_from_row", "axle_probe"]
