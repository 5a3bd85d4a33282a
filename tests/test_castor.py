"""The smart-wheel castor base against hand-derived cases.

References: the straight roll of a body under constant force with Coulomb and
viscous friction, v(t) = (F - F_c)/D (1 - exp(-D t/m)); the swivel of one drive
on a held base, whose steady rate balances the wheels' couple against their
rolling friction, the tyres sliding on the offset circle and the bearing,
  beta'* = (s (F - F_c) - e F_grip - tau_c) / (2 D (s/2)^2 + D_p);
a trolley's castors trailing behind their pivots' velocity; and passivity (a
coasting base never gains energy).
"""

import math

import numpy as np
import pytest

from ropod.params import TABLE_I, ParameterError
from ropod.params import STANDARD_GRAVITY as G
from ropod.plant.castor import CASTOR_OFFSET, WHEEL_DISTANCE, CastorBase, CastorDrive, ContactPlant, OmniWheels
from ropod.plant.omni import fit_wheels

DT = 1e-3
DRIVE = CastorDrive()
WHEELS = 8


def _ramp_deficit(coulomb, force):
    """Speed the regularised Coulomb friction leaves on top of the exact one after a start from rest:
    while v < ramp it resists with F_c v / ramp, about half of F_c for the m ramp / F it takes to
    cross the ramp: a deficit impulse F_c m ramp / (2 F), i.e. F_c ramp / (2 F) of speed."""
    return coulomb * CastorBase().friction_ramp / (2 * force)


@pytest.mark.parametrize("motors, push", [(5.0, 0.0), (0.0, 60.0)])
def test_equal_wheel_forces_or_a_push_along_aligned_castors_roll_straight(motors, push):
    plant = ContactPlant()
    plant.reset()
    n = 3000
    twist, angles = plant.run(np.full((4, 2), motors), (push, 0.0, 0.0), n)
    m, f_c, d = CastorBase().mass, WHEELS * DRIVE.coulomb[0], WHEELS * DRIVE.damping[0]
    force = WHEELS * motors + push
    t = DT * np.arange(n + 1)
    expected = (force - f_c) / d * (1 - np.exp(-d * t / m))
    # the semi-implicit Euler error is O(h lambda) = 1e-5 of the change; the regularised start adds
    # the ramp deficit (3.4e-4 m/s here): twice it bounds both
    assert twist[:, 0] == pytest.approx(expected, abs=2 * _ramp_deficit(f_c, force))
    assert np.all(twist[:, 1:] == 0.0) and np.all(angles == 0.0)


def test_opposite_wheel_forces_swivel_a_drive_at_the_rate_its_frictions_allow():
    # a base too heavy to move (1e12 kg, 1e12 kg m^2), its tyres' grip that of the 36.5 kg base
    # (71.6 N per drive); drive 0's wheels -+20 N, the others idle. Swivelling in place, the axle
    # runs round the pivot on the offset circle and its tyres slide sideways at their grip, so
    #   J_p beta'' = s (F - F_c) - e F_grip - tau_c - (2 D (s/2)^2 + D_p) beta'
    base = CastorBase(mass=1e12, inertia=1e12, grip=0.8 * 36.5 / 1e12)
    plant = ContactPlant(base)
    plant.reset()
    force = np.zeros((4, 2))
    force[0] = (-20.0, 20.0)  # left back, right forward: a positive (counter-clockwise) swivel
    grip = 0.8 * 36.5 * G / 4
    s, e = WHEEL_DISTANCE, CASTOR_OFFSET
    damping = 2 * DRIVE.damping[0] * (s / 2) ** 2 + DRIVE.bearing_damping
    rate = (s * (20.0 - DRIVE.coulomb[0]) - e * grip - DRIVE.bearing_coulomb) / damping
    # 8 s: 17 time constants J_p / damping (0.47 s), the approach is e^-17 = 4e-8 of the rate
    plant.run(force, (0.0, 0.0, 0.0), 8000)
    assert plant.rates[0] == pytest.approx(rate, rel=1e-6)
    assert np.abs(plant.lateral_forces[0]) == pytest.approx(grip, rel=1e-12)
    assert np.abs(plant.rates[1:]).max() < 1e-9  # the idle castors: the base does not move
    # opposite wheels roll opposite ways by the same angle: the pair turned, it did not travel
    left, right = plant.wheel_angles[0]
    assert left == pytest.approx(-right, rel=1e-9)


