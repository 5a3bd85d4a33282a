"""The closed loop: plant + encoders + controller + operator at the control rate.

Each period k (t_k = k dt): the encoders read the plant's position at t_k,
the controller returns its wrench F_k, the person pushes with F_push,k
(looking at the true velocity), and the plant moves under F_k + F_push,k held
until t_{k+1}. The controller never sees the push; the response carries both
the true push and the observer's estimate so they can be compared from outside.

The plant is either the decoupled base of eq. (1) (:mod:`ropod.plant.decoupled`)
or the omni-wheel base with friction per wheel (:mod:`ropod.plant.omni`); the
kernel gets the parameters of one of them (the other ``None``) and calls
``plant_step`` or ``omni_step``. Both states are records with the body position and
twist as fields ``position`` and ``velocity``, so encoders and operator read them the same way.

The kernel takes its inputs in groups (:class:`Robot`, :class:`Controller`,
:class:`Hand`, :class:`Sensor`, and optionally :class:`Reference` and
:class:`Recording`). What is unused is ``None``: the omni plant's or the
decoupled plant's parameters (the other runs), the encoder noise, the
reference trajectory, the record. numba compiles one specialisation per
combination and prunes the branches of a ``None`` argument (of the function
that tests it, not a member of a group: :func:`closed_loop` hands the members
that may be None on to its loop as arguments), so a batch runs the loop
without noise, references, record or omni plant in its code. :func:`simulate` passes noise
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
from typing import NamedTuple

import numpy as np

from .._jit import (
    GENERIC,
    njit_closure,
    njit_inline,
    njit_kernel,
    njit_parallel,
    prange,
)
from ..control.config import ControllerConfig
from ..control.controller import CompliantController
from ..control.faults import Fault
from ..control.records import STATE, records
from ..control.step import controller_step, kernel_structure
from ..kinematics import CastorGeometry
from ..params import ParameterError, RobotParams, check_positive
from ..plant.decoupled import (
    PLANT,
    PLANT_STATE,
    DecoupledPlant,
    FrictionCurve,
    plant_params,
    plant_step,
    plant_structure,
)
from ..plant.omni import OmniParams, OmniPlant, omni_step
from ..plant.sensors import Encoders, quantise
from .operator import Operator, operator_push
from .response import Response


class Robot(NamedTuple):
    """The simulated base: one of ``decoupled`` (ropod.plant.decoupled's parameters, eq. 1) and
    ``omni`` (ropod.plant.omni's) is given, the other None; ``state`` the plant's state."""

    decoupled: np.ndarray | None
    omni: np.ndarray | None
    state: np.ndarray


class Controller(NamedTuple):
    """The controller's records (ropod.control.records): parameters and state, (1,) each, and wheels."""

    params: np.ndarray
    state: np.ndarray
    wheels: np.ndarray


class Hand(NamedTuple):
    """The person (ropod.sim.operator): parameters, state, whether the hand tracks ``target``,
    and the per-step scripted push (N, N, N m) and target velocity (m/s, m/s, rad/s)."""

    params: np.ndarray
    state: np.ndarray
    tracking: bool
    push: np.ndarray
    target: np.ndarray


class Sensor(NamedTuple):
    """The encoders: resolution (3,) (m, m, rad; 0: ideal) and per-step noise (or None: none)."""

    resolution: np.ndarray
    noise: np.ndarray | None


class Reference(NamedTuple):
    """The controller's reference trajectory: velocity and acceleration, per step or constant."""

    velocity: np.ndarray
    acceleration: np.ndarray


# one recorded sample: the true state, the push and what the controller did with it
SAMPLE = np.dtype([
    ("position", np.float64, (3,)),         # plant's body position (m, m, rad)
    ("velocity", np.float64, (3,)),         # plant's body twist (m/s, m/s, rad/s)
    ("push", np.float64, (3,)),             # the true push (N, N, N m)
    ("force", np.float64, (3,)),            # the controller's applied wrench (N, N, N m)
    ("f_ext_hat", np.float64, (3,)),        # the observer's estimate of the push (N, N, N m)
    ("force_unlimited", np.float64, (3,)),  # the wrench without the acceleration limit (N, N, N m)
    ("aid_factor", np.float64, (3,)),       # the fades' factor alpha (1)
    ("world_pose", np.float64, (3,)),       # omni plant: world X, Y (m), yaw (rad); 0 for the decoupled
    ("fault", np.int64),                    # the controller's Fault this period
])
SIGNALS = ("position", "velocity", "push", "force", "f_ext_hat", "force_unlimited", "aid_factor")


class Recording(NamedTuple):
    """Where the kernel records: samples (m,) SAMPLE, wheel_force (m, n_wheels) N along each drive."""

    samples: np.ndarray
    wheel_force: np.ndarray


@njit_inline
def _at(arr, k, i):
    """Element i of step k of a per-step input, or of its only row when constant (broadcast)."""
    return arr[k, i] if arr.shape[0] > 1 else arr[0, i]


@njit_inline
def _reference(reference, k, vr, ar):
    """The reference of step k into vr, ar (x_ref = 0 without one: zeros, written before the loop)."""
    for i in range(3):
        vr[i] = _at(reference.velocity, k, i)
        ar[i] = _at(reference.acceleration, k, i)


@njit_inline
def _record(sample, wheel_force, robot_state, cs, wheels, allocates, push, out, code):
    """A recorded sample: the true plant state (its record), push, wrench and the controller's view."""
    for i in range(3):
        sample.position[i] = robot_state.position[i]
        sample.velocity[i] = robot_state.velocity[i]
        sample.push[i] = push[i]
        sample.force[i] = out[i]
        sample.f_ext_hat[i] = cs.f_hat[i]
        sample.force_unlimited[i] = cs.f_unlimited[i]
        sample.aid_factor[i] = cs.alpha[i]
    if allocates:
        for j in range(wheels.shape[0]):
            wheel_force[j] = wheels[j].force
    sample.fault = code


@njit_kernel
def closed_loop(robot, controller, hand, sensor, reference, recording, dt, n_steps, every, scratch,
                c_structure, p_structure):
    """Run ``n_steps`` periods; record every ``every``-th sample.

    robot, controller, hand, sensor: :class:`Robot`, :class:`Controller`, :class:`Hand`,
    :class:`Sensor`. Per-step inputs (push, target, noise, the reference) are
    (n_steps, 3) or (1, 3) for constants. reference: :class:`Reference`, or None for
    x_ref = 0. recording: :class:`Recording` of ceil(n_steps / every) samples, or None.
    scratch is a (6, 3) work array (the kernel allocates nothing).
    c_structure, p_structure: the controller's and the plant's kernel structure
    (``kernel_structure``, ``plant_structure``), constants of a
    batch's specialisation (:func:`_batch_kernel`), or GENERIC.
    Returns the first fault code (0 if none).
    """
    # the members that may be None are handed on as arguments, where numba prunes their branches
    return _periods(robot.decoupled, robot.omni, sensor.noise, reference, recording, robot.state, controller,
                    hand, sensor.resolution, dt, n_steps, every, scratch, c_structure, p_structure)


@njit_kernel
def _periods(decoupled, omni, noise, reference, recording, pS, controller, hand, resolution, dt, n_steps, every,
             scratch, c_structure, p_structure):
    """:func:`closed_loop`'s periods, its optional members (None: unused) as arguments of their own."""
    meas, out, force, push, vr, ar = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4], scratch[5]
    out[:] = 0.0
    vr[:] = 0.0
    ar[:] = 0.0
    p, cs, wheels = controller.params[0], controller.state[0], controller.wheels
    ps = pS[0]  # the plant's state record
    first_fault = Fault.NONE
    # counters, not k % every: that integer division per period was 13 ns per axis-step of a batch
    r, next_record = 0, 0
    for k in range(n_steps):
        # the encoders read the plant's position at t_k: noise and quantisation
        for i in range(3):
            x = ps.position[i]
            if noise is not None:
                x += _at(noise, k, i)
            meas[i] = quantise(x, resolution[i])
        if reference is not None:
            _reference(reference, k, vr, ar)
        code = controller_step(p, cs, wheels, k * dt, meas, vr, ar, out, c_structure)
        if code != Fault.NONE and first_fault == Fault.NONE:
            first_fault = code
        for i in range(3):
            push[i] = operator_push(hand.params, hand.state, i, _at(hand.push, k, i), _at(hand.target, k, i),
                                    ps.velocity[i], dt, hand.tracking)
            force[i] = out[i] + push[i]
        if recording is not None and k == next_record:
            sample = recording.samples[r]
            _record(sample, recording.wheel_force[r], ps, cs, wheels, p.allocate, push, out, code)
            if omni is not None:  # the omni plant's world pose (the decoupled plant has none)
                for i in range(3):
                    sample.world_pose[i] = ps.world[i]
            r += 1
            next_record += every
        # the plant moves under the wrench and the push for dt (the one of the two plants given)
        if decoupled is not None:
            plant_step(decoupled, pS, force, dt, p_structure)
        if omni is not None:
            omni_step(omni, pS, force, dt)
    return first_fault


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


def _refuse_slope(config: ControllerConfig) -> None:
    """The compiled closed loop has a level floor, no IMU and no castors: slope compensation there would
    do nothing, and a castor controller's wheel rows would stand still."""
    if config.slope is not None:
        raise ParameterError(field="config.slope", value="(configured)",
                             rule="slope compensation needs a floor and an IMU: the compiled closed loop has "
                                  "neither; run it with ropod.sim.incline.simulate_on_floor")
    if isinstance(config.wheel_geometry, CastorGeometry):
        raise ParameterError(field="config.geometry", value="(castor drives)",
                             rule="a castor controller follows its pivots, which this decoupled or omni-wheel "
                                  "closed loop has not: run it on the castor base (ropod run --sim, or "
                                  "ropod.sim.docked.simulate_docked with base=CastorBase())")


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
    _refuse_slope(config)
    encoders = encoders or Encoders()
    check_positive("duration", duration)
    dt = config.dt
    n = int(round(duration / dt))
    if int(record_every) != record_every or record_every < 1:
        raise ParameterError(f"record_every = {record_every!r}: must be an integer >= 1")
    every = int(record_every)
    robot = Robot(*_plant_arrays(real, plant, friction, dt, initial_velocity))
    controller = CompliantController(config)
    controller.activate()
    timepts = np.arange(n) * dt
    push, target = operator.kernel_inputs(timepts)
    # ideal encoders add a constant zero row rather than passing None: x + 0.0 is x, and the
    # single runs, noisy or not, then share one compiled specialisation per plant (a cold
    # compile is 20-40 s; the add costs nothing measurable at one robot)
    noise = encoders.noise(n) if any(tuple(encoders.noise_std)) else np.zeros((1, 3))
    if v_ref is None and a_ref is None:
        reference = None
    else:
        reference = Reference(_per_step(np.zeros(3) if v_ref is None else v_ref, n, "v_ref"),
                              _per_step(np.zeros(3) if a_ref is None else a_ref, n, "a_ref"))
    m = (n + every - 1) // every
    recording = Recording(records(SAMPLE, m), np.zeros((m, len(controller.wheel_forces))))
    hand = Hand(operator.kernel_params(), np.zeros(3), operator.tracking, push, target)
    first = closed_loop(robot, Controller(controller.params, controller.kernel_state, controller.wheels), hand,
                        Sensor(encoders.resolution_array(), noise), reference, recording, dt, n, every,
                        np.zeros((6, 3)), GENERIC, GENERIC)
    samples = recording.samples
    return Response(timepts=timepts[::every], **{name: samples[name] for name in SIGNALS},
                    wheel_force=recording.wheel_force, fault=samples["fault"], first_fault=int(first),
                    world_pose=samples["world_pose"] if robot.omni is not None else None)


@njit_parallel
def _batch(cP, cS, cW, pP, pS, hand, resolution, dt, n_steps, faults, c_structure, p_structure):
    for b in prange(cP.shape[0]):
        own = Hand(hand.params, np.zeros(3), hand.tracking, hand.push, hand.target)
        # the decoupled plant, ideal encoders, x_ref = 0, no record (final states only)
        faults[b] = closed_loop(Robot(pP[b], None, pS[b:b + 1]), Controller(cP[b:b + 1], cS[b:b + 1], cW[b]),
                                own, Sensor(resolution, None), None, None, dt, n_steps, n_steps,
                                np.zeros((6, 3)), c_structure, p_structure)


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
        if c_structure == GENERIC:
            # a run-time int, not a literal: the controller step's generic specialisation, the
            # one every single run and the real-time update use (compiled once per process)
            def run(cP, cS, cW, pP, pS, hand, resolution, dt, n_steps, faults):
                _batch(cP, cS, cW, pP, pS, hand, resolution, dt, n_steps, faults, np.int64(GENERIC), p_structure)
        else:
            def run(cP, cS, cW, pP, pS, hand, resolution, dt, n_steps, faults):
                _batch(cP, cS, cW, pP, pS, hand, resolution, dt, n_steps, faults, c_structure, p_structure)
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

    reals: B plant parameter sets, or a (B, 3) array of
    :data:`ropod.plant.decoupled.PLANT` records (see :func:`ropod.plant.decoupled.plant_params`). configs: one config for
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
    for c in configs:
        _refuse_slope(c)
    cP = np.concatenate([c.kernel_params() for c in configs]).view(np.recarray)
    tables = [c.wheel_table() for c in configs]
    if len({t.shape for t in tables}) != 1:
        raise ParameterError("configs: all must have the same number of wheels (geometry or wheel_nominal)")
    cW = np.stack(tables).view(np.recarray)  # one table per robot: its last fields are the robot's outputs
    if isinstance(reals, np.ndarray):
        if reals.dtype != PLANT or reals.ndim != 2 or reals.shape[1] != 3:
            raise ParameterError(f"reals: an array must be (B, 3) PLANT records (plant_params of each "
                                 f"robot, stacked), not {reals.dtype} {reals.shape}")
        pP = np.ascontiguousarray(reals).view(np.recarray)
    else:
        pP = np.stack([plant_params(r, dt=dt) for r in reals]).view(np.recarray)
    if cP.shape[0] == 1 and pP.shape[0] > 1:
        cP, cW = np.repeat(cP, pP.shape[0]).view(np.recarray), np.repeat(cW, pP.shape[0], axis=0).view(np.recarray)
    if cP.shape[0] != pP.shape[0]:
        raise ParameterError(f"configs ({cP.shape[0]}) and reals ({pP.shape[0]}) differ in count")
    check_positive("duration", duration)
    n = int(round(duration / dt))
    timepts = np.arange(n) * dt
    push, target = operator.kernel_inputs(timepts)
    B = pP.shape[0]
    pS = records(PLANT_STATE, B)  # each robot's plant state, at rest at the origin
    faults = np.zeros(B, dtype=np.int64)
    # the batch's kernel is compiled for what its robots may need (the first call with a
    # new structure compiles, later ones load it from the cache)
    hand = Hand(operator.kernel_params(), np.zeros(3), operator.tracking, push, target)
    _batch_kernel(kernel_structure(cP), plant_structure(pP))(
        cP, records(STATE, B), cW, pP, pS, hand, encoders.resolution_array(), dt, n, faults)
    return BatchResult(pS.position.copy(), pS.velocity.copy(), faults)
