"""Closed loops as python-control systems, built from the controller's own blocks.

Every block is made from the same :class:`ControllerConfig` the time-domain
kernel runs on (observer filter, velocity filter, nominal and desired
parameters, lead-lag, K), in two views:

* the block algebra in continuous time (the thesis's analysis, Section VI):
  Q(s)^n L(s), G_n^-1 = M_n s^2 + D_n s, ..., each strategy a controller C
  (encoder position x -> motor force F) whose inner algebraic loop through the
  observer's F_in is closed with ``control.feedback``; the closed loop is
  x / F_dist = G_r / (1 - G_r C) (positive feedback: the motor force adds to
  the push). Bode plots and the sympy comparison use it.
* the loop as it runs (:func:`running_loop`): the same blocks in state space,
  each minimal and present once, joined on named signals, in continuous time or
  exactly as the kernel computes each period: Q_1(z)^n L(z), the backward
  difference D(z) = (z - 1)/(T z), the one-period delay of F_in, the
  semi-implicit reference model, Tustin's lead-lag, and the plant held by a
  zero-order hold (``c2d(..., 'zoh')``). Poles, and the margins of the loop
  broken at the motor force (:func:`running_margins`), come from it.

Friction is off (linear analysis); its passivity criteria are in
:mod:`ropod.analysis.criteria`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.optimize import brentq

from ..control import ControllerConfig
from ..observer import derivative_gain, filter_pole
from ..params import AxisParams, ParameterError

STRATEGIES = ("impedance", "admittance", "force-feedback")


@dataclass(frozen=True)
class Blocks:
    """The continuous-time blocks of one axis' loop, all python-control TransferFunctions.

    plant: G_r (F -> x); inverse_nominal: G_n^-1 (x -> force, improper in
    continuous time); observer_filter: Q^n L; velocity: x -> velocity the law
    uses (L s); reference_model: G_d (F_hat -> x_d); position_controller: C_p.
    """

    plant: ct.TransferFunction
    inverse_nominal: ct.TransferFunction
    observer_filter: ct.TransferFunction
    velocity: ct.TransferFunction
    reference_model: ct.TransferFunction
    position_controller: ct.TransferFunction
    nominal: AxisParams
    desired: AxisParams
    force_gain: float


def _axis_index(axis: str) -> int:
    return ("x", "y", "phi").index(axis)


def blocks(real: AxisParams, config: ControllerConfig, axis: str) -> Blocks:
    """Continuous-time blocks of ``axis`` for the loop with the real axis ``real``."""
    i = _axis_index(axis)
    n, d = config.nominal.axis(axis), config.desired.axis(axis)
    pc = config.position_controller[i]
    plant_c = ct.tf([1.0], [real.mass, real.damping, 0.0])
    lead_lag_c = ct.tf([pc.gain / (2 * math.pi * pc.zero_hz), pc.gain],
                       [1.0 / (2 * math.pi * pc.pole_hz), 1.0])
    v_cut = config.velocity_cutoff_hz
    s = ct.tf("s")
    g = config.observer.g
    lowpass = ct.tf([1.0], [1.0]) if math.isinf(v_cut) else ct.tf(
        [2 * math.pi * v_cut], [1.0, 2 * math.pi * v_cut])
    q = ct.tf([g], [1.0, g]) ** config.observer.order
    return Blocks(
        plant=plant_c, inverse_nominal=n.mass * s * s + n.damping * s,
        observer_filter=q * lowpass, velocity=lowpass * s,
        reference_model=ct.tf([1.0], [d.mass, d.damping, 0.0]),
        position_controller=lead_lag_c, nominal=n, desired=d, force_gain=config.force_gain)


def _inner(unit, loop):
    """1 / (1 + loop): the algebraic loop through the observer's F_in input."""
    return ct.feedback(unit, loop)


