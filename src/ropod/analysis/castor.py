"""The compliant controller on the smart-wheel castor base, measured.

The base (:class:`ropod.plant.castor.CastorBase`, four drives at the corners of a
0.5 m square by default) is driven through its contact plant
(:func:`ropod.sim.docked.simulate_docked` with no cart): wheel and pivot encoders in,
least-norm wheel forces on ``J(beta)`` out. The controller (:func:`castor_config`) is
the thesis's impedance law with the per-wheel nominal (W1) on the castor Jacobian at
the pivot angles it reads (control/castor.py). What is measured:

* :func:`felt_once_moving`: Section VIII's felt walk on one axis from given castor
  angles, fitted from the moment the base moves (half the walk's first speed): the
  castors' breakaway from their start is a start from rest, which the encoders cannot
  see coming (the thesis's standstill problem), not the felt dynamics;
* :func:`direction_change`: a hand walking at a speed turns its direction by 90 deg
  over ``turn`` s; the felt-force deviation ``|F - (M_d a + D_d v + F_c,d v/|v|)|``
  (the push less what the desired felt base needs for the motion it makes, planar);
* :func:`felt_force_over_direction`: the steady push at a walking speed over push
  directions, from castors turned away from each;
* :func:`let_go`: a push that breaks the castors away, a walking push, then nothing:
  :func:`ropod.analysis.coupling.measure`'s rest and rotation per metre.

Inputs are the base, its castors' start angles and the controller; the nominal (masses
and per-wheel friction) is given, or by default the base's own parameters (what the
per-drive identification, :mod:`ropod.identify.drives`, estimates: within 2.5 % per wheel).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..control import ControllerConfig
from ..control.wheel_nominal import WheelNominal
from ..params import TABLE_IV, AxisParams, ParameterError, RobotParams
from ..plant.castor import CastorBase, CastorDrive
from ..sim.docked import DockedResponse, simulate_docked
from ..sim.operator import Operator
from .coupling import CouplingMetrics, measure, translational_push
from .felt import felt_walk, felt_walk_least_duration, felt_walk_profile, fit_felt_run

AXES = ("x", "y", "phi")
# the felt-force deviation's smoothing (s): the tyres' sideways spring rings at 105 rad/s
# (plant/castor.py); 20 ms of moving mean takes it out of the push and the acceleration
SMOOTH = 0.02


def uneven_base(rng: np.random.Generator, spread: float = 0.3, base: CastorBase = CastorBase()) -> CastorBase:
    """``base`` (default the four-drive square) on new drives: every wheel's rolling friction
    (Coulomb and viscous, each drawn) ``1 -+ spread`` times the even :class:`CastorDrive`'s (the
    omni base's unevenness), the bearings the default's; ``base``'s own drives are replaced."""
    if not (isinstance(spread, (int, float)) and 0.0 <= spread < 1.0):
        raise ParameterError(field="spread", value=spread, rule="must be in [0, 1) (a share of the even friction)")
    d = CastorDrive()

    def drawn(values):
        return tuple(v * f for v, f in zip(values, rng.uniform(1.0 - spread, 1.0 + spread, 2)))
    return dataclasses.replace(base, drives=tuple(CastorDrive(drawn(d.coulomb), drawn(d.damping))
                                                  for _ in base.positions))


def castor_nominal(base: CastorBase, wheels: WheelNominal | None = None) -> tuple[RobotParams, WheelNominal]:
    """The controller's nominal of ``base``: masses (the base's mass on x and y; its inertia plus
    the drives' own about their pivots on yaw, which turn with the base in a pure turn) and the
    per-wheel friction (given, or the base's own wheels: left, right per drive)."""
    if not isinstance(base, CastorBase):
        raise ParameterError(field="base", value=base, rule="must be a CastorBase")
    if wheels is None:
        coulomb = tuple(c for d in base.drives for c in d.coulomb)
        damping = tuple(c for d in base.drives for c in d.damping)
        wheels = WheelNominal(coulomb=coulomb, damping=damping, geometry=base.geometry)
    inertia = base.inertia + len(base.positions) * base.pivot_inertia
    masses = RobotParams(AxisParams(base.mass, 0.0, 0.0), AxisParams(base.mass, 0.0, 0.0),
                         AxisParams(inertia, 0.0, 0.0))
    return masses, wheels


