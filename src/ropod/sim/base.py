"""A simulated base behind the hardware protocol (:class:`ropod.interface.Base`).

:class:`SimulatedBase` is the decoupled plant of eq. (1) with exact stick-slip
(:class:`ropod.plant.decoupled.DecoupledPlant`) seen through TURTLE-like
encoders (quantised, seeded Gaussian noise). One ``write`` applies the wrench
for one period and advances the plant by ``dt``; ``read`` returns the encoder
sample at the start of the current period. Nothing of the true parameters is
reachable through the protocol: a procedure has to measure them.

Two things a real base does that the bare plant does not:

* **carrying a load** (:class:`LoadModel`): a centred load of ``mass`` kg adds
  to the mass and yaw inertia, and the friction and damping grow in
  proportion to the added normal force ``N = mass g`` (rolling resistance of
  loaded wheels); the growth coefficients are explicit and configurable;
* **a wall** (:meth:`SimulatedBase.block`): the position of an axis cannot
  pass a fixed value (one direction) or cannot change at all (both), for the
  failure modes of the procedures.

Optionally it stands on a :class:`ropod.plant.floor.Floor` (gravity's wrench on
the loaded x mass added to the motors' each period, its pose the plant's x, y,
yaw positions: the decoupled axes do not turn the body frame, so this holds
while the base does not turn far) and carries an IMU (:class:`ropod.plant.imu.Imu`,
``read_imu()`` of the protocol: the specific force of the last period and the
yaw rate, as :class:`ropod.sim.wheel_base.SimulatedWheelBase` reads it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .._jit import entry_array, entry_point, njit
from ..kinematics import DEFAULT_CENTRE_DISTANCE
from ..params import (
    AXES,
    SAMPLE_TIME,
    TABLE_I,
    AxisParams,
    ParameterError,
    RobotParams,
    check_finite,
    check_nonnegative,
    check_positive,
    per_axis,
)
from ..plant.decoupled import DecoupledPlant, FrictionCurve, plant_step
from ..plant.floor import Floor
from ..plant.imu import Imu, ImuStream, floor_gravity, specific_force
from ..plant.sensors import Encoders, quantise

# Section VII-B: "Each omni-directional wheel is capable of delivering a maximum
# of 103N"; three wheels give at most 3 x 103 N on a translational axis (an upper
# bound: the allocation of ropod.control.allocation gives less along x for the
# assumed layout) and 3 x 103 N x 0.2 m on yaw (all wheels tangential).
WHEEL_FORCE = 103.0
MAX_BODY_FORCE = (3 * WHEEL_FORCE, 3 * WHEEL_FORCE, 3 * WHEEL_FORCE * DEFAULT_CENTRE_DISTANCE)
GRAVITY = 9.81  # m/s^2

# noise rows are drawn from the generator in blocks of this many periods; the
# sequence equals Encoders(seed=...).noise(n) row by row (same generator, same order)
_NOISE_BLOCK = 4096


@dataclass(frozen=True)
class LoadModel:
    """A centred load on the base, and how friction and damping grow with it.

    mass: load mass in kg (>= 0); adds to the x and y masses.
    radius_of_gyration: m (>= 0); adds ``mass r^2`` to the yaw inertia.
    rolling_resistance: Coulomb friction added per newton of added normal force
        ``N = mass g`` (dimensionless, >= 0): ``dF_c = rolling_resistance N`` on
        x and y, ``dF_c lever`` on phi.
    damping_per_newton: viscous damping added per newton of normal force
        (s/m, >= 0): ``dD = damping_per_newton N`` on x and y and
        ``dD lever^2`` on phi (a wheel at ``lever`` rolls at ``lever w``).
    static_ratio: static / Coulomb of the added friction (>= 1): the static
        level grows by ``static_ratio dF_c`` (on the base's own static level).
    lever: wheel-to-centre distance in m (> 0) that turns wheel forces into
        yaw torque (0.2 m, the assumed TURTLE layout of ropod.kinematics).
    gravity: m/s^2.

    The model is linear in the normal force, the simplest reading of "friction
    and damping only increase if the mass of the robot-load combination
    increases" (Section VII-A). The defaults (1 % rolling resistance, 0.002
    s/m) are assumptions: the thesis measured no loaded robot.
    """

    mass: float = 0.0
    radius_of_gyration: float = 0.25
    rolling_resistance: float = 0.01
    damping_per_newton: float = 0.002
    static_ratio: float = 1.0
    lever: float = DEFAULT_CENTRE_DISTANCE
    gravity: float = GRAVITY

    def __post_init__(self) -> None:
        for name in ("mass", "radius_of_gyration", "rolling_resistance", "damping_per_newton"):
            object.__setattr__(self, name, check_nonnegative(name, getattr(self, name)))
        object.__setattr__(self, "lever", check_positive("lever", self.lever))
        object.__setattr__(self, "gravity", check_positive("gravity", self.gravity))
        ratio = check_finite("static_ratio", self.static_ratio)
        if ratio < 1.0:
            raise ParameterError(f"static_ratio = {ratio!r}: must be >= 1 (static >= Coulomb)")
        object.__setattr__(self, "static_ratio", ratio)

    @property
    def normal_force(self) -> float:
        """Added normal force in N."""
        return self.mass * self.gravity


def loaded(real: RobotParams, friction: dict[str, FrictionCurve] | None = None,
           load: LoadModel | None = None) -> tuple[RobotParams, dict[str, FrictionCurve]]:
    """The base plus its load: (parameters, per-axis friction curves) for the plant.

    ``friction`` gives the unloaded base's static level and Stribeck velocity
    per axis (default: static = Coulomb); the load adds to every axis as
    :class:`LoadModel` describes.
    """
    load = load or LoadModel()
    friction = dict(friction or {})
    for name in friction:
        if name not in AXES:
            raise ParameterError(f"friction[{name!r}]: axis must be one of {AXES}")
    normal = load.normal_force
    axes, curves = {}, {}
    for name in AXES:
        ax = real.axis(name)
        curve = friction.get(name, FrictionCurve())
        static = ax.coulomb if curve.static is None else float(curve.static)
        if name == "phi":
            d_mass = load.mass * load.radius_of_gyration ** 2
            d_coulomb = load.rolling_resistance * normal * load.lever
            d_damping = load.damping_per_newton * normal * load.lever ** 2
        else:
            d_mass = load.mass
            d_coulomb = load.rolling_resistance * normal
            d_damping = load.damping_per_newton * normal
        axes[name] = AxisParams(ax.mass + d_mass, ax.damping + d_damping, ax.coulomb + d_coulomb)
        curves[name] = FrictionCurve(static=static + load.static_ratio * d_coulomb,
                                     stribeck_velocity=curve.stribeck_velocity, bristles=curve.bristles)
    return RobotParams(**axes), curves


class Block(IntEnum):
    """A wall on one body axis (:meth:`SimulatedBase.block`), the values the kernel reads."""

    NONE = 0       # no wall
    POSITIVE = 1   # the position cannot increase (wall ahead)
    NEGATIVE = -1  # it cannot decrease
    BOTH = 2       # it cannot change at all


# the members under their module-level names (tests and scripts import these)
BLOCK_NONE, BLOCK_POSITIVE, BLOCK_NEGATIVE, BLOCK_BOTH = Block.NONE, Block.POSITIVE, Block.NEGATIVE, Block.BOTH


@njit
def base_read(state, noise_row, resolution, out):
    """Encoder sample: ``quantise(position + noise)`` per axis, into ``out``."""
    ps = state[0]
    for i in range(3):
        out[i] = quantise(ps.position[i] + noise_row[i], resolution[i])


@njit
def apply_walls(state, walls, wall_position):
    """A rigid, non-bouncing wall: an axis that reaches it stops dead on it."""
    ps = state[0]
    for i in range(3):
        w = walls[i]
        if w == Block.NONE:
            continue
        x = ps.position[i]
        if w == Block.BOTH or (w == Block.POSITIVE and x >= wall_position[i]) or (
                w == Block.NEGATIVE and x <= wall_position[i]):
            ps.position[i] = wall_position[i]
            ps.velocity[i] = 0.0


@njit
def base_write(pp, state, force, max_force, enabled, walls, wall_position, applied, external, total, dt):
    """One period: clip to the actuator limits (zero if disabled), add the ``external`` wrench
    (gravity on a slope), step, walls. ``applied``: the motors' wrench; ``total``: scratch.

    Returns False (and applies nothing) if ``force`` is not finite.
    """
    for i in range(3):
        if not math.isfinite(force[i]):
            return False
    for i in range(3):
        f = force[i] if enabled else 0.0
        if f > max_force[i]:
            f = max_force[i]
        elif f < -max_force[i]:
            f = -max_force[i]
        applied[i] = f
        total[i] = f + external[i]
    plant_step(pp, state, total, dt)
    apply_walls(state, walls, wall_position)
    return True


class SimulatedBase:
    """The decoupled plant behind :class:`ropod.interface.Base`.

    Inputs: ``write(force)``, body wrench N, N, N m held for one period,
    clipped to ``max_force`` per axis (the actuators' limit), zero while
    disabled. Outputs: ``read() -> (t, position)``, time in s and encoder
    positions m, m, rad (quantised to ``encoders.resolution`` after adding
    seeded noise of ``encoders.noise_std``). State: the plant's positions and
    velocities, the period counter, the noise generator, walls.

    real, friction: the unloaded base (Table I, static = Coulomb by default);
    load: what it carries (:class:`LoadModel`); dt: period in s; floor: the floor it stands
    on (None: level); imu: its IMU (None: none, and no ``read_imu``).
    The true parameters stay inside: nothing in the protocol returns them
    (tests that need them compute them with :func:`loaded`).
    """

    def __init__(self, real: RobotParams = TABLE_I.value,
                 friction: dict[str, FrictionCurve] | None = None,
                 load: LoadModel | None = None, encoders: Encoders | None = None,
                 dt: float = SAMPLE_TIME, max_force=MAX_BODY_FORCE, substeps: int | None = None,
                 floor: Floor | None = None, imu: Imu | None = None):
        self.dt = check_positive("dt", dt)
        params, curves = loaded(real, friction, load)
        if floor is not None and not isinstance(floor, Floor):
            raise ParameterError(f"floor = {floor!r}: must be a Floor or None")
        if imu is not None and not isinstance(imu, Imu):
            raise ParameterError(f"imu = {imu!r}: must be an Imu or None")
        self._floor, self._mass = floor, params.x.mass
        self._gravity, self._total, self._velocity_before = np.zeros(3), np.zeros(3), np.zeros(3)
        if imu is not None:
            self._imu = ImuStream(imu, self.dt)
            self.read_imu = self._read_imu
        self._plant = DecoupledPlant(params, curves, self.dt, substeps)
        encoders = encoders or Encoders()
        self._resolution = encoders.resolution_array()
        self._noise_std = np.array(tuple(encoders.noise_std), dtype=float)
        self._rng = np.random.default_rng(encoders.seed) if self._noise_std.any() else None
        self._noise = np.zeros((_NOISE_BLOCK, 3))
        self._max_force = np.array(tuple(per_axis("max_force", max_force, check_positive)))
        self._walls = np.zeros(3, dtype=np.int64)
        self._wall_position = np.zeros(3)
        self._enabled = False
        self._k = 0
        self._force = np.zeros(3)
        self._draw_noise_block()
        # per period from Python: the compiled entries, without the dispatcher's typing of the records
        state = self._plant.state
        # views of the state's body fields (the recarray's attribute lookup costs about 1 us a call)
        self._position_now, self._velocity_now = state["position"][0], state["velocity"][0]
        self._read = entry_point(base_read, state, self._noise[0], self._resolution, np.empty(3))
        self._write = entry_point(base_write, self._plant.params, state, self._force, self._max_force, self._enabled,
                                  self._walls, self._wall_position, self._force, self._gravity, self._total,
                                  self.dt)

    # --- the protocol ------------------------------------------------------
    def read(self) -> tuple[float, np.ndarray]:
        meas = np.empty(3)
        self._read(self._plant.state, self._noise[self._k % _NOISE_BLOCK], self._resolution, meas)
        return self._k * self.dt, meas

    def write(self, force) -> None:
        f = force if isinstance(force, np.ndarray) and force.dtype == np.float64 else np.asarray(
            force, dtype=np.float64)
        state = self._plant.state
        self._velocity_before[:] = self._velocity_now
        if self._floor is not None:
            self._gravity[:] = self._floor.wrench(self._mass, self._position_now)
        if f.shape != (3,) or not self._write(self._plant.params, state, entry_array(f), self._max_force,
                                              self._enabled, self._walls, self._wall_position, self._force,
                                              self._gravity, self._total, self.dt):
            raise ParameterError(f"force = {force!r}: must be three finite values")
        self._k += 1
        if self._k % _NOISE_BLOCK == 0:
            self._draw_noise_block()

    def enable(self) -> None:
        self._enabled = True

    def disable(self) -> None:
        self._enabled = False
        self._force[:] = 0.0

    # --- simulator-only controls (not part of the protocol) ----------------
    @property
    def enabled(self) -> bool:
        return self._enabled

    @property
    def applied_force(self) -> np.ndarray:
        """The wrench applied during the last period (after clipping), N, N, N m."""
        return self._force.copy()

    def block(self, axis: str, direction: int = Block.BOTH) -> None:
        """Put a wall on ``axis`` at its current position.

        direction: a :class:`Block`: ``BOTH`` (2) the position cannot change at all;
        ``POSITIVE`` (+1) it cannot increase (wall ahead); ``NEGATIVE`` (-1) it cannot decrease.
        """
        if axis not in AXES:
            raise ParameterError(f"axis = {axis!r}: must be one of {AXES}")
        if direction not in (Block.BOTH, Block.POSITIVE, Block.NEGATIVE):
            raise ParameterError(f"direction = {direction!r}: must be 2 (both), +1 or -1")
        i = AXES.index(axis)
        self._walls[i] = direction
        self._wall_position[i] = self._plant.state.position[0, i]
        apply_walls(self._plant.state, self._walls, self._wall_position)

    def unblock(self, axis: str) -> None:
        self._walls[AXES.index(axis)] = Block.NONE

    # --- internals ---------------------------------------------------------
    def _read_imu(self) -> np.ndarray:
        """The IMU of the protocol: this period's reading (4,), accelerometer x, y, z (m/s^2) and
        gyro z (rad/s), of the specific force ``a_b - g_b`` over the last period (ropod.plant.imu)."""
        s = self._plant.state
        v = s.velocity[0]
        a = (v - self._velocity_before) / self.dt
        g_b = floor_gravity(0.0, 0.0, 0.0) if self._floor is None else self._floor.gravity(s.position[0])
        return self._imu.read(specific_force(v, a, g_b), (0.0, 0.0, v[2]))

    def _draw_noise_block(self) -> None:
        if self._rng is not None:
            self._noise = self._rng.standard_normal((_NOISE_BLOCK, 3)) * self._noise_std


__all__ = ["BLOCK_BOTH", "BLOCK_NEGATIVE", "BLOCK_NONE", "BLOCK_POSITIVE", "GRAVITY", "Block",
           "LoadModel", "MAX_BODY_FORCE", "SimulatedBase", "WHEEL_FORCE", "loaded"]
