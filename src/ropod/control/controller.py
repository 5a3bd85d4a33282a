"""The composed compliant controller: encoders -> observer -> compliant law -> body wrench.

Lifecycle: ``configure(config)`` -> ``activate()`` -> ``update(...)`` every period
-> ``deactivate()``. The per-step work is one compiled kernel
(:func:`controller_step`) over plain scalars that serves one robot in real time
and batches of robots in sweeps alike.

Safe state: zero force and torque on every axis. A holonomic base on free
wheels can always be pushed by hand, so "no assistance" is the state that
cannot hurt anyone. The controller enters it, latches it and reports why when
its inputs cannot be trusted (see :data:`FAULT_REASONS`); only ``activate()``
(a deliberate re-start, which re-initialises the observer) leaves it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._jit import njit_inline, njit_kernel
from ..observer import (
    N_OBSERVER_STATE,
    derivative_gain,
    filter_pole,
    friction_sign,
    observer_axis_step,
)
from ..params import (
    AXES,
    SAMPLE_TIME,
    TABLE_III,
    TABLE_IV,
    ObserverParams,
    ParameterError,
    PerAxis,
    RobotParams,
    check_nonnegative,
    check_positive,
    per_axis,
)
from .admittance import PositionController, lead_lag_step, reference_model_step
from .force_feedback import check_force_feedback_design, force_feedback_force
from .impedance import check_impedance_design, impedance_force

# --- compliant laws --------------------------------------------------------
LAW_OFF = 0          # observer runs, output zero (estimation only, Fig. 5 without feedback)
LAW_IMPEDANCE = 1    # eq. (5) on the observer without its feedback loop (Fig. 6)
LAW_REJECTION = 2    # Fig. 5 with its feedback loop: F = -F_hat (disturbance rejection)
LAW_ADMITTANCE = 3   # eq. (6) + lead-lag position loop on the observer with its feedback loop (Fig. 7)
LAW_FORCE_FEEDBACK = 4  # F = K F_hat on the observer without its feedback loop (Fig. 8)
LAWS = {"off": LAW_OFF, "impedance": LAW_IMPEDANCE, "rejection": LAW_REJECTION,
        "admittance": LAW_ADMITTANCE, "force-feedback": LAW_FORCE_FEEDBACK}

# --- faults ------------------------------------------------------------------
FAULT_NONE = 0
FAULT_TIME_NONFINITE = 1
FAULT_TIME_NOT_INCREASING = 2
FAULT_STALE = 3
FAULT_POSITION_NONFINITE = 4
FAULT_ENCODER_JUMP = 5
FAULT_REFERENCE_NONFINITE = 6
FAULT_OUTPUT_NONFINITE = 7
FAULT_INACTIVE = 8
FAULT_INPUT_SHAPE = 9
FAULT_REASONS = {
    FAULT_NONE: "ok",
    FAULT_TIME_NONFINITE: "timestamp is NaN or infinite",
    FAULT_TIME_NOT_INCREASING: "timestamp did not increase (duplicate sample or time going backwards)",
    FAULT_STALE: "time step longer than max_dt (stale or missing encoder samples)",
    FAULT_POSITION_NONFINITE: "encoder position is NaN or infinite",
    FAULT_ENCODER_JUMP: "encoder jumped: implied speed above max_speed (wrap or glitch)",
    FAULT_REFERENCE_NONFINITE: "reference velocity or acceleration is NaN or infinite",
    FAULT_OUTPUT_NONFINITE: "computed force was not finite (overflow)",
    FAULT_INACTIVE: "controller is not active",
    FAULT_INPUT_SHAPE: "time, position or reference is not a number / three numbers",
}

# --- kernel layout -----------------------------------------------------------
# parameter row (per axis)
C_MASS_N, C_DAMP_N, C_COUL_N, C_MASS_D, C_DAMP_D, C_COUL_D = 0, 1, 2, 3, 4, 5
C_POLE_Q, C_GAIN_ACC, C_ORDER, C_POLE_V, C_DEADBAND, C_MAX_SPEED = 6, 7, 8, 9, 10, 11
C_LAW, C_DT, C_DT_MAX = 12, 13, 14
C_FORCE_GAIN, C_PC_B0, C_PC_B1, C_PC_A1 = 15, 16, 17, 18
N_CONTROLLER_PARAMS = 19
# state row (per axis)
X_POS_PREV, X_T_PREV, X_INIT, X_VEL, X_VEL_LAW, X_F_HAT, X_ACC, X_F_CMD, X_FAULT = range(9)
X_POS_D, X_VEL_DEV, X_PC_ERR, X_PC_U = 9, 10, 11, 12
X_OBSERVER = 13
N_CONTROLLER_STATE = X_OBSERVER + N_OBSERVER_STATE


@njit_inline
def enter_safe_state(S, out, code):
    for i in range(3):
        S[i, X_FAULT] = code
        S[i, X_F_CMD] = 0.0
        out[i] = 0.0
    return code


@njit_inline
def controller_step(P, S, t, position, v_ref, a_ref, out):
    """One control period for one robot; returns a fault code (0 = ok).

    P, S: (3, N_CONTROLLER_PARAMS) parameters and (3, N_CONTROLLER_STATE) state.
    t: sample time (s); position: encoder positions x, y (m), phi (rad);
    v_ref, a_ref: reference velocity and acceleration (zero for x_ref = 0).
    out: body force x, y (N) and torque phi (N m), written in place.
    """
    latched = S[0, X_FAULT]
    if latched != 0.0:
        return enter_safe_state(S, out, int(latched))
    if not math.isfinite(t):
        return enter_safe_state(S, out, FAULT_TIME_NONFINITE)
    for i in range(3):
        if not math.isfinite(position[i]):
            return enter_safe_state(S, out, FAULT_POSITION_NONFINITE)
        if not (math.isfinite(v_ref[i]) and math.isfinite(a_ref[i])):
            return enter_safe_state(S, out, FAULT_REFERENCE_NONFINITE)
    if S[0, X_INIT] == 0.0:  # first sample: no velocity yet, no assistance
        for i in range(3):
            S[i, X_POS_PREV] = position[i]
            S[i, X_POS_D] = position[i]  # admittance: the desired position starts where the robot is
            S[i, X_T_PREV] = t
            S[i, X_INIT] = 1.0
            S[i, X_F_CMD] = 0.0
            out[i] = 0.0
        return FAULT_NONE
    dt = t - S[0, X_T_PREV]
    if not dt > 0.0:
        return enter_safe_state(S, out, FAULT_TIME_NOT_INCREASING)
    if dt > P[0, C_DT_MAX]:
        return enter_safe_state(S, out, FAULT_STALE)
    for i in range(3):
        if abs(position[i] - S[i, X_POS_PREV]) > P[i, C_MAX_SPEED] * dt:
            return enter_safe_state(S, out, FAULT_ENCODER_JUMP)
    for i in range(3):
        velocity = (position[i] - S[i, X_POS_PREV]) / dt
        v_law = P[i, C_POLE_V] * S[i, X_VEL_LAW] + (1.0 - P[i, C_POLE_V]) * velocity
        sgn_v = friction_sign(v_law, P[i, C_DEADBAND])
        f_hat, acc = observer_axis_step(
            S, i, X_OBSERVER, P[i, C_POLE_Q], P[i, C_GAIN_ACC], int(P[i, C_ORDER]), P[i, C_POLE_V],
            P[i, C_MASS_N], P[i, C_DAMP_N], P[i, C_COUL_N], v_law, sgn_v, S[i, X_F_CMD])
        law = int(P[i, C_LAW])
        if law == LAW_IMPEDANCE:
            force = impedance_force(
                P[i, C_MASS_N], P[i, C_DAMP_N], P[i, C_COUL_N], P[i, C_MASS_D], P[i, C_DAMP_D], P[i, C_COUL_D],
                f_hat, v_law, sgn_v, friction_sign(v_law - v_ref[i], P[i, C_DEADBAND]),
                v_ref[i], a_ref[i])
        elif law == LAW_ADMITTANCE:
            x_d, v_dev = reference_model_step(
                S[i, X_POS_D], S[i, X_VEL_DEV], f_hat, v_ref[i], P[i, C_MASS_D], P[i, C_DAMP_D], P[i, C_COUL_D],
                friction_sign(S[i, X_VEL_DEV], P[i, C_DEADBAND]), P[i, C_DT])
            err = x_d - position[i]
            u = lead_lag_step(err, S[i, X_PC_ERR], S[i, X_PC_U], P[i, C_PC_B0], P[i, C_PC_B1], P[i, C_PC_A1])
            S[i, X_POS_D] = x_d
            S[i, X_VEL_DEV] = v_dev
            S[i, X_PC_ERR] = err
            S[i, X_PC_U] = u
            # Fig. 7: position loop on the base made nominal by the observer's feedback
            force = u - f_hat + P[i, C_COUL_N] * sgn_v
        elif law == LAW_FORCE_FEEDBACK:
            force = force_feedback_force(P[i, C_FORCE_GAIN], f_hat)
        elif law == LAW_REJECTION:
            force = -f_hat
        else:
            force = 0.0
        S[i, X_POS_PREV] = position[i]
        S[i, X_T_PREV] = t
        S[i, X_VEL] = velocity
        S[i, X_VEL_LAW] = v_law
        S[i, X_F_HAT] = f_hat
        S[i, X_ACC] = acc
        S[i, X_F_CMD] = force
        out[i] = force
    for i in range(3):
        if not math.isfinite(out[i]):
            return enter_safe_state(S, out, FAULT_OUTPUT_NONFINITE)
    return FAULT_NONE


@njit_kernel
def controller_update(P, S, t, position, io):
    """controller_step for a caller outside numba: io rows are v_ref, a_ref, out.

    Fewer arguments: numba's dispatcher costs about 1.2 us a call from Python
    plus about 0.08 us per array argument, most of the real-time update's cost.
    """
    return controller_step(P, S, t, position, io[0], io[1], io[2])


def inner_loop_poles(mass_nominal: float, mass_desired: float, observer: ObserverParams,
                     dt: float) -> np.ndarray:
    """Poles of the discrete loop F -> F_hat -> F closed by (5) through F_in.

    The observer subtracts Q F_in with F_in the force of the previous period,
    and (5) multiplies F_hat by (k - 1), k = M_n / M_d, so
    F = -(k - 1) Q_1(z)^n z^-1 F with Q_1 = (1 - a) z / (z - a):
    characteristic polynomial (z - a)^n + (k - 1) (1 - a)^n z^(n - 1) = 0.
    A very small desired mass (large k) pushes a pole out of the unit circle
    at 1 kHz; the ideal analysis (Q = 1, continuous time) cannot see this.
    """
    a = filter_pole(observer, dt)
    n = observer.order
    k = mass_nominal / mass_desired
    poly = np.poly(np.full(n, a))  # (z - a)^n
    tail = np.zeros(n + 1)
    tail[1] = (k - 1.0) * (1.0 - a) ** n  # z^(n-1) term
    return np.roots(poly + tail)


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the controller needs, validated where it enters.

    nominal: model of the base used by observer and law (Table III by default).
    desired: felt dynamics (Table IV by default).
    observer: Q filter (1 Hz, first order by default).
    dt: control period (s), 1 ms on the TURTLE.
    law: "impedance" (eq. 5), "admittance" (eq. 6 + position loop), "force-feedback"
        (F = K F_hat), "rejection" (observer with its feedback loop) or "off".
    compliant_axes: axes on which the law acts; others output zero.
    velocity_cutoff_hz: first-order low-pass L on the encoder velocity used by
        observer, law and friction sign, and on the observer's force path so
        the estimate stays unbiased (``inf``: raw backward difference).
    friction_deadband: speed (m/s, m/s, rad/s) below which sign(v) is a ramp.
    max_speed: encoder steps implying more than this speed (m/s, m/s, rad/s)
        are glitches and trip the safe state.
    max_dt: longest accepted time between samples (s); longer is stale.
    real: the real base, if known, to check eqs. (20)/(34) exactly; otherwise
        the conservative rule real >= nominal is applied.
    force_gain: K of force feedback (> 0).
    position_controller: admittance's inner lead-lag per axis (x, y, phi); by
        default the thesis's (300 N/m, 0.01 Hz, 20 Hz) on x and y, and on phi
        the same scaled by nominal inertia / mass (same bandwidth).
    """

    nominal: RobotParams = TABLE_III
    desired: RobotParams = TABLE_IV
    observer: ObserverParams = field(default_factory=ObserverParams)
    dt: float = SAMPLE_TIME
    law: str = "impedance"
    compliant_axes: tuple[str, ...] = AXES
    velocity_cutoff_hz: float = 20.0
    friction_deadband: PerAxis | tuple | float = (0.01, 0.01, 0.05)
    max_speed: PerAxis | tuple | float = (5.0, 5.0, 15.0)
    max_dt: float | None = None
    real: RobotParams | None = None
    force_gain: float = 1.0
    position_controller: tuple[PositionController, ...] | PositionController | None = None

    def __post_init__(self) -> None:
        check_positive("dt", self.dt)
        if self.law not in LAWS:
            raise ParameterError(f"law = {self.law!r}: must be one of {sorted(LAWS)}")
        for axis in self.compliant_axes:
            if axis not in AXES:
                raise ParameterError(f"compliant_axes: {axis!r} is not one of {AXES}")
        if not self.velocity_cutoff_hz > 0.0:
            raise ParameterError(f"velocity_cutoff_hz = {self.velocity_cutoff_hz!r}: must be > 0 (inf: off)")
        object.__setattr__(self, "friction_deadband", per_axis("friction_deadband", self.friction_deadband))
        object.__setattr__(self, "max_speed", per_axis("max_speed", self.max_speed, check_positive))
        max_dt = 5.0 * self.dt if self.max_dt is None else self.max_dt
        check_positive("max_dt", max_dt)
        if max_dt < self.dt:
            raise ParameterError(f"max_dt = {max_dt!r}: must be >= dt = {self.dt!r}")
        object.__setattr__(self, "max_dt", float(max_dt))
        check_positive("force_gain", self.force_gain)
        pc = self.position_controller
        if pc is None:
            base = PositionController()
            pc = (base, base, base.scaled(self.nominal.phi.mass / self.nominal.y.mass))
        elif isinstance(pc, PositionController):
            pc = (pc, pc, pc)
        pc = tuple(pc)
        if len(pc) != 3 or not all(isinstance(c, PositionController) for c in pc):
            raise ParameterError(f"position_controller = {pc!r}: must be one or three PositionController")
        object.__setattr__(self, "position_controller", pc)
        if self.law == "force-feedback":
            for axis in self.compliant_axes:
                check_force_feedback_design(axis, self.nominal.axis(axis), self.force_gain,
                                            None if self.real is None else self.real.axis(axis))
        if self.law in ("impedance", "admittance"):  # same criteria, Section VI-B
            for axis in self.compliant_axes:
                nominal, desired = self.nominal.axis(axis), self.desired.axis(axis)
                check_impedance_design(axis, nominal, desired,
                                       None if self.real is None else self.real.axis(axis))
                poles = inner_loop_poles(nominal.mass, desired.mass, self.observer, self.dt)
                if self.law == "impedance" and np.max(np.abs(poles)) >= 1.0:
                    raise ParameterError(
                        f"{axis}: desired mass = {desired.mass!r}: the discrete loop through the "
                        f"observer's F_in needs |z| < 1, has |z| = {np.max(np.abs(poles)):.6g} "
                        f"(M_n/M_d = {nominal.mass / desired.mass:.4g} too large at dt = {self.dt!r} s)")

    def kernel_params(self) -> np.ndarray:
        """Pack into the kernel's (3, N_CONTROLLER_PARAMS) array."""
        P = np.zeros((3, N_CONTROLLER_PARAMS))
        a_q = filter_pole(self.observer, self.dt)
        c_acc = derivative_gain(self.observer, self.dt)
        a_v = 0.0 if math.isinf(self.velocity_cutoff_hz) else math.exp(
            -2.0 * math.pi * self.velocity_cutoff_hz * self.dt)
        for i, axis in enumerate(AXES):
            n, d = self.nominal.axis(axis), self.desired.axis(axis)
            law = LAWS[self.law] if axis in self.compliant_axes else LAW_OFF
            P[i] = (n.mass, n.damping, n.coulomb, d.mass, d.damping, d.coulomb,
                    a_q, c_acc, self.observer.order, a_v,
                    tuple(self.friction_deadband)[i], tuple(self.max_speed)[i],
                    law, self.dt, self.max_dt,
                    self.force_gain, *self.position_controller[i].tustin(self.dt))
        return P


