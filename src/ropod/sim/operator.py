"""Operator models: the person who pushes the robot.

An :class:`Operator` applies, per axis, a scripted force profile plus
(optionally) the force of a hand that tracks a target velocity:

    F_push = profile(t) + sat_{max_force}( kp (v_target(t) - v) + ki int (v_target - v) dt )

The hand sees the true velocity (the person feels the motion), is limited to
``max_force`` like a real arm, and its integrator stops while saturated (a
person does not wind up). Scripted profiles are steps, ramps and sines;
``walk`` builds a person who accelerates to a walking speed and holds it.
All forces in N (x, y) and N m (phi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .._jit import njit_inline
from ..params import AXES, ParameterError, check_nonnegative, check_positive

# the person's tracking gains, one record per body axis x, y, phi (array of shape (3,))
OPERATOR = np.dtype([
    ("kp", np.float64),         # N s/m (N m s/rad for phi): on the velocity error
    ("ki", np.float64),         # N/m (N m/rad): on its integral
    ("max_force", np.float64),  # N (N m): the arm's saturation
], align=True)

Signal = Callable[[np.ndarray], np.ndarray]


@njit_inline
def operator_push(oP, oS, i, scripted, v_target, velocity, dt, tracking):
    """Push on axis i this period (scripted + force-limited velocity tracking).

    oP: the gains, (3,) :data:`OPERATOR` records; oS (3,): the person's state, per axis the
    integral of the velocity error, m (rad for phi), zero at the start.
    """
    if not tracking:
        return scripted
    err = v_target - velocity
    gains = oP[i]
    f_max = gains.max_force
    u = gains.kp * err + gains.ki * (oS[i] + err * dt)
    if u > f_max:
        u = f_max
    elif u < -f_max:
        u = -f_max
    else:
        oS[i] += err * dt  # integrate only while not saturated (no wind-up)
    return scripted + u


def person_wrench(oP, oS, scripted, v_target, velocity, dt, tracking, out):
    """The person's body wrench this period into ``out`` (3,): :func:`operator_push` on each axis
    (scripted + the hand's tracking force); returns ``out``."""
    if not tracking:  # the scripted push alone
        out[:] = scripted
        return out
    for i in range(3):
        out[i] = operator_push(oP, oS, i, scripted[i], v_target[i], velocity[i], dt, tracking)
    return out


def _axis_index(axis: str) -> int:
    if axis not in AXES:
        raise ParameterError(f"axis = {axis!r}: must be one of {AXES}")
    return AXES.index(axis)


def step(axis: str, amplitude: float, start: float = 0.0, stop: float = np.inf) -> Signal:
    """Force step of ``amplitude`` on ``axis`` from ``start`` to ``stop`` (s)."""
    i = _axis_index(axis)

    def f(t):
        out = np.zeros((len(t), 3))
        out[:, i] = np.where((t >= start) & (t < stop), amplitude, 0.0)
        return out
    return f


def ramp(axis: str, slope: float, start: float = 0.0, stop: float = np.inf) -> Signal:
    """Force rising at ``slope`` (N/s) from ``start``; zero after ``stop``."""
    i = _axis_index(axis)

    def f(t):
        out = np.zeros((len(t), 3))
        out[:, i] = np.where((t >= start) & (t < stop), slope * (t - start), 0.0)
        return out
    return f


def sine(axis: str, amplitude: float, frequency_hz: float, start: float = 0.0,
         stop: float = np.inf) -> Signal:
    """``amplitude sin(2 pi f (t - start))`` between ``start`` and ``stop``."""
    i = _axis_index(axis)
    check_positive("frequency_hz", frequency_hz)

    def f(t):
        out = np.zeros((len(t), 3))
        on = (t >= start) & (t < stop)
        out[:, i] = np.where(on, amplitude * np.sin(2 * np.pi * frequency_hz * (t - start)), 0.0)
        return out
    return f


def piecewise(axis: str, times, values) -> Signal:
    """Piecewise-linear signal on ``axis`` through (times[i], values[i]); held outside."""
    i = _axis_index(axis)
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    if times.shape != values.shape or times.ndim != 1 or np.any(np.diff(times) < 0):
        raise ParameterError("times, values: must be 1-D, equal length, times non-decreasing")

    def f(t):
        out = np.zeros((len(t), 3))
        out[:, i] = np.interp(t, times, values)
        return out
    return f


def trapezoid(axis: str, speed: float, accel: float, hold: float, start: float = 0.0) -> Signal:
    """Velocity reference: accelerate at ``accel`` to ``speed``, hold ``hold`` s, decelerate."""
    check_positive("accel", accel)
    check_nonnegative("hold", hold)
    t_acc = abs(speed) / accel
    return piecewise(axis, [start, start + t_acc, start + t_acc + hold, start + 2 * t_acc + hold],
                     [0.0, speed, speed, 0.0])


@dataclass(frozen=True)
class Operator:
    """A person: scripted push plus an optional hand tracking a target velocity.

    push: t (N,) -> force (N, 3); None for no scripted push.
    target_velocity: t (N,) -> velocity (N, 3) the hand tracks; None: no hand.
    kp (N s/m), ki (N/m), max_force (N, N m for phi): per axis (x, y, phi).
    """

    push: Signal | None = None
    target_velocity: Signal | None = None
    kp: tuple[float, float, float] = (400.0, 400.0, 8.0)
    ki: tuple[float, float, float] = (2000.0, 2000.0, 40.0)
    max_force: tuple[float, float, float] = (150.0, 150.0, 30.0)
    label: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "max_force"):
            values = tuple(getattr(self, name))
            if len(values) != 3:
                raise ParameterError(f"{name} = {values!r}: must be three values (x, y, phi)")
            for axis, v in zip(AXES, values):
                (check_positive if name == "max_force" else check_nonnegative)(f"{name}.{axis}", v)

    @property
    def tracking(self) -> bool:
        return self.target_velocity is not None

    def kernel_params(self) -> np.ndarray:
        """The gains as the kernel reads them: (3,) :data:`OPERATOR` records, one per axis."""
        out = np.zeros(3, dtype=OPERATOR).view(np.recarray)  # attribute access without numba too
        out["kp"], out["ki"], out["max_force"] = self.kp, self.ki, self.max_force
        return out

    def kernel_inputs(self, timepts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`sample`, with an unused signal reduced to one constant row (the kernel broadcasts it)."""
        push, target = self.sample(timepts)
        return (push if self.push is not None else push[:1],
                target if self.tracking else target[:1])

    def sample(self, timepts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Scripted push and target velocity on ``timepts``, each (N, 3)."""
        zeros = np.zeros((len(timepts), 3))
        push = zeros if self.push is None else np.asarray(self.push(timepts), dtype=float)
        target = zeros if self.target_velocity is None else np.asarray(
            self.target_velocity(timepts), dtype=float)
        for name, arr in (("push", push), ("target_velocity", target)):
            if arr.shape != (len(timepts), 3) or not np.all(np.isfinite(arr)):
                raise ParameterError(f"operator {name}: must give finite values of shape (N, 3)")
        return push, target


def walk(axis: str, speed: float, accel: float = 0.5, hold: float = 6.0, start: float = 0.5,
         **hand) -> Operator:
    """A person who walks the robot to ``speed`` at ``accel``, holds, then stops it."""
    return Operator(target_velocity=trapezoid(axis, speed, accel, hold, start),
                    label=f"walk {axis} {speed:g}", **hand)


def walk_towards(heading: float, speed: float = 0.5, start: float = 0.5, ramp: float = 1.0) -> Operator:
    """A person's hand walking the base to ``speed`` m/s along ``heading`` (rad, body frame) from
    ``start`` s, reached in ``ramp`` s and held (the base turning under it: the hand's direction
    stays the body's own)."""
    if not math.isfinite(heading):
        raise ParameterError(f"heading = {heading!r}: must be finite (rad)")
    check_positive("speed", speed)
    check_nonnegative("start", start)
    check_positive("ramp", ramp)
    d = np.array([math.cos(heading), math.sin(heading), 0.0])
    return Operator(target_velocity=lambda t: np.outer(np.clip((t - start) / ramp, 0.0, 1.0) * speed, d),
                    label=f"walk towards {heading:g} rad at {speed:g}")


def held_wrench(wrench, start: float = 0.5, stop: float = 3.5) -> Operator:
    """A person holding the body wrench ``wrench`` (N, N, N m, about the base's centre) from ``start``
    to ``stop`` s, then letting go; no hand tracking a speed."""
    w = np.asarray(wrench, float)
    if w.shape != (3,) or not np.all(np.isfinite(w)):
        raise ParameterError(f"wrench = {wrench!r}: must be three finite numbers (N, N, N m)")
    check_nonnegative("start", start)
    if not stop > start:
        raise ParameterError(f"stop = {stop!r}: must be after start = {start!r}")
    return Operator(push=lambda t: np.outer((t >= start) & (t < stop), w), label=f"held {tuple(w)}")


def free_push(push: Signal, label: str = "") -> Operator:
    """A scripted push only; the robot coasts freely when it ends."""
    return Operator(push=push, label=label)