def controller(strategy: str, b: Blocks) -> ct.TransferFunction:
    """C(s) or C(z): encoder position x -> motor force F, inner F_in loop closed."""
    qo, gi = b.observer_filter, b.inverse_nominal
    if strategy == "impedance":
        k = b.nominal.mass / b.desired.mass
        c = b.nominal.damping - k * b.desired.damping
        # (5) F = (k-1) F_hat + c v, F_hat = Q L (G_n^-1 x - F_in): F = (k-1) Q L G_n^-1 x + c v - (k-1) Q L F_in
        return _inner(1, (k - 1) * qo) * ((k - 1) * qo * gi + c * b.velocity)
    if strategy == "admittance":
        cp, gd = b.position_controller, b.reference_model
        # Fig. 7: F = C_p (G_d F_hat - x) - F_hat, F_hat = Q L (G_n^-1 x - F_in)
        # -> F = (C_p G_d - 1) Q L G_n^-1 x - C_p x - (C_p G_d - 1) Q L F_in
        return _inner(1, (cp * gd - 1) * qo) * ((cp * gd - 1) * qo * gi - cp)
    if strategy == "force-feedback":
        K = b.force_gain
        # Section IV-E: F = K F_hat = K Q L (G_n^-1 x - F_in)
        return _inner(1, K * qo) * (K * qo * gi)
    raise ParameterError(f"strategy = {strategy!r}: must be one of {STRATEGIES}")


def closed_loop(strategy: str, real: AxisParams, config: ControllerConfig, axis: str,
                discrete: bool = False, reduce: bool = True) -> ct.TransferFunction | ct.StateSpace:
    """x / F_dist with the real filters (continuous, or exactly the 1 kHz kernel if ``discrete``).

    Continuous: the transfer function of the block algebra; ``reduce`` cancels the
    pole-zero pairs it leaves (minreal), without it the transfer function is exactly
    the product of the blocks. Discrete: :func:`running_loop`'s closed loop in state
    space (its poles cluster near z = 1, where polynomial coefficients would lose them
    to rounding), never reduced.
    """
    if discrete:
        return running_loop(strategy, real, config, axis, discrete=True).closed
    b = blocks(real, config, axis)
    loop = ct.feedback(b.plant, controller(strategy, b), sign=+1)
    return ct.minreal(loop, verbose=False) if reduce else loop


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


# --- the loop as it runs -------------------------------------------------------
# One axis' loop in state space, each block minimal and present once, joined by
# python-control's interconnect on named signals, in the kernel's order:
#   encoders x -> velocity filter v (L D(z), or L s) -> observer F_hat = H_v v + H_F F_in
#   -> law -> F; F_in = F one period late (discrete) or F (continuous); plant: x = G_r (F + F_dist).
# Its eigenvalues are the loop's poles; broken at the motor force it gives the return
# ratio whose margins `ropod check` reports.


@dataclass(frozen=True)
class RunningLoop:
    """One axis' loop as it runs, in state space.

    closed: F_dist (N or N m) -> x (m or rad); its eigenvalues are the loop's poles.
    open: the loop broken at the motor force: u (force into the plant) -> F (the
    controller's force); the return ratio is L = -F/u (the closed loop is G_r / (1 + L)).
    dt: 0 (continuous) or the control period (s).
    """

    closed: ct.StateSpace
    open: ct.StateSpace
    dt: float

    @property
    def poles(self) -> np.ndarray:
        """Closed-loop poles: rad/s (continuous) or the z-plane (discrete)."""
        return np.linalg.eigvals(self.closed.A) if self.closed.nstates else np.zeros(0)

    def return_ratio(self, omega: np.ndarray) -> np.ndarray:
        """L(j omega) or L(e^(j omega T)) = -F/u at ``omega`` (rad/s)."""
        return -frequency_response(self.open, np.atleast_1d(omega))


def _stage_poly(pole: float, order: int) -> np.ndarray:
    return np.poly(np.full(order, pole)) if order else np.ones(1)


