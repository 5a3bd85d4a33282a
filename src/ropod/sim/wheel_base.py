"""A simulated omni-wheel base behind the drive-level protocol (:class:`ropod.interface.WheelBase`).

:class:`SimulatedWheelBase` is what the runtime (:mod:`ropod.runtime.runner`)
drives in place of a robot: the omni-wheel plant with friction per wheel
(:class:`ropod.plant.omni.OmniPlant`), wheel encoders, and the world around
it. Per hardware period ``k`` (``t_k = k dt``):

1. ``read()`` returns ``(t_k, wheel_angle)``: each wheel's encoder angle,
   ``theta_j = (J x)_j / r`` (the rim travel of wheel j is the drive row of
   J applied to the body-axis positions, because ``s = J nu`` with J constant),
   plus seeded Gaussian noise, quantised to ``angle_resolution`` (rad/count);
2. ``write(f)`` holds the wheel forces ``f`` (N along each drive) for the
   period: clipped to ``max_wheel_force`` (the drives' limit, 103 N, Section
   VII-B), zero for a disabled base or a wheel whose command is ignored
   (:meth:`ignore_wheel`, a motor fault); the body wrench ``J^T f`` plus the
   person's push (an :class:`ropod.sim.operator.Operator`, which sees the true
   velocity), plus any wall contact, moves the plant by ``dt``.

The world (simulator-only controls, not part of the protocol): a wall
(:meth:`add_wall`, a stiff spring-damper contact on a world-frame line), a load
put on the base while it runs (:meth:`carry`, momentum kept), an extra push
(:meth:`set_extra_push`, e.g. 500 N). The true state for tests and logs is
in :attr:`truth`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._jit import entry_array, entry_point, njit_kernel
from ..kinematics import OmniGeometry
from ..params import ParameterError, check_finite, check_nonnegative, check_positive
from ..plant.omni import (
    OmniParams,
    OmniPlant,
    WheelFriction,
    omni_params,
    omni_set_velocity,
    omni_step,
)
from ..plant.brake import Brake
from ..plant.floor import Floor
from ..plant.imu import Imu, ImuStream, floor_gravity, specific_force
from ..plant.sensors import quantise
from .base import WHEEL_FORCE, LoadModel
from .operator import Operator, operator_push

# 8192 counts per wheel revolution (2048 lines x 4), the encoder of DEFAULT_RESOLUTION
DEFAULT_ANGLE_RESOLUTION = 2.0 * math.pi / 8192
# periods of push and encoder noise drawn per block
_BLOCK = 1000

# the wall: one record (an array of shape (1,); the kernel reads wall[0])
WALL = np.dtype([
    ("normal_x", np.float64),   # unit normal, world X, pointing out of the wall (towards the free side)
    ("normal_y", np.float64),   # unit normal, world Y
    ("offset", np.float64),     # m: the half plane normal . (X, Y) < offset is solid
    ("stiffness", np.float64),  # N/m, contact spring
    ("damping", np.float64),    # N s/m, contact damper
    ("active", np.bool_),       # a wall is there
], align=True)


@njit_kernel
def wheel_base_step(pP, pS, W2B, wheel_force, enabled, ignored, max_force, applied, oP, oS,
                    push_row, target_row, tracking, extra, wall, truth_push, wrench, gravity, dt):
    """One hardware period: drives, person, wall, gravity -> plant moved by ``dt``.

    W2B (3, n): wheel forces -> body wrench (J^T); wheel_force (n,) commanded N;
    ignored (n,) 1 where the drive ignores its command; applied (n,) out: what
    the drives apply; push_row, target_row (3,): the operator's scripted push
    and target velocity this period; extra (3,): an added body push; wall
    (1,) of :data:`WALL`; truth_push (3,) out: the total push on the body (person, extra
    and wall), N, N, N m; wrench (3,) scratch (the kernel allocates nothing); gravity (3,):
    gravity's body wrench on a slope (N, N, N m; no push: not in truth_push).
    """
    n = wheel_force.shape[0]
    for j in range(n):
        f = wheel_force[j] if (enabled and ignored[j] == 0.0) else 0.0
        if f > max_force:
            f = max_force
        elif f < -max_force:
            f = -max_force
        applied[j] = f
    # wall: contact force along the world normal (pointing away from the wall) when inside
    contact_x = 0.0
    contact_y = 0.0
    w = wall[0]
    if w.active:
        gap = w.normal_x * pS[0].world[0] + w.normal_y * pS[0].world[1] - w.offset
        if gap < 0.0:
            yaw = pS[0].world[2]
            c = math.cos(yaw)
            s = math.sin(yaw)
            v_world_x = c * pS[0].velocity[0] - s * pS[0].velocity[1]
            v_world_y = s * pS[0].velocity[0] + c * pS[0].velocity[1]
            v_normal = w.normal_x * v_world_x + w.normal_y * v_world_y
            f_normal = -w.stiffness * gap - w.damping * v_normal
            if f_normal > 0.0:  # a wall pushes, never pulls
                fx = f_normal * w.normal_x
                fy = f_normal * w.normal_y
                contact_x = c * fx + s * fy   # into the body frame: R(-yaw)
                contact_y = -s * fx + c * fy
    for i in range(3):
        motor = 0.0
        for j in range(n):
            motor += W2B[i, j] * applied[j]
        hand = operator_push(oP, oS, i, push_row[i], target_row[i], pS[0].velocity[i], dt, tracking)
        truth_push[i] = hand + extra[i] + (contact_x if i == 0 else (contact_y if i == 1 else 0.0))
        wrench[i] = motor + truth_push[i] + gravity[i]
    omni_step(pP, pS, wrench, dt)


@njit_kernel
def wheel_angles(rim_rows, pS, noise_row, resolution, out):
    """Encoder angles ``quantise((J x)_j / r + noise_j)`` (rad) into ``out``."""
    for j in range(out.shape[0]):
        theta = noise_row[j]
        for i in range(3):
            theta += rim_rows[j, i] * pS[0].position[i]
        out[j] = quantise(theta, resolution)


@dataclass(frozen=True)
class Truth:
    """What only the simulator knows, at the start of the current period.

    t (s); position (body-axis integrals x, y, phi: m, m, rad); velocity (body
    twist m/s, m/s, rad/s); world_pose (X, Y, yaw: m, m, rad); push (the total
    push of the last period: person, extra push and wall, N, N, N m);
    applied_wheel_force (N per wheel, last period).
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    world_pose: np.ndarray
    push: np.ndarray
    applied_wheel_force: np.ndarray