@pytest.mark.parametrize("start", [60.0, 120.0, -100.0])
def test_a_pushed_passive_base_trails_its_castors_behind_the_push_like_a_trolley(start):
    # a 60 N push along x from castors all turned by ``start``. Each castor swings round until its
    # axle trails its pivot: its rolling direction along the pivot's own velocity (v + w z x r_j),
    # forward. With a Coulomb bearing a castor stops short, where the lateral share of the push on
    # the offset, e P/4 sin(a), no longer beats the bearing's tau_c (a = 19.5 deg for 0.05 N m; the
    # regularised bearing then creeps on): so the bearing here is viscous only. Drives of a
    # quarter of the Table I friction (a rolling wheel's Coulomb force does not resist the swivel:
    # both wheels roll forward and keep their friction; only the viscous part differs)
    drive = CastorDrive(DRIVE.coulomb, DRIVE.damping, 0.0, DRIVE.bearing_damping).scaled(0.25)
    base = CastorBase(drives=(drive,) * 4)
    plant = ContactPlant(base)
    plant.reset(angles=np.radians([start] * 4))
    plant.run(np.zeros((4, 2)), (60.0, 0.0, 0.0), 2000)
    vx, vy, w = plant.twist
    pivots = np.array(base.positions)
    velocity = np.stack([vx - w * pivots[:, 1], vy + w * pivots[:, 0]], axis=1)
    misalignment = np.angle(np.exp(1j * (plant.angles - np.arctan2(velocity[:, 1], velocity[:, 0]))))
    assert np.degrees(np.abs(misalignment)).max() < 1.0
    # the base goes where it is pushed: the drives' turning drags it round by a few degrees (their
    # bearings' and inertias' reaction), so its heading is not kept; its travel stays near the push
    travel = math.atan2(plant.pose[1], plant.pose[0])
    assert abs(math.degrees(travel)) < 10.0 and vx > 1.0


def test_a_coasting_base_never_gains_energy():
    rng = np.random.default_rng(4)
    for trial in range(3):
        plant = ContactPlant()
        plant.reset(twist=(0.8 * math.cos(trial), 0.8 * math.sin(trial), rng.uniform(-2, 2)),
                    angles=rng.uniform(-math.pi, math.pi, 4))
        energy = [plant.energy]
        for _ in range(400):
            plant.step(np.zeros((4, 2)))
            energy.append(plant.energy)
        # every force is friction, the tyres' damping or their spring (whose energy is counted):
        # dissipative, step by step
        assert np.diff(energy).max() <= 0.0
        assert energy[-1] < 0.5 * energy[0]


@pytest.mark.parametrize("kwargs, field", [
    (dict(positions=()), "positions"),
    (dict(positions=((0.0, 0.0),), drives=(DRIVE, DRIVE)), "drives"),
    (dict(offset=0.0), "offset"),
    (dict(substeps=0), "substeps"),
    (dict(mass=float("inf")), "mass"),
])
def test_bad_bases_are_named(kwargs, field):
    with pytest.raises(ParameterError) as err:
        CastorBase(**kwargs)
    assert err.value.field == field


def test_bad_inputs_are_named():
    with pytest.raises(ParameterError, match="coulomb"):
        CastorDrive(coulomb=(1.0,))
    plant = ContactPlant()
    with pytest.raises(ParameterError, match="angles"):
        plant.reset(angles=(0.0, 0.0))
    with pytest.raises(ParameterError, match="must be finite"):
        plant.step(np.full((4, 2), np.nan))
    from ropod.plant.castor import Cart

    with pytest.raises(ParameterError, match="mass"):
        Cart(mass=-1.0)
    with pytest.raises(ParameterError, match="at least one wheel"):
        Cart(fixed=(), casters=())


