"""Friction and damping of each omni wheel, from encoders and commanded forces.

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

More wheels than body axes (a four-wheel base, four two-wheel drives). No twist
moves one wheel alone (J has more rows than columns), so the runs are body
twists along directions in which every wheel slides (translations at 15 deg +
k 30 deg and both yaw senses, each kept if its slowest wheel rolls at least
:data:`MIN_SHARE` of its fastest), under a body-space PD of the same bandwidth
(``W = M_g (w_c^2 (x_ref - x) + 2 zeta w_c (nu_ref - nu_f))``, the commanded
wheel forces its least-norm split). At constant twist (no Coriolis force: the
runs translate or turn, never both) the body balance is

    W = sum_j J_j^T (d_j s_j + c_j sign(s_j))                               (I2)

linear in the 2n unknowns (d_j, c_j); the runs' mean wrenches and encoder rim
speeds stacked give one least-squares fit of all wheels, with 95 % bounds from
its covariance (t-distribution, 3 runs x axes - 2n degrees of freedom). The
design must have full rank (else ``ParameterError`` names the geometry).

Not identified: roller damping (it adds ``(J^-T L^T D_r L J^-1)_jj`` to the
slope and is attributed to the drive; with more wheels it enters (I2) through
``L^T D_r L nu`` and biases the drive dampings it aligns with), static friction
above Coulomb (the procedure measures sliding only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit_inline, njit_kernel
from ..analysis.coupling import coupling_config
from scipy import stats

from ..analysis.fit import Estimate, LineFit, fit_line
from ..control.controller import ControllerConfig
from ..control.wheel_nominal import WheelNominal
from ..params import TABLE_III, ParameterError, RobotParams, check_positive
from ..plant.omni import OmniParams, OmniPlant, omni_step
from ..plant.sensors import Encoders, quantise
from .common import IdentificationError, ProtocolReader, check_level

# rim speeds (m/s) of the runs: the walking range of Figs. 19-21 scaled to one
# wheel (0.1..0.5 m/s of rim speed is 0.07..0.33 m/s of body speed plus a turn)
SPEEDS = (0.1, 0.2, 0.3, 0.4, 0.5)
RAMP_TIME = 0.5   # s to reach each speed (2 m/s^2 at the fastest, well inside the motors)
SETTLE = 1.5      # s at speed before the window: > 9 time constants of the 2 Hz PD
WINDOW = 1.0      # s averaged per point
BANDWIDTH_HZ = 2.0  # w_c / 2 pi of the position loop
ZETA = 1.0        # critically damped
VELOCITY_CUTOFF_HZ = 20.0  # low-pass on the encoder rim speed, as the controller's
MIN_SHARE = 0.2   # redundant wheels: a run's slowest wheel rolls >= this share of its fastest
CONFIDENCE = 0.95


@njit_inline
def wheel_reference(k, speed, n_ramp, n_hold):
    """Rim-speed reference of the moving wheel at period k: ramp up, hold, ramp down (m/s)."""
    if k < n_ramp:
        return speed * (k + 1) / n_ramp
    if k < n_ramp + n_hold:
        return speed
    return speed * (2 * n_ramp + n_hold - k - 1) / n_ramp


@njit_inline
def wheel_step(rim, rim_prev, rim_f, p_ref, s_ref, wheel, gains, dt, f):
    """One period of the per-wheel position loop: wheel forces ``f`` (N) from rim positions (m).

    rim, rim_prev: encoder rim positions now and one period ago; rim_f: low-passed
    rim speeds (updated); p_ref: rim-position references (the moving wheel's
    advances by ``s_ref dt``, the others hold); gains: (m_g w_c^2, 2 zeta m_g w_c,
    velocity pole).

        f = m_g (w_c^2 (p_ref - p) + 2 zeta w_c (s_ref - s_f))
    """
    kp, kd, pole = gains[0], gains[1], gains[2]
    p_ref[wheel] += s_ref * dt
    for j in range(3):
        rim_f[j] = pole * rim_f[j] + (1.0 - pole) * (rim[j] - rim_prev[j]) / dt
        target = s_ref if j == wheel else 0.0
        f[j] = kp * (p_ref[j] - rim[j]) + kd * (target - rim_f[j])


@njit_inline
def wheel_period(k, speed, n_ramp, n_settle, n_window, rim, rim_prev, rim_f, p_ref, wheel, gains, dt, f,
                 window):
    """Period k of one run: reference, :func:`wheel_step`, and the measurement window's books.

    window (3,): sum of the moving wheel's force over the window, its rim position
    at the window's start and end; the run's point is (sum / n_window,
    (end - start) / (n_window dt)). rim_prev becomes rim.
    """
    n_hold = n_settle + n_window
    wheel_step(rim, rim_prev, rim_f, p_ref, wheel_reference(k, speed, n_ramp, n_hold), wheel, gains, dt, f)
    if k == n_ramp + n_settle:
        window[1] = rim[wheel]
    if k == n_ramp + n_hold:
        window[2] = rim[wheel]
    if n_ramp + n_settle <= k < n_ramp + n_hold:
        window[0] += f[wheel]
    for j in range(3):
        rim_prev[j] = rim[j]


@njit_kernel
def wheel_run(wP, S, J, wheel, speed, gains, dt, n_ramp, n_settle, n_window, resolution, scratch, out):
    """One constant-speed run of ``wheel`` from the current state; out = (mean force, mean speed).

    wP, S: omni plant parameters and state (moved in place). J: twist -> rim speeds.
    gains: (m_g w_c^2, 2 zeta m_g w_c, velocity pole). resolution: encoder count per body axis.
    scratch: (8, 3) work array (the kernel allocates nothing).
    The run ends at rest (the same reference decelerates over n_ramp), position loop still on.
    """
    meas, rim_prev, rim_f, p_ref, wrench, f, rim, window = (scratch[0], scratch[1], scratch[2], scratch[3],
                                                            scratch[4], scratch[5], scratch[6], scratch[7])
    rim_f[:] = 0.0
    window[:] = 0.0
    for i in range(3):
        meas[i] = quantise(S[0].position[i], resolution[i])
    for j in range(3):
        rim_prev[j] = J[j, 0] * meas[0] + J[j, 1] * meas[1] + J[j, 2] * meas[2]
        p_ref[j] = rim_prev[j]
    for k in range(2 * n_ramp + n_settle + n_window):
        for i in range(3):
            meas[i] = quantise(S[0].position[i], resolution[i])
        for j in range(3):
            rim[j] = J[j, 0] * meas[0] + J[j, 1] * meas[1] + J[j, 2] * meas[2]
        wheel_period(k, speed, n_ramp, n_settle, n_window, rim, rim_prev, rim_f, p_ref, wheel, gains, dt, f,
                     window)
        # W = J^T f
        for i in range(3):
            wrench[i] = J[0, i] * f[0] + J[1, i] * f[1] + J[2, i] * f[2]
        omni_step(wP, S, wrench, dt)
    out[0] = window[0] / n_window
    out[1] = (window[2] - window[1]) / (n_window * dt)


@njit_kernel
def twist_run(wP, S, J, W2F, direction, speed, gains, dt, n_ramp, n_settle, n_window, resolution, scratch,
              out):
    """One constant-twist run along ``direction`` (3,) at ``speed`` x it (I2); out (6,) = mean
    commanded wrench over the window (N, N, N m), encoder body travel over it (m, m, rad).

    wP, S: omni plant parameters and state (moved in place); J (n, 3): twist -> rim speeds;
    W2F (n, 3): least-norm wrench -> wheel forces. gains (3, 3): per body axis (m_g w_c^2,
    2 zeta m_g w_c, velocity pole). scratch (6, max(3, n)): work rows (allocates nothing).
    """
    meas, prev, vel_f, ref, f, wrench = (scratch[0], scratch[1], scratch[2], scratch[3], scratch[4],
                                         scratch[5])
    n = J.shape[0]
    out[:] = 0.0
    for i in range(3):
        meas[i] = quantise(S[0].position[i], resolution[i])
        prev[i] = meas[i]
        ref[i] = meas[i]
        vel_f[i] = 0.0
    n_hold = n_settle + n_window
    for k in range(2 * n_ramp + n_hold):
        v = wheel_reference(k, speed, n_ramp, n_hold)
        for i in range(3):
            meas[i] = quantise(S[0].position[i], resolution[i])
            vel_f[i] = gains[i, 2] * vel_f[i] + (1.0 - gains[i, 2]) * (meas[i] - prev[i]) / dt
            prev[i] = meas[i]
            ref[i] += direction[i] * v * dt
            wrench[i] = gains[i, 0] * (ref[i] - meas[i]) + gains[i, 1] * (direction[i] * v - vel_f[i])
        for i in range(3):
            if k == n_ramp + n_settle:
                out[3 + i] = meas[i]
            if k == n_ramp + n_hold:
                out[3 + i] = meas[i] - out[3 + i]
        for j in range(n):  # the drives' forces, least-norm, and the wrench they make (J^T f)
            f[j] = W2F[j, 0] * wrench[0] + W2F[j, 1] * wrench[1] + W2F[j, 2] * wrench[2]
        for i in range(3):
            acc = 0.0
            for j in range(n):
                acc += J[j, i] * f[j]
            wrench[i] = acc
            if n_ramp + n_settle <= k < n_ramp + n_hold:
                out[i] += acc / n_window
        omni_step(wP, S, wrench, dt)


@dataclass(frozen=True)
class WheelIdentification:
    """Per-wheel line fits of (I1): ``fits[j]`` force (N) against rim speed (m/s).

    speeds, forces: (n_wheels, runs): three wheels, the folded (rim speed, force) points
    of each wheel's own runs; more wheels, every wheel's mean rim speed (m/s, signed)
    and commanded force (N, the least-norm split of the mean wrench) in each run of
    the joint fit (I2). ``coulomb``/``damping`` give each wheel's estimate;
    :meth:`nominal` the controller's model.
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


