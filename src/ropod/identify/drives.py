"""Friction of each wheel and each pivot bearing of a castor base, from the power its motors put in.

The omni base's joint fit (I2, :mod:`ropod.identify.wheels`) balances the commanded wrench
against the wheels' friction at constant twist. On castor drives that balance is not closed:
at any constant twist the pivots stand still relative to the base, so each bearing's static
friction holds whatever sideways tyre force the last swing left (up to ``tau_c / e``, 5 N per
drive on the default drives, a wheel's rolling friction's size), and that force is in the
wrench. Fitted on it, the eight Coulomb levels of an uneven base came out 27-56 % off.

Those held forces do no work: the bearing does not turn, the tyres do not slide sideways. So
the procedure balances power instead. Over a window in which the base's motion is steady (its
kinetic energy the same at both ends), the power the motors put in equals what the wheels'
rolling friction and the bearings dissipate:

    sum_w mean(f_w s_w) = sum_w (c_w mean|s_w| + d_w mean s_w^2)
                          + sum_j (tau_j mean|beta_j'| + D_j mean beta_j'^2)          (I3)

with ``f_w`` the commanded force of wheel w (N), ``s_w`` its rim speed (m/s, from its
encoder), ``beta_j'`` drive j's pivot rate relative to the base (rad/s, from its pivot
encoder); ``c_w`` each wheel's Coulomb level (N), ``d_w`` its viscous damping (N s/m),
``tau_j`` each bearing's Coulomb torque (N m), ``D_j`` its damping (N m s/rad). One window is
one equation, linear in the unknowns; the runs are chosen so that the stacked design
separates every wheel's level and every bearing:

* translations in twelve directions (every wheel at the same speed: the levels' sum), as four
  triangles (legs 120 deg apart), so that the base keeps within 2 m of where it began;
* turns about the base's centre, both senses (each drive's two wheels at ``rho w -+ h w``,
  ``h`` half the wheel distance: left against right);
* turns about a point between the centre and each drive (that drive's pair at a smaller
  radius than the others: drive against drive);
* turns about each drive's pivot: that drive stands still on the floor while the base turns
  round it, so its bearing slides at the turn's rate and its wheels hardly roll (the bearing,
  alone).

The viscous parts are fitted as one damping for every wheel and one for every bearing. Per
wheel they cannot be told apart by steady twists: with the castors trailing, drive j's pair
rolls at ``|v_pj| -+ h w``, so ``sum_w d_w s_w^2`` is a quadratic form in the twist,
``sum_j (d_l,j + d_r,j) |v + w z x r_j|^2`` plus the pairs' differences, and for two drives
opposite each other (``r_k = -r_j``, the square's diagonals) ``|v + w z x r_j|^2 + |v - w z
x r_j|^2 = 2 |v|^2 + 2 w^2 |r_j|^2`` is the same for both diagonals whatever the twist: a
damping moved from one diagonal's drives to the other's changes no run's power
(tests/test_identify_drives.py checks the rank). The viscous part is 3-4 % of a wheel's
friction at walking speed (0.23 N s/m at 0.5 m/s against 3.4 N), so a shared value costs the
levels little: each wheel's Coulomb level came within 2.5 % of the plant's on uneven bases
(+-30 %) with half a count of encoder noise.

Each at two speeds (the fastest wheel's rim speed, :data:`SPEEDS`: the Coulomb and viscous
parts apart), the faster first: the castors swing round to the run's twist under it (a
slower run started from the last run's castors was still swinging in its window, which broke
its balance by up to 43 mW of a 3 W run), and the slower one starts from them. The base
follows each run's twist under a body-space PD on the castor odometry
(:class:`ropod.kinematics.CastorOdometry`), its wrench split least-norm on ``J(beta)`` at the
pivots read; the power is ``sum_k f_k (r_k+1 - r_k) / T`` per wheel (the force held over
each period times the encoder's travel in it: a quantised reading's error telescopes), the
speeds' means over 50 ms chunks of encoder travel. The procedure runs through the drive
protocol (wheel and pivot encoders in, wheel forces out), as on a robot.

Not identified: static friction above Coulomb (the runs slide), the tyres' sideways damping
(no slip in a steady run), the wheels' spin inertia (lumped in the base's mass).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from ..analysis.fit import Estimate
from ..control.wheel_nominal import WheelNominal
from ..kinematics import CastorGeometry, CastorOdometry, angle_step, castor_rows, least_norm_rows
from ..params import ParameterError, RobotParams, check_positive
from .common import IdentificationError, ProtocolReader, check_level

SPEEDS = (0.15, 0.35)   # m/s, the fastest wheel's rim speed in each run (a walk's range)
RAMP_TIME = 0.5         # s to reach the run's speed and to stop again
SETTLE = 2.0            # s at speed before the window: the castors swing round to the run's twist
WINDOW = 1.0            # s of the balance (I3)
CHUNK = 0.05            # s of encoder travel per speed sample (a count is 0.8 mm/s over it)
BANDWIDTH_HZ = 2.0      # w_c / 2 pi of the body-space position loop
ZETA = 1.0
VELOCITY_CUTOFF_HZ = 20.0
CONFIDENCE = 0.95
# m, m, rad: the loop's error at which the base is not following (twice the 0.021 m and 0.29 rad
# of the runs on uneven bases that followed)
MAX_LAG = (0.05, 0.05, 0.6)


def drive_runs(geometry: CastorGeometry) -> np.ndarray:
    """The runs' twists (k, 3): body (vx m/s, vy m/s, w rad/s), each scaled so that its fastest
    wheel rolls at 1 m/s with the castors trailing (module docstring's list)."""
    if not isinstance(geometry, CastorGeometry):
        raise ParameterError(field="geometry", value=geometry, rule="must be a CastorGeometry (castor drives)")
    r = np.asarray(geometry.positions, float)
    h = 0.5 * geometry.distance
    # the twelve directions as four triangles, each leg 120 deg from the last: the base comes back
    # to where a triangle began (through the directions in turn it wandered 6.8 m away), and no
    # leg reverses the castors (a castor reversed starts from its unstable, leading equilibrium)
    angles = np.radians([15.0 + 30.0 * k + 120.0 * leg for k in range(4) for leg in range(3)])
    twists = [(math.cos(a), math.sin(a), 0.0) for a in angles]
    centres = [np.zeros(2)] + [0.6 * p for p in r] + list(r)
    for centre in centres:
        for sense in (1.0, -1.0):  # a turn at w about ``centre``: v = w z x (0 - centre)
            twists.append((sense * centre[1], -sense * centre[0], sense))
    out = []
    for twist in np.array(twists):
        v_p = twist[:2] + twist[2] * np.column_stack([-r[:, 1], r[:, 0]])  # each pivot's velocity
        # trailing castors roll at sqrt(|v_p|^2 - (e w)^2) -+ h w (their axle centres do not slide)
        along = np.sqrt(np.maximum(np.sum(v_p**2, axis=1) - (geometry.offset * twist[2]) ** 2, 0.0))
        fastest = np.max(along + h * abs(twist[2]))
        out.append(twist / fastest)
    return np.array(out)


@dataclass(frozen=True)
class DriveIdentification:
    """(I3) fitted: per wheel (2N, left and right per drive) ``coulomb`` (N) and ``damping``
    (N s/m, the one shared value repeated), per drive ``bearing_coulomb`` (N m) and
    ``bearing_damping`` (N m s/rad, shared), each an :class:`~ropod.analysis.fit.Estimate` with
    its 95 % bounds; ``residual_std`` W; ``regressors`` (runs, 2 (2N) + 2N) each window's
    ``mean|s_w|`` (m/s), ``mean s_w^2`` (m^2/s^2), ``mean|beta_j'|`` (rad/s), ``mean beta_j'^2``
    (rad^2/s^2) and ``power`` (runs,) W its motors' mean power; ``geometry`` the drives'."""

    coulomb: tuple[Estimate, ...]
    damping: tuple[Estimate, ...]
    bearing_coulomb: tuple[Estimate, ...]
    bearing_damping: tuple[Estimate, ...]
    residual_std: float
    regressors: np.ndarray
    power: np.ndarray
    geometry: CastorGeometry

    @property
    def runs(self) -> int:
        return len(self.power)

    def as_dict(self) -> dict:
        """Plain numbers (JSON): per wheel and per drive each estimate's value and 95 % bounds."""
        def est(e):
            return {"value": e.value, "lower": e.lower, "upper": e.upper}
        n = self.geometry.n_drives
        return {"wheels": [{"drive": j // 2, "side": ("left", "right")[j % 2], "coulomb_N": est(self.coulomb[j])}
                           for j in range(2 * n)],
                "damping_N_s_per_m": est(self.damping[0]),
                "bearings": [{"drive": j, "coulomb_N_m": est(self.bearing_coulomb[j])} for j in range(n)],
                "bearing_damping_N_m_s_per_rad": est(self.bearing_damping[0]),
                "residual_W": self.residual_std, "runs": self.runs}

    def nominal(self, bound: str = "lower", **kwargs) -> WheelNominal:
        """The controller's per-wheel model (:class:`WheelNominal` on the castor geometry): each
        wheel at its lower 95 % bound (the thesis's choice for Table III, real >= nominal) or its
        ``"value"``; negative lower bounds clipped to 0; kwargs go to WheelNominal."""
        if bound not in ("lower", "value"):
            raise ParameterError(field="bound", value=bound, rule="must be 'lower' or 'value'")

        def pick(e):
            return max(0.0, e.lower if bound == "lower" else e.value)
        return WheelNominal(coulomb=tuple(pick(e) for e in self.coulomb),
                            damping=tuple(pick(e) for e in self.damping), geometry=self.geometry, **kwargs)


def fit_drives(regressors, power, geometry: CastorGeometry) -> DriveIdentification:
    """Least squares of (I3) over the windows: ``regressors`` (runs, 2 (2N) + 2N) and ``power``
    (runs,) W as :class:`DriveIdentification` holds them; the viscous parts shared (module
    docstring), 95 % bounds from the residual (t-distribution). Raises ParameterError when
    the runs cannot separate the terms."""
    n_w, n_d = geometry.n_wheels, geometry.n_drives
    regressors = np.asarray(regressors, dtype=float)
    power = np.asarray(power, dtype=float)
    if regressors.ndim != 2 or regressors.shape[1] != 2 * n_w + 2 * n_d or power.shape != regressors.shape[:1]:
        raise ParameterError(field="regressors", value=regressors.shape,
                             rule=f"must be (runs, {2 * n_w + 2 * n_d}) with one power per run")
    design = np.column_stack([regressors[:, :n_w], regressors[:, n_w:2 * n_w].sum(axis=1),
                              regressors[:, 2 * n_w:2 * n_w + n_d], regressors[:, 2 * n_w + n_d:].sum(axis=1)])
    k = design.shape[1]
    dof = design.shape[0] - k
    rank = np.linalg.matrix_rank(design)
    if rank < k or dof < 1:
        raise ParameterError(field="geometry", value=geometry,
                             rule=f"its runs ({design.shape[0]}) must separate the {n_w} wheels' and {n_d} "
                                  f"bearings' {k} friction terms (design of rank {rank})")
    scale = np.linalg.norm(design, axis=0)  # columns of W/(m/s) and W/(m^2/s^2): equilibrate them
    theta_s, *_ = np.linalg.lstsq(design / scale, power, rcond=None)
    theta = theta_s / scale
    residual_std = float(np.sqrt(np.sum((power - design @ theta) ** 2) / dof))
    covariance = residual_std**2 * np.linalg.inv(design.T @ design)
    t = stats.t.ppf(0.5 + CONFIDENCE / 2.0, dof)
    se = np.sqrt(np.diag(covariance))
    est = [Estimate(float(v), float(v - t * s), float(v + t * s)) for v, s in zip(theta, se)]
    return DriveIdentification(tuple(est[:n_w]), (est[n_w],) * n_w, tuple(est[n_w + 1:n_w + 1 + n_d]),
                               (est[-1],) * n_d, residual_std, regressors, power, geometry)


def identify_drives_on(base, *, speeds=SPEEDS, mass_guess: RobotParams | None = None, pace=None, level=None,
                       progress=None) -> DriveIdentification:
    """(I3)'s procedure through the drive protocol of a castor base (``read()`` wheel angles,
    ``read_pivots()``, ``write(wheel forces)``, ``enable()``, ``disable()``, ``dt``, ``geometry``
    a :class:`CastorGeometry`): a :class:`ropod.sim.contact_base.ContactWheelBase` or a robot's.

    speeds: the fastest wheel's rim speed per run (m/s, >= 2 distinct, > 0); mass_guess: the
    position loop's masses (x, y kg; yaw kg m^2; default the base's order, 40 kg and 1 kg m^2:
    only its transients depend on them); pace: called before each read (a robot's clock wait;
    None for a simulated base); level: the IMU's level calibration where the base has one
    (the floor checked level first, :func:`ropod.identify.common.check_level`); progress:
    called with (twist, twists) after each twist's runs (both speeds). The base is enabled for the procedure and left
    disabled, with a zero write, whatever happens. A sample whose time does not advance, a
    failed read or a non-finite encoder aborts with :class:`IdentificationError`, and so does
    a base that does not follow its reference (more than :data:`MAX_LAG` behind: blocked, or a
    drive that does not answer its force). 60 runs of 4 s on the default drives (4 min).
    The balance takes the commanded forces as the motors' (the runs need 2-10 N a wheel): a
    drive that limits its force below them, and still follows, biases its wheels' levels.
    """
    geometry = getattr(base, "geometry", None)
    if not isinstance(geometry, CastorGeometry) or not callable(getattr(base, "read_pivots", None)):
        raise ParameterError(field="base", value=base,
                             rule="must be a castor base: a CastorGeometry and read_pivots() (pivot encoders)")
    speeds = np.asarray(speeds, dtype=float)
    if speeds.ndim != 1 or len(np.unique(speeds)) < 2 or not np.all(speeds > 0.0) or not np.all(np.isfinite(speeds)):
        raise ParameterError(field="speeds", value=speeds.tolist(),
                             rule="need >= 2 distinct finite rim speeds > 0 (m/s)")
    dt = check_positive("base.dt", base.dt)
    masses = np.array([40.0, 40.0, 1.0]) if mass_guess is None else np.array(
        [mass_guess.x.mass, mass_guess.y.mass, mass_guess.phi.mass])
    w_c = 2.0 * math.pi * BANDWIDTH_HZ
    kp, kd = masses * w_c**2, 2.0 * ZETA * masses * w_c
    pole = math.exp(-2.0 * math.pi * VELOCITY_CUTOFF_HZ * dt)
    n_ramp, n_settle, n_window, n_chunk = (max(1, int(round(t / dt))) for t in (RAMP_TIME, SETTLE, WINDOW, CHUNK))
    n_window -= n_window % n_chunk
    n_w, n_d = geometry.n_wheels, geometry.n_drives
    radius = geometry.wheel_radius
    positions = np.ascontiguousarray(geometry.positions, dtype=np.float64)
    odometry = CastorOdometry(geometry)
    J, split = np.zeros((n_w, 3)), np.zeros((n_w, 3))
    read = ProtocolReader(base, "drives", pace, pivots=True)

    def sample():
        _, angle, pivots = read()
        rim = radius * np.asarray(angle, dtype=np.float64)
        if rim.shape != (n_w,) or pivots.shape != (n_d,) or not (np.all(np.isfinite(rim))
                                                                 and np.all(np.isfinite(pivots))):
            raise IdentificationError("drives", f"the encoders read {n_w} wheel and {n_d} pivot angles, "
                                                f"finite: got {rim.tolist()} and {pivots.tolist()}")
        return rim, pivots, odometry.update(angle, pivots).copy()

    def run(twist, speed, state):
        rim, pivots, x = state
        ref, prev, vel = x.copy(), x.copy(), np.zeros(3)
        n_hold = n_settle + n_window
        power = 0.0
        chunk_rim, chunk_pivots = rim.copy(), pivots.copy()
        rows = np.zeros(2 * n_w + 2 * n_d)
        for k in range(2 * n_ramp + n_hold):
            level_k = min(1.0, (k + 1) / n_ramp, max(0.0, (2 * n_ramp + n_hold - k - 1) / n_ramp))
            nu_ref = twist * speed * level_k
            vel = pole * vel + (1.0 - pole) * (x - prev) / dt
            ref += nu_ref * dt
            lag = ref - x
            if np.any(np.abs(lag) > MAX_LAG):
                raise IdentificationError("drives", f"the base does not follow its reference: {lag[0]:.3f} m, "
                                                    f"{lag[1]:.3f} m, {lag[2]:.3f} rad behind (limit {MAX_LAG}; "
                                                    "blocked, or a drive not answering its force)")
            wrench = kp * lag + kd * (nu_ref - vel)
            castor_rows(positions, pivots, geometry.distance, geometry.offset, J)
            least_norm_rows(J, split)
            f = split @ wrench
            base.write(f)
            prev = x
            rim_next, pivots_next, x = sample()
            j = k + 1 - n_ramp - n_settle  # the sample's index in the window (0: its start)
            if 0 < j <= n_window:
                power += float(f @ (rim_next - rim))
            if 0 <= j <= n_window and j % n_chunk == 0:
                if j:
                    step_rim = rim_next - chunk_rim
                    step_pivots = angle_step(pivots_next, chunk_pivots)  # (an encoder may wrap at +-pi)
                    rows[:n_w] += np.abs(step_rim)
                    rows[n_w:2 * n_w] += step_rim**2 / (n_chunk * dt)
                    rows[2 * n_w:2 * n_w + n_d] += np.abs(step_pivots)
                    rows[2 * n_w + n_d:] += step_pivots**2 / (n_chunk * dt)
                chunk_rim[:], chunk_pivots[:] = rim_next, pivots_next
            rim, pivots = rim_next, pivots_next
        T = n_window * dt
        return rows / T, power / T, (rim, pivots, x)

    check_level(base, "drives", level)
    runs = drive_runs(geometry)
    design, power = [], []
    base.enable()
    try:
        state = sample()
        for i, twist in enumerate(runs):
            for speed in sorted(speeds, reverse=True):  # the faster first: it swings the castors round
                row, p, state = run(twist, float(speed), state)
                design.append(row)
                power.append(p)
            if progress is not None:
                progress(i + 1, len(runs))
    finally:
        try:
            base.write(np.zeros(n_w))
        finally:
            base.disable()
    return fit_drives(np.array(design), np.array(power), geometry)


__all__ = ["DriveIdentification", "SPEEDS", "drive_runs", "fit_drives", "identify_drives_on"]
