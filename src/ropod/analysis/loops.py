"""Closed loops as python-control systems, built from the controller's own blocks.

Every block is made from the same :class:`ControllerConfig` the time-domain
kernel runs on (observer filter, velocity filter, nominal and desired
parameters, lead-lag, K), in two forms:

* continuous time (the thesis's analysis, Section VI): Q(s)^n L(s), G_n^-1 = M_n s^2 + D_n s, ...
* discrete time, exactly what the kernel computes each period: Q_1(z)^n L(z),
  the backward difference D(z) = (z - 1)/(T z), the one-period delay of F_in,
  the semi-implicit reference model, Tustin's lead-lag, and the plant held by
  a zero-order hold (``c2d(..., 'zoh')``).

Each strategy is a controller C (encoder position x -> motor force F) whose
inner algebraic loop through the observer's F_in is closed with
``control.feedback``; the closed loop is x / F_dist = G_r / (1 - G_r C)
(positive feedback: the motor force adds to the push). Friction is off
(linear analysis); its passivity criteria are in :mod:`ropod.analysis.criteria`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

from ..control.controller import ControllerConfig
from ..observer import filter_pole
from ..params import AxisParams, ParameterError

STRATEGIES = ("impedance", "admittance", "force-feedback")


@dataclass(frozen=True)
class Blocks:
    """The blocks of one axis' loop, all python-control TransferFunctions.

    plant: G_r (F -> x); inverse_nominal: G_n^-1 (x -> force, improper in
    continuous time); observer_filter: Q^n L; velocity: x -> velocity the law
    uses (L s, or L D(z)); reference_model: G_d (F_hat -> x_d);
    position_controller: C_p; delay: the one-period delay of F_in (1 in
    continuous time).
    """

    plant: ct.TransferFunction
    inverse_nominal: ct.TransferFunction
    observer_filter: ct.TransferFunction
    velocity: ct.TransferFunction
    reference_model: ct.TransferFunction
    position_controller: ct.TransferFunction
    delay: ct.TransferFunction
    nominal: AxisParams
    desired: AxisParams
    force_gain: float


def _axis_index(axis: str) -> int:
    return ("x", "y", "phi").index(axis)


def blocks(real: AxisParams, config: ControllerConfig, axis: str, discrete: bool = False) -> Blocks:
    """Blocks of ``axis`` for the loop with the real axis ``real``."""
    i = _axis_index(axis)
    n, d = config.nominal.axis(axis), config.desired.axis(axis)
    T = config.dt
    pc = config.position_controller[i]
    plant_c = ct.tf([1.0], [real.mass, real.damping, 0.0])
    lead_lag_c = ct.tf([pc.gain / (2 * math.pi * pc.zero_hz), pc.gain],
                       [1.0 / (2 * math.pi * pc.pole_hz), 1.0])
    v_cut = config.velocity_cutoff_hz
    if not discrete:
        s = ct.tf("s")
        g = config.observer.g
        lowpass = ct.tf([1.0], [1.0]) if math.isinf(v_cut) else ct.tf(
            [2 * math.pi * v_cut], [1.0, 2 * math.pi * v_cut])
        q = ct.tf([g], [1.0, g]) ** config.observer.order
        return Blocks(
            plant=plant_c, inverse_nominal=n.mass * s * s + n.damping * s,
            observer_filter=q * lowpass, velocity=lowpass * s,
            reference_model=ct.tf([1.0], [d.mass, d.damping, 0.0]),
            position_controller=lead_lag_c, delay=ct.tf([1.0], [1.0]),
            nominal=n, desired=d, force_gain=config.force_gain)
    z = ct.tf([1.0, 0.0], [1.0], T)
    a = filter_pole(config.observer, T)
    stage = (1 - a) * z / (z - a)
    lowpass = ct.tf([1.0], [1.0], dt=T) if math.isinf(v_cut) else (
        lambda av: (1 - av) * z / (z - av))(math.exp(-2 * math.pi * v_cut * T))
    diff = (z - 1) / (T * z)
    # reference model, semi-implicit Euler of (6):
    # v[k] = v[k-1] + T (F_hat[k] - D_d v[k-1]) / M_d, x_d[k] = x_d[k-1] + T v[k]
    b0, b1, a1 = pc.tustin(T)
    # each block in state space: composed as polynomials, the loop's poles
    # (clustered near z = 1 at 1 kHz) would be lost to rounding
    return Blocks(
        plant=ct.ss(ct.c2d(plant_c, T, "zoh")),
        inverse_nominal=ct.ss(n.mass * diff * diff + n.damping * diff),
        observer_filter=ct.ss(stage) ** config.observer.order * ct.ss(lowpass),
        velocity=ct.ss(lowpass) * ct.ss(diff),
        reference_model=ct.ss(T * z / (z - 1)) * ct.ss((T / d.mass) * z / (z - 1 + T * d.damping / d.mass)),
        position_controller=ct.ss(ct.tf([b0, b1], [1.0, a1], T)),
        delay=ct.ss(1 / z), nominal=n, desired=d, force_gain=config.force_gain)


def _inner(unit, loop):
    """1 / (1 + loop): the algebraic loop through the observer's F_in input."""
    return ct.feedback(unit if isinstance(loop, ct.TransferFunction) else ct.ss([], [], [], [[1.0]], loop.dt),
                       loop)


