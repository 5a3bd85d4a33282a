"""A simulated base on the contact plant behind the drive-level protocol (:class:`ropod.interface.WheelBase`).

:class:`ContactWheelBase` is what the runtime (:mod:`ropod.runtime.runner`) drives in place of
a castor robot, or of an omni-wheel one with a cart docked: the contact plant
(:class:`ropod.plant.castor.ContactPlant`) on its drives (a
:class:`~ropod.plant.castor.CastorBase` or the thesis's omni wheels,
:class:`~ropod.plant.castor.OmniWheels`), a docked cart if any (:class:`~ropod.plant.castor.Cart`),
their encoders, and a person. Per hardware period ``k`` (``t_k = k dt``):

1. ``read()`` returns ``(t_k, wheel_angle)``: each wheel's encoder angle (rad, forward
   positive; castor drives 2N: left, right per drive), with seeded Gaussian noise of
   ``noise_counts`` counts, quantised to ``angle_resolution`` rad a count; on castor drives
   ``read_pivots()`` the same period's pivot encoder angles (rad, N, relative to the base; 0
   rolls along +x), same resolution and noise;
2. ``write(f)`` holds the wheel forces ``f`` (N, one per wheel, along each wheel's rolling
   direction) for the period, clipped to ``max_wheel_force`` (zero while disabled), with the
   person's push (an :class:`~ropod.sim.operator.Operator`, which sees the true twist) and the
   added push of :meth:`~ContactWheelBase.set_extra_push` on the base.

The drive protocol of a smart-wheel drive: per drive two wheel encoders and one pivot
encoder in, two wheel forces out; the base's :attr:`geometry`
(:class:`~ropod.kinematics.CastorGeometry`, or the omni base's ``OmniGeometry``) says where the
drives are. The true state is in :attr:`truth` (the same :class:`ropod.sim.wheel_base.Truth`
as the omni plant's; the twist and pose are the base's, docked or not).
"""

from __future__ import annotations

import math

import numpy as np

from ..control.allocation import MAX_WHEEL_FORCE
from ..params import ParameterError, check_nonnegative, check_positive
from ..plant.castor import CastorBase, ContactPlant, OmniWheels
from .docked import ANGLE_RESOLUTION, undocked
from .operator import Operator, person_wrench
from .wheel_base import Truth, extra_push


class ContactWheelBase:
    """A simulated base on the contact plant: wheel (and pivot) encoders in, wheel forces out
    (module docstring).

    base: the drives and the body (:class:`CastorBase` or :class:`OmniWheels`); cart: a cart
    docked on it (None: none); angles: the castors' pivot angles at the start (rad; default 0);
    operator: the person (default nobody); dt: the hardware period (s).
    """

    def __init__(self, base: CastorBase | OmniWheels = CastorBase(), operator: Operator | None = None, *,
                 cart=None, dt: float = 1e-3, angles=None, noise_counts: float = 0.0, seed: int = 0,
                 angle_resolution: float = ANGLE_RESOLUTION, max_wheel_force: float = MAX_WHEEL_FORCE):
        if not isinstance(base, (CastorBase, OmniWheels)):
            raise ParameterError(field="base", value=base, rule="must be a CastorBase or OmniWheels")
        self.dt = check_positive("dt", dt)
        self.geometry = base.geometry
        self.plant = ContactPlant(base, self.dt, cart)
        self.plant.reset(angles=angles)
        self.angle_resolution = check_positive("angle_resolution", angle_resolution)
        self._noise = check_nonnegative("noise_counts", noise_counts) * self.angle_resolution
        self.max_wheel_force = check_positive("max_wheel_force", max_wheel_force)
        self._rng = np.random.default_rng(seed)
        self.operator = operator or Operator()
        self._hand, self._hand_state = self.operator.kernel_params(), np.zeros(3)
        self._castor = isinstance(base, CastorBase)
        self._n = self.plant.n_powered  # drives: two wheels each on castors, one an omni wheel
        n_wheels = base.geometry.n_wheels
        self._applied = np.zeros(n_wheels)
        self._drive = np.zeros((self._n, 2))  # the plant's (left, right) per drive; an omni wheel's halves
        self._push = np.zeros(3)
        self._extra = np.zeros(3)
        self._position = np.zeros(3)
        self._enabled = False
        self._k = 0
        if self._castor:  # the pivot encoders: only a castor base has them (the runtime asks for them)
            self.read_pivots = self._read_pivots

    def _quantised(self, angle: np.ndarray) -> np.ndarray:
        noise = self._rng.standard_normal(angle.shape) * self._noise if self._noise else 0.0
        q = self.angle_resolution
        return q * np.floor((angle + noise) / q + 0.5)

    # --- the protocol ------------------------------------------------------
    def read(self) -> tuple[float, np.ndarray]:
        angle = self.plant.drives.wheel_angle[:self._n]
        return self._k * self.dt, self._quantised(angle.reshape(-1) if self._castor else angle[:, 0])

    def _read_pivots(self) -> np.ndarray:
        """The pivot encoders of the current period (rad, one per drive)."""
        return self._quantised(np.array(self.plant.drives.angle[:self._n]))

    def write(self, wheel_force) -> None:
        try:
            f = np.asarray(wheel_force, dtype=np.float64)
        except (TypeError, ValueError):
            f = None
        n = self._applied.shape[0]
        if f is None or f.shape != (n,) or not math.isfinite(f.sum()):
            each = "N, left and right per drive" if self._castor else "N, one per wheel"
            raise ParameterError(field="wheel_force", value=wheel_force, rule=f"must be {n} finite values ({each})")
        np.clip(f, -self.max_wheel_force, self.max_wheel_force, out=self._applied)
        if not self._enabled:
            self._applied[:] = 0.0
        if self._castor:
            self._drive[:] = self._applied.reshape(-1, 2)
        else:  # an omni wheel: the plant's two halves share its force
            self._drive[:, 0] = self._drive[:, 1] = 0.5 * self._applied
        t = np.array([self._k * self.dt])
        scripted, target = self.operator.sample(t)
        person_wrench(self._hand, self._hand_state, scripted[0], target[0], self.plant.state[0].twist, self.dt,
                      self.operator.tracking, self._push)
        self._push += self._extra
        self._position += self.dt * self.plant.state[0].twist
        self.plant.step(self._drive, self._push)
        self._k += 1

    @property
    def enabled(self) -> bool:
        """Whether the drives are enabled (they apply the written forces)."""
        return self._enabled

    def undock(self) -> bool:
        """The docked cart comes off: the base goes on alone in the same state. False: no cart."""
        if self.plant.cart is None:
            return False
        self.plant = undocked(self.plant)
        return True

    def set_extra_push(self, wrench) -> None:
        """An added push on the body (N, N, N m, body frame), held until changed."""
        self._extra[:] = extra_push(wrench)

    def enable(self) -> None:
        self._enabled = True

    def disable(self) -> None:
        self._enabled = False

    def truth_vector(self) -> list[float]:
        """push, twist and world pose of :attr:`truth` as 9 floats (cheap, for a wire)."""
        s = self.plant.state[0]
        return [*self._push.tolist(), *s.twist.tolist(), *s.pose.tolist()]

    @property
    def truth(self) -> Truth:
        s = self.plant.state[0]
        return Truth(self._k * self.dt, self._position.copy(), s.twist.copy(), s.pose.copy(), self._push.copy(),
                     self._applied.copy())


__all__ = ["ContactWheelBase"]
