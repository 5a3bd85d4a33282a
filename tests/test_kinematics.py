"""Omni-wheel kinematics against rigid-body mechanics and the symmetric closed forms.

References used below:
* rigid-body velocity of the contact point, ``v + wz x p_i``, projected on the
  drive direction ``u_i`` (computed here with explicit vectors, independently
  of the kernel's row formula);
* the wrench of forces ``f_i u_i`` at ``p_i``: ``F = sum f_i u_i``,
  ``Mz = sum (p_i x f_i u_i)_z``;
* virtual work, ``f . s = w . twist``;
* the symmetric three-wheel layout in sympy (exact).

Tolerances: every map is a 3x3 (or n x 3) product or a solve with condition
number below 10 for these layouts, so results carry a few units of rounding,
about 1e-15 relative; 1e-12 relative leaves three orders of margin and is the
bound the issue asks for.
"""

import math

import numpy as np
import pytest
import sympy as sp

from ropod.kinematics import (
    DEFAULT_CENTRE_DISTANCE,
    DEFAULT_MOUNTING_ANGLES,
    DEFAULT_WHEEL_RADIUS,
    OmniGeometry,
    body_increment,
    integrate_pose,
    matvec,
)
from ropod.params import ParameterError

REL = 1e-12  # see module docstring


def geometries():
    """Default TURTLE-like base, a skewed three-wheel base and a four-wheel base."""
    return [
        OmniGeometry(),
        OmniGeometry(wheel_radius=0.05, centre_distance=(0.18, 0.22, 0.25),
                     mounting_angle=(0.3, 2.2, 4.0), drive_angle=(2.0, 3.5, 5.2)),
        OmniGeometry(wheel_radius=0.076, centre_distance=0.3,
                     mounting_angle=tuple(math.radians(a) for a in (45, 135, 225, 315))),
    ]


def random_twists(rng, n):
    # up to 2 m/s and 4 rad/s: beyond walking speed (1.4 m/s, Section II-B)
    return np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(-4, 4, n)])


def random_wrenches(rng, n):
    # up to 500 N and 100 N m, the sweep range of issue 5
    return np.column_stack([rng.uniform(-500, 500, n), rng.uniform(-500, 500, n),
                            rng.uniform(-100, 100, n)])


def contact_points_and_directions(g: OmniGeometry):
    p = np.array([[d * math.cos(a), d * math.sin(a)]
                  for a, d in zip(g.mounting_angle, g.centre_distance)])
    u = np.array([[math.cos(b), math.sin(b)] for b in g.drive_angle])
    return p, u


def rel_err(actual, expected):
    return np.max(np.abs(actual - expected)) / np.max(np.abs(expected))


@pytest.mark.parametrize("g", geometries(), ids=["turtle", "skewed", "four"])
def test_rim_speed_is_contact_point_velocity(g):
    rng = np.random.default_rng(1)
    twist = random_twists(rng, 1000)
    p, u = contact_points_and_directions(g)
    # v_contact = (vx - wz p_y, vy + wz p_x)
    vcx = twist[:, None, 0] - twist[:, None, 2] * p[None, :, 1]
    vcy = twist[:, None, 1] + twist[:, None, 2] * p[None, :, 0]
    expected = vcx * u[None, :, 0] + vcy * u[None, :, 1]
    assert rel_err(g.rim_speeds(twist), expected) < REL
    assert rel_err(g.wheel_speeds(twist), expected / g.wheel_radius) < REL


@pytest.mark.parametrize("g", geometries(), ids=["turtle", "skewed", "four"])
def test_wrench_is_sum_of_wheel_forces(g):
    rng = np.random.default_rng(2)
    f = rng.uniform(-103, 103, (1000, g.n_wheels))
    p, u = contact_points_and_directions(g)
    fx = f @ u[:, 0]
    fy = f @ u[:, 1]
    mz = f @ (p[:, 0] * u[:, 1] - p[:, 1] * u[:, 0])  # (p x u)_z
    assert rel_err(g.wrench(f), np.column_stack([fx, fy, mz])) < REL


@pytest.mark.parametrize("g", geometries(), ids=["turtle", "skewed", "four"])
def test_round_trips(g):
    rng = np.random.default_rng(3)
    twist = random_twists(rng, 1000)
    wrench = random_wrenches(rng, 1000)
    # twist -> rim speeds -> twist is the identity (J has full column rank)
    assert rel_err(g.twist(g.rim_speeds(twist)), twist) < REL
    # wrench -> least-norm forces -> wrench is the identity (J^T J (J^T J)^-1 = I)
    assert rel_err(g.wrench(g.wheel_forces(wrench)), wrench) < REL
    assert rel_err(g.wheel_torques(wrench), g.wheel_radius * g.wheel_forces(wrench)) < REL


def test_three_wheels_forces_round_trip():
    """With three wheels J is square: forces -> wrench -> forces is the identity too."""
    g = OmniGeometry()
    f = np.random.default_rng(4).uniform(-103, 103, (1000, 3))
    assert rel_err(g.wheel_forces(g.wrench(f)), f) < REL


