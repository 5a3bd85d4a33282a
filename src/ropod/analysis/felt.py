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

from dataclasses import dataclass

import numpy as np

from ..control.controller import ControllerConfig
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
WINDOW = 2.0   # s averaged per constant-speed point
ACCEL_TIME = 3.0  # s of each constant-acceleration phase
ACCEL_SKIP = 1.0  # s skipped at the start of it (Q and the hand settle)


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


def _hold_push(real: RobotParams | None, config: ControllerConfig, axis: str, speed: float,
               encoders: Encoders | None, friction, operator_kwargs, plant=None) -> float:
    """Mean push over the window while the hand holds ``speed`` (after SETTLE)."""
    t_acc = abs(speed) / RAMP[axis]
    t_hold = t_acc + SETTLE
    duration = t_hold + WINDOW
    op = Operator(target_velocity=piecewise(axis, [0.0, t_acc], [0.0, speed]), **operator_kwargs)
    r = simulate(real, op, duration, config, encoders=encoders, friction=friction, plant=plant)
    i = AXES.index(axis)
    window = r.timepts >= t_hold
    return float(np.mean(r.push[window, i]))


def _accel_push(real, config, axis, accel, damping, coulomb, encoders, friction,
                operator_kwargs, plant=None) -> float:
    """Mean of push - D_e v - F_c,e over the settled part of a constant-acceleration phase."""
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
    return float(np.mean(residual))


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


def runs_per_axis(axis: str) -> int:
    """Number of simulations :func:`measure_felt` runs with the default protocol."""
    return len(SPEEDS[axis]) + len(ACCELS[axis])
