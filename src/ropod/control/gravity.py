"""Gravity on a slope as a known input: the slope estimate times the nominal mass.

The thesis's observer counts every force it does not know as the person's push,
gravity on a ramp too (its conclusion). With an IMU the controller knows it: the
slope estimate of :mod:`ropod.control.slope` gives the body-frame gravity
``g_b`` apart from the base's own acceleration and from any push, and the
nominal model (quick mass ID with the load) gives the mass it acts on. Its
wrench

    G_hat = (M_n,x g_b,x, M_n,y g_b,y, 0)

enters the controller period (control/step.py) twice: as a known input of the
observer, ``F_in = F_motor + G_hat``, so that ``F_hat`` is the person alone, and
as a feed-forward, the motors' wrench ``F_law - G_hat``, so that the motors hold
the base against gravity whatever the law and the aid. The person then feels
the level's dynamics. A nominal mass that is wrong by ``dM`` leaves
``dM g_b`` unheld; the observer sees that residual as a constant push, and the
base answers it as it would a hand of that force (no runaway: the felt damping
and friction bound the speed). The yaw torque of a load whose centre of mass is
off the base's centre is not in ``G_hat`` (the nominal model has no centre of
mass): it is felt as a steady twist.

The IMU's sample is judged before it is used (:func:`imu_fault`): a NaN, a
reading at the part's full scale (saturated: the true value is unknown) or a
reading repeated bit for bit for ``frozen_periods`` periods (a MEMS part's noise
is many output counts; a frozen word is a dead bus or a hung part) enters the
safe state with its reason, as a missing sample does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit_inline, njit_kernel
from ..params import STANDARD_GRAVITY, ParameterError, check_positive
from .faults import Fault
from .records import records
from .slope import DEFAULT_TIME_CONSTANT, SLOPE_PARAMS, SLOPE_STATE, level_calibration, slope_step
from .step import step_fault

# an IMU sample the controller takes: accelerometer x, y, z (m/s^2), gyro z (rad/s)
IMU_SAMPLE = 4

IMU_CHECK = np.dtype([
    ("accel_range", np.float64),          # the accelerometer's full scale (m/s^2): a reading at it is saturated
    ("gyro_range", np.float64),           # the gyro's (rad/s)
    ("frozen_periods", np.int64),         # this many identical samples in a row: frozen
    ("last", np.float64, (IMU_SAMPLE,)),  # the last sample
    ("repeats", np.int64),                # how many samples in a row equalled the one before
], align=True)


@dataclass(frozen=True)
class SlopeCompensation:
    """Gravity compensation from an IMU at the base's centre, axes along ``base_link``.

    tau: time constant of each stage of the slope estimate's low-pass (s).
    accel_offset, gyro_offset: the level calibration's offsets (m/s^2, rad/s, body
        frame; :func:`ropod.control.slope.level_calibration`, at rest on a level floor).
    accel_range, gyro_range: the part's full scale (m/s^2, rad/s; the TDK ICM-42688-P at
        +-4 g and +-250 dps by default): a reading at it is saturated.
    frozen_periods: identical samples in a row that mean a frozen IMU (20: 20 ms at 1 kHz;
        the part's noise is 18 output counts rms, so a live part repeats a reading on all four
        channels with a probability of about 1e-6 per period, twenty in a row never).
    brake_slope: steeper than this (rad; 1 deg), the safe state is braked, not free wheels: the
        controller's ``brake`` output asks for the brake whenever it is not in control.
    hold_time: gravity the wheels' limits leave unheld, more than the nominal friction holds,
        for this long (s) trips the safe state (``SLOPE_TOO_STEEP``): braked.
    """

    tau: float = DEFAULT_TIME_CONSTANT
    accel_offset: tuple = (0.0, 0.0, 0.0)
    gyro_offset: tuple = (0.0, 0.0, 0.0)
    accel_range: float = 4.0 * STANDARD_GRAVITY
    gyro_range: float = math.radians(250.0)
    frozen_periods: int = 20
    brake_slope: float = math.radians(1.0)
    hold_time: float = 0.05

    def __post_init__(self) -> None:
        for name in ("tau", "accel_range", "gyro_range", "brake_slope", "hold_time"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        for name in ("accel_offset", "gyro_offset"):
            vector = np.asarray(getattr(self, name), dtype=float) if _numbers(getattr(self, name)) else None
            if vector is None or vector.shape != (3,) or not np.isfinite(vector).all():
                raise ParameterError(field=name, value=getattr(self, name),
                                     rule="must be three finite numbers (body x, y, z)")
            object.__setattr__(self, name, tuple(float(v) for v in vector))
        n = self.frozen_periods
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise ParameterError(field="frozen_periods", value=n, rule="must be an integer >= 2")

    @classmethod
    def calibrated(cls, accels, gyros, **settings) -> "SlopeCompensation":
        """The compensation with the offsets of readings (n, 3) at rest on a level floor
        (:func:`ropod.control.slope.level_calibration`: accelerometer m/s^2, gyro rad/s)."""
        accel_offset, gyro_offset = level_calibration(accels, gyros)
        return cls(accel_offset=tuple(accel_offset), gyro_offset=tuple(gyro_offset), **settings)

    def records(self) -> tuple[np.recarray, np.recarray, np.recarray]:
        """The estimator's parameters and state and the IMU check, (1,) records each."""
        p = records(SLOPE_PARAMS, 1)
        p[0].tau = self.tau
        p[0]["accel_offset"] = self.accel_offset
        p[0]["gyro_offset"] = self.gyro_offset
        check = records(IMU_CHECK, 1)
        check[0].accel_range = self.accel_range
        check[0].gyro_range = self.gyro_range
        check[0].frozen_periods = self.frozen_periods
        return p, records(SLOPE_STATE, 1), check


