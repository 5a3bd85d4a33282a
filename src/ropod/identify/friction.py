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
from enum import IntEnum

import numpy as np

from .._jit import njit
from ..analysis.fit import Estimate, LineFit, fit_line
from ..params import ParameterError, check_nonnegative, check_positive
from .common import (
    REASONS,
    REST_FIELDS,
    IdentificationError,
    Status,
    axis_index,
    drive,
    fail,
    record_array,
    rest_block,
    start_rest,
)

MAX_SEGMENTS = 4  # segments of constant acceleration per run at most (capacity of the records)
MAX_RUNS = 64     # runs per experiment at most (capacity of the records)


class Phase(IntEnum):
    """Where the tracked experiments are (state field ``phase``)."""

    TRACK = 0  # tracking a run's reference
    REST = 1   # zero force until the encoder is still
    END = 2    # done or failed: zero force


# One run's reference and window (kernel_params), units of the axis: m or rad.
RUN = np.dtype([
    ("n_segments", np.int64),                             # segments in use
    ("duration", np.float64, (MAX_SEGMENTS,)),            # s: each segment's length
    ("acceleration", np.float64, (MAX_SEGMENTS,)),        # m/s^2: each segment's acceleration
    ("window_start", np.float64),                         # s from the run's start
    ("window_end", np.float64),                           # s from the run's start
], align=True)

# The kernel's parameters (kernel_params), units of the axis: N, m or N m, rad.
PARAMS = np.dtype([
    ("dt", np.float64),              # s, the period
    ("kp", np.float64),              # N/m: position gain, M_g w_c^2
    ("kd", np.float64),              # N s/m: velocity gain, 2 zeta M_g w_c
    ("pole_v", np.float64),          # 1: the velocity low-pass's pole per period
    ("mass_ff", np.float64),         # kg: M_g of the acceleration feed-forward
    ("max_force", np.float64),       # N: force limit
    ("max_error", np.float64),       # m: tracking error that aborts
    ("sat_steps", np.int64),         # periods at the force limit that abort
    ("rest_steps", np.int64),        # periods of one block at rest
    ("rest_timeout", np.int64),      # periods waited for rest at most
    ("rest_tolerance", np.float64),  # m: allowed change of a block mean at rest
    ("n_runs", np.int64),            # runs in use
    ("max_steps", np.int64),         # periods the experiments may take at most
    ("runs", RUN, (MAX_RUNS,)),
], align=True)

# One run's window sums, tau the time since the window's start (s), x relative to the
# position at its start (m or rad); the fit x = c0 + c1 tau + c2 tau^2 is solved from them.
WINDOW = np.dtype([
    ("n", np.int64),                      # samples in the window
    ("force_sum", np.float64),            # N: sum of the commanded force
    ("tau_sums", np.float64, (5,)),       # s^m: sum of tau^m, m = 0..4
    ("x_sums", np.float64, (3,)),         # m s^m: sum of x tau^m, m = 0..2
], align=True)

# The kernel's state (tracking_state), units of the axis: N, m or N m, rad.
STATE = np.dtype([
    ("status", np.int64),            # Status: RUNNING, DONE or why it stopped
    ("phase", np.int64),             # Phase
    ("run", np.int64),               # the current run
    ("j", np.int64),                 # periods since the phase began
    ("k", np.int64),                 # periods since the start
    ("x_start", np.float64),         # m: position the run's reference starts from
    ("v_filtered", np.float64),      # m/s: low-passed encoder velocity
    ("x_prev", np.float64),          # m: the previous reading
    ("saturated", np.int64),         # periods at the force limit in a row
    ("window_x0", np.float64),       # m: position at the window's start
    *REST_FIELDS,
    ("travel_min", np.float64),      # m: least reading so far
    ("travel_max", np.float64),      # m: largest reading so far
    ("windows", WINDOW, (MAX_RUNS,)),
], align=True)


@njit
def reference(r, t):
    """Reference (x, v, a) at time t of run record ``r``: segments of constant acceleration from rest."""
    x = 0.0
    v = 0.0
    t0 = 0.0
    for seg in range(r.n_segments):
        dur = r.duration[seg]
        acc = r.acceleration[seg]
        if t < t0 + dur:
            tau = t - t0
            # constant acceleration: x = x0 + v0 tau + a tau^2 / 2
            return x + v * tau + 0.5 * acc * tau * tau, v + acc * tau, acc
        x += v * dur + 0.5 * acc * dur * dur
        v += acc * dur
        t0 += dur
    return x, v, 0.0


@njit
def run_duration(r):
    total = 0.0
    for seg in range(r.n_segments):
        total += r.duration[seg]
    return total


def tracking_state() -> np.ndarray:
    """A fresh state record (one-element array of :data:`STATE`): RUNNING, tracking run 0."""
    S = record_array(STATE)
    S["status"] = Status.RUNNING
    S["phase"] = Phase.TRACK
    S["rest_prev"] = np.nan
    return S


