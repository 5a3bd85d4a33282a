"""Omni-wheel plant (per-wheel friction, exact stick-slip) against eq. (1) and closed forms.

Default layout (OmniGeometry): tangential wheels at 60, 180, 300 degrees,
R = 0.2 m. The reduction to the decoupled model holds exactly (module
docstring of ropod.plant.omni): viscous damping on every axis, Coulomb
friction along x (wheel 1 stays stuck, wheels 0 and 2 slide: sqrt(3) c) and
yaw (all slide: 3 R c). Both plants are exact closed forms, so they agree to
rounding; the omni plant goes through J^-1 and generalised eigenvectors
(condition number of M_w about 30), so the budget is looser than the
decoupled plant's own 1e-11: 1e-9 relative over 10^4 periods (measured
values are given next to each assertion).
"""

import math

import numpy as np
import pytest
from conftest import DT

from ropod.kinematics import OmniGeometry
from ropod.params import TABLE_I, AxisParams, ParameterError, RobotParams
from ropod.plant.decoupled import DecoupledPlant
from ropod.plant.omni import (
    OMNI_STATE,
    OmniParams,
    OmniPlant,
    WheelFriction,
    fit_wheels,
    omni_params,
    omni_run,
)

REAL = TABLE_I.value
GEOMETRY = OmniGeometry()
R = GEOMETRY.centre_distance[0]
MASS, INERTIA = REAL.x.mass, REAL.phi.mass


def equal_base(damping=0.9, coulomb=10.0, static=None, roller_damping=0.2, coriolis=True, **kw):
    wheel = WheelFriction(damping, coulomb, static, roller_damping)
    return OmniParams(MASS, INERTIA, (wheel,) * 3, GEOMETRY, coriolis=coriolis, **kw)


def run(plant, wrench, n_steps):
    """positions, velocities (n_steps + 1, 3) under a (3,) or (n_steps, 3) wrench (compiled loop)."""
    w = np.atleast_2d(np.asarray(wrench, dtype=float))
    pos = np.empty((n_steps + 1, 3))
    vel = np.empty((n_steps + 1, 3))
    omni_run(plant.params, plant.state, np.ascontiguousarray(w), plant.dt, n_steps, pos, vel)
    return pos, vel


def run_decoupled(plant, wrench, n_steps):
    w = np.atleast_2d(np.asarray(wrench, dtype=float))
    pos = np.empty((n_steps + 1, 3))
    vel = np.empty((n_steps + 1, 3))
    pos[0], vel[0] = plant.position, plant.velocity
    for k in range(n_steps):
        plant.step(w[k if w.shape[0] > 1 else 0])
        pos[k + 1], vel[k + 1] = plant.position, plant.velocity
    return pos, vel


# --------------------------------------------------------------------------
# the mapping
# --------------------------------------------------------------------------

def test_equivalent_decoupled_is_the_derived_mapping():
    d, c, dr = 0.9, 10.0, 0.2
    eq = equal_base(d, c, None, dr).equivalent_decoupled()
    # J^T diag(d) J + L^T diag(d_r) L = diag(3(d + d_r)/2, 3(d + d_r)/2, 3 d R^2); rounding of cos/sin only
    assert eq.x.damping == pytest.approx(1.5 * (d + dr), rel=1e-14)
    assert eq.y.damping == pytest.approx(1.5 * (d + dr), rel=1e-14)
    assert eq.phi.damping == pytest.approx(3 * d * R * R, rel=1e-14)
    # power-equivalent Coulomb sum_j c |J_j e|: (sqrt(3), 2, 3R) c
    assert eq.x.coulomb == pytest.approx(math.sqrt(3) * c, rel=1e-14)
    assert eq.y.coulomb == pytest.approx(2 * c, rel=1e-14)
    assert eq.phi.coulomb == pytest.approx(3 * R * c, rel=1e-14)
    # off-diagonal body damping vanishes for equal wheels (120 degree sums), to rounding
    body = equal_base(d, c, None, dr).body_damping
    assert np.max(np.abs(body - np.diag(np.diag(body)))) < 1e-15
    # stick thresholds: f = J^-T W, (-1, 0, 1)/sqrt(3) along x, (1, -2, 1)/3 along y, 1/(3R) along yaw
    s = 12.0
    thr = equal_base(d, c, s, dr).stick_threshold()
    assert thr == pytest.approx([math.sqrt(3) * s, 1.5 * s, 3 * R * s], rel=1e-14)