def castor_config(base: CastorBase, wheels: WheelNominal | None = None, safety: bool = True,
                  **kwargs) -> ControllerConfig:
    """The impedance controller on ``base`` (Table IV's desired by default, its Coulomb friction
    along the planar motion: ``planar_friction``; kwargs go to :class:`ControllerConfig`); safety False: without the fades, the sustain rule and the
    acceleration limits (the thesis's Section VIII controller), the wheel limits kept."""
    nominal, wheels = castor_nominal(base, wheels)
    kwargs.setdefault("planar_friction", True)  # the same felt friction in every push direction
    config = ControllerConfig(nominal=nominal, geometry=base.geometry, wheel_nominal=wheels, **kwargs)
    if safety:
        return config
    return dataclasses.replace(config, speed_fade=None, yaw_rate_fade=None, sustain=None, accel_limit=None,
                               yaw_accel_limit=None)


def _axis(axis: str) -> int:
    if axis not in AXES:
        raise ParameterError(field="axis", value=axis, rule=f"must be one of {AXES}")
    return AXES.index(axis)


def felt_once_moving(base: CastorBase, axis: str, angles, config: ControllerConfig) -> tuple[AxisParams,
                                                                                             DockedResponse]:
    """Section VIII's felt walk on ``axis`` from pivot ``angles`` (rad), fitted
    (:func:`~ropod.analysis.felt.fit_felt_run`) from the moment the base moves faster than
    half the walk's first speed. Returns the felt parameters and the run. Raises
    ParameterError if the fit comes out unphysical (a negative term) or the base never moves."""
    i = _axis(axis)
    duration = felt_walk_least_duration(axis)
    run = simulate_docked(None, felt_walk(axis, duration), duration, config, base=base, angles=angles)
    r = run.response
    breaks = felt_walk_profile(axis, duration)[0]
    low = felt_walk_profile(axis, duration)[1][1]
    moving = np.flatnonzero(np.abs(r.velocity[:, i]) > low / 2)
    if not moving.size:
        raise ParameterError(field="angles", value=tuple(angles), rule=f"the felt walk on {axis} never moved the base")
    breaks[1] = max(breaks[1], r.timepts[moving[0]])
    return fit_felt_run(r.timepts, r.velocity, r.push, axis, breaks=breaks), run


def _moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    kernel = np.ones(n) / n
    return np.stack([np.convolve(x[:, i], kernel, "same") for i in range(x.shape[1])], axis=1)


def felt_deviation(run: DockedResponse, desired: RobotParams = TABLE_IV, deadband: float = 0.01) -> np.ndarray:
    """(N,) N: ``|F - (M_d a + D_d v + F_c,d v/|v|)|`` over x, y (planar: the desired dynamics are
    isotropic there), push and velocity smoothed over :data:`SMOOTH`, the friction's sign a ramp over
    ``deadband`` m/s; the smoothing's half window at either end is zero."""
    r = run.response
    dt = float(r.timepts[1] - r.timepts[0])
    n = max(1, int(round(SMOOTH / dt)))
    v = _moving_mean(r.velocity[:, :2], n)
    push = _moving_mean(r.push[:, :2], n)
    a = np.gradient(v, dt, axis=0)
    speed = np.hypot(v[:, 0], v[:, 1])
    direction = v / np.maximum(speed, 1e-12)[:, None] * np.clip(speed / deadband, 0.0, 1.0)[:, None]
    d = desired.x
    if (desired.y.mass, desired.y.damping, desired.y.coulomb) != (d.mass, d.damping, d.coulomb):
        raise ParameterError(field="desired", value=desired, rule="must be the same on x and y (isotropic)")
    deviation = np.hypot(*(push - (d.mass * a + d.damping * v + d.coulomb * direction)).T)
    deviation[:n] = deviation[-n:] = 0.0
    return deviation


@dataclass(frozen=True)
class DirectionChange:
    """A walk whose direction turns by 90 deg: ``run``; ``deviation`` (N,) N (:func:`felt_deviation`);
    ``peak`` N, its largest from the turn's start; ``settle`` s, from the turn's end until it stays
    below ``band`` N; ``steady`` N, its largest in the second before the turn."""

    run: DockedResponse
    deviation: np.ndarray
    peak: float
    settle: float
    steady: float
    band: float