def controller(strategy: str, b: Blocks) -> ct.TransferFunction:
    """C(s) or C(z): encoder position x -> motor force F, inner F_in loop closed."""
    qo, gi, dly = b.observer_filter, b.inverse_nominal, b.delay
    if strategy == "impedance":
        k = b.nominal.mass / b.desired.mass
        c = b.nominal.damping - k * b.desired.damping
        # (5) F = (k-1) F_hat + c v, F_hat = Q L (G_n^-1 x - F_in): F = (k-1) Q L G_n^-1 x + c v - (k-1) Q L F_in
        return _inner(1, (k - 1) * qo * dly) * ((k - 1) * qo * gi + c * b.velocity)
    if strategy == "admittance":
        cp, gd = b.position_controller, b.reference_model
        # Fig. 7: F = C_p (G_d F_hat - x) - F_hat, F_hat = Q L (G_n^-1 x - F_in)
        # -> F = (C_p G_d - 1) Q L G_n^-1 x - C_p x - (C_p G_d - 1) Q L F_in
        return _inner(1, (cp * gd - 1) * qo * dly) * ((cp * gd - 1) * qo * gi - cp)
    if strategy == "force-feedback":
        K = b.force_gain
        # Section IV-E: F = K F_hat = K Q L (G_n^-1 x - F_in)
        return _inner(1, K * qo * dly) * (K * qo * gi)
    raise ParameterError(f"strategy = {strategy!r}: must be one of {STRATEGIES}")


def closed_loop(strategy: str, real: AxisParams, config: ControllerConfig, axis: str,
                discrete: bool = False, reduce: bool = True) -> ct.TransferFunction | ct.StateSpace:
    """x / F_dist with the real filters (continuous, or exactly the 1 kHz kernel if ``discrete``).

    ``reduce`` cancels the pole-zero pairs the block algebra leaves (minreal,
    continuous time); without it the transfer function is exactly the product
    of the blocks. The discrete state-space loop is never reduced (its
    uncontrollable/unobservable modes are the kernel's real internal states).

    The discrete loop is returned in state space: its poles cluster near
    z = 1 (1 Hz and below at 1 kHz), where polynomial coefficients lose the
    roots to rounding; the state-space interconnection keeps them.
    """
    b = blocks(real, config, axis, discrete)
    c = controller(strategy, b)
    loop = ct.feedback(b.plant, c, sign=+1)
    return ct.minreal(loop, verbose=False) if reduce and not discrete else loop


def ideal_closed_loop(strategy: str, real: AxisParams, config: ControllerConfig,
                      axis: str) -> ct.TransferFunction:
    """Q = 1 forms: eq. (19) for impedance and admittance (perfect position loop), (26) for force feedback."""
    n, d = config.nominal.axis(axis), config.desired.axis(axis)
    if strategy in ("impedance", "admittance"):
        # (19) 1 / ((M_r - M_n + M_d) s^2 + (D_r - D_n + D_d) s)
        return ct.tf([1.0], [real.mass - n.mass + d.mass, real.damping - n.damping + d.damping, 0.0])
    if strategy == "force-feedback":
        K = config.force_gain
        # (26) (K + 1) / ((M_r - K M_n + K M_r) s^2 + (D_r - K D_n + K D_r) s)
        return ct.tf([K + 1.0], [real.mass - K * n.mass + K * real.mass,
                                 real.damping - K * n.damping + K * real.damping, 0.0])
    raise ParameterError(f"strategy = {strategy!r}: must be one of {STRATEGIES}")


def position_loop(real: AxisParams, config: ControllerConfig, axis: str) -> ct.TransferFunction:
    """Open loop C_p G of admittance's inner position loop (continuous time).

    With the observer's feedback loop (Q ~ 1) the position controller sees the
    nominal model; with nominal = real, as in Fig. 9, that is G_r.
    """
    b = blocks(real, config, axis)
    return b.position_controller * ct.tf([1.0], [b.nominal.mass, b.nominal.damping, 0.0])


def frequency_response(sys: ct.TransferFunction, omega: np.ndarray) -> np.ndarray:
    """Complex response of ``sys`` at ``omega`` (rad/s), continuous or discrete."""
    return np.asarray(ct.frequency_response(sys, omega).complex).reshape(-1)
