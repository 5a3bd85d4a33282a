"""Friction, damping and inertia from tracked references (Appendix A-C).

The thesis gives the TURTLE's existing position controller a trapezoidal
reference (constant acceleration, constant velocity, constant deceleration,
Fig. 18) and records the force. During the constant-velocity part only
Coulomb friction and viscous damping act, so the mean force at several speeds,
fitted by a line, gives the damping (slope) and the Coulomb friction (offset
at zero speed) with 95 % t-distribution bounds (Table I). The inertia comes
from a constant-acceleration reference: the force minus the fitted friction
and damping, over the acceleration.

Here the position controller is ours, run on the encoder only:

    u = M_g a_ref + kp (x_ref - x) + kd (v_ref - v_f),    |u| <= max_force

with ``v_f`` the backward-difference encoder velocity through a first-order
low-pass (``velocity_cutoff_hz``), and gains placing a critically damped pair
at ``bandwidth_hz`` for the mass guess ``M_g``: ``kp = M_g w_c^2``,
``kd = 2 zeta M_g w_c``. The mass guess only shapes the transient (a real
mass above the guess only slows and under-damps the loop; the default guesses
are Table III's, below the unloaded robot's); the identification uses the
*measured* force, whatever the controller does. PD without integrator: at constant speed the
position error settles to a constant ``(D v + F_c) / kp`` and the force to a
constant, the quantity measured.

What is measured per run, over its window of ``T`` seconds: the mean
commanded force ``u_bar = (1/T) int u dt`` (exact: the force is held over
each period) and the encoder trajectory, fitted by least squares with
``x = c0 + c1 t + c2 t^2`` (``v_bar = c1 + c2 T`` the mean speed, ``a_bar = 2 c2``).
Integrating eq. (1) over the window while sliding in one direction,

    u_bar = M a_bar + D v_bar + F_c sign(v),

so constant-speed windows (``a_bar ~ 0``) give the (speed, force) points of
Figs. 19-21, and constant-acceleration windows the inertia.

Runs alternate in direction (+v, -v, ...) so the robot stays near its start;
points are folded to positive speed (``sign(v) u_bar`` against ``|v_bar|``).

State machine (one call per period, :func:`tracking_step`): for each run,
TRACK its reference (segments of constant acceleration) then REST (zero force
until the encoder is still), until all runs are done or a failure: the
tracking error above ``max_error``, or the force at its limit for longer than
``saturation_time`` (blocked, or too heavy): zero force and a reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from ..analysis.fit import Estimate, LineFit, fit_line
from ..params import ParameterError, check_nonnegative, check_positive
from .common import (
    DONE,
    FAIL_NO_REST,
    FAIL_TIMEOUT,
    FAIL_TRACKING,
    REASONS,
    RUNNING,
    IdentificationError,
    axis_index,
    drive,
    rest_block,
)

MAX_SEGMENTS = 4
MAX_RUNS = 64

# --- parameter layout: header, then one block per run ------------------------------
(T_DT, T_KP, T_KD, T_POLE_V, T_MASS_FF, T_FMAX, T_MAX_ERROR, T_SAT_STEPS, T_REST_STEPS,
 T_REST_TIMEOUT, T_REST_TOL, T_N_RUNS, T_MAX_STEPS) = range(13)
N_TP_HEADER = 13
# run block: n_segments, (duration, acceleration) x MAX_SEGMENTS, window start, window end
R_NSEG, R_SEG = 0, 1
R_WIN0 = R_SEG + 2 * MAX_SEGMENTS
R_WIN1 = R_WIN0 + 1
N_RUN_FIELDS = R_WIN1 + 1

# --- state layout ----------------------------------------------------------------------
TPH_TRACK, TPH_REST, TPH_END = 0.0, 1.0, 2.0
(U_STATUS, U_PHASE, U_RUN, U_J, U_K, U_XSTART, U_VF, U_XPREV, U_SAT, U_WIN_X0,
 U_REST_N, U_REST_SUM, U_REST_MIN, U_REST_MAX, U_REST_PREV, U_WAIT,
 U_TRAVEL_MIN, U_TRAVEL_MAX, U_MAX_ERR) = range(19)
N_TS_HEADER = 19
# per run accumulators: n, sum u, sum tau^0..4, sum x, x tau, x tau^2 (x relative to window start)
A_N, A_SU, A_T0, A_T1, A_T2, A_T3, A_T4, A_X, A_XT, A_XT2 = range(10)
N_ACC = 10


@njit
def reference(P, run, t):
    """Reference (x, v, a) at time t of run ``run``: segments of constant acceleration from rest."""
    base = N_TP_HEADER + run * N_RUN_FIELDS
    x = 0.0
    v = 0.0
    n_seg = int(P[base + R_NSEG])
    t0 = 0.0
    for s in range(n_seg):
        dur = P[base + R_SEG + 2 * s]
        acc = P[base + R_SEG + 2 * s + 1]
        if t < t0 + dur:
            tau = t - t0
            # constant acceleration: x = x0 + v0 tau + a tau^2 / 2
            return x + v * tau + 0.5 * acc * tau * tau, v + acc * tau, acc
        x += v * dur + 0.5 * acc * dur * dur
        v += acc * dur
        t0 += dur
    return x, v, 0.0


@njit
def run_duration(P, run):
    base = N_TP_HEADER + run * N_RUN_FIELDS
    total = 0.0
    for s in range(int(P[base + R_NSEG])):
        total += P[base + R_SEG + 2 * s]
    return total


@njit
def tracking_init(S):
    S[:] = 0.0
    S[U_STATUS] = RUNNING
    S[U_PHASE] = TPH_TRACK
    S[U_REST_PREV] = np.nan


@njit
def _tfail(S, code):
    S[U_STATUS] = code
    S[U_PHASE] = TPH_END
    return 0.0


@njit
def tracking_step(P, S, x):
    """One period of the tracked-reference experiments; returns the force to apply.

    x: encoder position of the axis (m or rad). ``S[U_STATUS]``: RUNNING, DONE
    or a failure code (zero force from then on). Per-run window sums in ``S``.
    """
    if S[U_STATUS] != RUNNING:
        return 0.0
    k = S[U_K]
    S[U_K] = k + 1.0
    dt = P[T_DT]
    if k == 0.0:
        S[U_TRAVEL_MIN] = x
        S[U_TRAVEL_MAX] = x
        S[U_XSTART] = x
        S[U_XPREV] = x
    S[U_TRAVEL_MIN] = min(S[U_TRAVEL_MIN], x)
    S[U_TRAVEL_MAX] = max(S[U_TRAVEL_MAX], x)
    if k >= P[T_MAX_STEPS]:
        return _tfail(S, FAIL_TIMEOUT)
    # encoder velocity: backward difference through a first-order low-pass
    velocity = (x - S[U_XPREV]) / dt
    S[U_VF] = P[T_POLE_V] * S[U_VF] + (1.0 - P[T_POLE_V]) * velocity
    S[U_XPREV] = x
    run = int(S[U_RUN])
    j = S[U_J]
    S[U_J] = j + 1.0

    if S[U_PHASE] == TPH_TRACK:
        t = j * dt
        x_ref, v_ref, a_ref = reference(P, run, t)
        err = S[U_XSTART] + x_ref - x
        S[U_MAX_ERR] = max(S[U_MAX_ERR], abs(err))
        if abs(err) > P[T_MAX_ERROR]:
            return _tfail(S, FAIL_TRACKING)
        u = P[T_MASS_FF] * a_ref + P[T_KP] * err + P[T_KD] * (v_ref - S[U_VF])
        if u > P[T_FMAX] or u < -P[T_FMAX]:
            u = P[T_FMAX] if u > 0.0 else -P[T_FMAX]
            S[U_SAT] += 1.0
            if S[U_SAT] > P[T_SAT_STEPS]:
                return _tfail(S, FAIL_TRACKING)
        else:
            S[U_SAT] = 0.0
        base = N_TP_HEADER + run * N_RUN_FIELDS
        if t >= P[base + R_WIN0] and t < P[base + R_WIN1]:
            acc = N_TS_HEADER + run * N_ACC
            if S[acc + A_N] == 0.0:
                S[U_WIN_X0] = x
            tau = t - P[base + R_WIN0]
            xr = x - S[U_WIN_X0]
            S[acc + A_N] += 1.0
            S[acc + A_SU] += u
            tp = 1.0
            for m in range(5):
                S[acc + A_T0 + m] += tp
                if m < 3:
                    S[acc + A_X + m] += xr * tp
                tp *= tau
        if t + dt >= run_duration(P, run):
            S[U_PHASE] = TPH_REST
            S[U_J] = 0.0
            S[U_WAIT] = 0.0
            S[U_REST_N] = 0.0
            S[U_REST_PREV] = np.nan
        return u

    if S[U_PHASE] == TPH_REST:
        # zero force until block means of the encoder stop changing (as quick_mass)
        complete, moved, spread = rest_block(S, U_REST_N, U_REST_SUM, U_REST_MIN, U_REST_MAX,
                                             U_REST_PREV, U_WAIT, x, P[T_REST_STEPS])
        if complete:
            if moved <= P[T_REST_TOL] and spread <= 4.0 * P[T_REST_TOL]:
                if run + 1 >= P[T_N_RUNS]:
                    S[U_STATUS] = DONE
                    S[U_PHASE] = TPH_END
                    return 0.0
                S[U_RUN] = run + 1.0
                S[U_PHASE] = TPH_TRACK
                S[U_J] = 0.0
                S[U_XSTART] = x
                S[U_SAT] = 0.0
                return 0.0
        if S[U_WAIT] >= P[T_REST_TIMEOUT]:
            return _tfail(S, FAIL_NO_REST)
        return 0.0
    return 0.0


@dataclass(frozen=True)
class TrackingConfig:
    """Position controller and timing of the tracked experiments (one axis, its units).

    mass_guess: M_g of the gains and the acceleration feed-forward (kg or kg m^2).
    bandwidth_hz, damping_ratio: the closed loop's pair for the mass guess.
    velocity_cutoff_hz: low-pass on the encoder velocity.
    max_force: force limit (N or N m); saturation_time: s at the limit that abort.
    max_error: tracking error (m or rad) that aborts.
    ramp_accel: acceleration of the trapezoids' ramps (m/s^2 or rad/s^2, Fig. 18 uses 1.8).
    settle, window: s at constant speed before and during the averaging window.
    cruise: speed the constant-acceleration runs start from (moving: no stick-slip).
    accel_time, accel_skip: s of constant acceleration, and s of it skipped.
    rest_time, rest_timeout, rest_tolerance: block length (s), longest wait
        (s), and the allowed change of the block mean (m or rad) for "at rest".
    """

    mass_guess: float = 33.0
    bandwidth_hz: float = 2.0
    damping_ratio: float = 1.0
    velocity_cutoff_hz: float = 20.0
    max_force: float = 309.0
    saturation_time: float = 0.5
    max_error: float = 0.1
    ramp_accel: float = 1.0
    settle: float = 1.0
    window: float = 2.0
    cruise: float = 0.2
    accel_time: float = 2.0
    accel_skip: float = 0.5
    rest_time: float = 0.1
    rest_timeout: float = 3.0
    rest_tolerance: float = 1.0e-4

    def __post_init__(self) -> None:
        for name in ("mass_guess", "bandwidth_hz", "damping_ratio", "velocity_cutoff_hz",
                     "max_force", "saturation_time", "max_error", "ramp_accel", "window",
                     "cruise", "accel_time", "rest_time", "rest_timeout", "rest_tolerance"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        for name in ("settle", "accel_skip"):
            object.__setattr__(self, name, check_nonnegative(name, getattr(self, name)))
        if not self.accel_skip < self.accel_time:
            raise ParameterError(f"accel_skip = {self.accel_skip!r}: must be < accel_time "
                                 f"({self.accel_time!r})")

    def header(self, dt: float, n_runs: int, max_steps: int) -> np.ndarray:
        check_positive("dt", dt)
        w = 2.0 * math.pi * self.bandwidth_hz
        h = np.zeros(N_TP_HEADER)
        h[T_DT] = dt
        h[T_KP] = self.mass_guess * w * w
        h[T_KD] = 2.0 * self.damping_ratio * self.mass_guess * w
        h[T_POLE_V] = math.exp(-2.0 * math.pi * self.velocity_cutoff_hz * dt)
        h[T_MASS_FF] = self.mass_guess
        h[T_FMAX] = self.max_force
        h[T_MAX_ERROR] = self.max_error
        h[T_SAT_STEPS] = max(1, round(self.saturation_time / dt))
        h[T_REST_STEPS] = max(2, round(self.rest_time / dt))
        h[T_REST_TIMEOUT] = max(2, round(self.rest_timeout / dt))
        h[T_REST_TOL] = self.rest_tolerance
        h[T_N_RUNS] = n_runs
        h[T_MAX_STEPS] = max_steps
        return h


# Defaults per axis (x, y: m/s, m/s^2, kg; phi: rad/s, rad/s^2, kg m^2), spanning the
# walking range like Figs. 19-21 and Section VIII; the mass guesses are Table III's.
SPEEDS = {"x": np.linspace(0.1, 1.2, 12), "y": np.linspace(0.1, 1.2, 12),
          "phi": np.linspace(0.3, 3.0, 10)}
ACCELS = {"x": np.array([0.25, 0.5, 0.75, 1.0]), "y": np.array([0.25, 0.5, 0.75, 1.0]),
          "phi": np.array([1.0, 2.0, 3.0, 4.0])}
DEFAULT_TRACKING = {
    "x": TrackingConfig(),
    "y": TrackingConfig(),
    "phi": TrackingConfig(mass_guess=0.669, max_force=61.8, max_error=0.5, ramp_accel=3.0,
                          cruise=0.5, rest_tolerance=5.0e-4),
}


def speed_runs(speeds, config: TrackingConfig) -> list[tuple[list[tuple[float, float]], float, float]]:
    """Trapezoids (Fig. 18) for ``speeds``, alternating direction: (segments, window start, end)."""
    runs = []
    for n, speed in enumerate(np.asarray(speeds, dtype=float)):
        if not speed > 0.0:
            raise ParameterError(f"speeds[{n}] = {speed!r}: must be > 0")
        d = 1.0 if n % 2 == 0 else -1.0
        t_acc = speed / config.ramp_accel
        hold = config.settle + config.window
        runs.append(([(t_acc, d * config.ramp_accel), (hold, 0.0), (t_acc, -d * config.ramp_accel)],
                     t_acc + config.settle, t_acc + hold))
    return runs


def accel_runs(accels, config: TrackingConfig) -> list[tuple[list[tuple[float, float]], float, float]]:
    """Constant-acceleration references from ``cruise`` speed, alternating direction."""
    runs = []
    for n, accel in enumerate(np.asarray(accels, dtype=float)):
        if not accel > 0.0:
            raise ParameterError(f"accels[{n}] = {accel!r}: must be > 0")
        d = 1.0 if n % 2 == 0 else -1.0
        t0 = config.cruise / config.ramp_accel
        v_end = config.cruise + accel * config.accel_time
        start = t0 + config.settle
        runs.append(([(t0, d * config.ramp_accel), (config.settle, 0.0),
                      (config.accel_time, d * accel), (v_end / config.ramp_accel, -d * config.ramp_accel)],
                     start + config.accel_skip, start + config.accel_time))
    return runs


def kernel_params(runs, config: TrackingConfig, dt: float) -> np.ndarray:
    """Header plus one block per run, for :func:`tracking_step`."""
    if not 1 <= len(runs) <= MAX_RUNS:
        raise ParameterError(f"runs: must be 1..{MAX_RUNS} (got {len(runs)})")
    total = sum(sum(d for d, _ in segs) + config.rest_timeout for segs, _, _ in runs)
    P = np.zeros(N_TP_HEADER + len(runs) * N_RUN_FIELDS)
    P[:N_TP_HEADER] = config.header(dt, len(runs), int(math.ceil(total / dt)) + 10)
    for r, (segs, w0, w1) in enumerate(runs):
        if not 1 <= len(segs) <= MAX_SEGMENTS:
            raise ParameterError(f"run {r}: must have 1..{MAX_SEGMENTS} segments")
        base = N_TP_HEADER + r * N_RUN_FIELDS
        P[base + R_NSEG] = len(segs)
        for s, (dur, acc) in enumerate(segs):
            P[base + R_SEG + 2 * s] = check_nonnegative("segment duration", dur)
            P[base + R_SEG + 2 * s + 1] = acc
        P[base + R_WIN0] = w0
        P[base + R_WIN1] = w1
    return P


def state_size(n_runs: int) -> int:
    return N_TS_HEADER + n_runs * N_ACC


@dataclass(frozen=True)
class WindowStats:
    """One run's window: mean force (N or N m), mean speed and acceleration from the encoder fit."""

    direction: float
    force: float
    speed: float
    accel: float
    samples: int