def test_fit_to_table_I_reports_its_residuals():
    fit = fit_wheels(REAL)
    # equal wheels: 3(d + d_r)/2 is one number for Dx = 1.852 and Dy = 1.126, so it sits
    # between them; the numbers are the fit's own, checked against its equivalent
    for err, eq, target in zip(fit.damping_error, fit.equivalent, REAL):
        assert err == pytest.approx((eq.damping - target.damping) / target.damping, rel=1e-12)
    assert fit.equivalent.x.damping < REAL.x.damping and fit.equivalent.y.damping > REAL.y.damping
    # one c for (sqrt(3), 2, 3R) c against (26.87, 26.167, 4.686): no axis exact (measured
    # -34 %, -22 %, +30 %): the thesis's translational friction is larger than the drive
    # friction alone explains with R = 0.2 m (roller friction is not modelled)
    assert all(abs(e) < 0.4 for e in fit.coulomb_error)
    w = fit.wheels[0]
    assert all(wh == w for wh in fit.wheels)


# --------------------------------------------------------------------------
# reduction to eq. (1)
# --------------------------------------------------------------------------

def test_equal_viscous_wheels_reduce_exactly_on_all_axes():
    # c = 0, no Coriolis term (eq. 1 has none): the body is linear, M_b dnu/dt = W - diag(D) nu,
    # and both plants solve it in closed form, so they agree to rounding on every axis
    base = equal_base(0.9, 0.0, None, 0.2, coriolis=False)
    omni = OmniPlant(base, DT)
    dec = DecoupledPlant(base.equivalent_decoupled(), dt=DT)
    rng = np.random.default_rng(1)
    wrench = np.repeat(rng.uniform(-1, 1, size=(100, 3)) * [60.0, 60.0, 8.0], 100, axis=0)  # 10 s
    pos, vel = run(omni, wrench, len(wrench))
    pos_d, vel_d = run_decoupled(dec, wrench, len(wrench))
    scale_p = np.max(np.abs(pos_d), axis=0)
    scale_v = np.max(np.abs(vel_d), axis=0)
    err = max(np.max(np.abs(pos - pos_d) / scale_p), np.max(np.abs(vel - vel_d) / scale_v))
    assert err < 1e-9, err  # rounding only (measured 3e-12)


@pytest.mark.parametrize("axis", [0, 2], ids=["x", "yaw"])
def test_equal_wheels_with_coulomb_reduce_exactly_along_x_and_yaw(axis):
    # a push that breaks away, reverses, stops and sticks (below static) along one axis:
    # along x wheel 1 stays stuck and wheels 0, 2 slide (sqrt(3) c); along yaw all slide (3 R c).
    # No Coriolis term, as in eq. (1): with it, backwards x motion is directionally unstable
    # (test_backwards_x_motion_on_a_stuck_rear_wheel_is_weathervane_unstable) and amplifies rounding
    base = equal_base(0.9, 10.0, None, 0.2, coriolis=False)
    omni = OmniPlant(base, DT)
    dec = DecoupledPlant(base.equivalent_decoupled(), dt=DT)
    level = (60.0, 0.0, 8.0)[axis]
    profile = np.concatenate([np.full(1500, 1.0), np.full(2000, -1.0), np.full(1500, 0.0),
                              np.full(2000, 0.2), np.full(3000, -1.0), np.full(8000, 0.0)])
    wrench = np.zeros((len(profile), 3))
    wrench[:, axis] = level * profile
    pos, vel = run(omni, wrench, len(wrench))
    pos_d, vel_d = run_decoupled(dec, wrench, len(wrench))
    scale_p = np.max(np.abs(pos_d[:, axis]))
    scale_v = np.max(np.abs(vel_d[:, axis]))
    err_p = np.max(np.abs(pos[:, axis] - pos_d[:, axis])) / scale_p
    err_v = np.max(np.abs(vel[:, axis] - vel_d[:, axis])) / scale_v
    assert err_p < 1e-9 and err_v < 1e-9, (err_p, err_v)  # rounding (measured <= 2.4e-13)
    # the other axes stay at rounding level (mirror rows of J are mirrors only to 1 ulp)
    others = [i for i in range(3) if i != axis]
    assert np.max(np.abs(vel[:, others])) < 1e-11 * scale_v
    # ends at rest exactly, like eq. (1) with stick (final 0.2 * level push is below static)
    assert np.all(vel[-1] == 0.0) and np.all(vel_d[-1] == 0.0)
    assert omni.diagnostics["event_cap"] == 0 and omni.diagnostics["no_mode"] == 0


