"""The closed loop: plant + encoders + controller + operator at the control rate.

Each period k (t_k = k dt): the encoders read the plant's position at t_k,
the controller returns its wrench F_k, the person pushes with F_push,k
(looking at the true velocity), and the plant moves under F_k + F_push,k held
until t_{k+1}. The controller never sees the push; the response carries both
the true push and the observer's estimate so they can be compared from outside.

The whole loop is one compiled kernel; :func:`simulate_batch` runs many robots
(different parameters, same horizon) over the same kernel in parallel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._jit import njit_inline, njit_kernel, njit_parallel, prange
from ..control.controller import (
    C_DT,
    FAULT_NONE,
    FAULT_REASONS,
    N_CONTROLLER_STATE,
    X_F_HAT,
    CompliantController,
    ControllerConfig,
    controller_step,
)
from ..params import AXES, ParameterError, RobotParams, check_positive
from ..plant.decoupled import (
    N_PLANT_STATE,
    S_POS,
    S_VEL,
    DecoupledPlant,
    FrictionCurve,
    plant_params,
    plant_step,
)
from ..plant.sensors import Encoders, quantise
from .operator import N_OPERATOR_STATE, Operator, operator_push


@njit_inline
def _at(arr, k, i):
    """Element i of step k of a per-step input, or of its only row when constant (broadcast)."""
    return arr[k, i] if arr.shape[0] > 1 else arr[0, i]


@njit_kernel
def closed_loop(cP, cS, pP, pS, oP, oS, tracking, push, target, noise, resolution,
                v_ref, a_ref, dt, n_steps, every,
                rec_pos, rec_vel, rec_push, rec_force, rec_fhat, rec_fault, scratch):
    """Run ``n_steps`` periods; record every ``every``-th into the rec_* arrays.

    Per-step inputs (push, target, noise, v_ref, a_ref) are (n_steps, 3) or
    (1, 3) for constants; scratch is a (6, 3) work array (the kernel allocates
    nothing). Returns the first fault code (0 if none).
    """
    meas, out, force, hand, vr, ar = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4], scratch[5]
    out[:] = 0.0
    first_fault = FAULT_NONE
    for k in range(n_steps):
        for i in range(3):
            meas[i] = quantise(pS[i, S_POS] + _at(noise, k, i), resolution[i])
            vr[i] = _at(v_ref, k, i)
            ar[i] = _at(a_ref, k, i)
        code = controller_step(cP, cS, k * dt, meas, vr, ar, out)
        if code != FAULT_NONE and first_fault == FAULT_NONE:
            first_fault = code
        for i in range(3):
            hand[i] = operator_push(oP, oS, i, _at(push, k, i), _at(target, k, i), pS[i, S_VEL], dt,
                                    tracking)
            force[i] = out[i] + hand[i]
        if k % every == 0:
            r = k // every
            for i in range(3):
                rec_pos[r, i] = pS[i, S_POS]
                rec_vel[r, i] = pS[i, S_VEL]
                rec_push[r, i] = hand[i]
                rec_force[r, i] = out[i]
                rec_fhat[r, i] = cS[i, X_F_HAT]
            rec_fault[r] = code
        plant_step(pP, pS, force, dt)
    return first_fault


@dataclass(frozen=True)
class Response:
    """Time response of the closed loop (python-control style: named fields).

    timepts (N,) s; position, velocity (N, 3) true plant state (m, m, rad /
    m/s, m/s, rad/s); push (N, 3) the true push (N, N, N m); f_ext_hat (N, 3)
    the observer's estimate; force (N, 3) the controller's wrench; fault (N,)
    the controller's fault code per sample; first_fault the first code seen.
    """

    timepts: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    push: np.ndarray
    f_ext_hat: np.ndarray
    force: np.ndarray
    fault: np.ndarray
    first_fault: int

    @property
    def reason(self) -> str:
        return FAULT_REASONS[self.first_fault]

    def signals(self) -> dict[str, np.ndarray]:
        """Flat named columns with units, for CSV/JSON output."""
        cols = {"time_s": self.timepts}
        units = {"position": ("m", "m", "rad"), "velocity": ("m_per_s", "m_per_s", "rad_per_s"),
                 "push": ("N", "N", "N_m"), "f_ext_hat": ("N", "N", "N_m"), "force": ("N", "N", "N_m")}
        for name, u in units.items():
            arr = getattr(self, name)
            for i, axis in enumerate(AXES):
                cols[f"{name}_{axis}_{u[i]}"] = arr[:, i]
        cols["fault"] = self.fault.astype(float)
        return cols


def _per_step(arr: np.ndarray, n: int, name: str) -> np.ndarray:
    arr = np.ascontiguousarray(arr, dtype=float)
    if arr.ndim == 1:
        arr = arr.reshape(1, 3)
    if arr.shape not in ((1, 3), (n, 3)) or not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name}: must be finite with shape (1, 3) or ({n}, 3)")
    return arr


def simulate(real: RobotParams, operator: Operator, duration: float,
             config: ControllerConfig | None = None, *,
             friction: dict[str, FrictionCurve] | None = None,
             encoders: Encoders | None = None, record_every: int = 1,
             v_ref=None, a_ref=None, initial_velocity=(0.0, 0.0, 0.0)) -> Response:
    """Simulate one robot for ``duration`` s at the controller's rate.

    real: the simulated base (only the simulator knows it).
    config: controller configuration (defaults: Table III nominal, Table IV desired).
    friction: per-axis low-speed friction curves for the plant (static, Stribeck).
    encoders: encoder model (default resolution, no noise).
    v_ref, a_ref: optional reference trajectory for the controller, (N, 3) or (3,).
    """
    config = config or ControllerConfig()
    encoders = encoders or Encoders()
    check_positive("duration", duration)
    dt = config.dt
    n = int(round(duration / dt))
    if int(record_every) != record_every or record_every < 1:
        raise ParameterError(f"record_every = {record_every!r}: must be an integer >= 1")
    every = int(record_every)
    plant = DecoupledPlant(real, friction, dt)
    plant.reset(velocity=initial_velocity)
    controller = CompliantController(config)
    controller.activate()
    timepts = np.arange(n) * dt
    push, target = operator.sample(timepts)
    if not operator.tracking:
        target = target[:1]
    if operator.push is None:
        push = push[:1]
    noise = encoders.noise(n) if any(tuple(encoders.noise_std)) else np.zeros((1, 3))
    vr = _per_step(np.zeros(3) if v_ref is None else v_ref, n, "v_ref")
    ar = _per_step(np.zeros(3) if a_ref is None else a_ref, n, "a_ref")
    m = (n + every - 1) // every
    pos, vel, hand, force, f_hat = (np.zeros((m, 3)) for _ in range(5))
    rec_fault = np.zeros(m, dtype=np.int64)
    op_state = np.zeros((3, N_OPERATOR_STATE))
    first = closed_loop(controller.params, controller.state, plant.params, plant.state,
                        operator.kernel_params(), op_state, operator.tracking,
                        push, target, noise, encoders.resolution_array(), vr, ar, dt, n, every,
                        pos, vel, hand, force, f_hat, rec_fault, np.zeros((6, 3)))
    return Response(timepts=timepts[::every], position=pos, velocity=vel, push=hand,
                    f_ext_hat=f_hat, force=force, fault=rec_fault, first_fault=int(first))


@njit_parallel
def _batch(cP, pP, oP, tracking, push, target, noise, resolution, dt, n_steps,
           final_pos, final_vel, faults):
    for b in prange(cP.shape[0]):
        cS = np.zeros((3, N_CONTROLLER_STATE))
        pS = np.zeros((3, N_PLANT_STATE))
        oS = np.zeros((3, N_OPERATOR_STATE))
        zero = np.zeros((1, 3))
        rec = np.zeros((1, 3))
        rec_fault = np.zeros(1, dtype=np.int64)
        # record only step 0 (every = n_steps): the batch keeps final states, not series
        faults[b] = closed_loop(cP[b], cS, pP[b], pS, oP, oS, tracking, push, target, noise,
                                resolution, zero, zero, dt, n_steps, n_steps,
                                rec, rec, rec, rec, rec, rec_fault, np.zeros((6, 3)))
        for i in range(3):
            final_pos[b, i] = pS[i, S_POS]
            final_vel[b, i] = pS[i, S_VEL]


@dataclass(frozen=True)
class BatchResult:
    """Final state of each robot of a batch: position, velocity (B, 3); first fault (B,)."""

    position: np.ndarray
    velocity: np.ndarray
    fault: np.ndarray


def simulate_batch(reals: list[RobotParams] | np.ndarray, operator: Operator, duration: float,
                   configs: list[ControllerConfig] | ControllerConfig | np.ndarray | None = None,
                   *, encoders: Encoders | None = None) -> BatchResult:
    """Simulate B robots (same operator and horizon) over the one kernel, in parallel.

    reals: B plant parameter sets, or a packed (B, 3, N_PLANT_PARAMS) array
    (see :func:`ropod.plant.decoupled.plant_params`). configs: one config for all,
    B configs, or a packed (B, 3, N_CONTROLLER_PARAMS) array. Encoder noise is
    not applied in batches (use :func:`simulate` for noisy single runs).
    """
    encoders = encoders or Encoders()
    if isinstance(configs, np.ndarray):
        cP = np.ascontiguousarray(configs, dtype=float)
        dt = float(cP[0, 0, C_DT])
    else:
        configs = configs or ControllerConfig()
        if isinstance(configs, ControllerConfig):
            configs = [configs]
        dt = configs[0].dt
        if any(c.dt != dt for c in configs):
            raise ParameterError("configs: all must share one dt")
        cP = np.stack([c.kernel_params() for c in configs])
    if isinstance(reals, np.ndarray):
        pP = np.ascontiguousarray(reals, dtype=float)
    else:
        pP = np.stack([plant_params(r, dt=dt) for r in reals])
    if cP.shape[0] == 1 and pP.shape[0] > 1:
        cP = np.ascontiguousarray(np.broadcast_to(cP, (pP.shape[0],) + cP.shape[1:]))
    if cP.shape[0] != pP.shape[0]:
        raise ParameterError(f"configs ({cP.shape[0]}) and reals ({pP.shape[0]}) differ in count")
    check_positive("duration", duration)
    n = int(round(duration / dt))
    timepts = np.arange(n) * dt
    push, target = operator.sample(timepts)
    if not operator.tracking:
        target = target[:1]
    if operator.push is None:
        push = push[:1]
    B = pP.shape[0]
    pos, vel = np.zeros((B, 3)), np.zeros((B, 3))
    faults = np.zeros(B, dtype=np.int64)
    _batch(cP, pP, operator.kernel_params(), operator.tracking, push, target, np.zeros((1, 3)),
           encoders.resolution_array(), dt, n, pos, vel, faults)
    return BatchResult(pos, vel, faults)