def _check_speeds(speeds) -> np.ndarray:
    speeds = np.asarray(speeds, dtype=float)
    if speeds.ndim != 1 or len(np.unique(speeds)) < 2 or not np.all(speeds > 0.0):
        raise ParameterError(f"speeds = {speeds.tolist()!r}: need >= 2 distinct speeds > 0 (m/s)")
    return speeds


def _loop_gains(J: np.ndarray, mass_guess: RobotParams, dt: float) -> np.ndarray:
    """(m_g w_c^2, 2 zeta m_g w_c, velocity pole), m_g = min diag(J^-T M J^-1) of the guess."""
    Jinv = np.linalg.inv(J)
    Mb = np.diag([mass_guess.x.mass, mass_guess.y.mass, mass_guess.phi.mass])
    m_g = float(np.min(np.diag(Jinv.T @ Mb @ Jinv)))
    w_c = 2.0 * math.pi * BANDWIDTH_HZ
    return np.array([m_g * w_c**2, 2.0 * ZETA * m_g * w_c,
                     math.exp(-2.0 * math.pi * VELOCITY_CUTOFF_HZ * dt)])


def _identify(run, speeds) -> WheelIdentification:
    """Both directions of every speed on each wheel, ``run(j, rim speed) -> (mean force, mean speed)``."""
    pts_v = np.zeros((3, 2 * len(speeds)))
    pts_f = np.zeros((3, 2 * len(speeds)))
    for j in range(3):
        k = 0
        for v in speeds:
            for sign in (1.0, -1.0):  # alternate, so the base stays near its start
                force, speed = run(j, sign * v, first=(k == 0))
                pts_v[j, k] = abs(speed)
                pts_f[j, k] = math.copysign(1.0, speed) * force
                k += 1
    return WheelIdentification(pts_v, pts_f, tuple(fit_line(pts_v[j], pts_f[j]) for j in range(3)))


