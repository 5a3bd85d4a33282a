"""The base a procedure (or, later, a runtime) talks to: the whole hardware contract.

A holonomic base offers exactly what the thesis's TURTLE offers: encoder-derived
positions of the three body axes, and a force/torque it applies per axis. The
identification procedures (:mod:`ropod.identify`) use nothing else, so the same
code runs on the simulator (:class:`ropod.sim.base.SimulatedBase`) and on a
robot that implements this protocol.

Timing contract (one control period):

1. ``t, position = base.read()`` -- the sample at the start of the period;
2. ``base.write(force)`` -- the wrench applied *from now until the next write*
   (zero-order hold, as a motor amplifier applies it). On the simulator the
   write is also what advances time by one period ``dt``; on hardware the
   runtime's fixed-rate clock does.

Axes and units (REP-103, body frame ``base_link``, see :mod:`ropod.kinematics`):
index 0 = x (m, N), 1 = y (m, N), 2 = phi (rad, N m). Positions are the
integrals of the body twist as the encoders report them (quantised, noisy);
no velocity, acceleration or force is measured.

Safe state: zero force on every axis. Whoever drives the base writes zero
before giving up, whatever went wrong; ``disable()`` additionally switches
the drives off (a holonomic base on free wheels can always be pushed by hand).

A robot's drives speak wheels, not body axes: :class:`WheelBase` is the
protocol a user implements for a real base (wheel encoder angles with the
hardware's timestamp in, wheel forces out), and the runtime
(:mod:`ropod.runtime.runner`) maps it to the body axes through the base's
:class:`ropod.kinematics.OmniGeometry`. Drives commanded in current instead of
force are wrapped in :class:`CurrentDrive` (one force constant per wheel).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .params import ParameterError


@runtime_checkable
class Base(Protocol):
    """A holonomic base: read encoder positions, write a body wrench.

    Attributes:
        dt: control period in s (the time between two samples).

    A base never reveals its true mass, damping or friction: procedures have
    to measure them through :meth:`read` and :meth:`write`.
    """

    dt: float

    def read(self) -> tuple[float, np.ndarray]:
        """Sample at the start of this period.

        Returns ``(t, position)``: time in s (increasing by ``dt`` per period)
        and the encoder-derived body positions ``[x (m), y (m), phi (rad)]``
        as a new array of shape (3,).
        """
        ...

    def write(self, force) -> None:
        """Apply the body wrench ``[Fx (N), Fy (N), Mz (N m)]`` until the next write.

        Three finite values. The base may clip them to its actuator limits.
        Ignored (zero applied) while the base is disabled.
        """
        ...

    def enable(self) -> None:
        """Switch the drives on; writes take effect from now on."""
        ...

    def disable(self) -> None:
        """Switch the drives off: zero force from now on, writes are ignored."""
        ...


@runtime_checkable
class WheelBase(Protocol):
    """A holonomic base at the level of its drives: what a user implements for a robot.

    Attributes:
        dt: the hardware's sample period in s (the runtime runs at this rate).
        geometry: the wheel layout (:class:`ropod.kinematics.OmniGeometry`),
            which maps wheel angles to body positions and body wrenches to
            wheel forces.

    Timing contract: :meth:`read` returns the newest sample the hardware has
    (it does not wait); its timestamp comes from the hardware's clock and
    advances by ``dt`` per hardware period. Reading twice within one period
    returns the same sample again (same timestamp): the runtime counts that as
    a repeated sample, it is not an error of the base. :meth:`write` sets the
    wheel forces the drives hold until the next write; a drive that hears
    nothing for a while should fall back to zero on its own (a watchdog, about
    the runtime's drive timeout of 20 ms), because the runtime cannot write
    once it is gone. A missed period is normal: the runtime steps across it
    with the hardware's timestamps; only a gap beyond the drive timeout is a
    fault (:mod:`ropod.runtime.runner`).
    """

    dt: float
    geometry: object

    def read(self) -> tuple[float, np.ndarray]:
        """The newest sample: ``(t, wheel_angle)``, t in s on the hardware's clock and
        the encoder angle of every wheel in rad (positive = the wheel's drive
        direction of :class:`ropod.kinematics.OmniGeometry`), a new array.

        Raises ``TimeoutError`` or ``OSError`` if the hardware does not answer.
        """
        ...

    def write(self, wheel_force) -> None:
        """Hold these wheel forces (N along each drive direction, one per wheel) until the next write."""
        ...

    def enable(self) -> None:
        """Switch the drives on."""
        ...

    def disable(self) -> None:
        """Switch the drives off: zero force, the wheels turn freely."""
        ...

    # Optional, for a base on slopes (the runtime uses them where they exist):
    #
    # def read_imu(self) -> np.ndarray:
    #     """The IMU's sample of the current period, (4,): accelerometer x, y, z (m/s^2) and gyro z
    #     (rad/s), ``base_link`` axes, mounted at the base's centre. Raises ``TimeoutError`` or
    #     ``OSError`` if the IMU does not answer (the controller then enters its safe state)."""
    #
    # def set_brake(self, on: bool) -> None:
    #     """Engage (True) or release (False) the wheels' brake: on a slope the safe state is braked."""
    #
    # For a base on smart-wheel castor drives (``geometry`` a CastorGeometry; the runner needs it):
    #
    # def read_pivots(self) -> np.ndarray:
    #     """The pivot encoders' angles of the current period (rad, one per drive, relative to the
    #     base, 0 rolling along +x). Raises ``TimeoutError`` or ``OSError`` if they do not answer."""


class CurrentDrive:
    """A :class:`WheelBase` whose drives take motor currents, seen as one that takes forces.

    inner: the base whose ``write`` takes currents (A per wheel);
    force_constant: N per A at the rim, one per wheel or one for all (> 0, finite):
    ``current = wheel_force / force_constant``. ``read``, ``enable`` and
    ``disable`` pass through unchanged.
    """

    def __init__(self, inner, force_constant):
        self.inner = inner
        self.dt = inner.dt
        self.geometry = inner.geometry
        n = inner.geometry.n_wheels
        k = np.broadcast_to(np.asarray(force_constant, dtype=float), (n,)).copy()
        if not (np.all(np.isfinite(k)) and np.all(k > 0.0)):
            raise ParameterError(f"force_constant = {force_constant!r}: must be finite and > 0 "
                                 f"(N/A), one value or one per wheel ({n})")
        self.force_constant = k
        self._current = np.zeros(n)

    def read(self) -> tuple[float, np.ndarray]:
        return self.inner.read()

    def write(self, wheel_force) -> None:
        np.divide(wheel_force, self.force_constant, out=self._current)
        self.inner.write(self._current)

    def enable(self) -> None:
        self.inner.enable()

    def disable(self) -> None:
        self.inner.disable()


ZERO_WRENCH = (0.0, 0.0, 0.0)

__all__ = ["Base", "CurrentDrive", "WheelBase", "ZERO_WRENCH"]