def extra_push(wrench) -> np.ndarray:
    """A simulated base's added push (N, N, N m, body frame), checked: three finite values."""
    w = np.asarray(wrench, dtype=float)
    if w.shape != (3,) or not np.all(np.isfinite(w)):
        raise ParameterError(f"wrench = {wrench!r}: must be three finite values")
    return w


class SimulatedWheelBase:
    """The omni-wheel plant behind :class:`ropod.interface.WheelBase`.

    Inputs: ``write(wheel_force)`` N per wheel along its drive, held one period;
    the operator's push (seeing the true velocity). Outputs: ``read() -> (t,
    wheel_angle)``, s and rad (noise ``noise_std`` rad, seeded; quantised to
    ``angle_resolution`` rad). State: the plant, the period counter, the
    operator's integrator, the world (wall, load, extra push, ignored wheels).

    plant: the base (e.g. :func:`ropod.analysis.coupling.coupled_base`, fitted to
    Table I); dt must equal its dt. Each ``write`` advances one period.
    """

    def __init__(self, plant: OmniPlant | OmniParams, operator: Operator | None = None,
                 *, dt: float = 1e-3, angle_resolution: float = DEFAULT_ANGLE_RESOLUTION,
                 noise_std: float = 0.0, seed: int = 0, max_wheel_force: float = WHEEL_FORCE,
                 floor: Floor | None = None, imu: Imu | None = None, brake: Brake | None = None):
        self.dt = check_positive("dt", dt)
        if isinstance(plant, OmniParams):
            plant = OmniPlant(plant, self.dt)
        if not isinstance(plant, OmniPlant):
            raise ParameterError(f"plant = {plant!r}: must be an OmniPlant or an OmniParams")
        if plant.dt != self.dt:
            raise ParameterError(f"plant.dt = {plant.dt!r}: must equal dt = {self.dt!r}")
        self._plant = plant
        self.geometry: OmniGeometry = plant.params_obj.geometry
        n = self.geometry.n_wheels
        self._rim_rows = np.ascontiguousarray(self.geometry.twist_to_wheel)
        self._w2b = np.ascontiguousarray(self.geometry.force_to_wrench, dtype=float)
        self.angle_resolution = check_nonnegative("angle_resolution", angle_resolution)
        self.noise_std = check_nonnegative("noise_std", noise_std)
        self.max_wheel_force = check_positive("max_wheel_force", max_wheel_force)
        self._rng = np.random.default_rng(seed)
        self.operator = operator or Operator()
        self._op_params = self.operator.kernel_params()
        self._op_state = np.zeros(3)
        self._wall = np.zeros(1, dtype=WALL).view(np.recarray)  # attribute access without numba too
        self._extra = np.zeros(3)
        self._ignored = np.zeros(n)
        self._applied = np.zeros(n)
        self._push = np.zeros(3)
        self._wrench = np.zeros(3)
        self._enabled = False
        self._k = 0
        # on a slope: the floor, the base's IMU and its brake (optional parts of the protocol)
        if floor is not None and not isinstance(floor, Floor):
            raise ParameterError(f"floor = {floor!r}: must be a Floor or None")
        self._floor = floor
        self._gravity = np.zeros(3)
        self._velocity_before = np.zeros(3)  # the body twist a period ago (the IMU's acceleration)
        if imu is not None:
            self._imu = ImuStream(imu, self.dt)
            self.read_imu = self._read_imu
        self._brake = brake
        if brake is not None:
            self._brake_asked, self._free_wheels = math.inf, plant.params_obj
            self.set_brake = self._set_brake
        self.braked = False
        self._draw_block()
        # per period from Python: the compiled entry, without the dispatcher's typing of the records
        self._step = entry_point(wheel_base_step, *self._step_args(self._applied, 0))
        # views of the state's body fields (the recarray's attribute lookup costs about 1 us a call)
        self._velocity_now, self._world_now = self._plant.state["velocity"][0], self._plant.state["world"][0]
        self._angles = entry_point(wheel_angles, self._rim_rows, self._plant.state, self._noise[0],
                                   self.angle_resolution, np.empty(self.geometry.n_wheels))

    # --- the protocol ------------------------------------------------------
    def read(self) -> tuple[float, np.ndarray]:
        angle = np.empty(self.geometry.n_wheels)
        self._angles(self._rim_rows, self._plant.state, self._noise[self._k % _BLOCK], self.angle_resolution, angle)
        return self._k * self.dt, angle

    def write(self, wheel_force) -> None:
        f = wheel_force
        if f.__class__ is not np.ndarray or f.dtype != np.float64:
            try:
                f = np.asarray(wheel_force, dtype=np.float64)
            except (TypeError, ValueError):
                f = None
        if f is None or f.shape != (self.geometry.n_wheels,) or not math.isfinite(f.sum()):
            raise ParameterError(f"wheel_force = {wheel_force!r}: must be "
                                 f"{self.geometry.n_wheels} finite values (N)")
        f = entry_array(f)
        self._velocity_before[:] = self._velocity_now
        if self._floor is not None:
            self._gravity[:] = self._floor.wrench(self._plant.params_obj.mass, self._world_now)
        if self._brake is not None:
            self._apply_brake()
        self._step(*self._step_args(f, self._k % _BLOCK))
        self._k += 1
        if self._k % _BLOCK == 0:
            self._draw_block()

    def enable(self) -> None:
        self._enabled = True

    def disable(self) -> None:
        self._enabled = False

    # --- the world (simulator only) ----------------------------------------
    @property
    def truth(self) -> Truth:
        s = self._plant.state
        return Truth(self._k * self.dt, s.position[0].copy(), s.velocity[0].copy(), s.world[0].copy(),
                     self._push.copy(), self._applied.copy())

    def truth_vector(self) -> list[float]:
        """push, velocity and world pose of :attr:`truth` as 9 floats (cheap, for a wire)."""
        s = self._plant.state
        return [*self._push.tolist(), *s.velocity[0].tolist(), *s.world[0].tolist()]

    @property
    def enabled(self) -> bool:
        return self._enabled

    @property
    def params(self) -> OmniParams:
        """The plant's current parameters (changed by :meth:`carry`)."""
        return self._plant.params_obj

    def ignore_wheel(self, wheel: int, ignored: bool = True) -> None:
        """A motor fault: wheel ``wheel``'s drive applies zero whatever it is told."""
        if not (isinstance(wheel, (int, np.integer)) and 0 <= wheel < self.geometry.n_wheels):
            raise ParameterError(f"wheel = {wheel!r}: must be 0..{self.geometry.n_wheels - 1}")
        self._ignored[wheel] = 1.0 if ignored else 0.0

    def set_extra_push(self, wrench) -> None:
        """An added push on the body (N, N, N m, body frame), held until changed."""
        self._extra[:] = extra_push(wrench)

    def add_wall(self, normal=(-1.0, 0.0), offset: float = -1.0, stiffness: float = 1e5,
                 damping: float = 2e3) -> None:
        """A wall: the half plane ``n . (X, Y) < offset`` (world frame, m) is solid.

        normal: unit vector pointing out of the wall (away from it, towards the free side);
        stiffness (N/m, > 0) and damping (N s/m, >= 0) of the contact, which only pushes.
        Default: a wall 1 m ahead along world X (``-X < -1``, i.e. X > 1 is solid).
        1e5 N/m on 36 kg is an 8.4 Hz contact, resolved at 1 kHz (omega dt = 0.05).
        """
        n = np.asarray(normal, dtype=float)
        if n.shape != (2,) or not np.all(np.isfinite(n)) or not abs(np.hypot(*n) - 1.0) < 1e-9:
            raise ParameterError(f"normal = {normal!r}: must be a unit vector (X, Y)")
        self._wall[0] = (n[0], n[1], check_finite("offset", offset), check_positive("stiffness", stiffness),
                         check_nonnegative("damping", damping), True)

    def remove_wall(self) -> None:
        self._wall["active"] = False

    def carry(self, load: LoadModel) -> None:
        """Put ``load`` on the base now (e.g. 464 kg on the 36 kg base: 500 kg in all).

        Mass and yaw inertia grow as :class:`LoadModel` says; each of the n wheels carries
        an n-th of the added normal force N, so its Coulomb (and static) friction grows
        by ``rolling_resistance N / n`` and its drive damping by
        ``damping_per_newton N / n``. Momentum is kept (the load, at rest, is
        picked up inelastically), so the twist drops by the mass and inertia ratios.
        """
        if not isinstance(load, LoadModel):
            raise ParameterError(f"load = {load!r}: must be a LoadModel")
        old = self._plant.params_obj
        share = load.mass * load.gravity / self.geometry.n_wheels
        wheels = tuple(WheelFriction(w.damping + load.damping_per_newton * share,
                                     w.coulomb + load.rolling_resistance * share,
                                     w.static + load.static_ratio * load.rolling_resistance * share,
                                     w.roller_damping) for w in old.wheels)
        new = OmniParams(old.mass + load.mass, old.inertia + load.mass * load.radius_of_gyration ** 2,
                         wheels, old.geometry, old.coriolis, old.substeps)
        s = self._plant.state
        v = s.velocity[0] * np.array([old.mass / new.mass, old.mass / new.mass, old.inertia / new.inertia])
        self._plant.params_obj = new
        self._plant.params = omni_params(new)
        if self._brake is not None:  # the brake acts on the loaded base from now on
            self._free_wheels, self.braked = new, False
            self._apply_brake()
        omni_set_velocity(self._plant.params, s, float(v[0]), float(v[1]), float(v[2]))

    def _read_imu(self) -> np.ndarray:
        """The IMU of the protocol (ropod.interface.WheelBase): this period's reading (4,),
        accelerometer x, y, z (m/s^2), gyro z (rad/s), of the specific force a_b - g_b at the centre."""
        s = self._plant.state
        v = s.velocity[0]
        a = (v - self._velocity_before) / self.dt  # over the last period
        g_b = floor_gravity(0.0, 0.0, 0.0) if self._floor is None else self._floor.gravity(s.world[0])
        return self._imu.read(specific_force(v, a, g_b), (0.0, 0.0, v[2]))

    @property
    def brake_requested(self) -> bool:
        """The brake was asked for and not released since (it holds ``engage_time`` after the ask)."""
        return self._brake is not None and self._brake_asked < math.inf

    def _set_brake(self, on: bool) -> None:
        """The brake of the protocol: asked for now, holding ``engage_time`` later; released at once."""
        self._brake_asked = min(self._brake_asked, self._k * self.dt) if on else math.inf
        self._apply_brake()

    def _apply_brake(self) -> None:
        holding = self._k * self.dt - self._brake_asked >= self._brake.engage_time - 1e-12
        if holding != self.braked:
            s = self._plant.state
            slope = 0.0 if self._floor is None else float(self._floor.slope_at(s.world[0, 0], s.world[0, 1]))
            params = self._brake.braked_omni(self._free_wheels, slope) if holding else self._free_wheels
            self._plant.params_obj = params
            self._plant.params = omni_params(params)
            self.braked = holding

    # --- internals ---------------------------------------------------------
    def _step_args(self, wheel_force: np.ndarray, b: int) -> tuple:
        """:func:`wheel_base_step`'s arguments for period ``b`` of the block."""
        return (self._plant.params, self._plant.state, self._w2b, wheel_force, self._enabled,
                self._ignored, self.max_wheel_force, self._applied, self._op_params,
                self._op_state, self._push_block[b], self._target_block[b],
                self.operator.tracking, self._extra, self._wall, self._push, self._wrench, self._gravity,
                self.dt)

    def _draw_block(self) -> None:
        t = (self._k + np.arange(_BLOCK)) * self.dt
        self._push_block, self._target_block = (np.ascontiguousarray(a) for a in self.operator.sample(t))
        n = self.geometry.n_wheels
        self._noise = (self._rng.standard_normal((_BLOCK, n)) * self.noise_std if self.noise_std > 0
                       else np.zeros((_BLOCK, n)))


__all__ = ["DEFAULT_ANGLE_RESOLUTION", "WALL", "SimulatedWheelBase", "Truth", "wheel_base_step"]