def test_four_wheels_least_norm():
    """For > 3 wheels the split is numpy's minimum-norm solution of J^T f = w."""
    g = geometries()[2]
    wrench = random_wrenches(np.random.default_rng(5), 200)
    f = g.wheel_forces(wrench)
    reference = np.linalg.lstsq(g.force_to_wrench, wrench.T, rcond=None)[0].T
    assert rel_err(f, reference) < REL
    # and it is orthogonal to the internal (null-space) forces that make no wrench
    null = np.linalg.svd(g.force_to_wrench)[2][-1]
    assert np.max(np.abs(f @ null)) < REL * np.max(np.abs(f))


@pytest.mark.parametrize("g", geometries(), ids=["turtle", "skewed", "four"])
def test_virtual_work_duality(g):
    """Power in wheel space f . s equals power in body space w . twist."""
    rng = np.random.default_rng(6)
    twist = random_twists(rng, 10_000)
    f = rng.uniform(-103, 103, (10_000, g.n_wheels))
    p_wheels = np.sum(f * g.rim_speeds(twist), axis=1)
    p_body = np.sum(g.wrench(f) * twist, axis=1)
    # relative to the sum of |terms| (a power near zero is a cancellation, not an error)
    scale = np.sum(np.abs(f * g.rim_speeds(twist)), axis=1)
    assert np.max(np.abs(p_wheels - p_body) / scale) < REL


def test_symmetric_closed_forms():
    """Three tangential wheels 120 deg apart: J^T J = diag(3/2, 3/2, 3 d^2), so
    f_i = (2/3)(-sin a_i Fx + cos a_i Fy) + Mz / (3 d)."""
    g = OmniGeometry()
    d = DEFAULT_CENTRE_DISTANCE
    a = np.array(DEFAULT_MOUNTING_ANGLES)
    J = g.twist_to_rim
    assert rel_err(J.T @ J, np.diag([1.5, 1.5, 3 * d * d])) < REL
    # pure yaw torque: equal wheel forces Mz / (3 d)
    assert rel_err(g.wheel_forces([0, 0, 12.0]), np.full(3, 12.0 / (3 * d))) < REL
    assert rel_err(g.wheel_forces([100.0, 0, 0]), -2 / 3 * np.sin(a) * 100.0) < REL
    assert rel_err(g.wheel_forces([0, 100.0, 0]), 2 / 3 * np.cos(a) * 100.0) < REL
    # pure yaw rate: every rim moves at d wz; pure forward speed: -sin a_i vx
    assert rel_err(g.rim_speeds([0, 0, 2.0]), np.full(3, 2.0 * d)) < REL
    assert rel_err(g.rim_speeds([1.0, 0, 0]), -np.sin(a)) < REL
    assert g.wheel_radius == DEFAULT_WHEEL_RADIUS
    # default drive directions are tangential: a_i + pi/2
    assert g.drive_angle == tuple(x + math.pi / 2 for x in DEFAULT_MOUNTING_ANGLES)


def test_sympy_symmetric_layout():
    """Symbolic J for wheels at a0 + 2 pi k / 3 (any a0), tangential drive, distance d."""
    a0, d, r = sp.symbols("a0 d r", positive=True)
    rows = []
    for k in range(3):
        a = a0 + 2 * sp.pi * k / 3
        b = a + sp.pi / 2
        rows.append([sp.cos(b), sp.sin(b), d * sp.sin(b - a)])
    J = sp.Matrix(rows)
    JtJ = sp.simplify(sp.expand_trig(J.T * J))
    assert sp.simplify(JtJ - sp.diag(sp.Rational(3, 2), sp.Rational(3, 2), 3 * d**2)) == sp.zeros(3)
    A = sp.simplify(J * JtJ.inv())  # wrench -> force
    assert all(sp.simplify(A[k, 2] - 1 / (3 * d)) == 0 for k in range(3))
    assert sp.simplify(A.T * J - sp.eye(3)) == sp.zeros(3)  # J^T A = I exactly
    # the default geometry is this matrix at a0 = 60 deg, d = 0.2 m (exact to rounding)
    subs = {a0: sp.pi / 3, d: sp.Rational(1, 5), r: sp.Rational(3, 50)}
    g = OmniGeometry()
    assert rel_err(g.twist_to_rim, np.array(J.subs(subs).evalf(30), dtype=float)) < REL
    assert rel_err(g.wrench_to_force, np.array(A.subs(subs).evalf(30), dtype=float)) < REL
    assert rel_err(g.twist_to_wheel, np.array((J / r).subs(subs).evalf(30), dtype=float)) < REL


