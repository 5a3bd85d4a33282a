"""Force feedback (Section IV-E): the motor adds K times the estimated push.

    F = K F_hat

on the observer without its feedback loop (Fig. 8, eq. 25). With Q = 1 the
felt dynamics are the real ones divided by (K + 1) up to the model mismatch,
eq. (26); every felt parameter scales together (one tuning knob).
"""

from __future__ import annotations

from .._jit import njit_inline


@njit_inline
def force_feedback_force(gain, f_hat):
    # Section IV-E: F = K F_hat
    return gain * f_hat


def check_force_feedback_design(axis: str, nominal, gain: float, real=None) -> None:
    """Raise ParameterError when eq. (27)/(40) show the design unstable or non-passive.

    With ``real`` unknown the conservative case real = nominal is used.
      (27) (D_r - D_n) K + D_r > 0 and (M_r - M_n) K + M_r > 0 (the thesis prints the
           second as (M_n - M_r) K - M_r > 0, its negative: docs/theory.md)
      (40) -F_c,r + K F_c,n - K F_c,r < 0 (friction block dissipative)
    """
    from ..params import ParameterError

    real = real if real is not None else nominal
    rules = (
        ("(27)", "(D_r - D_n) K + D_r > 0", (real.damping - nominal.damping) * gain + real.damping),
        ("(27)", "(M_r - M_n) K + M_r > 0", (real.mass - nominal.mass) * gain + real.mass),
        ("(40)", "F_c,r + K (F_c,r - F_c,n) > 0",
         real.coulomb + gain * (real.coulomb - nominal.coulomb)),
    )
    for eq, rule, margin in rules:
        if not margin > 0.0 and not (eq == "(40)" and margin == 0.0):
            raise ParameterError(f"{axis}: force_gain = {gain!r}: eq. {eq} needs {rule} (here {margin:.6g})")
