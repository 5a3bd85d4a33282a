"""The bases the node's runtime drives besides a robot: the simulated one with a world control, and a
body-axis view of a wheel base for the quick mass procedure."""

from __future__ import annotations

import numpy as np


class LosableBase:
    """The simulated base (omni wheels, or castor drives with their pivot encoders), plus one
    world control: :meth:`lose` (the drives stop answering), and :meth:`undock` (a docked cart
    comes off).

    Every read after ``lose()`` raises ``TimeoutError``, as a base whose link is
    gone does, until the drives are enabled again (the next activation); the
    runner's drive timeout turns that into ``FAULT_BASE``.
    """

    def __init__(self, inner):
        self.inner, self.dt, self.geometry = inner, inner.dt, inner.geometry
        self.lost = False
        if callable(getattr(inner, "read_pivots", None)):  # castor drives: their pivot encoders too
            self.read_pivots = self._read_pivots

    def read(self):
        if self.lost:
            raise TimeoutError("the simulated base stopped answering (injected: lose_base)")
        return self.inner.read()

    def _read_pivots(self):
        if self.lost:
            raise TimeoutError("the simulated base stopped answering (injected: lose_base)")
        return self.inner.read_pivots()

    def write(self, wheel_force) -> None:
        self.inner.write(wheel_force)

    def enable(self) -> None:
        self.lost = False  # drives that are enabled again answer again
        self.inner.enable()

    def disable(self) -> None:
        self.inner.disable()

    @property
    def truth(self):
        return self.inner.truth

    def lose(self) -> None:
        self.lost = True

    def undock(self) -> bool:
        """The docked cart comes off (the contact world's); False: there is none."""
        undock = getattr(self.inner, "undock", None)
        return bool(undock()) if undock is not None else False

    def set_extra_push(self, wrench) -> None:
        self.inner.set_extra_push(wrench)


class BodyAxes:
    """A wheel-level base seen as a body-axis :class:`ropod.interface.Base` (for the quick mass procedure).

    read: wheel angles -> body-axis positions ``(J^T J)^-1 J^T r theta``; write: a body
    wrench -> wheel forces ``J (J^T J)^-1 F`` (the runner's own maps).
    """

    def __init__(self, inner):
        g = inner.geometry
        self.inner, self.dt = inner, inner.dt
        self._angle_to_body = g.rim_to_twist * g.wheel_radius
        self._wrench_to_force = g.wrench_to_force
        if callable(getattr(inner, "read_imu", None)):  # the level check of the procedures reads it
            self.read_imu = inner.read_imu

    def read(self):
        t, angle = self.inner.read()
        return t, self._angle_to_body @ angle

    def write(self, force) -> None:
        self.inner.write(self._wrench_to_force @ np.asarray(force, dtype=float))

    def enable(self) -> None:
        self.inner.enable()

    def disable(self) -> None:
        self.inner.disable()


__all__ = ["BodyAxes", "LosableBase"]
