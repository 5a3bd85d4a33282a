"""The floor under the base: level, a constant slope, or a ramp profile with transitions.

Gravity acts on the base and its load through their centre of mass. On a floor
inclined by ``theta`` whose steepest descent points along the world azimuth
``downhill``, its in-plane part in the body frame of a base with heading
``phi`` is (:func:`ropod.plant.imu.floor_gravity`)

    g_xy = g sin(theta) (cos(psi), sin(psi)),   psi = downhill - phi

and the wrench on the base (m the moving mass, ``c`` the centre of mass from
the base's centre, body frame) is

    F = m g_xy,   M_z = c_x F_y - c_y F_x.

Every plant takes it as it takes a push: an external body wrench added to the
motors' over each period (``plant.step(motor + push + floor.wrench(...))``).
So it holds for the decoupled axes, the per-wheel omni base, the castor base
(:class:`ropod.plant.castor.ContactPlant`) and any plant added later: a passive
base sticks while the wrench stays inside its static friction (the castor
plant, whose Coulomb friction is regularised, creeps there below 1 mm/s) and
slides as the textbook's ``m a = m g sin(theta) - D v - F_c`` once it breaks
away (tests/test_floor.py).

Neglected: the normal force on the wheels is ``m g cos(theta)``, so the
friction a plant identified on the level falls by ``1 - cos(theta)`` on a slope,
0.35 % at 4.8 deg and 0.55 % at 6 deg, inside the 95 % bounds of Table I's
friction; the plants keep their level friction.

A ramp is a profile ``((s_0, theta_0), (s_1, theta_1), ...)``: the slope,
linear between points and constant beyond the ends, as a function of
``s = X cos(downhill) + Y sin(downhill)``, the world position along the
descent (m). A level floor that tilts to 4.8 deg over 0.5 m starting at
s = 2 m is ``((2.0, 0.0), (2.5, 0.0838))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import ParameterError, check_finite, check_nonnegative
from .imu import floor_gravity

MAX_SLOPE = math.radians(20.0)  # steeper than any wheeled base's floor (building codes: 4.8 deg)


@dataclass(frozen=True)
class Floor:
    """A floor: ``slope`` (rad, constant) or a ``profile`` ((s m, slope rad), ...) along ``downhill``.

    downhill: world azimuth of the steepest descent (rad, REP-103 ``odom``/``map`` frame).
    A profile, when given, replaces ``slope``; its ``s`` must increase.
    """

    slope: float = 0.0
    downhill: float = 0.0
    profile: tuple = ()

    def __post_init__(self) -> None:
        check_finite("downhill", self.downhill)
        self._check_slope("slope", self.slope)
        try:
            points = tuple((float(s), float(th)) for s, th in self.profile)
        except (TypeError, ValueError):
            raise ParameterError(field="profile", value=self.profile,
                                 rule="must be pairs (s in m, slope in rad)") from None
        for k, (s, th) in enumerate(points):
            check_finite(f"profile[{k}].s", s)
            self._check_slope(f"profile[{k}].slope", th)
            if k and s <= points[k - 1][0]:
                raise ParameterError(field=f"profile[{k}].s", value=s, rule="must increase along the profile")
        object.__setattr__(self, "profile", points)

    @staticmethod
    def _check_slope(name: str, value) -> None:
        if abs(check_finite(name, value)) > MAX_SLOPE:
            raise ParameterError(field=name, value=value, rule=f"must be within +-{MAX_SLOPE:.4f} rad (20 deg)")

    def slope_at(self, world_x, world_y) -> np.ndarray:
        """The slope (rad) at world positions (m); arrays broadcast."""
        if not self.profile:
            return np.full(np.broadcast(np.asarray(world_x), np.asarray(world_y)).shape, float(self.slope))
        s = np.asarray(world_x, float) * math.cos(self.downhill) + np.asarray(world_y, float) * math.sin(
            self.downhill)
        knots, slopes = np.array(self.profile).T
        return np.interp(s, knots, slopes)

    def gravity(self, world_pose) -> np.ndarray:
        """Body-frame gravity (m/s^2), shape (..., 3), at world poses (..., 3): X (m), Y (m), yaw (rad)."""
        pose = np.asarray(world_pose, float)
        return floor_gravity(self.slope_at(pose[..., 0], pose[..., 1]), self.downhill, pose[..., 2])

    def wrench(self, mass: float, world_pose, com=(0.0, 0.0)) -> np.ndarray:
        """Gravity's body wrench (N, N, N m), shape (..., 3), on ``mass`` (kg) with its centre at ``com`` (m)."""
        mass = check_nonnegative("mass", mass)
        cx, cy = (check_finite("com[0]", com[0]), check_finite("com[1]", com[1]))
        g = self.gravity(world_pose)
        fx, fy = mass * g[..., 0], mass * g[..., 1]
        return np.stack([fx, fy, cx * fy - cy * fx], axis=-1)


LEVEL = Floor()

__all__ = ["LEVEL", "MAX_SLOPE", "Floor"]