class CompliantController:
    """Force-sensorless compliant controller for one holonomic base.

    Inputs per period: time t (s), encoder positions (x, y in m, phi in rad),
    optional reference velocity/acceleration (default x_ref = 0).
    Output: body force x, y (N) and torque phi (N m), finite always; zeros in
    the safe state. State: observer filters, last position, last commanded
    force, fault code. ``f_ext_hat`` is the estimated push (N, N, N m).
    """

    def __init__(self, config: ControllerConfig | None = None):
        self.config: ControllerConfig | None = None
        self.active = False
        self._io = np.zeros((3, 3))  # v_ref, a_ref, output (see controller_update)
        self._out = self._io[2]
        self._refs_set = False
        self.fault = FAULT_INACTIVE
        if config is not None:
            self.configure(config)

    def configure(self, config: ControllerConfig) -> None:
        if not isinstance(config, ControllerConfig):
            raise ParameterError(f"config = {config!r}: must be a ControllerConfig")
        self.config = config
        self.params = config.kernel_params()
        self.state = np.zeros((3, N_CONTROLLER_STATE))
        self.active = False
        self.fault = FAULT_INACTIVE

    def activate(self) -> None:
        """Start (or re-start after a fault): clear state; the next sample initialises."""
        if self.config is None:
            raise RuntimeError("configure() the controller before activate()")
        self.reset()
        self.active = True
        self.fault = FAULT_NONE

    def deactivate(self) -> None:
        self.active = False
        self.fault = FAULT_INACTIVE
        self._out[:] = 0.0

    def reset(self) -> None:
        self.state[:] = 0.0
        self._io[:] = 0.0
        self._refs_set = False

    def update(self, t: float, position, v_ref=None, a_ref=None) -> np.ndarray:
        """One period: the body wrench (3,) to apply until the next call.

        The returned array is the controller's own output buffer, overwritten
        by the next update (a real-time update allocates nothing): copy it to
        keep it.
        """
        if not self.active:
            self._out[:] = 0.0
            return self._out
        try:
            t = float(t)
            if position.__class__ is not np.ndarray or position.dtype != np.float64:
                position = np.asarray(position, dtype=np.float64)
            if position.shape != (3,):
                raise ValueError("position must be three numbers")
            if v_ref is not None or a_ref is not None or self._refs_set:
                self._io[0] = 0.0 if v_ref is None else v_ref
                self._io[1] = 0.0 if a_ref is None else a_ref
                self._refs_set = v_ref is not None or a_ref is not None
        except (TypeError, ValueError):
            self.fault = int(enter_safe_state(self.state, self._out, FAULT_INPUT_SHAPE))
            return self._out
        self.fault = controller_update(self.params, self.state, t, position, self._io)
        return self._out

    @property
    def reason(self) -> str:
        return FAULT_REASONS[self.fault]

    @property
    def in_safe_state(self) -> bool:
        return self.fault != FAULT_NONE

    @property
    def f_ext_hat(self) -> np.ndarray:
        return self.state[:, X_F_HAT].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.state[:, X_VEL].copy()
