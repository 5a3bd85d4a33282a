"""Felt dynamics: the thesis's validation protocol (Section VIII, Appendix A-C).

A person (the operator model) walks the compliant robot at constant speeds;
the push needed to hold each speed, fitted linearly against speed, gives the
felt viscous damping (slope) and felt Coulomb friction (offset) with 95 %
bounds. Constant-acceleration runs, with that damping and friction removed,
give the felt mass or inertia. Expectation, eq. (28), steady state Q = 1:

    M_e = M_d + (M_r - M_n),  D_e = D_d + (D_r - D_n),  F_c,e = F_c,d + (F_c,r - F_c,n)

and the bounds the real parameters' confidence intervals (Table I) imply.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control import ControllerConfig
from ..params import AXES, AxisParams, IdentifiedRobot, ParameterError, RobotParams
from ..plant.decoupled import FrictionCurve
from ..plant.sensors import Encoders
from ..sim.closed_loop import simulate
from ..sim.operator import Operator, piecewise
from .fit import Estimate, LineFit, fit_line

# Protocol defaults per axis (x, y: m/s and m/s^2; phi: rad/s and rad/s^2),
# spanning the walking range of Section II-B like Figs. 11-13.
SPEEDS = {"x": np.linspace(0.1, 1.2, 12), "y": np.linspace(0.1, 1.2, 12),
          "phi": np.linspace(0.3, 3.0, 10)}
ACCELS = {"x": np.array([0.25, 0.5, 0.75, 1.0]), "y": np.array([0.25, 0.5, 0.75, 1.0]),
          "phi": np.array([1.0, 2.0, 3.0, 4.0])}
# speed the acceleration runs start from (moving, so the start is not a stick-slip transient)
CRUISE = {"x": 0.2, "y": 0.2, "phi": 0.5}
RAMP = {"x": 1.0, "y": 1.0, "phi": 3.0}  # acceleration to each constant speed (Fig. 18 uses 1.8 m/s^2)
SETTLE = 2.0   # s at each speed before the window (> 10 time constants of the 1 Hz Q)
WINDOW = 8.0   # s averaged per constant-speed point (Hann-weighted, :func:`window_mean`)
ACCEL_TIME = 3.0  # s of each constant-acceleration phase
ACCEL_SKIP = 1.0  # s skipped at the start of it (Q and the hand settle)
MIN_SEGMENT = 0.5  # s: the least settled span of a hold or ramp that fit_felt_run takes a slope of


def expected_felt(real: AxisParams, nominal: AxisParams, desired: AxisParams) -> AxisParams:
    """Eq. (28): felt = desired + (real - nominal), per parameter."""
    return AxisParams(desired.mass + real.mass - nominal.mass,
                      desired.damping + real.damping - nominal.damping,
                      desired.coulomb + real.coulomb - nominal.coulomb)


def expected_bounds(identified: IdentifiedRobot, axis: str, nominal: AxisParams,
                    desired: AxisParams) -> tuple[AxisParams, AxisParams]:
    """Eq. (28) at the lower and upper ends of the identified intervals."""
    return (expected_felt(identified.lower.axis(axis), nominal, desired),
            expected_felt(identified.upper.axis(axis), nominal, desired))


@dataclass(frozen=True)
class FeltDynamics:
    """Measured felt dynamics of one axis, with the raw points.

    speeds (m/s or rad/s) and forces (N or N m): one point per constant-speed run;
    accels and accel_forces: push minus fitted damping and friction per
    constant-acceleration run; velocity_fit / mass_fit: the two line fits.
    """

    axis: str
    speeds: np.ndarray
    forces: np.ndarray
    accels: np.ndarray
    accel_forces: np.ndarray
    velocity_fit: LineFit
    mass_fit: LineFit

    @property
    def damping(self) -> Estimate:
        return self.velocity_fit.slope

    @property
    def coulomb(self) -> Estimate:
        return self.velocity_fit.intercept

    @property
    def mass(self) -> Estimate:
        return self.mass_fit.slope


# The felt mass passes within this fraction of eq. (28): the thesis weighed the mass (no
# interval in Table I), and the constant-acceleration fit resolves it to about 2 %.
FELT_MASS_TOLERANCE = 0.05  # a fraction of the eq. (28) mass


@dataclass(frozen=True)
class FeltCheck:
    """One felt parameter against eq. (28): measured (with its 95 % interval), the eq. (28)
    value and the bounds it must lie in (units of the parameter); passed: inside them."""

    measured: Estimate
    expected: float
    bound_lower: float
    bound_upper: float

    @property
    def passed(self) -> bool:
        return bool(self.bound_lower <= self.measured.value <= self.bound_upper)

    def as_dict(self) -> dict:
        return {"measured": self.measured.value, "ci95_lower": self.measured.lower,
                "ci95_upper": self.measured.upper, "expected_eq28": self.expected,
                "bound_lower": self.bound_lower, "bound_upper": self.bound_upper, "passed": self.passed}


def check_felt(felt: FeltDynamics, real: IdentifiedRobot, nominal: AxisParams,
               desired: AxisParams) -> dict[str, FeltCheck]:
    """The Section VIII verdicts of ``felt`` (one axis) for the real robot ``real``.

    Mass: eq. (28) at the real robot's value, +- :data:`FELT_MASS_TOLERANCE`; damping and
    Coulomb friction: eq. (28) at both ends of the real robot's 95 % intervals (Table I).
    """
    expected = expected_felt(real.value.axis(felt.axis), nominal, desired)
    lo, hi = expected_bounds(real, felt.axis, nominal, desired)
    checks = {"mass": FeltCheck(felt.mass, expected.mass, (1.0 - FELT_MASS_TOLERANCE) * expected.mass,
                                (1.0 + FELT_MASS_TOLERANCE) * expected.mass)}
    for name in ("damping", "coulomb"):
        checks[name] = FeltCheck(getattr(felt, name), getattr(expected, name), getattr(lo, name),
                                 getattr(hi, name))
    return checks


def window_mean(samples: np.ndarray) -> float:
    """The level of ``samples`` under a Hann window: sum w x / sum w.

    A plain mean over T s leaves a fraction of about 1 / (pi f T) of a ring at f Hz,
    depending on the phase the window catches: the hand and the admittance base ring
    at 1.5 Hz by +-26 N through a hold, so a 2 s mean moved the fitted felt damping
    from 3.1 to -0.8 N s/m as the window slid by 0.2 s. Under a Hann window the
    leakage falls as 1 / (pi f T ((f T)^2 - 1)): 5 mN of that ring over WINDOW = 8 s.
    A settled (constant or linear) signal has the plain mean's level.
    """
    weights = np.hanning(samples.size + 2)[1:-1]  # no zero weights at the ends
    return float(np.sum(weights * samples) / np.sum(weights))


def _hold_push(real: RobotParams | None, config: ControllerConfig, axis: str, speed: float,
               encoders: Encoders | None, friction, operator_kwargs, plant=None) -> float:
    """Level of the push over the window while the hand holds ``speed`` (after SETTLE)."""
    t_acc = abs(speed) / RAMP[axis]
    t_hold = t_acc + SETTLE
    duration = t_hold + WINDOW
    op = Operator(target_velocity=piecewise(axis, [0.0, t_acc], [0.0, speed]), **operator_kwargs)
    r = simulate(real, op, duration, config, encoders=encoders, friction=friction, plant=plant)
    i = AXES.index(axis)
    window = r.timepts >= t_hold
    return window_mean(r.push[window, i])


def _accel_push(real, config, axis, accel, damping, coulomb, encoders, friction,
                operator_kwargs, plant=None) -> float:
    """Level of push - D_e v - F_c,e over the settled part of a constant-acceleration phase."""
    v0 = CRUISE[axis]
    t0 = SETTLE
    t1 = t0 + ACCEL_TIME
    op = Operator(target_velocity=piecewise(axis, [0.0, 0.5, t0, t1], [0.0, v0, v0, v0 + accel * ACCEL_TIME]),
                  **operator_kwargs)
    r = simulate(real, op, t1, config, encoders=encoders, friction=friction, plant=plant)
    i = AXES.index(axis)
    window = r.timepts >= t0 + ACCEL_SKIP
    v = r.velocity[window, i]
    residual = r.push[window, i] - damping * v - coulomb * np.sign(v)
    return window_mean(residual)


def measure_felt(real: RobotParams | None, config: ControllerConfig | None = None, axis: str = "x", *,
                 speeds=None, accels=None, encoders: Encoders | None = None,
                 friction: dict[str, FrictionCurve] | None = None,
                 operator_kwargs: dict | None = None, progress=None, plant=None) -> FeltDynamics:
    """Run the Section VIII protocol on one axis of a simulated robot.

    real: the decoupled base of eq. (1); or None with ``plant`` an omni-wheel
    base (:class:`ropod.plant.omni.OmniParams` / ``OmniPlant``), whose hand
    then holds the other two body axes at rest as on the decoupled base.
    progress: optional callable advanced once per run (for progress bars).
    config defaults to the thesis's controller without the safety features of
    Section IX (its Section VIII experiments ran without them).
    """
    config = config or ControllerConfig().without_safety()
    if axis not in AXES:
        raise ParameterError(f"axis = {axis!r}: must be one of {AXES}")
    speeds = SPEEDS[axis] if speeds is None else np.asarray(speeds, dtype=float)
    accels = ACCELS[axis] if accels is None else np.asarray(accels, dtype=float)
    operator_kwargs = operator_kwargs or {}
    forces = []
    for v in speeds:
        forces.append(_hold_push(real, config, axis, float(v), encoders, friction, operator_kwargs, plant))
        if progress:
            progress()
    forces = np.array(forces)
    vfit = fit_line(speeds, forces)
    residuals = []
    for a in accels:
        residuals.append(_accel_push(real, config, axis, float(a), vfit.slope.value,
                                     vfit.intercept.value, encoders, friction, operator_kwargs, plant))
        if progress:
            progress()
    residuals = np.array(residuals)
    mfit = fit_line(accels, residuals)
    return FeltDynamics(axis, speeds, forces, accels, residuals, vfit, mfit)


# one run that holds two speeds and ramps between them at several accelerations
# (x, y: m/s and m/s^2; phi: rad/s and rad/s^2): below the speed fade's start
# (0.75 m/s, 1.5 rad/s) and the acceleration limit (0.5 m/s^2, 1.5 rad/s^2), so
# the safety features of the default configuration do not act
RUN_SPEEDS = {"x": (0.1, 0.7), "y": (0.1, 0.7), "phi": (0.3, 1.4)}
RUN_ACCELS = {"x": (0.1, 0.2, 0.3), "y": (0.1, 0.2, 0.3), "phi": (0.3, 0.6, 1.0)}
RUN_HOLD = 2.0  # s at each of the two speeds


def felt_walk_profile(axis: str, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints (times s, target speeds) of a walk for :func:`fit_felt_run`.

    From rest to the low speed in 1 s, then cycles through RUN_ACCELS: hold
    the low speed RUN_HOLD s, ramp up at the acceleration, hold the high
    speed, ramp down at the same rate; repeated until ``duration``.
    """
    low, high = RUN_SPEEDS[axis]
    times, speeds = [0.0, 1.0], [0.0, low]
    t = 1.0
    while t < duration:
        for a in RUN_ACCELS[axis]:
            ramp = (high - low) / a
            for dt_phase, v in ((RUN_HOLD, low), (ramp, high), (RUN_HOLD, high), (ramp, low)):
                t += dt_phase
                times.append(t)
                speeds.append(v)
    return np.array(times), np.array(speeds)


