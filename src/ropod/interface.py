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

Issue 7 extends this protocol (wheel-level encoders and forces, force
constants, timestamps from the hardware clock); this is the minimal body-level
subset the procedures need.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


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


ZERO_WRENCH = (0.0, 0.0, 0.0)

__all__ = ["Base", "ZERO_WRENCH"]
