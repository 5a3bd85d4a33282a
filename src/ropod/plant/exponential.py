"""The exponential integrator's functions, shared by the plants' closed-form steps.

For dy/dt = g - lam y with constant g over t (z = lam t):
y(t) = y e^{-z} + g t phi1(z) and int_0^t y = y t phi1(z) + g t^2 phi2(z).
"""

from __future__ import annotations

import math

from .._jit import njit_inline


@njit_inline
def phi1(z):
    """(1 - exp(-z)) / z, accurate for small z."""
    if z < 1e-8:
        return 1.0 - 0.5 * z
    return -math.expm1(-z) / z


@njit_inline
def phi2(z):
    """(z - 1 + exp(-z)) / z^2, accurate for small z."""
    if z < 1e-3:
        return 0.5 - z / 6.0 + z * z / 24.0 - z * z * z / 120.0
    return (z + math.expm1(-z)) / (z * z)


__all__ = ["phi1", "phi2"]
