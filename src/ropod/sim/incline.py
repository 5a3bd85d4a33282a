"""A base on an inclined floor, its IMU and its controller, period by period.

The decoupled plant of eq. (1) (:class:`ropod.plant.decoupled.DecoupledPlant`),
its axes the body axes and its yaw the heading on the floor, feels gravity's
in-plane part ``M g_b`` (:class:`ropod.plant.floor.Floor`, the true mass) besides the
motors and the person. Its encoders are those of :class:`ropod.plant.sensors.Encoders`;
its IMU (:class:`ropod.plant.imu.Imu`) reads the specific force ``a_b - g_b`` of the
base's centre and its yaw rate. The controller (:class:`ropod.control.CompliantController`)
takes both each period, as a real base hands them over, and never sees the floor.

The loop runs in Python around the compiled controller update and plant step (a
few tens of microseconds a period): a minute of simulated time takes seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control import CompliantController, ControllerConfig
from ..control.faults import Fault
from ..control.gravity import SlopeCompensation
from ..params import STANDARD_GRAVITY, ParameterError, RobotParams, check_finite, check_positive
from ..plant.brake import Brake
from ..plant.decoupled import DecoupledPlant, FrictionCurve, plant_params, plant_step
from ..plant.floor import Floor
from ..plant.imu import Imu, ImuStream
from ..plant.sensors import Encoders
from .operator import Operator, person_wrench
from .response import Response


@dataclass(frozen=True)
class InclineResponse:
    """A run on a floor: the closed loop's :class:`Response` (with ``world_pose``) and the slope.

    slope (N,): the floor's true slope under the base (rad); slope_estimate (N,): the
    controller's estimate (rad; NaN without slope compensation); gravity (N, 3): gravity's
    true body wrench on the base (N, N, N m); gravity_hat (N, 3): the controller's estimate
    of it, held against by the motors (zero without compensation).
    """

    response: Response
    slope: np.ndarray
    slope_estimate: np.ndarray
    gravity: np.ndarray
    gravity_hat: np.ndarray
    braked: np.ndarray

    @property
    def rolled(self) -> float:
        """Distance (m) the base travelled from its first fault to the end of the run (0 without one):
        what it rolled before the brake held, if it did."""
        faulted = np.flatnonzero(self.response.fault != 0)
        if not faulted.size:
            return 0.0
        pose = self.response.world_pose
        return float(np.sum(np.hypot(*np.diff(pose[faulted[0]:, :2], axis=0).T)))


def simulate_on_floor(real: RobotParams, operator: Operator, duration: float, floor: Floor,
                      config: ControllerConfig | None = None, *, heading: float = 0.0,
                      friction: dict[str, FrictionCurve] | None = None, encoders: Encoders | None = None,
                      imu: Imu | None = None, brake: Brake | None = None,
                      fault: tuple[str, float] | None = None) -> InclineResponse:
    """Simulate the base on ``floor`` for ``duration`` s from rest at the world origin.

    real: the true base (its masses are what gravity acts on); heading: initial yaw on the
    floor (rad, REP-103 world frame); imu: the part (the ICM-42688-P, seed 0, by default);
    the controller reads it only if ``config.slope`` is set; brake: the wheels' brake
    (:class:`ropod.plant.brake.Brake` by default), applied while the controller's ``brake``
    output asks for it; fault: ``(kind, time s)``, one of :data:`FAULTS` from that time on.
    Other arguments as for :func:`ropod.sim.closed_loop.simulate`.
    """
    config = config or ControllerConfig()
    if not isinstance(floor, Floor):
        raise ParameterError(f"floor = {floor!r}: must be a Floor")
    brake = brake or Brake()
    kind, fault_time = fault if fault is not None else (None, math.inf)
    if kind is not None and kind not in FAULTS:
        raise ParameterError(field="fault", value=kind, rule=f"must be one of {FAULTS}")
    if kind is not None:
        check_finite("fault time", fault_time)
    check_positive("duration", duration)
    heading = check_finite("heading", heading)
    encoders = encoders or Encoders()
    imu = imu or Imu()
    dt = config.dt
    n = int(round(duration / dt))
    plant = DecoupledPlant(real, friction, dt)
    free_wheels = plant.params
    controller = CompliantController(config)
    controller.activate()
    timepts = np.arange(n) * dt
    scripted, target = operator.sample(timepts)
    hand, hand_state, tracking = operator.kernel_params(), np.zeros(3), operator.tracking
    noise = encoders.noise(n)
    resolution = encoders.resolution_array()
    grid = resolution > 0.0
    step = np.where(grid, resolution, 1.0)
    # the IMU's four channels the controller takes (accelerometer x, y, z; gyro z), period by period
    # as a simulated base reads them: the same draws as level_calibrated's second of calibration
    stream = ImuStream(imu, dt)
    full_scale = np.array([imu.spec.accel_range] * 3 + [imu.spec.gyro_range])
    mass = (real.x.mass, real.y.mass)
    rec = {name: np.zeros((n, 3)) for name in ("position", "velocity", "push", "f_ext_hat", "force", "force_unlimited",
                                              "aid_factor", "world_pose", "gravity", "gravity_hat")}
    slope, slope_hat, fault = np.zeros(n), np.full(n, np.nan), np.zeros(n, dtype=np.int64)
    state = controller.kernel_state.view(np.ndarray)  # plain views of the record the kernel writes
    watched = {name: state[field][0] for name, field in (("f_ext_hat", "f_hat"), ("force_unlimited", "f_unlimited"),
                                                         ("aid_factor", "alpha"), ("gravity_hat", "gravity"))}
    pose = np.array([0.0, 0.0, heading])
    v = np.zeros(3)
    accel = np.zeros(3)  # the base's body acceleration over the last period (m/s^2, m/s^2, rad/s^2)
    specific = np.zeros(3)
    rate = np.zeros(3)
    push = np.empty(3)
    first = Fault.NONE
    braked = np.zeros(n, dtype=bool)
    asked_since = math.inf  # when the brake was asked for (s)
    out = np.zeros(3)
    frozen = None
    for k in range(n):
        theta = float(floor.slope_at(pose[0], pose[1])) if floor.profile else floor.slope
        psi = floor.downhill - pose[2]
        g_x = STANDARD_GRAVITY * math.sin(theta) * math.cos(psi)
        g_y = STANDARD_GRAVITY * math.sin(theta) * math.sin(psi)
        position = plant.state.position[0]
        measured = np.where(grid, step * np.floor((position + noise[k]) / step + 0.5),
                            position + noise[k])  # (ropod.plant.sensors.quantise)
        # the specific force a_b - g_b of the centre (ropod.plant.imu) and the yaw rate
        specific[0] = accel[0] - v[2] * v[1] - g_x
        specific[1] = accel[1] + v[2] * v[0] - g_y
        specific[2] = STANDARD_GRAVITY * math.cos(theta)
        rate[2] = v[2]
        reading = stream.read(specific, rate)
        if timepts[k] < fault_time:
            out = controller.update(timepts[k], measured, imu=reading)
        else:
            out = _faulty_update(controller, kind, timepts[k] - fault_time, timepts[k], measured, reading,
                                 full_scale, out, frozen)
            frozen = reading if frozen is None else frozen
        # the brake: holding engage_time after it was asked for, released at once
        asked_since = (min(asked_since, timepts[k]) if controller.brake else math.inf)
        braked[k] = timepts[k] - asked_since >= brake.engage_time
        if braked[k] != (plant.params is not free_wheels):
            plant.params = plant_params(brake.braked(real, theta), None, dt) if braked[k] else free_wheels
        person_wrench(hand, hand_state, scripted[k], target[k], v, dt, tracking, push)
        gravity = (mass[0] * g_x, mass[1] * g_y, 0.0)
        rec["force"][k] = out
        plant_step(plant.params, plant.state, out + push + gravity, dt)  # (all three finite: no check)
        v_new = plant.state.velocity[0].copy()
        accel = (v_new - v) / dt
        c, s = math.cos(pose[2]), math.sin(pose[2])
        mean = 0.5 * (v + v_new)
        pose += dt * np.array([c * mean[0] - s * mean[1], s * mean[0] + c * mean[1], mean[2]])
        v = v_new
        rec["position"][k] = plant.state.position[0]
        rec["velocity"][k], rec["push"][k], rec["world_pose"][k], rec["gravity"][k] = v, push, pose, gravity
        for name, view in watched.items():
            rec[name][k] = view
        slope[k] = theta
        slope_hat[k] = controller.slope_estimate
        fault[k] = controller.fault
        if first == Fault.NONE and controller.fault != Fault.NONE:
            first = controller.fault
    response = Response(timepts, rec["position"], rec["velocity"], rec["push"], rec["f_ext_hat"], rec["force"],
                        rec["force_unlimited"], rec["aid_factor"], np.zeros((n, 0)), fault, int(first),
                        rec["world_pose"])
    return InclineResponse(response, slope, slope_hat, rec["gravity"], rec["gravity_hat"], braked)


@dataclass(frozen=True)
class RampCrossing:
    """A run over a ramp's start, as the slopes requirements judge it.

    entered: time (s) of the first sample on the ramp's full slope; settled: time (s) from
    then until the estimate is within ``tolerance`` of the floor (inf: never); worst_error:
    the estimate's largest error (rad) from ``settle`` s after entering on; largest_step: the
    largest change (N) of the commanded planar force in one period within ``window`` s of
    entering.
    """

    entered: float
    settled: float
    worst_error: float
    largest_step: float


def largest_force_step(timepts, force, at: float, window: float = 1.0) -> float:
    """The largest change (N) of the commanded x or y force (``force`` (N, 3), one row per period at
    ``timepts`` s) in one period within ``window`` s of ``at`` (s)."""
    near = np.abs(np.asarray(timepts)[1:] - at) <= window
    return float(np.abs(np.diff(np.asarray(force)[:, :2], axis=0)).max(axis=1)[near].max())


def ramp_crossing(run: InclineResponse, ramp: float, tolerance: float = math.radians(0.5), settle: float = 0.5,
                  window: float = 1.0) -> RampCrossing:
    """How a run crossed onto a ramp of slope ``ramp`` (rad); tolerance (rad), settle and window (s)."""
    t = run.response.timepts
    entered = float(t[np.argmax(run.slope >= ramp)])
    error = np.abs(run.slope_estimate - run.slope)
    within = t[(t >= entered) & (error <= tolerance)]
    settled = float(within[0] - entered) if within.size else math.inf
    return RampCrossing(entered, settled, float(error[t >= entered + settle].max()),
                        largest_force_step(t, run.response.force, entered, window))


def level_calibrated(imu: Imu, dt: float = 1e-3, seconds: float = 1.0, **settings) -> SlopeCompensation:
    """The level-floor calibration of the simulated part: its readings for ``seconds`` at rest on a
    level floor (the procedure docs/theory.md gives; the same seed's turn-on offsets as the run)."""
    n = int(round(check_positive("seconds", seconds) / check_positive("dt", dt)))
    accel, gyro = imu.sample(np.tile([0.0, 0.0, STANDARD_GRAVITY], (n, 1)), np.zeros((n, 3)), dt)
    return SlopeCompensation.calibrated(accel, gyro, **settings)


# what can go wrong on the floor, from the fault's time on
FAULTS = ("imu_nan", "imu_frozen", "imu_saturated", "imu_lost", "encoder_nan", "stale")


def _faulty_update(controller, kind, since, t, measured, reading, full_scale, last_out, frozen):
    """The controller's update with ``kind`` injected ``since`` s ago: the wrench the drives apply.

    stale: no sample reaches the controller for twice its ``max_dt``; the drives hold the last
    wrench for ``max_dt`` (their timeout) and then apply none; the next sample is stale.
    """
    if kind == "stale":
        max_dt = controller.config.max_dt
        if since < 2.0 * max_dt:
            return last_out if since < max_dt else np.zeros(3)
        return controller.update(t, measured, imu=reading)
    if kind == "encoder_nan":
        measured = measured.copy()
        measured[0] = math.nan
        return controller.update(t, measured, imu=reading)
    if kind == "imu_lost":
        return controller.update(t, measured)
    bad = reading.copy()
    if kind == "imu_nan":
        bad[0] = math.nan
    elif kind == "imu_saturated":
        bad[1] = full_scale[1]
    elif kind == "imu_frozen":
        bad = reading if frozen is None else frozen
    return controller.update(t, measured, imu=bad)


__all__ = ["FAULTS", "InclineResponse", "RampCrossing", "largest_force_step", "level_calibrated", "ramp_crossing",
           "simulate_on_floor"]