def direction_change(base: CastorBase, config: ControllerConfig, *, speed: float = 0.5, turn: float = 1.0,
                     start: float = 3.0, after: float = 3.0, angles=None, band: float = 2.0) -> DirectionChange:
    """A hand walks the base along x at ``speed`` m/s (reached in 1 s), from ``start`` s turns its
    direction to y over ``turn`` s at constant speed, walks on for ``after`` s."""
    if not (speed > 0.0 and turn > 0.0 and start >= 2.0 and after > 0.0):
        raise ParameterError(field="speed, turn, start, after", value=(speed, turn, start, after),
                             rule="must be > 0, > 0, >= 2 (s to settle the walk), > 0")

    def target(t):
        level = speed * np.clip(t, 0.0, 1.0)
        heading = 0.5 * math.pi * np.clip((t - start) / turn, 0.0, 1.0)
        return np.column_stack([level * np.cos(heading), level * np.sin(heading), np.zeros_like(t)])
    run = simulate_docked(None, Operator(target_velocity=target, label="turning walk"), start + turn + after,
                          config, base=base, angles=angles)
    t = run.response.timepts
    deviation = felt_deviation(run, config.desired)
    peak = float(deviation[t >= start].max())
    outside = np.flatnonzero((t >= start + turn) & (deviation > band))
    settle = float(t[outside[-1]] - (start + turn)) if outside.size else 0.0
    steady = float(deviation[(t >= start - 1.0) & (t < start)].max())
    return DirectionChange(run, deviation, peak, max(settle, 0.0), steady, band)


def felt_force_over_direction(base: CastorBase, config: ControllerConfig, directions, *, speed: float = 0.5,
                              turned: float = 0.5 * math.pi, duration: float = 5.0) -> np.ndarray:
    """The steady push (N, magnitude; mean over the last second) of a hand walking the base at
    ``speed`` m/s along each of ``directions`` (rad, body frame), from castors ``turned`` rad away
    from it."""
    out = []
    for direction in np.asarray(directions, float):
        c, s = math.cos(direction), math.sin(direction)

        def target(t, c=c, s=s):
            level = speed * np.clip(t, 0.0, 1.0)
            return np.column_stack([c * level, s * level, np.zeros_like(t)])
        angles = np.full(len(base.positions), direction + turned)
        r = simulate_docked(None, Operator(target_velocity=target), duration, config, base=base,
                            angles=angles).response
        last = r.timepts >= duration - 1.0
        out.append(float(np.hypot(*r.push[last, :2].mean(axis=0))))
    return np.array(out)


def let_go(base: CastorBase, config: ControllerConfig, direction: float, angles, *, breakaway: float = 80.0,
           force: float = 12.0, duration: float = 8.0) -> tuple[CouplingMetrics, DockedResponse]:
    """A push along ``direction`` (rad, body frame): ``breakaway`` N for 0.3 s (more than the castors'
    breakaway from most starts, 31-87 N measured), then ``force`` N to 2.2 s, then none; from pivot
    ``angles``. Returns :func:`ropod.analysis.coupling.measure` of the run (rest at its end, rotation
    per metre) and the run."""
    operator = translational_push(direction, force=force, breakaway=breakaway, breakaway_time=0.3)
    run = simulate_docked(None, operator, duration, config, base=base, angles=angles)
    return measure(run.response), run


def breakaway(base: CastorBase, direction: float, angles, *, rate: float = 20.0, speed: float = 0.01,
              duration: float = 6.0) -> float:
    """The push (N) at which a push ramped at ``rate`` N/s along ``direction`` (rad, body frame) gets
    the base to ``speed`` m/s from pivot ``angles`` (rad), under :func:`castor_config`; inf if it does
    not within ``duration`` s."""
    u = np.array([math.cos(direction), math.sin(direction), 0.0])
    run = simulate_docked(None, Operator(push=lambda t: np.outer(rate * t, u)), duration, castor_config(base),
                          base=base, angles=angles).response
    moving = np.flatnonzero(np.hypot(run.velocity[:, 0], run.velocity[:, 1]) > speed)
    return float(np.hypot(*run.push[moving[0], :2])) if moving.size else math.inf


def internal_force(run: DockedResponse, base: CastorBase, least: float = 1.0) -> np.ndarray:
    """(N,) the wheel forces' internal share ``|f - J J^+ f| / |J J^+ f|`` on the drives as they really
    are (``J(beta)`` at the plant's pivot angles; the controller splits on the encoders' angles),
    NaN where the wheel forces are below ``least`` N in norm. The internal part cancels in the body
    wrench: the drives pushing against each other."""
    f = np.asarray(run.response.wheel_force, float)
    n = len(base.positions)
    out = np.full(len(f), np.nan)
    for k in np.flatnonzero(np.linalg.norm(f, axis=1) >= least):
        J = base.geometry.at(run.angles[k, :n]).twist_to_rim
        useful = J @ np.linalg.lstsq(J, f[k], rcond=None)[0]
        out[k] = np.linalg.norm(f[k] - useful) / max(np.linalg.norm(useful), 1e-12)
    return out


__all__ = ["DirectionChange", "breakaway", "castor_config", "castor_nominal", "direction_change", "felt_deviation",
           "felt_force_over_direction", "felt_once_moving", "internal_force", "let_go", "uneven_base"]