def test_pure_y_push_turns_even_wheels():
    # the sense in which Coulomb does not reduce: sliding (+, -, +) along y has the
    # friction wrench c (0, 2, R), a torque c R even with equal wheels
    omni = OmniPlant(equal_base(0.9, 10.0, None, 0.2), DT)
    pos, vel = run(omni, [0.0, 60.0, 0.0], 2000)
    assert abs(pos[-1, 2]) > 1e-3 * abs(pos[-1, 1])


def test_backwards_x_motion_on_a_stuck_rear_wheel_is_weathervane_unstable():
    # With the Coriolis term, sliding along x with wheel 1 (rear, x = -R) stuck, the body's
    # remaining freedom keeps s_1 = -vy + R wz = 0: the mode e = (0, R, 1) (yaw about the
    # rear wheel). Its equation, (e^T M_b e) dwz/dt = e . F_cor - (e^T D_b e) wz with
    # e . F_cor = R (-M wz vx), grows at rate (-M R vx - e^T D_b e) / (M R^2 + I) when
    # moving backwards (vx < 0): an arrow flying tail first. Physics, not numerics.
    d, c, dr, speed = 0.9, 10.0, 0.2, 2.0
    base = equal_base(d, c, None, dr, substeps=10)
    omni = OmniPlant(base, DT)
    wz0 = 1e-6
    omni.reset(velocity=(-speed, R * wz0, wz0))
    # hold vx = -speed: push against the sliding friction sqrt(3) c and damping 1.5 (d + d_r) speed
    push = -(math.sqrt(3) * c + 1.5 * (d + dr) * speed)
    n = 300
    pos, vel = run(omni, [push, 0.0, 0.0], n)
    e = np.array([0.0, R, 1.0])
    rate = (MASS * R * speed - e @ base.body_damping @ e) / (MASS * R * R + INERTIA)
    measured = math.log(vel[n, 2] / vel[100, 2]) / ((n - 100) * DT)
    # the first 0.1 s let wheel 1's rounding-level start speed settle; tolerance 1 %:
    # first-order Coriolis split with h = 0.1 ms, vx drifts by O(wz^2); measured 6.585 vs 6.587 /s
    assert measured == pytest.approx(rate, rel=1e-2), (measured, rate)
    assert vel[n, 0] == pytest.approx(-speed, rel=1e-6)
    # forwards the same mode decays: the stuck wheel trails
    omni.reset(velocity=(speed, R * wz0, wz0))
    _, vel = run(omni, [-push, 0.0, 0.0], n)
    assert abs(vel[n, 2]) < wz0


# --------------------------------------------------------------------------
# energy, stick
# --------------------------------------------------------------------------

def uneven_bases():
    yield "table_I_uneven", OmniPlant.from_decoupled(REAL, unevenness=(1.3, 0.8, 1.1), static_ratio=1.2).params_obj
    yield "coulomb_only", OmniParams(MASS, INERTIA, (WheelFriction(0.0, 12.0), WheelFriction(0.0, 9.0),
                                                      WheelFriction(0.0, 15.0, 18.0)), GEOMETRY)
    yield "no_coriolis", OmniParams(MASS, INERTIA, (WheelFriction(0.5, 12.0, None, 1.0),
                                                     WheelFriction(1.0, 9.0), WheelFriction(0.2, 15.0)),
                                    GEOMETRY, coriolis=False)


