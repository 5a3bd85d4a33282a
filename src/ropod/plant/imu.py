"""An inertial measurement unit on the base: 3-axis accelerometer and gyro at the control rate.

The base's floor may be inclined (a ramp). Gravity then has a component in the
floor plane that the wheels feel as a push; the encoders cannot tell it from a
person's. An accelerometer can: at rest it reads the *specific force*
``f = a - g`` (the reaction of the floor, +g along the normal on the level), so
its in-plane part is gravity's, with the base's own acceleration added when it
moves.

Frames (REP-103): the body frame ``base_link`` has x forward, y left, z along
the floor normal, up. The IMU is mounted at the base's centre, axes aligned
with ``base_link`` (a mounting tilt is indistinguishable from an accelerometer
offset; the level-floor calibration of :mod:`ropod.control.slope` removes both).

A floor of slope ``theta`` whose steepest descent points along the world
azimuth ``downhill`` (rad, from the world x axis) gives, for a base with
heading ``phi``, gravity in the body frame

    g_b = g (sin(theta) cos(psi), sin(theta) sin(psi), -cos(theta)),  psi = downhill - phi

(:func:`floor_gravity`), and the accelerometer reads ``f = a_b - g_b``, with
``a_b`` the body-frame acceleration of the IMU: ``(v'x - w vy, v'y + w vx, 0)``
on a floor of constant slope, for body velocity ``v`` and yaw rate ``w``
(:func:`specific_force`). The gyro reads the body rate ``(0, 0, w)`` there.

Sensor errors per axis, the usual MEMS model (IEEE Std 952 / 1293 terms, as
Kalibr's IMU noise model uses them):

* white noise of density ``N`` (units/sqrt(Hz)): a sample at period ``dt``
  carries ``N / sqrt(dt)`` of standard deviation (the density integrated over
  the sample period, ``sigma_d = sigma_c / sqrt(dt)``);
* a turn-on bias drawn once per run (standard deviation ``bias_std``) that
  then walks: ``b_{k+1} = b_k + B sqrt(dt) n_k`` with random-walk density
  ``B`` (units sqrt(Hz), i.e. units/sqrt(s));
* saturation at the full-scale range and a 16-bit output over that range.

The default part, :data:`ICM_42688_P`, takes its figures from the TDK
InvenSense ICM-42688-P data sheet (DS-000347): accelerometer noise spectral
density 70 ug/sqrt(Hz), zero-g offset +-20 mg; gyroscope rate noise spectral
density 0.0028 dps/sqrt(Hz), zero-rate offset +-0.5 dps; full scale +-16 g and
+-2000 dps (the ranges chosen here: +-4 g, +-250 dps, enough for a pushed base
and finer in resolution). The data sheet gives no bias random walk; the
figures used (``1e-4 m/s^2/sqrt(s)``, ``1e-5 rad/s/sqrt(s)``) are of the order
Allan-variance measurements of consumer MEMS parts show, and make the walk
over a minute (8e-4 m/s^2, 0.005 deg of apparent slope) small beside the
turn-on offset, which is what the level calibration is for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import STANDARD_GRAVITY, ParameterError, check_nonnegative, check_positive

_MILLI_G = 1e-3 * STANDARD_GRAVITY
_DPS = math.pi / 180.0


@dataclass(frozen=True)
class ImuSpec:
    """A MEMS IMU's error figures, per axis (SI units).

    accel_noise_density: white noise of the accelerometer, m/s^2/sqrt(Hz).
    accel_bias_std: turn-on offset, standard deviation per axis, m/s^2.
    accel_bias_walk: bias random walk, m/s^2/sqrt(s).
    accel_range: full scale, +- m/s^2 (the output saturates there).
    gyro_noise_density: rad/s/sqrt(Hz). gyro_bias_std: rad/s.
    gyro_bias_walk: rad/s/sqrt(s). gyro_range: +- rad/s.
    bits: output word length over the full scale (16 for the part below).
    """

    accel_noise_density: float
    accel_bias_std: float
    accel_bias_walk: float
    accel_range: float
    gyro_noise_density: float
    gyro_bias_std: float
    gyro_bias_walk: float
    gyro_range: float
    bits: int = 16

    def __post_init__(self) -> None:
        for name in ("accel_noise_density", "accel_bias_std", "accel_bias_walk",
                     "gyro_noise_density", "gyro_bias_std", "gyro_bias_walk"):
            check_nonnegative(name, getattr(self, name))
        check_positive("accel_range", self.accel_range)
        check_positive("gyro_range", self.gyro_range)
        if self.accel_range < 1.5 * STANDARD_GRAVITY:
            # the reading at rest is g along the normal: a smaller range clips it
            raise ParameterError(field="accel_range", value=self.accel_range,
                                 rule=f"must be >= 1.5 g ({1.5 * STANDARD_GRAVITY:.2f} m/s^2)")
        if isinstance(self.bits, bool) or not isinstance(self.bits, (int, np.integer)) or not 8 <= self.bits <= 32:
            raise ParameterError(field="bits", value=self.bits, rule="must be an integer in 8..32")

    def lsb(self) -> tuple[float, float]:
        """One output count (accelerometer m/s^2, gyro rad/s): the full scale over 2^(bits-1)."""
        half = float(2 ** (self.bits - 1))
        return self.accel_range / half, self.gyro_range / half


# TDK InvenSense ICM-42688-P (data sheet DS-000347): see the module docstring.
ICM_42688_P = ImuSpec(
    accel_noise_density=70e-6 * STANDARD_GRAVITY,   # 70 ug/sqrt(Hz)
    accel_bias_std=20.0 * _MILLI_G,                  # +-20 mg zero-g offset
    accel_bias_walk=1e-4,
    accel_range=4.0 * STANDARD_GRAVITY,
    gyro_noise_density=0.0028 * _DPS,                # 0.0028 dps/sqrt(Hz)
    gyro_bias_std=0.5 * _DPS,                        # +-0.5 dps zero-rate offset
    gyro_bias_walk=1e-5,
    gyro_range=250.0 * _DPS,
)


def floor_gravity(slope, downhill, heading) -> np.ndarray:
    """Gravity in the body frame (m/s^2), shape (..., 3), of a base on an inclined floor.

    slope: the floor's inclination (rad, 0 is level). downhill: world azimuth of
    its steepest descent (rad). heading: the base's yaw in the world (rad).
    Arrays broadcast (a slope map along a path is an array of slopes).
    """
    slope, downhill, heading = np.broadcast_arrays(np.asarray(slope, float), np.asarray(downhill, float),
                                                   np.asarray(heading, float))
    psi = downhill - heading
    return STANDARD_GRAVITY * np.stack(
        [np.sin(slope) * np.cos(psi), np.sin(slope) * np.sin(psi), -np.cos(slope)], axis=-1)


def specific_force(velocity, acceleration, gravity) -> np.ndarray:
    """What an ideal accelerometer at the centre reads (m/s^2), shape (..., 3).

    velocity: body twist samples (..., 3) (m/s, m/s, rad/s), one (3,) or many (n, 3);
    acceleration: its time derivative, the same shape (m/s^2, m/s^2, rad/s^2);
    gravity: body-frame gravity (..., 3) or (3,), from :func:`floor_gravity`. The body
    frame turns with the base, so the IMU's acceleration has the transport terms
    ``(v'x - w vy, v'y + w vx)``.
    """
    v = np.asarray(velocity, float)
    a = np.asarray(acceleration, float)
    g = np.asarray(gravity, float)
    w = v[..., 2]
    out = np.empty(np.broadcast_shapes(v.shape, g.shape))
    out[..., 0] = a[..., 0] - w * v[..., 1] - g[..., 0]
    out[..., 1] = a[..., 1] + w * v[..., 0] - g[..., 1]
    out[..., 2] = -g[..., 2]
    return out


@dataclass(frozen=True)
class Imu:
    """A seeded IMU of part ``spec``: turns true signals into what the part reports."""

    spec: ImuSpec = ICM_42688_P
    seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ParameterError(field="seed", value=self.seed, rule="must be an integer >= 0")

    def sample(self, specific_force, rate, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Accelerometer (n, 3) m/s^2 and gyro (n, 3) rad/s readings of true (n, 3) signals at period ``dt`` (s)."""
        f = np.asarray(specific_force, float)
        w = np.asarray(rate, float)
        if f.ndim != 2 or f.shape[1] != 3 or w.shape != f.shape:
            raise ParameterError(field="specific_force, rate", value=(f.shape, w.shape),
                                 rule="must both have shape (n, 3)")
        if not (np.isfinite(f).all() and np.isfinite(w).all()):
            raise ParameterError(field="specific_force, rate", value="non-finite samples", rule="must be finite")
        errors = self.errors(len(f), dt)
        return self.word(f, w, errors)

    def errors(self, n: int, dt: float) -> tuple[np.ndarray, ...]:
        """The part's errors over ``n`` samples at period ``dt`` (s), drawn ahead of the signals
        they corrupt (a closed loop reads sample by sample): accelerometer bias and noise, gyro
        bias and noise, each (n, 3) (m/s^2, rad/s). The same draws as :meth:`sample`'s."""
        dt = check_positive("dt", dt)
        rng = np.random.default_rng(self.seed)
        s = self.spec
        accel = self._draw(rng, n, dt, s.accel_noise_density, s.accel_bias_std, s.accel_bias_walk)
        gyro = self._draw(rng, n, dt, s.gyro_noise_density, s.gyro_bias_std, s.gyro_bias_walk)
        return (*accel, *gyro)

    def word(self, specific_force, rate, errors) -> tuple[np.ndarray, np.ndarray]:
        """The part's output words for true signals (n, 3) or (3,) and their :meth:`errors` rows."""
        lsb_a, lsb_w = self.spec.lsb()
        return (self._quantise(specific_force, errors[0], errors[1], self.spec.accel_range, lsb_a),
                self._quantise(rate, errors[2], errors[3], self.spec.gyro_range, lsb_w))

    @staticmethod
    def _draw(rng, n, dt, density, bias_std, walk, start=None) -> tuple[np.ndarray, np.ndarray]:
        """Bias (the turn-on offset, or ``start``: the last bias of a block before, plus the walk)
        and white noise, (n, 3) each."""
        first = bias_std * rng.standard_normal(3) if start is None else start
        bias = first + np.cumsum(walk * math.sqrt(dt) * rng.standard_normal((n, 3)), axis=0)
        return bias, density / math.sqrt(dt) * rng.standard_normal((n, 3))

    @staticmethod
    def _quantise(truth, bias, noise, full_scale, lsb) -> np.ndarray:
        reading = truth + bias + noise
        # the output word: counts of one lsb, clipped to the full scale (saturation)
        return np.clip(lsb * np.round(reading / lsb), -full_scale, full_scale)