def _running_blocks(strategy: str, real: AxisParams, config: ControllerConfig, axis: str,
                    discrete: bool) -> list:
    """The loop's blocks as named SISO state-space systems (friction off, x_ref = 0)."""
    i = _axis_index(axis)
    n, d = config.nominal.axis(axis), config.desired.axis(axis)
    pc, order, T = config.position_controller[i], config.observer.order, config.dt
    v_cut = config.velocity_cutoff_hz
    plant = ct.ss([[0.0, 1.0], [0.0, -real.damping / real.mass]], [[0.0], [1.0 / real.mass]], [[1.0, 0.0]], 0.0)
    if discrete:
        a, a_v = filter_pole(config.observer, T), (0.0 if math.isinf(v_cut) else math.exp(-2 * math.pi * v_cut * T))
        b, c_acc = 1.0 - a, derivative_gain(config.observer, T)
        plant = ct.c2d(plant, T, "zoh")
        # encoder velocity L(z) D(z) = (1 - a_v)(z - 1) / (T (z - a_v))
        velocity = ct.tf([(1 - a_v) / T, -(1 - a_v) / T], [1.0, -a_v], T)
        # observer (Section V), velocity path: M_n c (1 - Q_1) Q_1^(n-1) + D_n Q_1^n,
        # 1 - Q_1 = a (z - 1)/(z - a): numerator over (z - a)^n
        num_v = np.polyadd(n.mass * c_acc * a * b ** (order - 1) * np.polymul([1.0, -1.0], np.eye(1, order)[0]),
                           n.damping * b ** order * np.eye(1, order + 1)[0])
        h_v = ct.tf(num_v, _stage_poly(a, order), T)
        # force path: -Q_1^n L(z) F_in
        h_f = ct.tf(-(1 - a_v) * b ** order * np.eye(1, order + 2)[0], np.polymul(_stage_poly(a, order), [1.0, -a_v]), T)
        delay = ct.tf([1.0], [1.0, 0.0], T)
        # reference model (6), semi-implicit Euler: T^2 z^2 / (M_d (z - 1)(z - 1 + T D_d / M_d))
        reference = ct.tf([T * T / d.mass, 0.0, 0.0], np.polymul([1.0, -1.0], [1.0, -1.0 + T * d.damping / d.mass]), T)
        b0, b1, a1 = pc.tustin(T)
        lead_lag = ct.tf([b0, b1], [1.0, a1], T)
    else:
        if math.isinf(v_cut):
            raise ParameterError("velocity_cutoff_hz = inf: the continuous loop needs the velocity filter "
                                 "(a raw derivative is improper); the discrete loop is exact")
        g, w_v = config.observer.g, 2 * math.pi * v_cut
        velocity = ct.tf([w_v, 0.0], [1.0, w_v])                      # L(s) s
        q_n = g ** order
        h_v = ct.tf(np.polymul([n.mass * q_n, n.damping * q_n], [1.0]), _stage_poly(-g, order))  # Q^n (M_n s + D_n)
        h_f = ct.tf([-q_n * w_v], np.polymul(_stage_poly(-g, order), [1.0, w_v]))                 # -Q^n L
        delay = None
        reference = ct.tf([1.0], [d.mass, d.damping, 0.0])
        lead_lag = ct.tf([pc.gain / (2 * math.pi * pc.zero_hz), pc.gain], [1.0 / (2 * math.pi * pc.pole_hz), 1.0])
    out = [ct.ss(plant, inputs="F_plant", outputs="x", name="plant"),
           ct.ss(velocity, inputs="x", outputs="v", name="velocity"),
           ct.ss(h_v, inputs="v", outputs="f_v", name="observer_velocity"),
           ct.ss(h_f, inputs="F_in", outputs="f_f", name="observer_force"),
           ct.summing_junction(["f_v", "f_f"], "F_hat", name="observer_sum")]
    out.append(ct.ss(delay, inputs="F", outputs="F_in", name="delay") if delay is not None
               else ct.ss([], [], [], [[1.0]], inputs="F", outputs="F_in", name="delay"))
    if strategy == "impedance":
        k = n.mass / d.mass
        # (5) F = (k - 1) F_hat + (D_n - k D_d) v
        out.append(ct.ss([], [], [], [[k - 1.0, n.damping - k * d.damping]], inputs=["F_hat", "v"], outputs="F",
                         name="law", dt=plant.dt))
    elif strategy == "force-feedback":
        # Section IV-E: F = K F_hat
        out.append(ct.ss([], [], [], [[config.force_gain]], inputs="F_hat", outputs="F", name="law", dt=plant.dt))
    elif strategy == "admittance":
        # Fig. 7: x_d = G_d F_hat, u = C_p (x_d - x), F = u - F_hat
        out += [ct.ss(reference, inputs="F_hat", outputs="x_d", name="reference_model"),
                ct.summing_junction(["x_d", "-x"], "error", name="error"),
                ct.ss(lead_lag, inputs="error", outputs="u_p", name="position_controller"),
                ct.summing_junction(["u_p", "-F_hat"], "F", name="law")]
    else:
        raise ParameterError(f"strategy = {strategy!r}: must be one of {STRATEGIES}")
    return out