def window_stats(P: np.ndarray, S: np.ndarray, dt: float) -> list[WindowStats]:
    """Per-run window statistics from a finished kernel state (runs with a full window only)."""
    out = []
    for r in range(int(P[T_N_RUNS])):
        acc = N_TS_HEADER + r * N_ACC
        n = S[acc + A_N]
        base = N_TP_HEADER + r * N_RUN_FIELDS
        expected = int(round((P[base + R_WIN1] - P[base + R_WIN0]) / dt))
        if n < max(3, expected - 1):
            break
        t = S[acc + A_T0:acc + A_T0 + 5]
        # least squares x = c0 + c1 tau + c2 tau^2 from the window sums
        normal = np.array([[t[0], t[1], t[2]], [t[1], t[2], t[3]], [t[2], t[3], t[4]]])
        rhs = S[acc + A_X:acc + A_X + 3]
        c0, c1, c2 = np.linalg.solve(normal, rhs)
        length = n * dt
        direction = 1.0 if P[base + R_SEG + 1] > 0.0 else -1.0
        out.append(WindowStats(direction, float(S[acc + A_SU] / n), float(c1 + c2 * length),
                               float(2.0 * c2), int(n)))
    return out


def _failure_reason(S: np.ndarray, config: TrackingConfig) -> str:
    status = float(S[U_STATUS])
    if status == FAIL_TRACKING:
        return (f"tracking lost in run {int(S[U_RUN]) + 1}: error above {config.max_error:g} or "
                f"force at the limit {config.max_force:g} for {config.saturation_time:g} s "
                "(blocked, or too heavy)")
    return REASONS.get(status, "did not finish")


