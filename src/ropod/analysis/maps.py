"""Stability maps: closed-loop stability with the real Q over many designs at once.

For N points at once, the characteristic polynomial of x/F_dist (continuous
time, friction off) is assembled from the same blocks as
:mod:`ropod.analysis.loops` (as batched coefficient arrays) and tested with
the Routh-Hurwitz criterion, all in numpy, so 10^6 points take a fraction of a second.
The free integrator (a factor s, no stiffness by design) is divided out.

With G_r = 1/p_r, G_n = 1/p_n, G_d = 1/p_d, Q L = q_n/q_d, L = v_n/v_d,
C_p = c_n/c_d, the characteristic polynomials are (derived in
tests/test_maps.py with sympy from the block diagrams):

    impedance       p_r q_d v_d + (k-1) p_r q_n v_d - (k-1) q_n p_n v_d - c s v_n q_d
    admittance      p_r p_d c_d q_d + c_n q_n p_r - c_n q_n p_n + c_n p_d q_d - p_r p_d c_d q_n + p_n p_d c_d q_n
    force feedback  K q_n p_r + p_r q_d - K q_n p_n
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control.admittance import PositionController
from ..params import ParameterError

STRATEGIES = ("impedance", "admittance", "force-feedback")


def _poly(*coeffs) -> np.ndarray:
    """Batched polynomial (N, degree + 1) from per-coefficient arrays or scalars, highest first."""
    arrays = np.broadcast_arrays(*[np.asarray(c, dtype=float) for c in coeffs])
    return np.stack(arrays, axis=-1)


def pmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Product of batched polynomials (..., m) x (..., n) -> (..., m + n - 1)."""
    a, b = np.broadcast_arrays(a[..., :, None], b[..., None, :])
    m, n = a.shape[-2], b.shape[-1]
    out = np.zeros(a.shape[:-2] + (m + n - 1,))
    for i in range(m):
        out[..., i:i + n] += a[..., i, :] * b[..., i, :]
    return out


def padd(*polys: np.ndarray) -> np.ndarray:
    """Sum of batched polynomials of any degrees (aligned at the constant term)."""
    n = max(p.shape[-1] for p in polys)
    shape = np.broadcast_shapes(*[p.shape[:-1] for p in polys])
    out = np.zeros(shape + (n,))
    for p in polys:
        out[..., n - p.shape[-1]:] += p
    return out


def hurwitz(poly: np.ndarray) -> np.ndarray:
    """Routh-Hurwitz: True where every root has a negative real part (strictly)."""
    a = np.array(poly, dtype=float)
    a = a * np.sign(a[..., :1])  # leading coefficient positive
    if a.shape[-1] == 1:
        return a[..., 0] > 0
    even, odd = a[..., 0::2], a[..., 1::2]
    odd = np.concatenate([odd, np.zeros(odd.shape[:-1] + (even.shape[-1] - odd.shape[-1],))], axis=-1)
    stable = np.all(a > 0, axis=-1)  # necessary condition, cheap first cut
    prev, cur = even, odd
    for _ in range(a.shape[-1] - 2):
        pivot = cur[..., :1]
        stable &= pivot[..., 0] > 0
        safe = np.where(pivot > 0, pivot, 1.0)
        nxt = (pivot * prev[..., 1:] - prev[..., :1] * cur[..., 1:]) / safe
        nxt = np.concatenate([nxt, np.zeros(nxt.shape[:-1] + (1,))], axis=-1)
        prev, cur = cur, nxt
    return stable & (cur[..., 0] > 0)


def _strip_integrator(poly: np.ndarray) -> np.ndarray:
    """Divide out the factor s of the free integrator (structurally zero constant terms)."""
    while poly.shape[-1] > 1 and np.all(poly[..., -1] == 0.0):
        poly = poly[..., :-1]
    return poly


