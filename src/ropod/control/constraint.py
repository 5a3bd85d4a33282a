"""A docked cart's fixed axle, declared to the controller: the motions the pair is allowed.

A cart with two fixed wheels (and swivel castors) docked on the base makes one
rigid pair whose fixed wheels' axle cannot move sideways. With ``r`` the axle's
centre and ``h`` the wheels' rolling heading (body frame ``base_link``, m and rad),
``n = (-sin h, cos h)`` the axle's sideways direction, the pair's body twist
``nu = (v_x, v_y, w)`` obeys

    A nu = n . (v + w z x r) = 0,   A = (n_x, n_y, r_x n_y - r_y n_x),

and the tyres hold it with a force ``lambda n`` at ``r``: the wrench ``A^T lambda``.
On the mass matrix ``M`` the constrained dynamics ``M nu' = F + A^T lambda`` with
``A nu' = 0`` give ``lambda = -(A M^-1 A^T)^-1 A M^-1 F`` and ``M nu' = P F`` with

    (C1) P = I - A^T (A M^-1 A^T)^-1 A M^-1.

``P F`` is the part of a wrench that moves the pair; ``(I - P) F`` is what the axle
holds. ``P A^T = 0``: the tyres' reaction is removed from anything ``P`` is applied
to. The controller applies ``P`` to the observer's estimate (the reaction a blocked
direction shows is no push, and the part of a push the axle holds moves nothing) and
to its wrench (no force the tyres would have to carry), docs/theory.md "Docked carts"
derives why both and why ``M`` is the controller's nominal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import ParameterError, RobotParams, check_finite


def coupled_mass_matrix(mass_x: float, mass_y: float, inertia: float, com) -> np.ndarray:
    """A rigid body's mass matrix about the base's centre, body axes (3, 3; kg, kg m, kg m^2): its
    masses (kg) and yaw inertia about the base's centre (kg m^2), coupled through its centre of
    mass ``com`` (m): ``[[m_x, 0, -m_x c_y], [0, m_y, m_y c_x], [-m_x c_y, m_y c_x, I]]``."""
    c_x, c_y = com
    return np.array([[mass_x, 0.0, -mass_x * c_y], [0.0, mass_y, mass_y * c_x],
                     [-mass_x * c_y, mass_y * c_x, inertia]])


@dataclass(frozen=True)
class FixedAxle:
    """The fixed wheels' axle of a docked cart, in the base's body frame.

    centre: the axle's centre (m, m; ``base_link``), e.g. the midpoint of the two fixed
    wheels' contacts. heading: the direction the fixed wheels roll (rad, from +x towards +y).
    com: the docked pair's centre of mass (m, m; ``base_link``): off the base's centre it
    couples the axes of the pair's mass matrix (:meth:`mass_matrix`), and the projection
    must be taken on that matrix or the drives push into the axle (14-26 N RMS under a
    60 N push for a 100-300 kg cart 0.2 m off the base's centre, measured).
    """

    centre: tuple = (-0.4, 0.0)
    heading: float = 0.0
    com: tuple = (0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("centre", "com"):
            value = getattr(self, name)
            try:
                pair = tuple(float(c) for c in value)
            except (TypeError, ValueError):
                raise ParameterError(field=name, value=value, rule="must be two numbers (m)") from None
            if len(pair) != 2:
                raise ParameterError(field=name, value=value, rule="must be two numbers (m)")
            for k, c in enumerate(pair):
                check_finite(f"{name}[{k}]", c)
            object.__setattr__(self, name, pair)
        object.__setattr__(self, "heading", check_finite("heading", self.heading))

    @property
    def blocked(self) -> np.ndarray:
        """A (3,): the axle centre's sideways speed ``A nu`` (m/s) of a body twist (m/s, m/s, rad/s)."""
        n_x, n_y = -math.sin(self.heading), math.cos(self.heading)
        r_x, r_y = self.centre
        return np.array([n_x, n_y, r_x * n_y - r_y * n_x])

    def mass_matrix(self, nominal: RobotParams) -> np.ndarray:
        """The pair's mass matrix about the base's centre (:func:`coupled_mass_matrix`) of
        ``nominal``'s masses (its yaw inertia about the base's centre) and ``com``."""
        m_x, m_y, inertia = (a.mass for a in nominal)
        matrix = coupled_mass_matrix(m_x, m_y, inertia, self.com)
        if np.linalg.eigvalsh(matrix)[0] <= 0.0:
            raise ParameterError(field="com", value=self.com,
                                 rule=f"the pair's yaw inertia {inertia!r} kg m^2 about the base's centre must "
                                      f"exceed m |c|^2 (its inertia about its centre of mass is positive)")
        return matrix

    def projection(self, nominal: RobotParams) -> np.ndarray:
        """(C1) P (3, 3) on :meth:`mass_matrix` of ``nominal``."""
        a = self.blocked
        m_inv_a = np.linalg.solve(self.mass_matrix(nominal), a)
        return np.eye(3) - np.outer(a, m_inv_a) / float(a @ m_inv_a)

    def held(self, wrench, mass_matrix) -> np.ndarray:
        """lambda (N): the sideways force the axle's tyres carry under ``wrench`` (N, N, N m, (..., 3)) on
        a pair of mass matrix ``mass_matrix`` (3, 3; kg, kg m, kg m^2), positive along ``n``."""
        a = self.blocked
        m_inv_a = np.linalg.solve(np.asarray(mass_matrix, float), a)
        return -(np.asarray(wrench, float) @ m_inv_a) / float(a @ m_inv_a)


__all__ = ["FixedAxle", "coupled_mass_matrix"]