def test_kernels_match_numpy():
    g = OmniGeometry()
    rng = np.random.default_rng(7)
    twist = random_twists(rng, 50)
    out = np.empty(3)
    inc = np.empty(3)
    for t in twist:
        matvec(g.twist_to_rim, t, out)
        assert rel_err(out, g.rim_speeds(t)) < REL
        # wheel angles after dt = 1 ms of constant twist -> body increment = twist dt
        dtheta = g.wheel_speeds(t) * 1e-3
        body_increment(g.rim_to_twist, g.wheel_radius, dtheta, inc)
        assert rel_err(inc, t * 1e-3) < REL
        assert rel_err(g.body_increment(dtheta), t * 1e-3) < REL


@pytest.mark.parametrize("twist", [(0.8, 0.3, 1.5), (1.0, 0.0, 0.0), (0.0, 0.5, -3.0), (0.7, -0.2, 1e-7)])
def test_integrate_pose_is_exact_for_constant_twist(twist):
    """Body-frame increments integrate to the world-frame arc of a constant twist.

    Closed form (start at the origin, yaw 0): yaw(t) = wz t,
    [X, Y] = integral R(wz tau) [vx, vy] dtau
           = [vx sin(wz t) - vy (1 - cos wz t), vx (1 - cos wz t) + vy sin(wz t)] / wz.
    The SE(2) step is exact, so 2000 steps of 1 ms only add rounding: each step
    a few roundings of order 1e-16 of the pose, 2000 x 2.2e-16 = 4.4e-13 if
    they all add up (measured: at most 1.2e-13 m); checked at 1e-11 per unit
    of pose magnitude, which also covers sin/cos of the growing yaw.
    """
    g = OmniGeometry()
    vx, vy, wz = twist
    dt, n = 1e-3, 2000
    dtheta = g.wheel_speeds(np.array(twist)) * dt
    pose = np.zeros(3)
    inc = np.empty(3)
    for _ in range(n):
        body_increment(g.rim_to_twist, g.wheel_radius, dtheta, inc)
        integrate_pose(pose, inc)
    t = n * dt
    if wz == 0.0:
        expected = np.array([vx * t, vy * t, 0.0])
    else:
        # 1 - cos = 2 sin^2(./2): the plain difference loses ~1e-10 at wz t = 2e-7
        s, c = math.sin(wz * t), 2.0 * math.sin(0.5 * wz * t) ** 2
        expected = np.array([(vx * s - vy * c) / wz, (vx * c + vy * s) / wz, wz * t])
    assert np.max(np.abs(pose - expected)) < 1e-11 * max(1.0, np.max(np.abs(expected)))
    # the body-frame sum differs from the world pose as soon as the base turns
    if abs(wz * t) > 0.1:
        assert abs(n * inc[1] - pose[1]) > 1e-3


def test_integrate_pose_series_branch_is_continuous():
    """At the switch |dphi| = 1e-4 both branches of V agree to rounding (~1e-16)."""
    a, b = np.zeros(3), np.zeros(3)
    integrate_pose(a, np.array([0.3, -0.2, 1e-4 * (1 - 1e-12)]))  # series
    integrate_pose(b, np.array([0.3, -0.2, 1e-4 * (1 + 1e-12)]))  # closed form
    assert np.max(np.abs(a - b)) < 1e-15


def test_matrices_are_read_only():
    g = OmniGeometry()
    for name in ("twist_to_rim", "twist_to_wheel", "force_to_wrench", "wrench_to_force", "rim_to_twist"):
        with pytest.raises(ValueError):
            getattr(g, name)[0, 0] = 1.0


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(wheel_radius=0.0), ["wheel_radius", "0.0", "> 0"]),
        (dict(wheel_radius=-0.06), ["wheel_radius", "-0.06", "> 0"]),
        (dict(wheel_radius=math.nan), ["wheel_radius", "nan", "finite"]),
        (dict(wheel_radius="big"), ["wheel_radius", "'big'", "real number"]),
        (dict(centre_distance=-0.2), ["centre_distance[0]", "-0.2", ">= 0"]),
        (dict(centre_distance=math.inf), ["centre_distance[0]", "inf", "finite"]),
        (dict(centre_distance=(0.2, 0.2)), ["centre_distance", "one value per wheel (3)"]),
        (dict(mounting_angle=(0.0, math.pi)), ["mounting_angle", ">= 3 wheels", "has 2"]),
        (dict(mounting_angle=(0.0, math.nan, 1.0)), ["mounting_angle[1]", "nan", "finite"]),
        (dict(drive_angle=(0.0, 1.0)), ["drive_angle", "one value per wheel (3)"]),
        # all drive directions parallel: no lateral force, rank 2
        (dict(drive_angle=(0.0, 0.0, 0.0)), ["drive_angle", "rank 3"]),
        # radial drive (b = a): no wheel makes a torque, rank 2
        (dict(drive_angle=DEFAULT_MOUNTING_ANGLES), ["drive_angle", "rank 3"]),
        # all wheels at the centre: no torque
        (dict(centre_distance=0.0), ["centre_distance", "rank 3"]),
    ],
)
def test_geometry_validation(kwargs, words):
    with pytest.raises(ParameterError) as err:
        OmniGeometry(**kwargs)
    for w in words:
        assert w in str(err.value)