def _numbers(value) -> bool:
    try:
        return all(not isinstance(v, (bool, str, complex)) for v in value)
    except TypeError:
        return False


@njit_inline
def imu_fault(c, imu):
    """Fault of one IMU sample (accel x, y, z m/s^2, gyro z rad/s): NONE, or why it cannot be used."""
    if not (imu[0] - imu[0] + imu[1] - imu[1] + imu[2] - imu[2] + imu[3] - imu[3]) == 0.0:
        return Fault.IMU_NONFINITE
    if max(abs(imu[0]), abs(imu[1]), abs(imu[2])) >= c.accel_range or abs(imu[3]) >= c.gyro_range:
        return Fault.IMU_SATURATED
    same = imu[0] == c.last[0] and imu[1] == c.last[1] and imu[2] == c.last[2] and imu[3] == c.last[3]
    c.repeats = c.repeats + 1 if same else 0
    for k in range(IMU_SAMPLE):
        c.last[k] = imu[k]
    if c.repeats + 1 >= c.frozen_periods:
        return Fault.IMU_FROZEN
    return Fault.NONE


@njit_kernel
def gravity_update(SP, SS, C, P, S, t, position, imu, dt):
    """The slope estimate's period before the controller's: writes the controller state's gravity.

    SP, SS, C: the estimator's parameters and state and the IMU check ((1,) records);
    P, S: the controller's parameter and state records ((1,)); t (s), position (m, m, rad)
    as the controller takes them; imu: (IMU_SAMPLE,); dt: the control period (s), the step
    on a first sample. Returns a Fault (NONE: the estimate is written).
    """
    code = imu_fault(C[0], imu)
    if code != Fault.NONE:
        return code
    s = S[0]
    # a sample the controller will refuse (its check_sample names why) is not stepped: the
    # estimate stays the last trusted one, which the brake decision reads
    for i in range(3):
        if not math.isfinite(position[i]):
            return Fault.NONE
    if s.initialised:
        refused, dt = step_fault(P[0], s, t, position)
        if refused != Fault.NONE:
            return Fault.NONE
    slope_step(SP[0], SS[0], position, imu[:3], imu[3], dt)
    for i in range(2):
        s.gravity[i] = P[0].mass_nominal[i] * SS[0].gravity[i]
    s.gravity[2] = 0.0
    return Fault.NONE


def unheld_gravity(alloc_scale: float, gravity) -> float:
    """Gravity's planar force (N) the wheels' limits left unheld: the allocation scales the whole
    wrench ``F_law - G_hat`` by ``alloc_scale`` <= 1, so ``(1 - alloc_scale) |G_hat|`` of it is not applied."""
    return (1.0 - alloc_scale) * math.hypot(gravity[0], gravity[1])


__all__ = ["IMU_CHECK", "IMU_SAMPLE", "SlopeCompensation", "gravity_update", "imu_fault",
           "unheld_gravity"]