def test_the_wheels_roll_as_the_castor_jacobian_says_and_odometry_inverts_it():
    from ropod.kinematics import castor_body_twist, castor_jacobian

    base = CastorBase()
    plant = ContactPlant(base)
    plant.reset(angles=np.random.default_rng(2).uniform(-1, 1, 4))

    def push(p):  # 150 N along world 0.3 rad and 2 N m: the base translates and turns
        yaw = p.pose[2]
        return (150 * math.cos(0.3 - yaw), 150 * math.sin(0.3 - yaw), 2.0)

    for _ in range(1000):
        plant.step(np.zeros((4, 2)), push(plant))
    q0, nu0, b0 = plant.wheel_angles, plant.twist, plant.angles
    plant.step(np.zeros((4, 2)), push(plant))
    speeds = (plant.wheel_angles - q0).reshape(-1) * base.radius / DT
    beta, nu = (b0 + plant.angles) / 2, (nu0 + plant.twist) / 2
    # the rolling constraint holds up to the tyres' lateral slip d' (their deflection changing):
    # it enters a wheel's speed through the pivot's turn, times h/e, and the along-speed once;
    # the period's mid-point values stand for its mean to O(a dt^2) = 1e-6 m/s
    bound = 2 * (1 + base.distance / 2 / base.offset) * np.abs(plant.drives.slip).max() + 1e-5
    jac = castor_jacobian(base.positions, beta, base.distance, base.offset)
    assert np.abs(speeds - jac @ nu).max() < bound
    assert castor_body_twist(base.positions, beta, base.distance, base.offset, speeds) == pytest.approx(nu, abs=bound)
    with pytest.raises(ParameterError, match="wheel_speeds"):
        castor_body_twist(base.positions, beta, base.distance, base.offset, speeds[:5])


@pytest.mark.parametrize("wrench, axis", [((20.0, 0.0, 0.0), 0), ((0.0, 20.0, 0.0), 1), ((0.0, 0.0, 2.0), 2)])
def test_the_drives_inertia_about_their_pivots_is_felt_where_they_must_swivel(wrench, axis):
    # frictionless drives, castors along x, the wheel forces of least norm whose J^T f is the
    # wrench. Along x the castors roll: a = F / m. Sideways or turning, each pivot moves along its
    # n and the drive must swivel at n . v_p / e: its kinetic energy J_p (n . v_p / e)^2 / 2 adds
    # J_p / e^2 per drive to the mass sideways and J_p r_x^2 / e^2 to the inertia in yaw
    from ropod.kinematics import castor_jacobian

    free = CastorDrive((0.0, 0.0), (0.0, 0.0), 0.0, 0.0)
    base = CastorBase(drives=(free,) * 4)
    plant = ContactPlant(base)
    plant.reset()
    jac = castor_jacobian(base.positions, plant.angles, base.distance, base.offset)
    force = (jac @ np.linalg.solve(jac.T @ jac, np.array(wrench))).reshape(-1, 2)
    twist, _ = plant.run(force, (0.0, 0.0, 0.0), 100)
    reflected = base.pivot_inertia / base.offset ** 2
    rx = np.array(base.positions)[:, 0]
    inertia = [base.mass, base.mass + 4 * reflected, base.inertia + reflected * float(rx @ rx)][axis]
    accel = (twist[100, axis] - twist[40, axis]) / (60 * DT)
    # from 40 ms on: the tyres' spring (45 rad/s about the pivot, damped at 40 1/s) has settled to
    # 1 %; by 100 ms the castors have turned 2.4 deg (sideways), which moves the felt mass by 0.1 %
    tolerance = 1e-9 if axis == 0 else 0.02
    assert accel == pytest.approx(wrench[axis] / inertia, rel=tolerance)
    if axis:  # the drives' share: 5.5 times the base's mass sideways, 17 times its inertia in yaw
        assert accel < 0.2 * wrench[axis] / (base.mass if axis == 1 else base.inertia)


BASES = {"castor": CastorBase(), "omni": OmniWheels()}


def _docked(base):
    from ropod.plant.castor import Cart

    cart = Cart()  # 100 kg, fixed wheels 0.4 m behind the base's centre, castors 0.4 m ahead
    plant = ContactPlant(BASES[base], cart=cart)
    plant.reset()
    return cart, plant


def _base_friction_x(base):
    """The base's own Coulomb (N) and viscous (N s/m) friction rolling along x: its drives' wheels
    rolling straight, or the omni wheels' equivalent per axis (the omni plant's fit of Table I,
    ``sum_j c_j |J_j e_x|`` and ``(J^T diag(d) J + L^T diag(d_r) L)_xx``)."""
    if base == "castor":
        return WHEELS * DRIVE.coulomb[0], WHEELS * DRIVE.damping[0]
    x = fit_wheels(TABLE_I.value).equivalent.x
    return x.coulomb, x.damping