def _directions(J: np.ndarray) -> np.ndarray:
    """Unit-rim-speed twists (k, 3) in which every wheel slides: translations and both yaw senses."""
    candidates = [(math.cos(a), math.sin(a), 0.0) for a in np.radians(15.0 + 30.0 * np.arange(12))]
    candidates += [(0.0, 0.0, 1.0), (0.0, 0.0, -1.0)]
    out = []
    for twist in np.array(candidates):
        rim = np.abs(J @ twist)
        if rim.min() >= MIN_SHARE * rim.max():
            out.append(twist / rim.max())  # the fastest wheel at the run's speed
    return np.array(out)


def _fit_joint(J: np.ndarray, wrenches: np.ndarray, rims: np.ndarray) -> tuple[LineFit, ...]:
    """Least squares of (I2) over all runs: per wheel (damping, Coulomb) with 95 % bounds."""
    n = J.shape[0]
    rows = [np.hstack([J.T * s, J.T * np.sign(s)]) for s in rims]  # (3, 2n) per run
    A = np.vstack(rows)
    b = np.concatenate(wrenches)
    dof = A.shape[0] - 2 * n
    if np.linalg.matrix_rank(A) < 2 * n or dof < 1:
        raise ParameterError(f"geometry: its runs ({len(rims)}) cannot separate the {n} wheels' "
                             f"damping and Coulomb friction (design of rank {np.linalg.matrix_rank(A)} "
                             f"< {2 * n})")
    theta, *_ = np.linalg.lstsq(A, b, rcond=None)
    residual_std = float(np.sqrt(np.sum((b - A @ theta) ** 2) / dof))
    se = residual_std * np.sqrt(np.diag(np.linalg.inv(A.T @ A)))
    t = stats.t.ppf(0.5 + CONFIDENCE / 2.0, dof)

    def estimate(k):
        return Estimate(float(theta[k]), float(theta[k] - t * se[k]), float(theta[k] + t * se[k]))
    return tuple(LineFit(slope=estimate(j), intercept=estimate(n + j), residual_std=residual_std,
                         n=A.shape[0], confidence=CONFIDENCE) for j in range(n))


