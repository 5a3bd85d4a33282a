"""The floor's slope from the IMU and the encoders: gravity told apart from the base's own motion.

On an inclined floor the wheels feel gravity's in-plane part as a push. The
accelerometer reads the specific force ``f = a_b - g_b`` (as :mod:`ropod.plant.imu` models it),
the encoders give the base's own acceleration ``a_b``; their difference is
gravity in the body frame, and no push enters it (a push accelerates the base,
which both sensors see alike):

    g_b = a_b - f,   a_b = (v'x - w vy, v'y + w vx, 0)

with ``v`` the encoders' body velocity and ``w`` the gyro's yaw rate (the body
frame turns with the base). The encoders' acceleration is a second difference
of quantised positions (one count at 1 kHz is 46 m/s^2 of second difference),
so both sides pass the same low-pass Q_s, three first-order stages of time
constant ``tau`` (critically damped): ``Q_s(s) a_b - Q_s(s) f``. Three stages,
because the encoder side's noise after a second derivative is white in
acceleration times ``s^2``: two stages leave it unbounded in bandwidth, three
bound it. The same Q_s on both sides keeps the two in step, so the base's
acceleration cancels at every frequency Q_s passes, not only in steady state.

The step response of Q_s reaches 1 - e^-x (1 + x + x^2/2); a 4.8 deg ramp
entered at once is read within 0.5 deg (89.6 %) after x = 5.10 time
constants: ``tau`` = 0.05 s gives 0.26 s.

Slope and direction: ``theta = atan2(|g_xy|, -g_z)``, downhill in the body frame
``atan2(g_y, g_x)``; the planar gravity ``g_xy`` (m/s^2) is what a
compensation multiplies by the mass.

Calibration on the level (:func:`level_calibration`): at rest on a level floor
the accelerometer must read ``(0, 0, g)``; its mean reading minus that is its
offset plus the mounting tilt (the two cannot be told apart and need not be),
and the gyro's mean is its zero-rate offset. The ICM-42688-P's +-20 mg offset
alone would read as 1.1 deg of slope: the calibration is not optional.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit_inline, njit_kernel
from ..params import STANDARD_GRAVITY, ParameterError, check_positive
from .records import records

DEFAULT_TIME_CONSTANT = 0.05  # s, tau of each of Q_s's three stages (a ramp is read in 0.26 s, above)

SLOPE_PARAMS = np.dtype([
    ("tau", np.float64),                  # time constant of each stage of Q_s (s)
    ("accel_offset", np.float64, (3,)),   # accelerometer offset + mounting tilt, body frame (m/s^2)
    ("gyro_offset", np.float64, (3,)),    # gyro zero-rate offset (rad/s)
], align=True)

SLOPE_STATE = np.dtype([
    ("started", np.int64),                # 0 until the first sample has set the filters
    ("last_position", np.float64, (3,)),  # encoder body positions of the last sample (m, m, rad)
    ("velocity", np.float64, (2, 3)),     # Q_s's first two stages on the encoder velocity (m/s, m/s, rad/s)
    ("velocity_prev", np.float64, (3,)),  # the second stage one sample ago
    ("acceleration", np.float64, (2,)),   # third stage: the base's own acceleration a_b, x, y (m/s^2)
    ("force", np.float64, (3, 3)),        # Q_s's three stages on the specific force (m/s^2)
    ("gravity", np.float64, (3,)),        # output: body-frame gravity Q_s g_b (m/s^2)
    ("slope", np.float64),                # output: the floor's inclination (rad)
    ("downhill", np.float64),             # output: steepest descent in the body frame (rad from x)
], align=True)


@njit_inline
def _stage(y, u, a):
    """One first-order stage, exact for a held input: y <- a y + (1 - a) u, a = exp(-dt/tau)."""
    return a * y + (1.0 - a) * u


@njit_inline
def _start(p, s, position, accel):
    """The filters at rest on the first sample's reading: no transient from zero."""
    for i in range(3):
        s.last_position[i] = position[i]
        s.velocity[0, i] = 0.0
        s.velocity[1, i] = 0.0
        s.velocity_prev[i] = 0.0
        for k in range(3):
            s.force[k, i] = accel[i] - p.accel_offset[i]
    s.acceleration[0] = 0.0
    s.acceleration[1] = 0.0
    s.started = 1


