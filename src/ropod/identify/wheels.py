"""Friction and damping of each omni wheel, from encoders and commanded forces (issue 6).

Section VII's constant-speed procedure (Figs. 19-21), run per wheel instead of
per body axis. With three wheels J is invertible, so the rim speeds are
coordinates of the body twist and a twist exists that moves one wheel only:
``nu = J^-1 e_j s`` turns wheel j at rim speed s and leaves the other two at
rest. At constant rim speeds the wheel-space balance (O2 of
:mod:`ropod.plant.omni`) reads ``f = D_w s + lambda``; on the moving wheel

    f_j = D_w,jj s_j + c_j sign(s_j)                                      (I1)

(the wheels at rest hold whatever their row needs, and the rotating-frame
force of the twist has no component along wheel j's drive in the symmetric
layout: ``J_j . R90 J_j = 0``). So a line through the (speed, force) points of
wheel j gives its damping along the drive (slope) and its Coulomb friction
(offset), with 95 % bounds, the thesis's fit (Table I).

What the procedure uses is what a real base has: body positions from the
wheel encoders (quantised, as :class:`ropod.plant.sensors.Encoders`) and the
wrench it commands, mapped to wheel forces ``f = J^-T W``. The position
controller tracks a rim-position reference per wheel (a ramp to the speed,
then constant speed for the moving wheel, zero for the others):

    f = m_g (w_c^2 (p_ref - p) + 2 zeta w_c (s_ref - s_f))

with ``p = J x`` the rim positions, ``s_f`` the low-passed encoder rim
speeds and ``m_g`` a wheel-space mass guess (only the transient depends on
it: a PD settles to a constant force at constant speed, the quantity
measured). Per run the mean commanded force of wheel j over the window and
the encoder's mean rim speed (position difference over the window) are one
point; runs go both ways and are folded to positive speed.

Not identified: roller damping (it adds ``(J^-T L^T D_r L J^-1)_jj`` to the
slope and is attributed to the drive), static friction above Coulomb (the
procedure measures sliding only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit_kernel
from ..analysis.coupling import coupling_config
from ..analysis.fit import LineFit, fit_line
from ..control.controller import ControllerConfig
from ..control.wheel_nominal import WheelNominal
from ..params import TABLE_III, ParameterError, RobotParams, check_positive
from ..plant.omni import S_POS, OmniParams, OmniPlant, omni_step
from ..plant.sensors import Encoders, quantise

# rim speeds (m/s) of the runs: the walking range of Figs. 19-21 scaled to one
# wheel (0.1..0.5 m/s of rim speed is 0.07..0.33 m/s of body speed plus a turn)
SPEEDS = (0.1, 0.2, 0.3, 0.4, 0.5)
RAMP_TIME = 0.5   # s to reach each speed (2 m/s^2 at the fastest, well inside the motors)
SETTLE = 1.5      # s at speed before the window: > 9 time constants of the 2 Hz PD
WINDOW = 1.0      # s averaged per point
BANDWIDTH_HZ = 2.0  # w_c / 2 pi of the position loop
ZETA = 1.0        # critically damped
VELOCITY_CUTOFF_HZ = 20.0  # low-pass on the encoder rim speed, as the controller's


@njit_kernel
def wheel_run(wP, S, J, wheel, speed, gains, dt, n_ramp, n_settle, n_window, resolution, scratch, out):
    """One constant-speed run of ``wheel`` from the current state; out = (mean force, mean speed).

    wP, S: omni plant parameters and state (moved in place). J: twist -> rim speeds.
    gains: (m_g w_c^2, 2 zeta m_g w_c, velocity pole). resolution: encoder count per body axis.
    scratch: (6, 3) work array (the kernel allocates nothing).
    The run ends at rest (the same reference decelerates over n_ramp), position loop still on.
    """
    kp, kd, pole = gains[0], gains[1], gains[2]
    meas, prev, rim_f, p_ref, wrench, f = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4], scratch[5]
    rim_f[:] = 0.0
    for i in range(3):
        prev[i] = quantise(S[i, S_POS], resolution[i])
    for j in range(3):
        p_ref[j] = J[j, 0] * prev[0] + J[j, 1] * prev[1] + J[j, 2] * prev[2]
    n_total = 2 * n_ramp + n_settle + n_window
    f_sum = 0.0
    p_start = 0.0
    p_end = 0.0
    for k in range(n_total):
        for i in range(3):
            meas[i] = quantise(S[i, S_POS], resolution[i])
        # reference: ramp up, hold, ramp down (moving wheel only)
        if k < n_ramp:
            s_ref = speed * (k + 1) / n_ramp
        elif k < n_ramp + n_settle + n_window:
            s_ref = speed
        else:
            s_ref = speed * (n_total - k - 1) / n_ramp
        p_ref[wheel] += s_ref * dt
        for j in range(3):
            p = J[j, 0] * meas[0] + J[j, 1] * meas[1] + J[j, 2] * meas[2]
            s = (p - (J[j, 0] * prev[0] + J[j, 1] * prev[1] + J[j, 2] * prev[2])) / dt
            rim_f[j] = pole * rim_f[j] + (1.0 - pole) * s
            target = s_ref if j == wheel else 0.0
            # f = m_g (w_c^2 (p_ref - p) + 2 zeta w_c (s_ref - s_f))
            f[j] = kp * (p_ref[j] - p) + kd * (target - rim_f[j])
            if j == wheel:
                if k == n_ramp + n_settle:
                    p_start = p
                if k == n_ramp + n_settle + n_window:
                    p_end = p
        if n_ramp + n_settle <= k < n_ramp + n_settle + n_window:
            f_sum += f[wheel]
        # W = J^T f
        for i in range(3):
            wrench[i] = J[0, i] * f[0] + J[1, i] * f[1] + J[2, i] * f[2]
            prev[i] = meas[i]
        omni_step(wP, S, wrench, dt)
    out[0] = f_sum / n_window
    out[1] = (p_end - p_start) / (n_window * dt)


@dataclass(frozen=True)
class WheelIdentification:
    """Per-wheel line fits of (I1): ``fits[j]`` force (N) against rim speed (m/s).

    speeds, forces: (3, n) folded points per wheel. ``coulomb``/``damping``
    give each wheel's estimate; :meth:`nominal` the controller's model.
    """

    speeds: np.ndarray
    forces: np.ndarray
    fits: tuple[LineFit, ...]

    @property
    def coulomb(self) -> np.ndarray:
        return np.array([f.intercept.value for f in self.fits])

    @property
    def damping(self) -> np.ndarray:
        return np.array([f.slope.value for f in self.fits])

    def nominal(self, bound: str = "lower", **kwargs) -> WheelNominal:
        """:class:`WheelNominal` from the fits: each wheel at its lower 95 % bound (the
        thesis's choice for Table III: real >= nominal, eq. (34)) or its ``"value"``.

        Negative lower bounds are clipped to 0; kwargs go to WheelNominal (geometry, ...).
        """
        if bound not in ("lower", "value"):
            raise ParameterError(f"bound = {bound!r}: must be 'lower' or 'value'")
        pick = (lambda e: e.lower) if bound == "lower" else (lambda e: e.value)
        return WheelNominal(coulomb=tuple(max(0.0, pick(f.intercept)) for f in self.fits),
                            damping=tuple(max(0.0, pick(f.slope)) for f in self.fits), **kwargs)


def identify_wheels(base: OmniPlant | OmniParams, *, speeds=SPEEDS, mass_guess: RobotParams = TABLE_III,
                    encoders: Encoders | None = None, dt: float = 1e-3) -> WheelIdentification:
    """Run (I1)'s constant-speed procedure on each wheel of a simulated base.

    base: the simulated base (its parameters are used from rest; a given plant
    is not moved). mass_guess: masses for the wheel-space mass guess
    ``m_g = min diag(J^-T M J^-1)`` (Table III: below the real base).
    """
    params = base.params_obj if isinstance(base, OmniPlant) else base
    if not isinstance(params, OmniParams):
        raise ParameterError(f"base = {base!r}: must be an OmniPlant or OmniParams")
    speeds = np.asarray(speeds, dtype=float)
    if speeds.ndim != 1 or len(np.unique(speeds)) < 2 or not np.all(speeds > 0.0):
        raise ParameterError(f"speeds = {speeds.tolist()!r}: need >= 2 distinct speeds > 0 (m/s)")
    check_positive("dt", dt)
    encoders = encoders or Encoders()
    plant = OmniPlant(params, dt)
    J = np.ascontiguousarray(params.geometry.twist_to_rim)
    Jinv = np.linalg.inv(J)
    Mb = np.diag([mass_guess.x.mass, mass_guess.y.mass, mass_guess.phi.mass])
    m_g = float(np.min(np.diag(Jinv.T @ Mb @ Jinv)))
    w_c = 2.0 * math.pi * BANDWIDTH_HZ
    gains = np.array([m_g * w_c**2, 2.0 * ZETA * m_g * w_c,
                      math.exp(-2.0 * math.pi * VELOCITY_CUTOFF_HZ * dt)])
    n_ramp, n_settle, n_window = (int(round(t / dt)) for t in (RAMP_TIME, SETTLE, WINDOW))
    resolution = encoders.resolution_array()
    out = np.zeros(2)
    scratch = np.zeros((6, 3))
    pts_v = np.zeros((3, 2 * len(speeds)))
    pts_f = np.zeros((3, 2 * len(speeds)))
    for j in range(3):
        plant.reset()
        k = 0
        for v in speeds:
            for sign in (1.0, -1.0):  # alternate, so the base stays near its start
                wheel_run(plant.params, plant.state, J, j, sign * v, gains, dt,
                          n_ramp, n_settle, n_window, resolution, scratch, out)
                pts_v[j, k] = abs(out[1])
                pts_f[j, k] = math.copysign(1.0, out[1]) * out[0]
                k += 1
    fits = tuple(fit_line(pts_v[j], pts_f[j]) for j in range(3))
    return WheelIdentification(pts_v, pts_f, fits)


def identified_nominal(base: OmniPlant | OmniParams) -> WheelNominal:
    """``identify_wheels(base).nominal()``: the fixed controller's model of ``base``."""
    return identify_wheels(base).nominal()


def fixed_config(base: OmniPlant | OmniParams, configuration: str = "xyphi", safety: bool = True,
                 identification: WheelIdentification | None = None, **kwargs) -> ControllerConfig:
    """The fixed controller on ``base`` (issue 6): the decoupled controller's configuration
    (:func:`ropod.analysis.coupling.coupling_config`) with the per-wheel nominal identified
    on it, each wheel at its lower 95 % bound (as Table III takes Table I's).

    identification: a previous :func:`identify_wheels` result (else one is run,
    about 0.05 s of compiled simulation); kwargs go to :class:`ControllerConfig`.
    """
    identification = identification or identify_wheels(base)
    return coupling_config(configuration, safety, wheel_nominal=identification.nominal(), **kwargs)


__all__ = ["SPEEDS", "WheelIdentification", "fixed_config", "identified_nominal", "identify_wheels",
           "wheel_run"]