@dataclass(frozen=True)
class FrictionFit:
    """Damping and Coulomb friction of one axis from constant-speed runs (Figs. 19-21).

    damping (slope, N s/m or N m s/rad) and coulomb (offset, N or N m) with 95 %
    bounds; speeds, forces: the folded points; fit: the line fit.
    travel: peak-to-peak encoder travel (m or rad); duration: s.
    """

    axis: str
    ok: bool
    reason: str
    speeds: np.ndarray
    forces: np.ndarray
    fit: LineFit | None
    travel: float
    duration: float

    @property
    def damping(self) -> Estimate:
        return self.fit.slope

    @property
    def coulomb(self) -> Estimate:
        return self.fit.intercept


@dataclass(frozen=True)
class InertiaFit:
    """Mass or inertia of one axis from constant-acceleration runs (Appendix A-C).

    accels: measured mean accelerations; forces: mean force minus the removed
    damping and Coulomb friction; fit: line through (accel, force), slope =
    mass (kg or kg m^2) with 95 % bounds; ratio: the thesis's mean force over
    mean acceleration.
    """

    axis: str
    ok: bool
    reason: str
    accels: np.ndarray
    forces: np.ndarray
    fit: LineFit | None
    ratio: float
    travel: float
    duration: float

    @property
    def mass(self) -> Estimate:
        return self.fit.slope