@pytest.mark.parametrize("name,base", list(uneven_bases()), ids=lambda v: v if isinstance(v, str) else "")
def test_zero_input_never_creates_energy(name, base):
    rng = np.random.default_rng(3)
    for trial in range(5):
        omni = OmniPlant(base, DT)
        omni.reset(velocity=rng.uniform(-1, 1, 3) * [1.5, 1.5, 4.0])
        n = 8000
        _, vel = run(omni, [0.0, 0.0, 0.0], n)
        energy = 0.5 * (MASS * (vel[:, 0] ** 2 + vel[:, 1] ** 2) + INERTIA * vel[:, 2] ** 2)
        rise = np.max(np.diff(energy) / np.maximum(energy[:-1], 1e-300))
        # every part of a step is dissipative or energy-preserving in exact arithmetic;
        # rounding of a kinetic energy is ~1e-16 relative per step
        assert rise <= 1e-13, (name, trial, rise)
        assert np.all(vel[-1] == 0.0), (name, trial, vel[-1])  # Coulomb stops it in < 8 s
        assert omni.diagnostics["no_mode"] == 0 and omni.diagnostics["event_cap"] == 0


@pytest.mark.parametrize("name,base", list(uneven_bases()), ids=lambda v: v if isinstance(v, str) else "")
def test_stick_at_rest_below_static_for_60_s(name, base):
    # random wrenches whose wheel forces f = J^-T W stay within 0.999 of each static level
    Jinv_T = np.linalg.inv(np.asarray(GEOMETRY.twist_to_rim)).T
    static = np.array([w.static for w in base.wheels])
    rng = np.random.default_rng(11)
    f = rng.uniform(-0.999, 0.999, size=(60_000, 3)) * static
    wrench = f @ np.linalg.inv(Jinv_T).T  # W = J^T f
    assert np.max(np.abs(wrench @ Jinv_T.T) / static) < 0.9991
    omni = OmniPlant(base, DT)
    pos, vel = run(omni, wrench, len(wrench))
    assert np.all(pos == 0.0) and np.all(vel == 0.0)
    assert np.all(omni.state.rim == 0.0)  # rim speeds exactly 0: no creep


def test_breakaway_just_above_threshold_along_x():
    base = equal_base(0.9, 10.0, 12.0, 0.2)
    thr = base.stick_threshold()[0]
    for factor, moves in ((0.999, False), (1.001, True)):
        omni = OmniPlant(base, DT)
        pos, vel = run(omni, [factor * thr, 0.0, 0.0], 1000)
        assert (pos[-1, 0] > 0.0) == moves
        if moves:
            assert np.all(vel[1:, 0] > 0.0)


# --------------------------------------------------------------------------
# coupling by uneven wheels
# --------------------------------------------------------------------------

def rotation_per_metre(unevenness, force=60.0, push_steps=2000, coast_steps=6000):
    omni = OmniPlant.from_decoupled(REAL, unevenness=unevenness)
    wrench = np.zeros((push_steps + coast_steps, 3))
    wrench[:push_steps, 0] = force
    pos, vel = run(omni, wrench, len(wrench))
    assert np.all(vel[-1] == 0.0)  # coasted to rest
    return pos[-1, 2] / pos[-1, 0], omni


def test_even_wheels_do_not_turn_under_a_pure_x_push():
    ratio, omni = rotation_per_metre((1.0, 1.0, 1.0))
    assert abs(ratio) < 1e-12, ratio  # mirror rounding only (measured 2.9e-13 rad/m)
    # lateral world drift from the same rounding-level vy (measured about 3e-12 m per m)
    assert abs(omni.world_pose[1]) < 1e-11 * omni.world_pose[0]


def test_a_stickier_front_wheel_turns_the_base_under_a_pure_x_push():
    ratio, omni = rotation_per_metre((1.3, 1.0, 1.0))
    # wheel 0 (front left, drives along 150 deg) 30 % stickier: friction torque
    # R (c0 - c2) = 0.3 R c while sliding along x, so the base yaws; measured +0.129 rad/m
    assert ratio > 0.01, ratio
    # mirrored unevenness mirrors the rotation
    ratio_m, _ = rotation_per_metre((1.0, 1.0, 1.3))
    assert ratio_m == pytest.approx(-ratio, rel=1e-6)


# --------------------------------------------------------------------------
# closed form: pure yaw torque on viscous wheels
# --------------------------------------------------------------------------