@njit_inline
def slope_step(p, s, position, accel, gyro_z, dt):
    """One sample: encoder body positions (m, m, rad), accelerometer (m/s^2, 3), gyro z (rad/s), period (s).

    Writes ``s.gravity``, ``s.slope``, ``s.downhill``; returns the slope (rad).
    """
    if s.started == 0:
        _start(p, s, position, accel)
    a = math.exp(-dt / p.tau)
    for i in range(3):
        s.velocity_prev[i] = s.velocity[1, i]
        v = (position[i] - s.last_position[i]) / dt
        s.last_position[i] = position[i]
        s.velocity[0, i] = _stage(s.velocity[0, i], v, a)
        s.velocity[1, i] = _stage(s.velocity[1, i], s.velocity[0, i], a)
        s.force[0, i] = _stage(s.force[0, i], accel[i] - p.accel_offset[i], a)
        s.force[1, i] = _stage(s.force[1, i], s.force[0, i], a)
        s.force[2, i] = _stage(s.force[2, i], s.force[1, i], a)
    w = gyro_z - p.gyro_offset[2]
    vx, vy = s.velocity[1, 0], s.velocity[1, 1]
    ax = (vx - s.velocity_prev[0]) / dt - w * vy
    ay = (vy - s.velocity_prev[1]) / dt + w * vx
    s.acceleration[0] = _stage(s.acceleration[0], ax, a)
    s.acceleration[1] = _stage(s.acceleration[1], ay, a)
    s.gravity[0] = s.acceleration[0] - s.force[2, 0]
    s.gravity[1] = s.acceleration[1] - s.force[2, 1]
    s.gravity[2] = -s.force[2, 2]
    planar = math.hypot(s.gravity[0], s.gravity[1])
    s.slope = math.atan2(planar, -s.gravity[2])
    s.downhill = math.atan2(s.gravity[1], s.gravity[0])
    return s.slope


@njit_kernel
def _run(P, S, positions, accels, gyro_z, dt, out):
    p, s = P[0], S[0]
    for k in range(positions.shape[0]):
        slope_step(p, s, positions[k], accels[k], gyro_z[k], dt)
        out[k, 0] = s.gravity[0]
        out[k, 1] = s.gravity[1]
        out[k, 2] = s.gravity[2]
        out[k, 3] = s.slope
        out[k, 4] = s.downhill


class SlopeEstimator:
    """The slope estimate of a base, sample by sample or over a recording.

    tau: time constant of each of Q_s's three stages (s). accel_offset,
    gyro_offset: from :func:`level_calibration` (m/s^2, rad/s; body frame).
    """

    def __init__(self, tau: float = DEFAULT_TIME_CONSTANT, accel_offset=(0.0, 0.0, 0.0),
                 gyro_offset=(0.0, 0.0, 0.0)):
        self.params = records(SLOPE_PARAMS, 1)
        self.params[0].tau = check_positive("tau", tau)
        for name, value in (("accel_offset", accel_offset), ("gyro_offset", gyro_offset)):
            vector = np.asarray(value, float)
            if vector.shape != (3,) or not np.isfinite(vector).all():
                raise ParameterError(field=name, value=value, rule="must be three finite numbers (body x, y, z)")
            self.params[0][name] = vector
        self.state = records(SLOPE_STATE, 1)

    def reset(self) -> None:
        self.state[0] = np.zeros((), SLOPE_STATE)

    def run(self, positions, accels, gyro_z, dt: float) -> np.ndarray:
        """Estimates (n, 5): body gravity x, y, z (m/s^2), slope (rad), downhill (rad, body frame).

        positions: encoder body positions (n, 3) (m, m, rad); accels: accelerometer
        readings (n, 3) (m/s^2); gyro_z: yaw rate readings (n,) (rad/s); dt: period (s).
        Continues from the state the last call left.
        """
        dt = check_positive("dt", dt)
        positions = np.ascontiguousarray(positions, float)
        accels = np.ascontiguousarray(accels, float)
        gyro_z = np.ascontiguousarray(gyro_z, float)
        n = len(positions)
        if positions.shape != (n, 3) or accels.shape != (n, 3) or gyro_z.shape != (n,):
            raise ParameterError(field="positions, accels, gyro_z", value=(positions.shape, accels.shape,
                                 gyro_z.shape), rule="must have shapes (n, 3), (n, 3), (n,)")
        out = np.empty((n, 5))
        _run(self.params, self.state, positions, accels, gyro_z, dt, out)
        return out


def level_calibration(accels, gyros) -> tuple[np.ndarray, np.ndarray]:
    """Offsets (accelerometer m/s^2, gyro rad/s) from readings (n, 3) at rest on a level floor.

    The accelerometer's mean minus (0, 0, g), the gyro's mean. Refuses readings
    that are not at rest on the level: a mean whose norm is not g within 5 %
    (a part far off its specification, or the base not standing).
    """
    accels = np.asarray(accels, float)
    gyros = np.asarray(gyros, float)
    if accels.ndim != 2 or accels.shape[1] != 3 or len(accels) < 100 or gyros.shape != accels.shape:
        raise ParameterError(field="accels, gyros", value=(accels.shape, gyros.shape),
                             rule="must both be (n, 3) with n >= 100 samples at rest")
    mean = accels.mean(axis=0)
    norm = float(np.linalg.norm(mean))
    if abs(norm - STANDARD_GRAVITY) > 0.05 * STANDARD_GRAVITY:
        raise ParameterError(field="accels", value=f"|mean| {norm:.3f} m/s^2",
                             rule=f"must be g = {STANDARD_GRAVITY} m/s^2 within 5 % at rest")
    return mean - np.array([0.0, 0.0, STANDARD_GRAVITY]), gyros.mean(axis=0)


__all__ = ["DEFAULT_TIME_CONSTANT", "SLOPE_PARAMS", "SLOPE_STATE", "SlopeEstimator", "level_calibration",
           "slope_step"]
