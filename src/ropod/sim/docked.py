"""A base on its contacts (the thesis's omni wheels or smart-wheel castor drives), a docked cart if
any, its encoders and its controller, period by period.

The plant is :class:`ropod.plant.castor.ContactPlant` on :class:`~ropod.plant.castor.OmniWheels`
or :class:`~ropod.plant.castor.CastorBase`, with a :class:`~ropod.plant.castor.Cart` or none: one
rigid body, the cart's fixed wheels' tyres holding sideways until they slide, every castor
swivelling. Per period the controller reads the base's wheel encoders (``theta_j``, quantised
to ``angle_resolution`` rad a count, with seeded noise) as body-axis positions: on the omni
base ``(J^T J)^-1 J^T r theta`` (J is constant, so these integrate the body twist); on the
castor base the increments ``(J^T J)^-1 J^T r dtheta`` on ``J(beta)`` at the period's mid
pivot angles, which its pivot encoders read (same resolution). It returns a body wrench; the
drives apply its least-norm wheel forces ``J (J^T J)^-1 F`` (``J(beta)`` at the angles read).
The person's push (an :class:`~ropod.sim.operator.Operator`, a body wrench about the base's
centre) acts on the body. The controller never sees the cart: only what a declared
:class:`~ropod.control.constraint.FixedAxle` tells it, if one is, or what its axle probe
(:class:`~ropod.control.axle_probe.AxleProbe`) finds from the encoders.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control import CompliantController, ControllerConfig
from ..control.constraint import FixedAxle, coupled_mass_matrix
from ..control.faults import Fault
from ..params import AxisParams, ParameterError, RobotParams, check_nonnegative, check_positive
from ..control.castor import CastorRows
from ..kinematics import CastorGeometry, CastorOdometry, castor_rows, least_norm_rows, same_base
from ..plant.castor import Cart, CastorBase, ContactPlant, OmniWheels
from ..plant.omni import OmniParams
from .operator import Operator, person_wrench
from .response import Response

# 8192 counts per wheel revolution (2048 lines x 4), the simulated omni base's encoder
ANGLE_RESOLUTION = 2.0 * math.pi / 8192


@dataclass(frozen=True)
class DockedResponse:
    """A run of the docked pair: the closed loop's :class:`Response` (``world_pose`` of the base's
    centre) and what the cart's fixed wheels see.

    held (N,): the sideways force (N) the fixed axle's tyres would carry under the controller's
    wrench alone, on the pair's true mass matrix (:meth:`FixedAxle.held`): what the drives push
    into the blocked direction. tyre_force (N, n_fixed): each fixed wheel's sideways force (N).
    sliding (N,): a fixed wheel's tyre is at its grip (it slides sideways). angles (N, n):
    every contact's pivot angle (rad, base frame). axle: the cart's fixed axle. mass_ratio
    (N,): the online mass check's mu (real over nominal mass; NaN where it does not judge or
    without the check). fallback_time: when the controller fell back to its base model (s;
    NaN: it did not). undock: when the cart came off (s; NaN: it did not). cart: the cart docked
    (None: the base alone). probe_ratio (N,): the axle probe's judged ratio (C3; NaN where it
    does not judge or without the probe); probe_run (N,): how long its ratio has stayed below
    the threshold with the least responsive direction held (s; a finding at ``persist``);
    axle_time: when it found an axle (s; NaN: it did not), found_axle: the axle it found (None:
    none).
    """

    response: Response
    held: np.ndarray
    tyre_force: np.ndarray
    sliding: np.ndarray
    angles: np.ndarray
    axle: FixedAxle | None
    mass_ratio: np.ndarray
    fallback_time: float
    undock: float
    cart: Cart | None = None
    probe_ratio: np.ndarray | None = None
    probe_run: np.ndarray | None = None
    axle_time: float = math.nan
    found_axle: FixedAxle | None = None


def slab_cart(mass: float, axle: float, com=(0.0, 0.0)) -> Cart:
    """The cart of the docked figures: ``mass`` kg, its fixed wheels ``axle`` m behind the base's centre
    and 0.5 m apart, its castors 0.4 m ahead, the inertia of a 0.9 m x 0.6 m slab about ``com`` (m)."""
    return Cart(mass=mass, inertia=mass * (0.9 ** 2 + 0.6 ** 2) / 12, com=com, fixed=((-axle, 0.25), (-axle, -0.25)),
                casters=((0.4, 0.25), (0.4, -0.25)))


def mass_matrix(plant: ContactPlant) -> np.ndarray:
    """The pair's mass matrix about the base's centre, body axes (kg, kg m, kg m^2)."""
    p = plant.params[0]
    return coupled_mass_matrix(p.mass, p.mass, p.inertia + p.mass * float(p.com @ p.com), p.com)


def pair_model(base: OmniWheels, cart: Cart) -> tuple[RobotParams, FixedAxle]:
    """The docked pair as the controller's nominal would describe it, and its declared axle.

    Per axis, about the base's centre: the pair's mass matrix diagonal (:func:`mass_matrix`);
    damping and Coulomb friction the base's per-axis equivalents (``fit_wheels``' power-
    equivalent levels of its wheels) plus the cart's wheels rolling along their heading
    ``u``: ``|u_x|``, ``|u_y|`` of each wheel's level on x and y, its lever ``|r x u|`` on yaw
    (the level once, the damping squared). The axle: its centre, heading and the pair's
    centre of mass. What an identification of the docked pair estimates, given here from
    the parameters (the tests' and the benchmark's reference).
    """
    plant = ContactPlant(base, 1.0, cart)
    matrix = mass_matrix(plant)
    equivalent = OmniParams(base.mass, base.inertia, base.wheels, base.geometry).equivalent_decoupled()
    u = np.array([math.cos(cart.heading), math.sin(cart.heading)])
    wheels = np.asarray(cart.fixed + cart.casters, float)
    lever = np.abs(wheels[:, 0] * u[1] - wheels[:, 1] * u[0])
    coulomb, damping = cart.rolling
    extra_c = (coulomb * len(wheels) * abs(u[0]), coulomb * len(wheels) * abs(u[1]), coulomb * lever.sum())
    extra_d = (damping * len(wheels) * u[0] ** 2, damping * len(wheels) * u[1] ** 2, damping * (lever ** 2).sum())
    axes = tuple(AxisParams(float(matrix[i, i]), a.damping + extra_d[i], a.coulomb + extra_c[i])
                 for i, a in enumerate(equivalent))
    centre, heading = cart.axle
    return RobotParams(*axes), FixedAxle(centre, heading, tuple(float(c) for c in plant.params[0].com))


def docked_summary(run: DockedResponse) -> dict:
    """What a docked run adds to :func:`ropod.sim.summary.response_summary`: the force the drives
    pushed into the cart's fixed axle (RMS and largest, N), whether a fixed wheel slid, when the
    cart came off and when the controller fell back to its base model (s; None: it did not),
    and when the axle probe found an axle and which (its line's point nearest the base's
    centre, m, and the wheels' heading, rad; None: it did not)."""
    held = np.abs(run.held)
    found = run.found_axle
    return {"axle_force_rms_N": float(np.sqrt(np.mean(held ** 2))), "axle_force_max_N": float(held.max()),
            "fixed_wheel_slid": bool(run.sliding.any()),
            "undock_s": None if math.isnan(run.undock) else run.undock,
            "fallback_s": None if math.isnan(run.fallback_time) else run.fallback_time,
            "axle_found_s": None if found is None else run.axle_time,
            "axle_found": None if found is None else {"centre_m": [round(c, 4) for c in found.centre],
                                                      "heading_rad": round(found.heading, 4)}}


def undocked(plant: ContactPlant) -> ContactPlant:
    """The base of a docked ``plant`` alone, in the same state (pose, twist, its drives' wheel
    angles and rates, castor angles): the cart came off. A plant without a cart is returned as is."""
    if plant.cart is None:
        return plant
    alone = ContactPlant(plant.base, plant.dt)
    n = alone.n_drives
    castor = isinstance(plant.base, CastorBase)
    alone.reset(plant.state[0].pose, plant.state[0].twist, np.array(plant.drives.angle[:n]) if castor else None)
    alone.drives.wheel_angle = plant.drives.wheel_angle[:n]
    alone.drives.rate = plant.drives.rate[:n]
    return alone


class DockedBase:
    """The omni or castor base, a docked cart if any, behind the body-wrench protocol
    (:class:`ropod.interface.Base`).

    ``read()`` returns the time and the body-axis positions (m, m, rad) from the wheel encoders
    (quantised to ``angle_resolution`` rad, seeded noise of ``noise_counts`` counts; the module
    docstring gives the map); on the castor base :attr:`pivots` then holds the pivot encoders'
    angles of the period (rad, same resolution and noise), which the controller takes.
    ``write(force)`` applies the body wrench (N, N, N m) through the wheel forces
    ``J (J^T J)^-1 F`` and the person's :attr:`push` (a body wrench about the base's centre,
    simulator-only) for one period. ``angles``: the castors' pivot angles at the start (rad).
    :meth:`undock` takes the cart off (the base goes on alone in the same state); :attr:`plant`
    is the true state, for tests and records.
    """

    def __init__(self, cart: Cart | None, base: OmniWheels | CastorBase | None = None, dt: float = 1e-3, *,
                 noise_counts: float = 0.0, seed: int = 0, angle_resolution: float = ANGLE_RESOLUTION,
                 angles=None):
        self.base = base or OmniWheels()
        self.dt = check_positive("dt", dt)
        self._noise = check_nonnegative("noise_counts", noise_counts) * check_positive("angle_resolution",
                                                                                       angle_resolution)
        self._resolution = angle_resolution
        self._rng = np.random.default_rng(seed)
        self.plant = ContactPlant(self.base, dt, cart)
        self.plant.reset(angles=angles)
        self.geometry = geometry = self.base.geometry
        self.castor = isinstance(geometry, CastorGeometry)
        n = geometry.n_wheels
        if self.castor:  # J(beta) per period: odometry and least-norm forces
            self._odometry = CastorOdometry(geometry)
            self._rows = CastorRows(geometry, np.zeros(n))
            self.pivots = self._quantised(self.plant.drives.angle[:geometry.n_drives], geometry.n_drives)
            self._odometry.update(self._wheel_angles(), self.pivots)
        else:
            self._to_body = np.asarray(geometry.rim_to_twist) * geometry.wheel_radius
            self._to_wheels = np.asarray(geometry.wrench_to_force)
        self._drive = np.zeros((n // 2 if self.castor else n, 2))
        self.push = np.zeros(3)
        self.wheel_force = np.zeros(n)
        self.enabled = False
        self._k = 0

    def _quantised(self, angle, n):
        noise = self._rng.standard_normal(n) * self._noise if self._noise else 0.0
        q = self._resolution
        return q * np.floor((angle + noise) / q + 0.5)

    def read(self) -> tuple[float, np.ndarray]:
        if not self.castor:
            n = self.geometry.n_wheels
            return self._k * self.dt, self._to_body @ self._quantised(self.plant.drives.wheel_angle[:n, 0], n)
        angles = self._wheel_angles()
        self.pivots = self._quantised(self.plant.drives.angle[:self.geometry.n_drives], self.geometry.n_drives)
        return self._k * self.dt, self._odometry.update(angles, self.pivots).copy()

    def _wheel_angles(self) -> np.ndarray:
        n = self.geometry.n_drives
        return self._quantised(self.plant.drives.wheel_angle[:n].reshape(-1), 2 * n)

    def write(self, force) -> None:
        if not self.enabled:
            self.wheel_force = 0.0 * self.wheel_force
        elif self.castor:  # least-norm on the castors as the pivot encoders read them
            rows, g = self._rows, self.geometry
            castor_rows(rows.positions, self.pivots, g.distance, g.offset, rows.J)
            least_norm_rows(rows.J, rows.F)
            self.wheel_force = rows.F @ np.asarray(force, float)
        else:
            self.wheel_force = self._to_wheels @ np.asarray(force, float)
        if self.castor:
            self._drive[:] = self.wheel_force.reshape(-1, 2)
        else:
            self._drive[:, 0] = self._drive[:, 1] = 0.5 * self.wheel_force  # an omni wheel: the halves share it
        self.plant.step(self._drive, self.push)
        self._k += 1

    def enable(self) -> None:
        self.enabled = True

    def disable(self) -> None:
        self.enabled = False

    def undock(self) -> None:
        """The cart comes off: the base goes on alone in the same state (pose, twist, wheel angles)."""
        self.plant = undocked(self.plant)


def simulate_docked(cart: Cart | None, operator: Operator, duration: float, config: ControllerConfig | None = None,
                    *, base: OmniWheels | CastorBase | None = None, angles=None, noise_counts: float = 0.0, seed: int = 0,
                    angle_resolution: float = ANGLE_RESOLUTION, undock: float | None = None) -> DockedResponse:
    """Simulate the base with ``cart`` docked (None: the base alone) for ``duration`` s from rest.

    base: the omni-wheel base (:class:`OmniWheels`, Table I's by default) or a castor base
    (:class:`CastorBase`, its pivots starting at ``angles`` rad, default 0); config: the
    controller (its ``geometry`` must be the base's); noise_counts: encoder noise (standard
    deviation, counts) before quantisation, seeded by ``seed``; undock: the time (s) the cart
    comes off (the base goes on alone with its own momentum, the cart is no more simulated).
    """
    config = config or ControllerConfig()
    base = base or OmniWheels()
    if config.geometry is None or not same_base(config.geometry, base.geometry):
        raise ParameterError(field="config.geometry", value=config.geometry,
                             rule="must be the docked base's geometry (the drives apply its wheel forces)")
    check_positive("duration", duration)
    undock = math.inf if undock is None or cart is None else check_nonnegative("undock", undock)
    dt = config.dt
    n = int(round(duration / dt))
    docked = DockedBase(cart, base, dt, noise_counts=noise_counts, seed=seed, angle_resolution=angle_resolution,
                        angles=angles)
    docked.enable()
    n_wheels, n_powered = base.geometry.n_wheels, docked.plant.n_powered
    n_fixed = len(cart.fixed) if cart is not None else 0
    fixed = slice(n_powered, n_powered + n_fixed)
    axle = FixedAxle(*cart.axle) if n_fixed else None
    inertia = mass_matrix(docked.plant)
    controller = CompliantController(config)
    controller.activate()
    timepts = np.arange(n) * dt
    scripted, target = operator.sample(timepts)
    hand, hand_state, tracking = operator.kernel_params(), np.zeros(3), operator.tracking
    rec = {name: np.zeros((n, 3)) for name in ("position", "velocity", "push", "f_ext_hat", "force", "aid_factor",
                                              "world_pose")}
    wheel_force, fault = np.zeros((n, n_wheels)), np.zeros(n, dtype=np.int64)
    tyre_force, sliding = np.zeros((n, n_fixed)), np.zeros(n, dtype=bool)
    mass_ratio, probe_ratio, probe_run = np.full(n, np.nan), np.full(n, np.nan), np.zeros(n)
    grip = docked.plant.drives.grip[fixed]
    angles = np.zeros((n, docked.plant.n_drives))
    position = np.zeros(3)
    first = Fault.NONE
    for k in range(n):
        if timepts[k] >= undock and docked.plant.cart is not None:
            docked.undock()
        plant = docked.plant
        t, measured = docked.read()
        out = controller.update(t, measured, pivots=docked.pivots if docked.castor else None)
        person_wrench(hand, hand_state, scripted[k], target[k], plant.state[0].twist, dt, tracking, docked.push)
        rec["force"][k] = out
        rec["f_ext_hat"][k], rec["aid_factor"][k] = controller.f_ext_hat, controller.aid_factor
        docked.write(out)
        wheel_force[k] = docked.wheel_force
        position += dt * plant.state[0].twist
        rec["position"][k], rec["velocity"][k], rec["push"][k] = position, plant.state[0].twist, docked.push
        rec["world_pose"][k] = plant.state[0].pose
        tyre_force[k] = plant.drives.lateral_force[fixed] if plant.cart is not None else 0.0
        sliding[k] = bool(np.any(np.abs(tyre_force[k]) >= grip * (1.0 - 1e-12)))
        angles[k, :plant.n_drives] = plant.drives.angle
        fault[k] = controller.fault
        mass_ratio[k] = controller.kernel_state[0]["mc_ratio"]
        if controller.config.axle_probe is not None:
            probe_ratio[k], probe_run[k] = controller.state["probe_ratio"], controller.state["probe_low"] * dt
        if first == Fault.NONE and controller.fault != Fault.NONE:
            first = controller.fault
    # no acceleration limit is recorded here: the unlimited wrench is the applied one
    response = Response(timepts, rec["position"], rec["velocity"], rec["push"], rec["f_ext_hat"], rec["force"],
                        rec["force"], rec["aid_factor"], wheel_force, fault, int(first), rec["world_pose"])
    held = axle.held(rec["force"], inertia) if axle is not None else np.zeros(n)
    fallback = controller.mismatch_time if controller.fell_back else math.nan
    return DockedResponse(response, held, tyre_force, sliding, angles, axle, mass_ratio, fallback,
                          undock if math.isfinite(undock) else math.nan, cart, probe_ratio, probe_run, controller.axle_time,
                          controller.found_axle)


__all__ = ["ANGLE_RESOLUTION", "DockedBase", "DockedResponse", "docked_summary", "mass_matrix", "pair_model",
           "simulate_docked", "slab_cart", "undocked"]