class ImuStream:
    """The part's readings period by period over a run of open length (a simulated base's IMU).

    The errors are drawn in blocks of ``block`` periods from the part's seed; the bias walks on
    across blocks. :meth:`read` turns one period's true specific force (3,) and body rate (3,)
    into the part's words: the channels a controller takes, accelerometer x, y, z (m/s^2) and
    gyro z (rad/s).
    """

    def __init__(self, imu: Imu, dt: float, block: int = 1000):
        self.imu, self.dt, self.block = imu, check_positive("dt", dt), int(block)
        self._rng = np.random.default_rng(imu.seed)
        self._bias = None
        self._k = 0
        self._draw()

    def _draw(self) -> None:
        s = self.imu.spec
        last = (None, None) if self._bias is None else self._bias
        accel = Imu._draw(self._rng, self.block, self.dt, s.accel_noise_density, s.accel_bias_std,
                          s.accel_bias_walk, last[0])
        gyro = Imu._draw(self._rng, self.block, self.dt, s.gyro_noise_density, s.gyro_bias_std,
                         s.gyro_bias_walk, last[1])
        self._bias = (accel[0][-1], gyro[0][-1])
        self._errors = (*accel, *gyro)

    def read(self, specific_force, rate) -> np.ndarray:
        """This period's reading (4,): accelerometer x, y, z (m/s^2), gyro z (rad/s)."""
        i = self._k % self.block
        accel, gyro = self.imu.word(np.asarray(specific_force, float), np.asarray(rate, float),
                                    tuple(e[i] for e in self._errors))
        self._k += 1
        if self._k % self.block == 0:
            self._draw()
        return np.array([accel[0], accel[1], accel[2], gyro[2]])