def test_pure_yaw_torque_viscous_wheels_closed_form():
    d = 0.9
    base = equal_base(d, 0.0, None, 0.5)  # the rollers of tangential wheels carry no yaw
    omni = OmniPlant(base, DT)
    torque = 3.0
    n = 5000
    pos, vel = run(omni, [0.0, 0.0, torque], n)
    damping = 3 * d * R * R  # J^T diag(d) J, yaw entry
    lam = damping / INERTIA
    t = np.arange(n + 1) * DT
    # I dw/dt = Mz - 3 d R^2 w from rest: w = Mz/D (1 - e^{-lam t}),  phi = Mz/D (t - (1 - e^{-lam t})/lam)
    w_ref = torque / damping * -np.expm1(-lam * t)
    phi_ref = torque / damping * (t + np.expm1(-lam * t) / lam)
    assert np.max(np.abs(vel[1:, 2] - w_ref[1:]) / w_ref[1:]) < 1e-10  # rounding (measured 1.0e-12, 2.2e-12 for phi)
    assert np.max(np.abs(pos[1:, 2] - phi_ref[1:]) / phi_ref[1:]) < 1e-10
    assert np.max(np.abs(vel[:, :2])) < 1e-12 * np.max(w_ref) * R


# --------------------------------------------------------------------------
# more wheels than body axes: four omni wheels at 90 degrees, eight at 45
# --------------------------------------------------------------------------
# Wheel j at angle j 90 deg, driving tangentially, R4 from the centre:
# J = [(0, 1, R4), (-1, 0, R4), (0, -1, R4), (1, 0, R4)], rollers L = [(-1, 0, 0),
# (0, -1, 0), (1, 0, 0), (0, 1, 0)]. Under a pure x motion wheels 1 and 3 roll
# (s = -vx, +vx) and 0, 2 stand (s = 0); their rollers roll across instead.
R4 = 0.25
GEOMETRY4 = OmniGeometry(0.06, R4, tuple(math.radians(a) for a in (0.0, 90.0, 180.0, 270.0)))


def test_four_wheels_pushed_along_x_closed_form_each_wheel_its_share():
    # uneven drive wheels 1 and 3 (their friction makes a torque), stiff wheels 0 and 2 hold it
    wheels = (WheelFriction(0.0, 0.0, 50.0, 0.3), WheelFriction(0.8, 8.0, None, 0.0),
              WheelFriction(0.0, 0.0, 50.0, 0.5), WheelFriction(1.4, 12.0, None, 0.0))
    plant = OmniPlant(OmniParams(MASS, INERTIA, wheels, GEOMETRY4), DT)
    force, n = 60.0, 3000
    pos, vel = run(plant, [force, 0.0, 0.0], n)
    # M dvx/dt = F - (c1 + c3) - (d1 + d3 + dr0 + dr2) vx: each rolling wheel brings its own
    # Coulomb level and drive damping, each standing wheel its roller damping (hand-derived above)
    damping = 0.8 + 1.4 + 0.3 + 0.5
    v_inf = (force - 8.0 - 12.0) / damping
    lam = damping / MASS
    t = np.arange(n + 1) * DT
    v_ref = v_inf * -np.expm1(-lam * t)
    x_ref = v_inf * (t + np.expm1(-lam * t) / lam)
    # rounding only (null spaces and eigenvectors of a 3x3 problem; measured 2e-15)
    assert np.max(np.abs(vel[1:, 0] - v_ref[1:]) / v_ref[1:]) < 1e-10
    assert np.max(np.abs(pos[1:, 0] - x_ref[1:]) / x_ref[1:]) < 1e-10
    # the torque d ((d1 - d3) vx + c1 - c3) <= 2.4 N m needs holding forces of at most 4.8 N
    # on wheels 0 and 2, far below their 50 N: no y motion, no turn, to rounding
    assert np.max(np.abs(vel[:, 1:])) < 1e-12
    assert plant.diagnostics["no_mode"] == 0


