"""Impedance control, eq. (5), for one axis.

With k = M_n / M_d and the desired dynamics (2) ``M_d e'' + D_d e' + F_c,d sgn(e') = F_dist``
(e = x - x_ref) imposed on the nominal model (1):

    F = (k - 1) F_hat + k D_d v_ref + M_n a_ref + (D_n - k D_d) v + F_c,n sgn(v) - k F_c,d sgn(v - v_ref)

Eq. (5) prints both friction terms with sgn(x'); deriving it from (2) puts the
desired friction on the error rate e' = v - v_ref, which is the same for the
default x_ref = 0.
"""

from __future__ import annotations

from .._jit import njit_inline


@njit_inline
def impedance_force(mass_n, damping_n, coulomb_n, k, damping_d, coulomb_d,
                    f_hat, velocity, sgn_v, sgn_e, v_ref, a_ref):
    """Body force (N) or torque (N m) of eq. (5); k = M_n / M_d (the caller's, precomputed)."""
    # (5) F = (M_n/M_d - 1) F_hat + D_d M_n/M_d v_ref + M_n a_ref + (D_n - D_d M_n/M_d) v + F_c,n sgn - M_n/M_d F_c,d sgn
    return ((k - 1.0) * f_hat + k * damping_d * v_ref + mass_n * a_ref
            + (damping_n - k * damping_d) * velocity
            + coulomb_n * sgn_v - k * coulomb_d * sgn_e)


def check_impedance_design(axis: str, nominal, desired, real=None) -> None:
    """Raise ParameterError when the analysis shows the design unstable.

    Rules (Section VI-A, Appendix B), with ``real`` the real axis if known;
    without it the conservative reading of Section VI-A is used: the real
    parameters are at least the nominal ones, so the worst case is real = nominal.
      (20)  M_r - M_n + M_d > 0 and D_r - D_n + D_d > 0  (felt mass and damping positive)
      (34)  F_c,n - F_c,r - F_c,d < 0, or F_c,d = F_c,r - F_c,n = 0 (no friction
            at all: the friction block is zero, lossless)
    """
    from ..params import ParameterError

    real = real if real is not None else nominal
    felt_mass = real.mass - nominal.mass + desired.mass
    felt_damping = real.damping - nominal.damping + desired.damping
    felt_coulomb = real.coulomb - nominal.coulomb + desired.coulomb
    if not felt_mass > 0.0:
        raise ParameterError(
            f"{axis}: desired mass = {desired.mass!r}: eq. (20) needs M_r - M_n + M_d > 0 "
            f"(here {felt_mass:.6g} with M_r = {real.mass!r}, M_n = {nominal.mass!r})")
    if not felt_damping > 0.0:
        raise ParameterError(
            f"{axis}: desired damping = {desired.damping!r}: eq. (20) needs D_r - D_n + D_d > 0 "
            f"(here {felt_damping:.6g} with D_r = {real.damping!r}, D_n = {nominal.damping!r})")
    if not (felt_coulomb > 0.0 or (felt_coulomb == 0.0 and desired.coulomb == 0.0)):
        raise ParameterError(
            f"{axis}: desired coulomb = {desired.coulomb!r}: eq. (34) needs F_c,r - F_c,n + F_c,d > 0 "
            f"(here {felt_coulomb:.6g} with F_c,r = {real.coulomb!r}, F_c,n = {nominal.coulomb!r})")