def _run_tracked(base, axis, runs, config, progress):
    P = kernel_params(runs, config, base.dt)
    S = np.zeros(state_size(len(runs)))
    tracking_init(S)
    periods, _ = drive(base, axis, tracking_step, P, S, int(P[T_MAX_STEPS]) + 1, progress)
    return P, S, periods


def friction_from_windows(axis: str, stats: list[WindowStats], ok: bool, reason: str,
                          travel: float, duration: float) -> FrictionFit:
    speeds = np.array([w.direction * w.speed for w in stats])
    forces = np.array([w.direction * w.force for w in stats])
    fit = fit_line(speeds, forces) if ok else None
    return FrictionFit(axis, ok, reason, speeds, forces, fit, travel, duration)


def inertia_from_windows(axis: str, stats: list[WindowStats], damping: float, coulomb: float,
                         ok: bool, reason: str, travel: float, duration: float) -> InertiaFit:
    accels = np.array([w.direction * w.accel for w in stats])
    # force minus the damping and Coulomb friction identified before (Appendix A-C)
    forces = np.array([w.direction * w.force - damping * w.direction * w.speed - coulomb
                       for w in stats])
    fit = fit_line(accels, forces) if ok else None
    ratio = float(np.mean(forces) / np.mean(accels)) if ok else math.nan
    return InertiaFit(axis, ok, reason, accels, forces, fit, ratio, travel, duration)