def running_loop(strategy: str, real: AxisParams, config: ControllerConfig, axis: str,
                 discrete: bool = True) -> RunningLoop:
    """``axis``'s loop with the real plant ``real`` (friction off), the observer with its
    filters, the law and, if ``discrete``, the 1 kHz kernel (ZOH plant, F_in one period late)."""
    parts = _running_blocks(strategy, real, config, axis, discrete)
    closed = ct.interconnect(parts + [ct.summing_junction(["F", "F_dist"], "F_plant", name="push")],
                             inplist="F_dist", outlist="x")
    opened = ct.interconnect(parts, inplist="F_plant", outlist="F")
    return RunningLoop(ct.ss(closed.A, closed.B, closed.C, closed.D, closed.dt),
                       ct.ss(opened.A, opened.B, opened.C, opened.D, opened.dt), float(config.dt if discrete else 0.0))


def hand_loop(strategy: str, real: AxisParams, config: ControllerConfig, axis: str,
              kp: float, ki: float) -> RunningLoop:
    """The loop a person's hand closes around ``axis`` of the base, as the simulator runs it.

    The hand is the operator of :mod:`ropod.sim.operator` below its force limit: a discrete PI
    on the true speed, push_k = kp e_k + ki T (e_0 + ... + e_k), e = v_target - v (kp N s/m,
    ki N/m; N m s/rad, N m/rad on phi), added to the motor force; the base is the 1 kHz loop of
    :func:`running_loop`. closed: v_target -> v (its eigenvalues: the person + robot poles);
    open: broken at the push, F_dist -> the hand's force for v_target = 0, so L = -F/F_dist is the
    hand times the base's admittance v/F_dist.
    """
    parts = _running_blocks(strategy, real, config, axis, discrete=True)
    T = config.dt
    plant = ct.c2d(ct.ss([[0.0, 1.0], [0.0, -real.damping / real.mass]], [[0.0], [1.0 / real.mass]],
                         np.eye(2), np.zeros((2, 1))), T, "zoh")
    parts[0] = ct.ss(plant, inputs="F_plant", outputs=["x", "v_true"], name="plant")
    # kp + ki T z / (z - 1): the integral includes this period's error, as operator_push does
    hand = ct.ss(ct.tf([kp + ki * T, -kp], [1.0, -1.0], T), inputs="e", outputs="F_dist", name="hand")
    push = ct.summing_junction(["F", "F_dist"], "F_plant", name="push")
    closed = ct.interconnect(parts + [hand, push, ct.summing_junction(["v_target", "-v_true"], "e", name="hand_error")],
                             inplist="v_target", outlist="v_true")
    opened = ct.interconnect(parts + [hand, ct.summing_junction(["F", "u"], "F_plant", name="push"),
                                      ct.summing_junction(["-v_true"], "e", name="hand_error")],
                             inplist="u", outlist="F_dist")
    return RunningLoop(ct.ss(closed.A, closed.B, closed.C, closed.D, closed.dt),
                       ct.ss(opened.A, opened.B, opened.C, opened.D, opened.dt), float(T))