@pytest.mark.parametrize("margin,moves", [(-1e-3, False), (1e-3, True)])
def test_four_even_wheels_break_away_at_twice_the_static_level(margin, moves):
    # from rest the four stuck wheels share F_x least-norm, J+^T (F, 0, 0) = (0, -F/2, 0, F/2):
    # wheels 1 and 3 let go when F/2 exceeds their static level
    static, coulomb = 15.0, 10.0
    wheel = WheelFriction(0.5, coulomb, static, 0.0)
    plant = OmniPlant(OmniParams(MASS, INERTIA, (wheel,) * 4, GEOMETRY4), DT)
    force = 2.0 * static * (1.0 + margin)
    pos, vel = run(plant, [force, 0.0, 0.0], 200)
    if not moves:
        assert np.all(pos == 0.0) and np.all(vel == 0.0)  # stuck: exactly at rest
        return
    # broken away, wheels 1, 3 slide at 2 c: M dvx/dt = F - 2 c - 2 d vx (0, 2 still stuck)
    lam = 2 * 0.5 / MASS
    v_ref = (force - 2 * coulomb) / (2 * 0.5) * -np.expm1(-lam * 200 * DT)
    assert vel[-1, 0] == pytest.approx(v_ref, rel=1e-10)  # rounding
    assert np.max(np.abs(vel[:, 1:])) < 1e-12


def test_four_wheels_off_axis_push_all_wheels_slide_per_axis_closed_form():
    # a push at 30 deg: all four wheels slide, sigma = (+, -, -, +), and the friction
    # wrench -c sum_j sigma_j J_j = -c (2, 2, 0) is at 45 deg, not along the push;
    # D_b = J^T d J = diag(2 d, 2 d, 4 d R4^2): x and y obey their own first-order laws
    c, d = 5.0, 0.7
    plant = OmniPlant(OmniParams(MASS, INERTIA, (WheelFriction(d, c),) * 4, GEOMETRY4), DT)
    push = 60.0 * np.array([math.cos(math.radians(30.0)), math.sin(math.radians(30.0)), 0.0])
    n = 2000
    pos, vel = run(plant, push, n)
    lam = 2 * d / MASS
    t = np.arange(n + 1) * DT
    for i in (0, 1):
        v_ref = (push[i] - 2 * c) / (2 * d) * -np.expm1(-lam * t)
        assert np.max(np.abs(vel[1:, i] - v_ref[1:]) / v_ref[1:]) < 1e-10  # rounding
    # no turn: rounding of the 30 m/s translation over 2000 periods (measured 1.4e-12 rad/s
    # at 30 m/s, a rim speed of 4e-13 m/s), budget 1e-12 of the speed over R4
    assert np.max(np.abs(vel[:, 2])) < 1e-12 * np.max(np.abs(vel[:, :2])) / R4


def test_eight_wheels_pure_yaw_torque_viscous_closed_form():
    # eight tangential wheels at 45 deg (the wheel count of four two-wheel drives):
    # I dw/dt = Mz - 8 d R^2 w, every wheel's drive damping at lever R
    geometry = OmniGeometry(0.06, R4, tuple(math.radians(45.0 * j) for j in range(8)))
    d, torque, n = 0.4, 2.0, 3000
    plant = OmniPlant(OmniParams(MASS, INERTIA, (WheelFriction(d, 0.0, None, 0.3),) * 8, geometry), DT)
    pos, vel = run(plant, [0.0, 0.0, torque], n)
    damping = 8 * d * R4 * R4
    lam = damping / INERTIA
    t = np.arange(n + 1) * DT
    w_ref = torque / damping * -np.expm1(-lam * t)
    assert np.max(np.abs(vel[1:, 2] - w_ref[1:]) / w_ref[1:]) < 1e-10  # rounding
    assert np.max(np.abs(vel[:, :2])) < 1e-12
    assert plant.rim_speed == pytest.approx(np.full(8, R4 * vel[-1, 2]), rel=1e-12)


def test_one_compiled_plant_serves_every_wheel_count():
    # the wheel count is a field of the one OMNI record, not part of its type: bases of 3, 4
    # and 8 wheels (and every plant this module ran before) share one compiled omni_run
    if not hasattr(omni_run, "signatures"):
        pytest.skip("without numba there is nothing compiled")
    for geometry in (GEOMETRY, GEOMETRY4, OmniGeometry(0.06, R4, tuple(math.radians(45.0 * j) for j in range(8)))):
        wheels = (WheelFriction(0.4, 2.0, None, 0.1),) * geometry.n_wheels
        plant = OmniPlant(OmniParams(MASS, INERTIA, wheels, geometry), DT)
        pos, vel = run(plant, [30.0, 0.0, 0.0], 5)
        assert vel[-1, 0] > 0.0  # it moved: 30 N is above every base's Coulomb level along x
    assert len(omni_run.signatures) == 1, omni_run.signatures