def _identify_joint(plant: OmniPlant, speeds, mass_guess: RobotParams, resolution, dt: float,
                    timing) -> WheelIdentification:
    """(I2) on a base with more wheels than body axes: constant-twist runs, one joint fit."""
    g = plant.params_obj.geometry
    J = np.ascontiguousarray(g.twist_to_rim)
    W2F = np.ascontiguousarray(g.wrench_to_force)
    w_c = 2.0 * math.pi * BANDWIDTH_HZ
    masses = np.array([mass_guess.x.mass, mass_guess.y.mass, mass_guess.phi.mass])
    gains = np.column_stack([masses * w_c**2, 2.0 * ZETA * masses * w_c,
                             np.full(3, math.exp(-2.0 * math.pi * VELOCITY_CUTOFF_HZ * dt))])
    scratch = np.zeros((6, max(3, g.n_wheels)))
    out = np.zeros(6)
    wrenches, rims = [], []
    plant.reset()
    for direction in _directions(J):
        for v in speeds:
            twist_run(plant.params, plant.state, J, W2F, direction, v, gains, dt, *timing, resolution,
                      scratch, out)
            wrenches.append(out[:3].copy())
            rims.append(J @ out[3:6] / (timing[2] * dt))
    wrenches, rims = np.array(wrenches), np.array(rims)
    forces = wrenches @ W2F.T
    return WheelIdentification(rims.T, forces.T, _fit_joint(J, wrenches, rims))


def identify_wheels(base: OmniPlant | OmniParams, *, speeds=SPEEDS, mass_guess: RobotParams = TABLE_III,
                    encoders: Encoders | None = None, dt: float = 1e-3) -> WheelIdentification:
    """Run (I1)'s constant-speed procedure on each wheel of a simulated base (compiled, fast).

    base: the simulated base (its parameters are used from rest; a given plant
    is not moved). Three wheels: each wheel alone (I1); more: the joint fit (I2). mass_guess: masses for the wheel-space mass guess
    ``m_g = min diag(J^-T M J^-1)`` (Table III: below the real base).
    On a robot, the same procedure runs through the drive protocol:
    :func:`identify_wheels_on`.
    """
    params = base.params_obj if isinstance(base, OmniPlant) else base
    if not isinstance(params, OmniParams):
        raise ParameterError(f"base = {base!r}: must be an OmniPlant or OmniParams")
    speeds = _check_speeds(speeds)
    check_positive("dt", dt)
    encoders = encoders or Encoders()
    plant = OmniPlant(params, dt)
    J = np.ascontiguousarray(params.geometry.twist_to_rim)
    n_ramp, n_settle, n_window = (int(round(t / dt)) for t in (RAMP_TIME, SETTLE, WINDOW))
    resolution = encoders.resolution_array()
    if params.geometry.n_wheels > 3:
        return _identify_joint(plant, speeds, mass_guess, resolution, dt, (n_ramp, n_settle, n_window))
    gains = _loop_gains(J, mass_guess, dt)
    out = np.zeros(2)
    scratch = np.zeros((8, 3))

    def run(j, speed, first):
        if first:
            plant.reset()
        wheel_run(plant.params, plant.state, J, j, speed, gains, dt, n_ramp, n_settle, n_window,
                  resolution, scratch, out)
        return out[0], out[1]
    return _identify(run, speeds)


