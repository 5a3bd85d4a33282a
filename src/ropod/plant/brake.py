"""A spring-applied brake on the wheels: the safe state of a base on a slope.

Wheel-hub motors of mobile bases carry a spring-applied, power-off brake: it holds
unless current releases it, so a base that loses power or control stops. Braked,
the wheels do not turn and the base slides only on its tyres: the friction of
every axis becomes the tyres' sliding friction, ``mu m g cos(theta)`` on x and y
and that times the wheels' lever on yaw (every wheel at ``lever`` from the centre).
The brake engages ``engage_time`` after it is asked for (the armature's air gap
closing: tens of milliseconds for hub-motor brakes) and releases at once.

The grip ``mu`` = 0.6 is a rubber-on-floor figure (dry vinyl or concrete 0.5-0.8):
an assumption, stated as one.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from ..kinematics import DEFAULT_CENTRE_DISTANCE
from ..params import STANDARD_GRAVITY, AxisParams, RobotParams, check_nonnegative, check_positive
from .omni import OmniParams


@dataclass(frozen=True)
class Brake:
    """grip: the tyres' friction coefficient (1); engage_time: from request to holding (s);
    lever: wheel-to-centre distance (m) that turns the tyres' friction into a yaw torque."""

    grip: float = 0.6
    engage_time: float = 0.05
    lever: float = DEFAULT_CENTRE_DISTANCE

    def __post_init__(self) -> None:
        object.__setattr__(self, "grip", check_positive("grip", self.grip))
        object.__setattr__(self, "engage_time", check_nonnegative("engage_time", self.engage_time))
        object.__setattr__(self, "lever", check_positive("lever", self.lever))

    def braked(self, real: RobotParams, slope: float = 0.0) -> RobotParams:
        """The base with its wheels braked on a floor of ``slope`` (rad): the tyres' friction on every axis."""
        normal = real.x.mass * STANDARD_GRAVITY * math.cos(slope)
        slide = self.grip * normal
        return RobotParams(x=AxisParams(real.x.mass, real.x.damping, slide),
                           y=AxisParams(real.y.mass, real.y.damping, slide),
                           phi=AxisParams(real.phi.mass, real.phi.damping, slide * self.lever))

    def braked_omni(self, params: OmniParams, slope: float = 0.0) -> OmniParams:
        """The omni base with its wheels braked: each wheel's drive direction holds up to its tyre's
        grip, ``mu m g cos(theta) / n`` (its rollers still roll across it; three or more drive
        directions lock the body). The rest of the base is unchanged."""
        share = self.grip * params.mass * STANDARD_GRAVITY * math.cos(slope) / params.geometry.n_wheels
        wheels = tuple(dataclasses.replace(w, coulomb=max(w.coulomb, share), static=max(w.static, share))
                       for w in params.wheels)
        return dataclasses.replace(params, wheels=wheels)


__all__ = ["Brake"]