def characteristic(strategy: str, mass_real, damping_real, mass_nominal, damping_nominal,
                   mass_desired, damping_desired, bandwidth_hz, order: int = 1,
                   velocity_cutoff_hz: float = 20.0, force_gain: float = 1.0,
                   position_controller: PositionController | None = None) -> np.ndarray:
    """Batched characteristic polynomial (free integrator removed); arguments broadcast."""
    g = 2 * np.pi * np.asarray(bandwidth_hz, dtype=float)
    zero = np.zeros_like(g)
    one = np.ones_like(g)
    p_r = _poly(mass_real, damping_real, 0.0)
    p_n = _poly(mass_nominal, damping_nominal, 0.0)
    q_d = one[..., None]
    for _ in range(order):
        q_d = pmul(q_d, _poly(one, g))
    q_n = (g**order)[..., None]
    if math.isinf(velocity_cutoff_hz):
        v_n, v_d = one[..., None], one[..., None]
    else:
        wv = 2 * np.pi * velocity_cutoff_hz
        v_n, v_d = (wv * one)[..., None], _poly(one, wv * one)
    q_n, q_d = pmul(q_n, v_n), pmul(q_d, v_d)
    s = _poly(one, zero)
    if strategy == "impedance":
        k = np.asarray(mass_nominal, dtype=float) / np.asarray(mass_desired, dtype=float)
        c = np.asarray(damping_nominal, dtype=float) - k * np.asarray(damping_desired, dtype=float)
        km1 = (k - 1.0)[..., None]
        poly = padd(pmul(pmul(p_r, q_d), v_d), km1 * pmul(pmul(p_r, q_n), v_d),
                    -km1 * pmul(pmul(q_n, p_n), v_d), -c[..., None] * pmul(pmul(s, v_n), q_d))
    elif strategy == "admittance":
        pc = position_controller or PositionController()
        wz, wp = 2 * np.pi * pc.zero_hz, 2 * np.pi * pc.pole_hz
        c_n = _poly(pc.gain / wz * one, pc.gain * one)
        c_d = _poly(one / wp, one)
        p_d = _poly(mass_desired, damping_desired, 0.0)
        poly = padd(pmul(pmul(pmul(p_r, p_d), c_d), q_d), pmul(pmul(c_n, q_n), p_r),
                    -pmul(pmul(c_n, q_n), p_n), pmul(pmul(c_n, p_d), q_d),
                    -pmul(pmul(pmul(p_r, p_d), c_d), q_n), pmul(pmul(pmul(p_n, p_d), c_d), q_n))
    elif strategy == "force-feedback":
        K = force_gain
        poly = padd(K * pmul(q_n, p_r), pmul(p_r, q_d), -K * pmul(q_n, p_n))
    else:
        raise ParameterError(f"strategy = {strategy!r}: must be one of {STRATEGIES}")
    return _strip_integrator(poly)


@dataclass(frozen=True)
class StabilityMap:
    """stable[i, j, l] for real mass i (kg), nominal/real ratio j, observer bandwidth l (Hz)."""

    strategy: str
    mass_real: np.ndarray
    ratio: np.ndarray
    bandwidth_hz: np.ndarray
    stable: np.ndarray


def stability_map(strategy: str, mass_real, ratio, bandwidth_hz, *, damping_per_kg: float,
                  mass_desired: float, damping_desired: float, **blocks) -> StabilityMap:
    """Stable/unstable over a grid: real mass x (nominal = ratio x real) x observer bandwidth.

    The real damping grows with the carried mass (``damping_per_kg`` N s/m per kg, as
    the thesis assumes friction grows with load); the nominal mass and damping
    are ``ratio`` times the real ones; the desired ones are fixed.
    """
    axes = [np.asarray(a, float) for a in (mass_real, ratio, bandwidth_hz)]
    # an open grid: each block's polynomial has only the dimensions it depends on (the
    # observer's only the bandwidth's), and the products broadcast to the full grid; the
    # same floats as a full meshgrid, in 0.18 s instead of 0.4-0.9 s for 10^6 impedance points
    M, R, B = np.meshgrid(*axes, indexing="ij", sparse=True)
    D = damping_per_kg * M
    poly = characteristic(strategy, M, D, R * M, R * D, mass_desired, damping_desired, B, **blocks)
    grid = tuple(a.size for a in axes)
    return StabilityMap(strategy, *axes, hurwitz(np.broadcast_to(poly, grid + poly.shape[-1:])))