def identify_wheels_on(base, *, speeds=SPEEDS, mass_guess: RobotParams = TABLE_III,
                       pace=None, level=None) -> WheelIdentification:
    """(I1)'s procedure through the drive protocol (:class:`ropod.interface.WheelBase`).

    The same position loop and schedule as :func:`identify_wheels`, fed with the
    base's own wheel encoders (rim position ``r theta``) and writing wheel
    forces. pace: called once per period before the read (a robot's runtime
    passes its clock's wait for the next period, e.g.
    ``lambda: clock.sleep_until(...)``); None for a simulated base, whose
    ``write`` advances time. The base is enabled for the procedure and left
    disabled, with a zero write, whatever happens. A repeated sample (same
    timestamp) or a failed read aborts with ``IdentificationError``: the
    procedure's speeds would be wrong. On a base with an IMU the floor is checked level first
    (``level``: the IMU's level calibration, :func:`ropod.identify.common.check_level`).
    """
    geometry = base.geometry
    if geometry.n_wheels != 3:
        raise ParameterError(f"base.geometry.n_wheels = {geometry.n_wheels!r}: the procedure through the "
                             "drive protocol moves one wheel at a time and needs 3 wheels")
    speeds = _check_speeds(speeds)
    dt = check_positive("base.dt", base.dt)
    J = np.ascontiguousarray(geometry.twist_to_rim)
    gains = _loop_gains(J, mass_guess, dt)
    n_ramp, n_settle, n_window = (int(round(t / dt)) for t in (RAMP_TIME, SETTLE, WINDOW))
    radius = geometry.wheel_radius
    rim, rim_prev, rim_f, p_ref, f, window = (np.zeros(3) for _ in range(6))
    read = ProtocolReader(base, "wheels", pace)

    def sample():
        _, angle, _ = read()
        np.multiply(angle, radius, out=rim)
        if not np.all(np.isfinite(rim)):
            raise IdentificationError("wheels", "a wheel encoder reads NaN or inf")

    def run(j, speed, first):
        if not read.started:
            sample()  # the very first sample; later runs start from the last run's
        rim_prev[:] = rim
        p_ref[:] = rim
        rim_f[:] = 0.0
        window[:] = 0.0
        for k in range(2 * n_ramp + n_settle + n_window):
            if k:
                sample()
            wheel_period(k, speed, n_ramp, n_settle, n_window, rim, rim_prev, rim_f, p_ref, j, gains, dt, f,
                         window)
            base.write(f)
        sample()  # the state the next run starts from
        return window[0] / n_window, (window[2] - window[1]) / (n_window * dt)

    check_level(base, "wheels", level)
    base.enable()
    try:
        return _identify(run, speeds)
    finally:
        try:
            base.write(np.zeros(3))
        finally:
            base.disable()


def identified_nominal(base: OmniPlant | OmniParams) -> WheelNominal:
    """``identify_wheels(base).nominal()``: the fixed controller's model of ``base``."""
    return identify_wheels(base).nominal()


def fixed_config(base: OmniPlant | OmniParams, configuration: str = "xyphi", safety: bool = True,
                 identification: WheelIdentification | None = None, **kwargs) -> ControllerConfig:
    """The fixed controller on ``base`` (Section VIII's uneven wheels): the decoupled
    controller's configuration (:func:`ropod.analysis.coupling.coupling_config`) with the
    per-wheel nominal identified on it, each wheel at its lower 95 % bound (as Table III
    takes Table I's).

    identification: a previous :func:`identify_wheels` result (else one is run,
    about 0.05 s of compiled simulation); kwargs go to :class:`ControllerConfig`.
    """
    identification = identification or identify_wheels(base)
    return coupling_config(configuration, safety, wheel_nominal=identification.nominal(), **kwargs)


__all__ = ["SPEEDS", "WheelIdentification", "fixed_config", "identified_nominal", "identify_wheels",
           "identify_wheels_on", "twist_run", "wheel_period", "wheel_reference", "wheel_run", "wheel_step"]