@njit
def _accumulate(s, w, x, u, tau):
    """One sample of the run's window sums ``w`` (a WINDOW record)."""
    if w.n == 0:
        s.window_x0 = x
    xr = x - s.window_x0
    w.n += 1
    w.force_sum += u
    tp = 1.0
    for m in range(5):
        w.tau_sums[m] += tp
        if m < 3:
            w.x_sums[m] += xr * tp
        tp *= tau


@njit
def _track(p, s, x, j):
    """TRACK: the PD position controller on the run's reference (module docstring)."""
    dt = p.dt
    run = s.run
    r = p.runs[run]
    t = j * dt
    x_ref, v_ref, a_ref = reference(r, t)
    err = s.x_start + x_ref - x
    if abs(err) > p.max_error:
        return fail(s, Status.TRACKING, Phase.END)
    u = p.mass_ff * a_ref + p.kp * err + p.kd * (v_ref - s.v_filtered)
    if u > p.max_force or u < -p.max_force:
        u = p.max_force if u > 0.0 else -p.max_force
        s.saturated += 1
        if s.saturated > p.sat_steps:
            return fail(s, Status.TRACKING, Phase.END)
    else:
        s.saturated = 0
    if t >= r.window_start and t < r.window_end:
        _accumulate(s, s.windows[run], x, u, t - r.window_start)
    if t + dt >= run_duration(r):
        s.phase = Phase.REST
        s.j = 0
        start_rest(s)
    return u


@njit
def _rest(p, s, x):
    """REST: zero force until block means of the encoder stop changing (as quick_mass)."""
    complete, moved, spread = rest_block(s, x, p.rest_steps)
    if complete and moved <= p.rest_tolerance and spread <= 4.0 * p.rest_tolerance:
        if s.run + 1 >= p.n_runs:
            s.status = Status.DONE
            s.phase = Phase.END
            return 0.0
        s.run += 1
        s.phase = Phase.TRACK
        s.j = 0
        s.x_start = x
        s.saturated = 0
        return 0.0
    if s.wait >= p.rest_timeout:
        return fail(s, Status.NO_REST, Phase.END)
    return 0.0


@njit
def tracking_period(p, s, x):
    """One period of the tracked-reference experiments on records ``p`` (PARAMS), ``s`` (STATE).

    x: encoder position of the axis (m or rad). Returns the force to apply; zero once
    ``s.status`` is not RUNNING. Per-run window sums in ``s.windows``.
    """
    if s.status != Status.RUNNING:
        return 0.0
    k = s.k
    s.k = k + 1
    dt = p.dt
    if k == 0:
        s.travel_min = x
        s.travel_max = x
        s.x_start = x
        s.x_prev = x
    s.travel_min = min(s.travel_min, x)
    s.travel_max = max(s.travel_max, x)
    if k >= p.max_steps:
        return fail(s, Status.TIMEOUT, Phase.END)
    # encoder velocity: backward difference through a first-order low-pass
    velocity = (x - s.x_prev) / dt
    s.v_filtered = p.pole_v * s.v_filtered + (1.0 - p.pole_v) * velocity
    s.x_prev = x
    j = s.j
    s.j = j + 1
    if s.phase == Phase.TRACK:
        return _track(p, s, x, j)
    if s.phase == Phase.REST:
        return _rest(p, s, x)
    return 0.0


@njit
def tracking_step(P, S, x):
    """One period on the one-element record arrays ``P`` (PARAMS) and ``S`` (STATE), as
    :func:`ropod.identify.common.drive` calls it; returns the force (N or N m)."""
    return tracking_period(P[0], S[0], x)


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

    def gains(self, dt: float) -> dict[str, float]:
        """The controller's fields of the kernel's parameters (:data:`PARAMS`) at period ``dt`` (s)."""
        check_positive("dt", dt)
        w = 2.0 * math.pi * self.bandwidth_hz
        return {"dt": dt, "kp": self.mass_guess * w * w, "kd": 2.0 * self.damping_ratio * self.mass_guess * w,
                "pole_v": math.exp(-2.0 * math.pi * self.velocity_cutoff_hz * dt),
                "mass_ff": self.mass_guess, "max_force": self.max_force, "max_error": self.max_error,
                "sat_steps": max(1, round(self.saturation_time / dt)),
                "rest_steps": max(2, round(self.rest_time / dt)),
                "rest_timeout": max(2, round(self.rest_timeout / dt)),
                "rest_tolerance": self.rest_tolerance}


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
    """The kernel's parameter record (one-element array of :data:`PARAMS`) for ``runs``."""
    if not 1 <= len(runs) <= MAX_RUNS:
        raise ParameterError(f"runs: must be 1..{MAX_RUNS} (got {len(runs)})")
    total = sum(sum(d for d, _ in segs) + config.rest_timeout for segs, _, _ in runs)
    P = record_array(PARAMS)
    for name, value in config.gains(dt).items():
        P[name] = value
    P["n_runs"] = len(runs)
    P["max_steps"] = int(math.ceil(total / dt)) + 10
    for n, (segs, w0, w1) in enumerate(runs):
        if not 1 <= len(segs) <= MAX_SEGMENTS:
            raise ParameterError(f"run {n}: must have 1..{MAX_SEGMENTS} segments")
        r = P["runs"][0, n]
        r["n_segments"] = len(segs)
        for k, (dur, acc) in enumerate(segs):
            r["duration"][k] = check_nonnegative("segment duration", dur)
            r["acceleration"][k] = acc
        r["window_start"] = w0
        r["window_end"] = w1
    return P