# --------------------------------------------------------------------------
# state handling and validation
# --------------------------------------------------------------------------

def test_reset_sets_consistent_rim_speeds():
    omni = OmniPlant(equal_base(), DT)
    omni.reset(position=(1.0, 2.0, 0.5), velocity=(0.3, -0.2, 0.4))
    assert omni.rim_speed == pytest.approx(GEOMETRY.rim_speeds([0.3, -0.2, 0.4]), abs=1e-16)
    assert omni.world_pose.tolist() == [1.0, 2.0, 0.5]
    assert omni.state.shape == (1,) and omni.state.dtype == OMNI_STATE  # one record
    assert omni.energy == pytest.approx(0.5 * (MASS * 0.13 + INERTIA * 0.16))


def test_world_pose_follows_a_turning_base():
    omni = OmniPlant(equal_base(0.0, 0.0, None, 0.0, coriolis=False), DT)
    omni.reset(velocity=(1.0, 0.0, 1.0))  # no friction, no Coriolis: constant twist, a unit circle
    run(omni, [0.0, 0.0, 0.0], int(round(math.pi / DT)))
    x, y, yaw = omni.world_pose
    t = round(math.pi / DT) * DT
    assert x == pytest.approx(math.sin(t), abs=1e-9) and y == pytest.approx(1 - math.cos(t), abs=1e-9)
    assert yaw == pytest.approx(t, rel=1e-12)


@pytest.mark.parametrize("kwargs,match", [
    (dict(damping=-1.0), "damping"),
    (dict(coulomb=5.0, static=4.0), "static"),
    (dict(roller_damping=float("nan")), "roller_damping"),
])
def test_wheel_friction_validation(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        WheelFriction(**kwargs)


def test_omni_params_validation():
    w = (WheelFriction(),) * 3
    with pytest.raises(ParameterError, match="mass"):
        OmniParams(0.0, 1.0, w)
    with pytest.raises(ParameterError, match="inertia"):
        OmniParams(1.0, -1.0, w)
    with pytest.raises(ParameterError, match="wheels"):
        OmniParams(1.0, 1.0, w[:2])
    four = OmniGeometry(mounting_angle=(0.0, 1.5, 3.0, 4.5))
    with pytest.raises(ParameterError, match="must be 4 WheelFriction"):
        OmniParams(1.0, 1.0, w, four)  # one per wheel of the geometry
    nine = OmniGeometry(mounting_angle=tuple(0.7 * j for j in range(9)))
    with pytest.raises(ParameterError, match="n_wheels = 9"):
        OmniParams(1.0, 1.0, (WheelFriction(),) * 9, nine)  # 2^n precomputed modes: at most 8
    with pytest.raises(ParameterError, match="substeps"):
        OmniParams(1.0, 1.0, w, substeps=0)
    with pytest.raises(ParameterError, match="substeps"):
        OmniParams(1.0, 1.0, w, substeps=1.5)
    with pytest.raises(ParameterError, match="params"):
        omni_params("not params")


def test_from_decoupled_validation():
    with pytest.raises(ParameterError, match="mass"):
        OmniPlant.from_decoupled(REAL.replace_axis("y", AxisParams(30.0, 1.0, 20.0)))
    with pytest.raises(ParameterError, match="unevenness"):
        OmniPlant.from_decoupled(REAL, unevenness=(1.0, 1.0))
    with pytest.raises(ParameterError, match=r"unevenness\[1\]"):
        OmniPlant.from_decoupled(REAL, unevenness=(1.0, 0.0, 1.0))
    with pytest.raises(ParameterError, match="static_ratio"):
        OmniPlant.from_decoupled(REAL, static_ratio=0.9)
    zero = RobotParams(REAL.x, REAL.y, AxisParams(0.73, 0.0, 4.0))
    with pytest.raises(ParameterError, match="damping"):
        fit_wheels(zero)


@pytest.mark.parametrize("wrench", [(1.0, 2.0), (1.0, float("nan"), 0.0), "abc"])
def test_step_rejects_bad_wrench(wrench):
    with pytest.raises(ParameterError, match="wrench"):
        OmniPlant(equal_base(), DT).step(wrench)
