"""The closed loop: plant + encoders + controller + operator at the control rate.

Each period k (t_k = k dt): the encoders read the plant's position at t_k,
the controller returns its wrench F_k, the person pushes with F_push,k
(looking at the true velocity), and the plant moves under F_k + F_push,k held
until t_{k+1}. The controller never sees the push; the response carries both
the true push and the observer's estimate so they can be compared from outside.

The plant is either the decoupled base of eq. (1) (:mod:`ropod.plant.decoupled`)
or the omni-wheel base with friction per wheel (:mod:`ropod.plant.omni`); the
kernel gets the parameters of one of them (the other ``None``) and calls
``plant_step`` or ``omni_step``. Both keep body position and twist in columns
S_POS, S_VEL of the state, so encoders and operator read them the same way.

The kernel's optional inputs are ``None`` when unused: the omni parameters
(then the decoupled plant runs), the encoder noise, the reference trajectory
and the record. numba compiles one specialisation per combination and prunes
the branches of a ``None`` argument, so a batch runs the loop without noise,
references, record or omni plant in its code. :func:`simulate` passes noise
always (a zero row for ideal encoders), so noisy and ideal single runs share
one specialisation per plant. (With them present as arrays
of zeros and run-time switches, the batch cost 45 instead of 39 ns per
axis-step on one thread: nothing of it executed, but its code and registers
were there.)

The whole loop is one compiled kernel; :func:`simulate_batch` runs many robots
(different parameters, same horizon) over the same kernel in parallel. A
batch also compiles it for its *structure* (``ropod._jit.has``): the discrete
choices its robots share (laws, observer order, fades, limits, allocation,
Stribeck friction, sub-steps) are constants of its specialisation, so the code
of the others is not in it (39 -> 27 ns per axis-step on one thread for the
benchmark's batch). :func:`simulate` runs the generic specialisation, which
reads every choice from the parameters, so that one compiled kernel serves all
configurations; both give the same floats (tests/test_sim.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._jit import (
    GENERIC,
    njit_closure,
    njit_inline,
    njit_kernel,
    njit_parallel,
    prange,
)
from ..control.controller import (
    A_FORCE,
    FAULT_NONE,
    FAULT_REASONS,
    N_CONTROLLER_STATE,
    X_ALPHA,
    X_F_HAT,
    X_F_UNLIMITED,
    CompliantController,
    ControllerConfig,
    controller_step,
    kernel_structure,
)
from ..params import AXES, ParameterError, RobotParams, check_positive
from ..plant import omni as _omni
from ..plant.decoupled import (
    N_PLANT_STATE,
    S_POS,
    S_VEL,
    DecoupledPlant,
    FrictionCurve,
    plant_params,
    plant_step,
    plant_structure,
)
from ..plant.omni import S_WORLD, OmniParams, OmniPlant, omni_step
from ..plant.sensors import Encoders, quantise
from .operator import N_OPERATOR_STATE, Operator, operator_push

# encoders and operator read S_POS, S_VEL of either plant's state
if (_omni.S_POS, _omni.S_VEL) != (S_POS, S_VEL):  # pragma: no cover - layout guard
    raise ImportError("omni and decoupled plant states must share the S_POS, S_VEL columns")


@njit_inline
def _at(arr, k, i):
    """Element i of step k of a per-step input, or of its only row when constant (broadcast)."""
    return arr[k, i] if arr.shape[0] > 1 else arr[0, i]


# recorded signals, per axis
SIGNALS = ("position", "velocity", "push", "force", "f_ext_hat", "force_unlimited", "aid_factor")
R_POS, R_VEL, R_PUSH, R_FORCE, R_FHAT, R_UNLIMITED, R_ALPHA = range(len(SIGNALS))

@njit_kernel
def closed_loop(cP, cS, cA, pP, wP, pS, oP, oS, tracking, push, target, noise, resolution,
                v_ref, a_ref, dt, n_steps, every, rec, rec_wheel, rec_world, rec_fault, scratch,
                c_structure, p_structure):
    """Run ``n_steps`` periods; record every ``every``-th sample.

    wP: None for the decoupled plant (pP (3, N_PLANT_PARAMS) drives ``plant_step``),
    or the omni plant's (N_OMNI_PARAMS,) parameters (``omni_step``; pP None).
    pS: the plant's state, (3, N_PLANT_STATE) or (3, N_OMNI_STATE).
    Per-step inputs (push, target, noise, v_ref, a_ref) are (n_steps, 3) or
    (1, 3) for constants; noise None: ideal encoders up to ``resolution``;
    v_ref and a_ref both None: x_ref = 0. rec (m, 3, N_SIGNALS) takes the
    signals of SIGNALS, rec_wheel (m, n_wheels) the wheel forces, rec_fault (m,)
    the fault codes, rec_world (m, 3) the omni plant's world pose X, Y, yaw
    (not written for the decoupled plant, which has none); all four None: no
    record. scratch is a (6, 3) work array (the kernel allocates nothing).
    c_structure, p_structure: the controller's and the plant's kernel structure
    (``kernel_structure``, ``plant_structure``), constants of a
    batch's specialisation (:func:`_batch_kernel`), or GENERIC.
    Returns the first fault code (0 if none).
    """
    meas, out, force, hand, vr, ar = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4], scratch[5]
    out[:] = 0.0
    if v_ref is None:
        vr[:] = 0.0
        ar[:] = 0.0
    first_fault = FAULT_NONE
    # counters, not k % every: that integer division per period was 13 ns per axis-step of a batch
    r, next_record = 0, 0
    for k in range(n_steps):
        for i in range(3):
            x = pS[i, S_POS]
            if noise is not None:
                x += _at(noise, k, i)
            meas[i] = quantise(x, resolution[i])
            if v_ref is not None:
                vr[i] = _at(v_ref, k, i)
                ar[i] = _at(a_ref, k, i)
        code = controller_step(cP, cS, cA, k * dt, meas, vr, ar, out, c_structure)
        if code != FAULT_NONE and first_fault == FAULT_NONE:
            first_fault = code
        for i in range(3):
            hand[i] = operator_push(oP, oS, i, _at(push, k, i), _at(target, k, i), pS[i, S_VEL], dt,
                                    tracking)
            force[i] = out[i] + hand[i]
        if rec is not None and k == next_record:
            for i in range(3):
                rec[r, i, R_POS] = pS[i, S_POS]
                rec[r, i, R_VEL] = pS[i, S_VEL]
                rec[r, i, R_PUSH] = hand[i]
                rec[r, i, R_FORCE] = out[i]
                rec[r, i, R_FHAT] = cS[i, X_F_HAT]
                rec[r, i, R_UNLIMITED] = cS[i, X_F_UNLIMITED]
                rec[r, i, R_ALPHA] = cS[i, X_ALPHA]
            for j in range(cA.shape[0]):
                rec_wheel[r, j] = cA[j, A_FORCE]
            rec_fault[r] = code
            if wP is not None:
                for i in range(3):
                    rec_world[r, i] = pS[i, S_WORLD]
            r += 1
            next_record += every
        # (two tests, each on the argument that is None where its call must go: numba prunes
        # a branch on a None argument, not one on an array)
        if pP is not None:
            plant_step(pP, pS, force, dt, p_structure)
        if wP is not None:
            omni_step(wP, pS, force, dt)
    return first_fault


@dataclass(frozen=True)
class Response:
    """Time response of the closed loop (python-control style: named fields).

    timepts (N,) s; position, velocity (N, 3) true plant state (m, m, rad /
    m/s, m/s, rad/s); push (N, 3) the true push (N, N, N m); f_ext_hat (N, 3)
    the observer's estimate; force (N, 3) the controller's applied wrench;
    force_unlimited (N, 3) the wrench it would have commanded without the
    acceleration limit (same state; before wheel limits); aid_factor (N, 3)
    the speed fade alpha; wheel_force (N, n_wheels) N along each drive
    direction; fault (N,) the fault code per sample; first_fault the first seen;
    world_pose (N, 3) world X, Y (m) and yaw (rad) of the omni-wheel plant
    (None for the decoupled plant, whose axes are not a rigid body's pose).
    """

    timepts: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    push: np.ndarray
    f_ext_hat: np.ndarray
    force: np.ndarray
    force_unlimited: np.ndarray
    aid_factor: np.ndarray
    wheel_force: np.ndarray
    fault: np.ndarray
    first_fault: int
    world_pose: np.ndarray | None = None

    @property
    def reason(self) -> str:
        return FAULT_REASONS[self.first_fault]

    def signals(self) -> dict[str, np.ndarray]:
        """Flat named columns with units, for CSV/JSON output."""
        cols = {"time_s": self.timepts}
        units = {"position": ("m", "m", "rad"), "velocity": ("m_per_s", "m_per_s", "rad_per_s"),
                 "push": ("N", "N", "N_m"), "f_ext_hat": ("N", "N", "N_m"), "force": ("N", "N", "N_m"),
                 "force_unlimited": ("N", "N", "N_m"), "aid_factor": ("1", "1", "1")}
        for name, u in units.items():
            arr = getattr(self, name)
            for i, axis in enumerate(AXES):
                cols[f"{name}_{axis}_{u[i]}"] = arr[:, i]
        for j in range(self.wheel_force.shape[1]):
            cols[f"wheel_force_{j}_N"] = self.wheel_force[:, j]
        if self.world_pose is not None:
            for i, name in enumerate(("X_m", "Y_m", "yaw_rad")):
                cols[f"world_{name}"] = self.world_pose[:, i]
        cols["fault"] = self.fault.astype(float)
        return cols


def _per_step(arr: np.ndarray, n: int, name: str) -> np.ndarray:
    arr = np.ascontiguousarray(arr, dtype=float)
    if arr.ndim == 1:
        arr = arr.reshape(1, 3)
    if arr.shape not in ((1, 3), (n, 3)) or not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name}: must be finite with shape (1, 3) or ({n}, 3)")
    return arr


def _plant_arrays(real, plant, friction, dt: float, initial_velocity):
    """(decoupled params or None, omni params or None, state) for :func:`simulate`."""
    if plant is None:
        if not isinstance(real, RobotParams):
            raise ParameterError(f"real = {real!r}: must be a RobotParams (or pass plant=)")
        decoupled = DecoupledPlant(real, friction, dt)
        decoupled.reset(velocity=initial_velocity)
        return decoupled.params, None, decoupled.state
    if real is not None:
        raise ParameterError(f"real = {real!r}: must be None when plant= gives the simulated base")
    if friction is not None:
        raise ParameterError("friction: applies to the decoupled plant only; the omni plant's "
                             "friction is per wheel (OmniParams.wheels)")
    if isinstance(plant, OmniParams):
        omni = OmniPlant(plant, dt)
    elif isinstance(plant, OmniPlant):
        if plant.dt != dt:
            raise ParameterError(f"plant.dt = {plant.dt!r}: must equal the controller's dt = {dt!r}")
        omni = OmniPlant(plant.params_obj, dt)  # fresh state: the caller's plant is not moved
    else:
        raise ParameterError(f"plant = {plant!r}: must be None, an OmniParams or an OmniPlant")
    omni.reset(velocity=initial_velocity)
    return None, omni.params, omni.state


def simulate(real: RobotParams | None, operator: Operator, duration: float,
             config: ControllerConfig | None = None, *,
             friction: dict[str, FrictionCurve] | None = None,
             encoders: Encoders | None = None, record_every: int = 1,
             v_ref=None, a_ref=None, initial_velocity=(0.0, 0.0, 0.0),
             plant: OmniParams | OmniPlant | None = None) -> Response:
    """Simulate one robot for ``duration`` s at the controller's rate.

    real: the simulated decoupled base of eq. (1) (only the simulator knows it);
        None when ``plant`` is given.
    plant: an omni-wheel base (:class:`OmniParams`, or an :class:`OmniPlant`
        whose parameters are used from rest; it is not moved) instead of
        ``real``; the response then carries ``world_pose``.
    config: controller configuration (defaults: Table III nominal, Table IV desired).
    friction: per-axis low-speed friction curves for the decoupled plant (static, Stribeck).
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
    pP, wP, pS = _plant_arrays(real, plant, friction, dt, initial_velocity)
    controller = CompliantController(config)
    controller.activate()
    timepts = np.arange(n) * dt
    push, target = operator.kernel_inputs(timepts)
    # ideal encoders add a constant zero row rather than passing None: x + 0.0 is x, and the
    # single runs, noisy or not, then share one compiled specialisation per plant (a cold
    # compile is 20-40 s; the add costs nothing measurable at one robot)
    noise = encoders.noise(n) if any(tuple(encoders.noise_std)) else np.zeros((1, 3))
    if v_ref is None and a_ref is None:
        vr = ar = None
    else:
        vr = _per_step(np.zeros(3) if v_ref is None else v_ref, n, "v_ref")
        ar = _per_step(np.zeros(3) if a_ref is None else a_ref, n, "a_ref")
    m = (n + every - 1) // every
    rec = np.zeros((m, 3, len(SIGNALS)))
    rec_wheel = np.zeros((m, controller.alloc.shape[0]))
    rec_world = np.zeros((m if wP is not None else 1, 3))
    rec_fault = np.zeros(m, dtype=np.int64)
    op_state = np.zeros((3, N_OPERATOR_STATE))
    first = closed_loop(controller.params, controller.state, controller.alloc, pP, wP, pS,
                        operator.kernel_params(), op_state, operator.tracking,
                        push, target, noise, encoders.resolution_array(), vr, ar, dt, n, every,
                        rec, rec_wheel, rec_world, rec_fault, np.zeros((6, 3)), GENERIC, GENERIC)
    signals = {name: rec[:, :, j] for j, name in enumerate(SIGNALS)}
    return Response(timepts=timepts[::every], **signals, wheel_force=rec_wheel, fault=rec_fault,
                    first_fault=int(first), world_pose=rec_world if wP is not None else None)


@njit_parallel
def _batch(cP, cA, pP, oP, tracking, push, target, resolution, dt, n_steps, final_pos, final_vel, faults,
           c_structure, p_structure):
    for b in prange(cP.shape[0]):
        cS = np.zeros((3, N_CONTROLLER_STATE))
        alloc = cA.copy()  # its last columns are per-robot outputs
        pS = np.zeros((3, N_PLANT_STATE))
        oS = np.zeros((3, N_OPERATOR_STATE))
        # the decoupled plant, ideal encoders, x_ref = 0, no record (final states only)
        faults[b] = closed_loop(cP[b], cS, alloc, pP[b], None, pS, oP, oS, tracking, push, target, None,
                                resolution, None, None, dt, n_steps, n_steps, None, None, None, None,
                                np.zeros((6, 3)), c_structure, p_structure)
        for i in range(3):
            final_pos[b, i] = pS[i, S_POS]
            final_vel[b, i] = pS[i, S_VEL]


_BATCH_KERNELS: dict = {}


def _batch_kernel(c_structure: int, p_structure: int):
    """_batch compiled for one structure: a small jitted function that passes both as
    constants, so numba types them as literals and compiles (or loads from its cache)
    a specialisation of _batch and closed_loop with them folded in.

    (Not numba.literally: a dispatcher that asks for a literal re-runs type
    inference on every call from Python, seconds for this kernel.)
    """
    key = (c_structure, p_structure)
    if key not in _BATCH_KERNELS:
        def run(cP, cA, pP, oP, tracking, push, target, resolution, dt, n_steps, pos, vel, faults):
            _batch(cP, cA, pP, oP, tracking, push, target, resolution, dt, n_steps, pos, vel, faults,
                   c_structure, p_structure)
        _BATCH_KERNELS[key] = njit_closure(run)
    return _BATCH_KERNELS[key]


@dataclass(frozen=True)
class BatchResult:
    """Final state of each robot of a batch: position, velocity (B, 3); first fault (B,)."""

    position: np.ndarray
    velocity: np.ndarray
    fault: np.ndarray


def simulate_batch(reals: list[RobotParams] | np.ndarray, operator: Operator, duration: float,
                   configs: list[ControllerConfig] | ControllerConfig | None = None,
                   *, encoders: Encoders | None = None) -> BatchResult:
    """Simulate B robots (same operator and horizon) over the one kernel, in parallel.

    reals: B plant parameter sets, or a packed (B, 3, N_PLANT_PARAMS) array
    (see :func:`ropod.plant.decoupled.plant_params`). configs: one config for
    all, or B configs sharing dt and wheel geometry. Encoder noise is not
    applied in batches (use :func:`simulate` for noisy single runs).

    The kernel is compiled for what the robots may need (``kernel_structure``:
    the laws, fades, limits and allocation any of them has; ``plant_structure``):
    about 30 s the first time a structure is met, from numba's cache after that.
    Configurations of different observer orders share the generic kernel.
    """
    encoders = encoders or Encoders()
    configs = configs or ControllerConfig()
    if isinstance(configs, ControllerConfig):
        configs = [configs]
    dt = configs[0].dt
    if any(c.dt != dt or c.geometry != configs[0].geometry or c.wheel_limits != configs[0].wheel_limits
           for c in configs):
        raise ParameterError("configs: all must share one dt, geometry and wheel_limits")
    cP = np.stack([c.kernel_params() for c in configs])
    cA = configs[0].allocation_table()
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
    push, target = operator.kernel_inputs(timepts)
    B = pP.shape[0]
    pos, vel = np.zeros((B, 3)), np.zeros((B, 3))
    faults = np.zeros(B, dtype=np.int64)
    # the batch's kernel is compiled for what its robots may need (the first call with a
    # new structure compiles, later ones load it from the cache)
    c_structure = kernel_structure(cP, cA)
    _batch_kernel(c_structure, plant_structure(pP))(
        cP, cA, pP, operator.kernel_params(), operator.tracking, push, target, encoders.resolution_array(),
        dt, n, pos, vel, faults)
    return BatchResult(pos, vel, faults)