@pytest.mark.parametrize("base", BASES)
def test_a_docked_cart_rolls_along_its_fixed_wheels_as_one_body(base):
    cart, plant = _docked(base)
    n, push = 3000, 100.0
    twist, _ = plant.run(np.zeros((plant.n_powered, 2)), (push, 0.0, 0.0), n)
    m = BASES[base].mass + cart.mass
    f_base, d_base = _base_friction_x(base)
    f_c = f_base + 4 * cart.rolling[0]
    d = d_base + 4 * cart.rolling[1]
    expected = (push - f_c) / d * (1 - np.exp(-d * DT * np.arange(n + 1) / m))
    assert twist[:, 0] == pytest.approx(expected, abs=2 * _ramp_deficit(f_c, push))
    # both layouts are mirror-symmetric about x: no sideways motion, no turn. The omni layout's
    # angles (60, 180, 300 deg) are not exact in binary, and the friction ramp's slope (F_c / ramp,
    # 2e3 N s/m a wheel) turns their rounding into a drift 6e-6 of the x speed here: bound 1e-4
    assert np.abs(twist[:, 1:]).max() < 1e-4 * np.abs(twist[:, 0]).max()


@pytest.mark.parametrize("base", BASES)
def test_pushed_sideways_away_from_its_fixed_axle_the_pair_turns_about_the_axle(base):
    # 60 N along y at the castors' end (0.4, 0): the fixed wheels (axle centre at (-0.4, 0)) do not
    # slide sideways, so the pair turns about the axle: the axle centre's sideways speed
    # vy + w x_axle is the tyres' slip only, while the pushed end moves at vy + w 0.4
    _, plant = _docked(base)
    twist, _ = plant.run(np.zeros((plant.n_powered, 2)), (0.0, 60.0, 0.4 * 60.0), 2000)
    vx, vy, w = twist[-1]
    axle, end = vy - 0.4 * w, vy + 0.4 * w
    assert end > 0.2
    assert abs(axle) < 0.01 * end


@pytest.mark.parametrize("base", BASES)
def test_a_sideways_push_at_the_fixed_axle_is_held_below_the_tyres_grip_and_slides_above(base):
    cart, plant = _docked(base)
    grip = 2 * cart.grip * cart.mass * G / 4  # the two fixed wheels' share of the cart's weight
    forces = np.zeros((plant.n_powered, 2))
    plant.run(forces, (0.0, 0.75 * grip, -0.4 * 0.75 * grip), 1000)
    # held: the tyres' deflection only (grip / k = 2 mm at most), the free castors' share is small
    assert np.hypot(*plant.pose[:2]) < 2e-3
    _, plant = _docked(base)
    plant.run(forces, (0.0, 1.5 * grip, -0.4 * 1.5 * grip), 1000)
    assert np.hypot(*plant.pose[:2]) > 0.1  # slid


def test_the_odometry_takes_pivot_readings_that_wrap_at_pi():
    # an absolute pivot encoder reads within +-pi: a castor turning through pi jumps by -2 pi in
    # one period. The odometry's increments must be those of the continuous angles (the same
    # floats: the period's mid angle differs by 2 pi at most, cos and sin do not see it)
    from ropod.kinematics import CastorOdometry, castor_jacobian

    geometry = CastorBase().geometry
    rng = np.random.default_rng(4)
    beta = 3.0 + np.cumsum(np.full((400, 4), 0.002), axis=0)  # every castor through pi
    nu = np.array([0.3, -0.1, 0.4])
    rim = np.cumsum([castor_jacobian(geometry.positions, b, geometry.distance, geometry.offset) @ nu * 1e-3
                     + rng.normal(0.0, 1e-6, 8) for b in beta], axis=0)
    angle = rim / geometry.wheel_radius
    wrapped = np.remainder(beta + math.pi, 2.0 * math.pi) - math.pi
    assert np.any(np.abs(np.diff(wrapped, axis=0)) > math.pi)  # the readings do jump
    continuous, read = CastorOdometry(geometry), CastorOdometry(geometry)
    for k in range(len(beta)):
        x = continuous.update(angle[k], beta[k]).copy()
        y = read.update(angle[k], wrapped[k])
    assert y == pytest.approx(x, abs=1e-12)
