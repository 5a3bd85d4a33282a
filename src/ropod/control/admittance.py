"""Admittance control, eq. (6), for one axis: a reference model and an inner position loop.

Reference model (6), written for the deviation d = x_d - x_ref from the
reference the robot would follow untouched:

    M_d d'' + D_d d' + F_c,d sgn(d') = F_hat

integrated once per period (semi-implicit Euler: d' first, then x_d with the
new d'), so its discrete transfer function is
G_d(z) = T^2 z^2 / (M_d (z - 1)(z - 1 + T D_d / M_d)). Its Coulomb friction is exact
(stick-slip) while the base moves and the observer's ramp over the friction deadband at
standstill (:func:`reference_model_step` says why).

Inner position controller: the thesis's lead-lag ("pole and zero at 0.01 Hz
and 20 Hz respectively and a gain of 300"). The reading that reproduces its
16.2 Hz bandwidth on the y axis is a DC gain of 300 N/m, a zero at 0.01 Hz
and a pole at 20 Hz (a lead network),

    C_p(s) = K (1 + s / w_z) / (1 + s / w_p),   w_z = 2 pi 0.01, w_p = 2 pi 20,

whose open loop with the y axis of Table I crosses 0 dB at 16.2 Hz (the other
reading, pole at 0.01 Hz and zero at 20 Hz, is a lag network that never
reaches 0 dB above 0.1 Hz). Discretised with Tustin's rule.

The scheme uses the observer *with* its feedback loop (Fig. 7, eq. 22): the
motor force is C_p (x_d - x) - F_hat (+ the nominal Coulomb friction
feed-forward), so the position loop acts on a base that behaves like the
nominal model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._jit import njit_inline
from ..params import check_positive


@dataclass(frozen=True)
class PositionController:
    """Lead-lag C_p(s) = gain (1 + s/w_z) / (1 + s/w_p); gain in N/m (N m/rad on phi)."""

    gain: float = 300.0
    zero_hz: float = 0.01
    pole_hz: float = 20.0

    def __post_init__(self) -> None:
        for name in ("gain", "zero_hz", "pole_hz"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))

    def tustin(self, dt: float) -> tuple[float, float, float]:
        """(b0, b1, a1) of u[k] = b0 e[k] + b1 e[k-1] - a1 u[k-1] (Tustin, s = 2/T (z-1)/(z+1))."""
        alpha_z = 2.0 / (dt * 2.0 * math.pi * self.zero_hz)
        alpha_p = 2.0 / (dt * 2.0 * math.pi * self.pole_hz)
        return (self.gain * (1.0 + alpha_z) / (1.0 + alpha_p),
                self.gain * (1.0 - alpha_z) / (1.0 + alpha_p),
                (1.0 - alpha_p) / (1.0 + alpha_p))

    def scaled(self, factor: float) -> "PositionController":
        """Same corners, gain times ``factor`` (e.g. inertia/mass: same bandwidth on phi)."""
        return PositionController(self.gain * factor, self.zero_hz, self.pole_hz)


@njit_inline
def reference_model_step(x_d, v_dev, f_hat, v_ref, mass_d, damping_d, coulomb_d, sgn_dev, moving, dt):
    """One period of (6); returns the new (x_d, d').

    While the base moves (``moving``), the felt Coulomb friction is exact: the reference sticks
    while ``|F_hat| <= F_c,d``, breaks away in the push's direction, and a motion the friction
    stops within the period ends at zero, without a reversal. At standstill it is ``sgn_dev``, the
    observer's ramp over the friction deadband. Why both (docs/safety.md, "The admittance
    reference model's friction"): with the ramp alone a push estimate below ``F_c,d`` moves the
    reference at ``F_hat deadband / F_c,d`` (inside 1 cm/s the ramp is a viscous 500 N s/m), and
    an uneven base's phantom push (a weak wheel rolling alone) crept it on for good; with the
    exact friction alone, at standstill ``u = 0`` with any ``|F_hat| <= F_c,d`` is an equilibrium
    of the law and the observer (which cannot see static friction), and the motors kept pushing
    the estimate they stopped with. The ramp's creep of a reference over a standing base is what
    bleeds that estimate. Without friction both are the linear (6).
    """
    # (6) M_d (x_d'' - x_ref'') + D_d (x_d' - x_ref') + F_c,d sgn(d') = F_hat
    if moving and coulomb_d > 0.0:
        inside = abs(f_hat) <= coulomb_d
        if v_dev == 0.0 and inside:
            return x_d + dt * v_ref, 0.0  # sticks
        s = (1.0 if v_dev > 0.0 else -1.0) if v_dev != 0.0 else (1.0 if f_hat > 0.0 else -1.0)
        v_new = v_dev + dt * (f_hat - damping_d * v_dev - coulomb_d * s) / mass_d
        if v_new * s < 0.0 and inside:
            v_new = 0.0  # the friction stopped it within the period: it sticks
        return x_d + dt * (v_ref + v_new), v_new
    v_dev = v_dev + dt * (f_hat - damping_d * v_dev - coulomb_d * sgn_dev) / mass_d
    return x_d + dt * (v_ref + v_dev), v_dev


@njit_inline
def lead_lag_step(error, error_prev, u_prev, b0, b1, a1):
    return b0 * error + b1 * error_prev - a1 * u_prev