def _measure(base, axis, values, name, noun, runs_of, result_of, config, progress, raise_on_failure):
    """Run the tracked experiments ``runs_of(values, config)`` and build the fit with ``result_of``."""
    if len(np.unique(values)) < 3:
        raise ParameterError(f"{name} = {values!r}: needs >= 3 distinct {noun} for the bounds")
    P, S, periods = _run_tracked(base, axis, runs_of(values, config), config, progress)
    ok = S[U_STATUS] == DONE
    reason = "ok" if ok else _failure_reason(S, config)
    result = result_of(window_stats(P, S, base.dt), ok, reason,
                       float(S[U_TRAVEL_MAX] - S[U_TRAVEL_MIN]), periods * base.dt)
    if raise_on_failure and not ok:
        raise IdentificationError(axis, reason, float(S[U_STATUS]))
    return result


def measure_friction(base, axis: str, speeds=None, config: TrackingConfig | None = None, *,
                     progress=None, raise_on_failure: bool = False) -> FrictionFit:
    """Constant-speed runs on ``axis`` of ``base``: damping and Coulomb friction with 95 % bounds."""
    axis_index(axis)
    config = config or DEFAULT_TRACKING[axis]
    speeds = SPEEDS[axis] if speeds is None else np.asarray(speeds, dtype=float)
    return _measure(base, axis, speeds, "speeds", "speeds", speed_runs,
                    lambda stats, *rest: friction_from_windows(axis, stats, *rest),
                    config, progress, raise_on_failure)


def measure_inertia(base, axis: str, damping: float, coulomb: float, accels=None,
                    config: TrackingConfig | None = None, *, progress=None,
                    raise_on_failure: bool = False) -> InertiaFit:
    """Constant-acceleration runs: mass/inertia with the given damping and Coulomb removed."""
    axis_index(axis)
    config = config or DEFAULT_TRACKING[axis]
    accels = ACCELS[axis] if accels is None else np.asarray(accels, dtype=float)
    return _measure(base, axis, accels, "accels", "accelerations", accel_runs,
                    lambda stats, *rest: inertia_from_windows(axis, stats, damping, coulomb, *rest),
                    config, progress, raise_on_failure)


__all__ = [
    "ACCELS", "DEFAULT_TRACKING", "FrictionFit", "InertiaFit", "SPEEDS", "TrackingConfig",
    "WindowStats", "accel_runs", "friction_from_windows", "inertia_from_windows", "kernel_params",
    "measure_friction", "measure_inertia", "reference", "speed_runs", "state_size",
    "tracking_init", "tracking_step", "window_stats",
]