def felt_walk_least_duration(axis: str = "x") -> float:
    """s: the felt walk's first full cycle of speeds and ramps, the least a fit of its three
    parameters (:func:`fit_felt_run`) needs."""
    return float(felt_walk_profile(axis, math.nextafter(1.0, 2.0))[0][-1])


def felt_walk(axis: str, duration: float, **hand) -> Operator:
    """The person of :func:`felt_walk_profile`: a hand tracking its target speed."""
    times, speeds = felt_walk_profile(axis, duration)
    return Operator(target_velocity=piecewise(axis, times, speeds), label=f"felt walk {axis}", **hand)


def fit_felt_run(timepts, velocity, push, axis: str, skip: float = ACCEL_SKIP, breaks=None) -> AxisParams:
    """Felt mass, damping and Coulomb friction from one run of :func:`felt_walk`.

    Least squares of ``push = M a + D v + F_c sign(v)`` over the samples more than ``skip``
    s after each breakpoint of the profile (the observer's Q and the hand settle), with ``a``
    each hold's or ramp's acceleration: the least-squares slope of the true velocity over
    the segment's samples (a segment with less than MIN_SEGMENT s of them is left out: its
    slope would be noise). The walk holds its speed or ramps it at a constant rate, so once
    settled that slope is the segment's acceleration; the per-sample central difference
    carries whatever the speed does within the segment besides. Where the hand and the base
    ring (the admittance law's position loop: the push's standard deviation within a hold
    0.2-1.1 N, the impedance law's 0.0-0.3 N) that ring in the acceleration regressor biased
    the per-sample fit (its own coefficient towards zero, the others with it): 6.9 kg and
    5.1 N s/m for an admittance walk whose slopes give 21.8 kg and 2.2 N s/m. The slope
    assumes the segment settled within ``skip``: a hand that is still closing in on its
    speed after it leaves a tail that reads as damping (a synthetic PI hand of kp = ki = 60
    on a mass and damper: -12 %). For the impedance law's walks the two fits differ by
    +0.3 % in mass, -0.6 to -0.9 % in damping and +0.1 % in Coulomb friction.
    timepts (N,) s; velocity, push (N, 3) true body twist and true push; samples with a
    non-finite time are left out.
    Works on any run of the profile: in-process, runtime or loopback.
    breaks: the breakpoints (s) of another walk of holds and ramps, from rest
    (the first is its start, the second where the first speed is reached).
    """
    t = np.asarray(timepts, dtype=float)
    i = AXES.index(axis)
    v = np.asarray(velocity, dtype=float)[:, i]
    f = np.asarray(push, dtype=float)[:, i]
    if breaks is None:
        breaks = felt_walk_profile(axis, float(np.nanmax(t)))[0]  # (a last read that failed has no time)
    breaks = np.asarray(breaks, dtype=float)
    segment = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, None)
    since = t - breaks[segment]
    use = (since >= skip) & (t >= breaks[1]) & np.isfinite(t) & np.isfinite(v) & np.isfinite(f)
    k, tu, vu = segment[use], since[use], v[use]
    span = np.zeros(len(breaks))
    np.maximum.at(span, k, tu - skip)
    keep = span[k] >= MIN_SEGMENT
    k, tu, vu, fu = k[keep], tu[keep], vu[keep], f[use][keep]

    def per_segment(x):
        return np.bincount(k, weights=x, minlength=len(breaks))
    n = np.maximum(per_segment(np.ones_like(tu)), 1.0)
    t_mean, v_mean = per_segment(tu) / n, per_segment(vu) / n
    dt, dv = tu - t_mean[k], vu - v_mean[k]
    var = per_segment(dt * dt)  # > 0 on every kept segment (it spans MIN_SEGMENT s)
    slope = np.divide(per_segment(dt * dv), var, out=np.zeros_like(var), where=var > 0.0)
    A = np.column_stack([slope[k], vu, np.sign(vu)])
    (mass, damping, coulomb), *_ = np.linalg.lstsq(A, fu, rcond=None)
    return AxisParams(float(mass), float(damping), float(coulomb))


def runs_per_axis(axis: str) -> int:
    """Number of simulations :func:`measure_felt` runs with the default protocol."""
    return len(SPEEDS[axis]) + len(ACCELS[axis])