@dataclass(frozen=True)
class WindowStats:
    """One run's window: mean force (N or N m), mean speed and acceleration from the encoder fit."""

    direction: float
    force: float
    speed: float
    accel: float
    samples: int


def window_stats(P: np.ndarray, S: np.ndarray, dt: float) -> list[WindowStats]:
    """Per-run window statistics from a finished kernel state (runs with a full window only).

    P, S: the one-element :data:`PARAMS` and :data:`STATE` arrays of the run.
    """
    p, s = P[0], S[0]
    out = []
    for r, w in zip(p["runs"][:p["n_runs"]], s["windows"]):
        n = w["n"]
        expected = int(round((r["window_end"] - r["window_start"]) / dt))
        if n < max(3, expected - 1):
            break
        t = w["tau_sums"]
        # least squares x = c0 + c1 tau + c2 tau^2 from the window sums
        normal = np.array([[t[0], t[1], t[2]], [t[1], t[2], t[3]], [t[2], t[3], t[4]]])
        c0, c1, c2 = np.linalg.solve(normal, w["x_sums"])
        length = n * dt
        direction = 1.0 if r["acceleration"][0] > 0.0 else -1.0
        out.append(WindowStats(direction, float(w["force_sum"] / n), float(c1 + c2 * length),
                               float(2.0 * c2), int(n)))
    return out


def _failure_reason(S: np.ndarray, config: TrackingConfig) -> str:
    status = Status(int(S["status"][0]))
    if status == Status.TRACKING:
        return (f"tracking lost in run {int(S['run'][0]) + 1}: error above {config.max_error:g} or "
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


def _run_tracked(base, axis, runs, config, progress, level):
    P = kernel_params(runs, config, base.dt)
    S = tracking_state()
    periods, _ = drive(base, axis, tracking_step, P, S, int(P["max_steps"][0]) + 1, progress, level=level)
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


def _measure(base, axis, values, name, noun, runs_of, result_of, config, progress, raise_on_failure, level):
    """Run the tracked experiments ``runs_of(values, config)`` and build the fit with ``result_of``."""
    if len(np.unique(values)) < 3:
        raise ParameterError(f"{name} = {values!r}: needs >= 3 distinct {noun} for the bounds")
    P, S, periods = _run_tracked(base, axis, runs_of(values, config), config, progress, level)
    status = Status(int(S["status"][0]))
    ok = status == Status.DONE
    reason = "ok" if ok else _failure_reason(S, config)
    result = result_of(window_stats(P, S, base.dt), ok, reason,
                       float(S["travel_max"][0] - S["travel_min"][0]), periods * base.dt)
    if raise_on_failure and not ok:
        raise IdentificationError(axis, reason, status)
    return result


def measure_friction(base, axis: str, speeds=None, config: TrackingConfig | None = None, *,
                     progress=None, raise_on_failure: bool = False, level=None) -> FrictionFit:
    """Constant-speed runs on ``axis`` of ``base``: damping and Coulomb friction with 95 % bounds.

    On a base with an IMU the floor is checked level first (``level``: the IMU's level
    calibration, :func:`ropod.identify.common.check_level`): off it, IdentificationError.
    """
    axis_index(axis)
    config = config or DEFAULT_TRACKING[axis]
    speeds = SPEEDS[axis] if speeds is None else np.asarray(speeds, dtype=float)
    return _measure(base, axis, speeds, "speeds", "speeds", speed_runs,
                    lambda stats, *rest: friction_from_windows(axis, stats, *rest),
                    config, progress, raise_on_failure, level)


def measure_inertia(base, axis: str, damping: float, coulomb: float, accels=None,
                    config: TrackingConfig | None = None, *, progress=None,
                    raise_on_failure: bool = False, level=None) -> InertiaFit:
    """Constant-acceleration runs: mass/inertia with the given damping and Coulomb removed
    (the level check and ``level`` as for :func:`measure_friction`)."""
    axis_index(axis)
    config = config or DEFAULT_TRACKING[axis]
    accels = ACCELS[axis] if accels is None else np.asarray(accels, dtype=float)
    return _measure(base, axis, accels, "accels", "accelerations", accel_runs,
                    lambda stats, *rest: inertia_from_windows(axis, stats, damping, coulomb, *rest),
                    config, progress, raise_on_failure, level)


__all__ = [
    "ACCELS", "DEFAULT_TRACKING", "MAX_RUNS", "MAX_SEGMENTS", "PARAMS", "RUN", "SPEEDS", "STATE", "WINDOW",
    "FrictionFit", "InertiaFit", "Phase", "TrackingConfig", "WindowStats", "accel_runs",
    "friction_from_windows", "inertia_from_windows", "kernel_params", "measure_friction",
    "measure_inertia", "reference", "speed_runs", "tracking_period", "tracking_state", "tracking_step",
    "window_stats",
]