@dataclass(frozen=True)
class Margins:
    """Margins of a return ratio L (the closed loop is 1 / (1 + L)).

    Every gain crossover (|L| = 1) with its phase margin 180 deg + angle L, wrapped to
    (-180, 180] (the phase lag that would put L on -1; negative: already past it), and
    every phase crossover (angle L = -180 deg) with its gain margin 1 / |L| (above 1: the
    gain may grow that much, below 1: shrink). The headline ``crossover_hz`` is the highest
    gain crossover (the loop's bandwidth: |L| < 1 above it) with its phase margin;
    ``gain_margin`` is the one nearest 1 (on a log scale). nan / inf: no such crossing.
    """

    crossover_hz: float
    phase_margin_deg: float
    gain_margin: float
    phase_crossover_hz: float
    crossovers: tuple[tuple[float, float], ...] = ()        # (Hz, phase margin deg)
    phase_crossovers: tuple[tuple[float, float], ...] = ()  # (Hz, gain margin)

    @property
    def gain_margin_db(self) -> float:
        return float(20 * np.log10(self.gain_margin))

    def as_dict(self) -> dict:
        def num(v):
            return None if not np.isfinite(v) else float(v)
        return {"crossover_hz": num(self.crossover_hz), "phase_margin_deg": num(self.phase_margin_deg),
                "gain_margin": num(self.gain_margin), "gain_margin_db": num(self.gain_margin_db),
                "phase_crossover_hz": num(self.phase_crossover_hz),
                "gain_crossovers": [{"hz": f, "phase_margin_deg": m} for f, m in self.crossovers],
                "phase_crossovers": [{"hz": f, "gain_margin": g} for f, g in self.phase_crossovers]}


MARGIN_GRID = 2000  # log-spaced points per search; each sign change is refined by brentq


def margins(loop_response, f_lo_hz: float, f_hi_hz: float) -> Margins:
    """Margins of L (``loop_response``: rad/s array -> complex array) between f_lo and f_hi (Hz)."""
    w = 2 * np.pi * np.logspace(np.log10(f_lo_hz), np.log10(f_hi_hz), MARGIN_GRID)
    L = loop_response(w)

    def at(x: float) -> complex:
        return complex(loop_response(np.array([x]))[0])

    def roots(fun, values):
        s = np.sign(values)
        return [brentq(lambda x: fun(at(x)), w[j], w[j + 1], xtol=1e-14 * w[j], rtol=1e-15)
                for j in np.nonzero(s[:-1] * s[1:] < 0)[0]]

    gain_x = roots(lambda r: math.log(abs(r)), np.log(np.abs(L)))
    phase_x = [x for x in roots(lambda r: r.imag / abs(r), L.imag / np.abs(L)) if at(x).real < 0]
    crossovers = tuple((x / (2 * np.pi), (math.degrees(np.angle(at(x))) + 360.0) % 360.0 - 180.0)
                       for x in gain_x)
    phase_crossovers = tuple((x / (2 * np.pi), 1.0 / abs(at(x))) for x in phase_x)
    crossover, pm = crossovers[-1] if crossovers else (math.nan, math.inf)
    phase_crossover, gm = min(phase_crossovers, key=lambda c: abs(math.log(c[1])), default=(math.nan, math.inf))
    return Margins(float(crossover), float(pm), float(gm), float(phase_crossover), crossovers, phase_crossovers)


def running_margins(loop: RunningLoop, f_lo_hz: float = 1e-4) -> Margins:
    """Margins of the loop broken at the motor force, up to Nyquist (discrete) or 10 kHz."""
    f_hi = 0.999 / (2 * loop.dt) if loop.dt else 1e4
    return margins(loop.return_ratio, f_lo_hz, f_hi)
