"""The controller's per-wheel nominal model (W1, W2) and its place in the kernel (issue 6)."""

import dataclasses
import math

import numpy as np
import pytest

from ropod.analysis import coupling as cp
from ropod.control import CompliantController, ControllerConfig
from ropod.control.allocation import MAX_WHEEL_FORCE, MAX_WHEEL_POWER
from ropod.control.records import PARAMS
from ropod.control.wheel_nominal import WheelNominal
from ropod.kinematics import OmniGeometry
from ropod.params import SAMPLE_TIME, TABLE_I, AxisParams, ParameterError, RobotParams
from ropod.sim import operator as op
from ropod.sim.closed_loop import simulate

R = OmniGeometry().centre_distance[0]
# a mecanum-like base: four wheels at the corners of a 0.5 m x 0.4 m rectangle, each driving
# (its rollers' free direction across it) at 45 degrees to the base's x axis, alternating
HALF_LENGTH, HALF_WIDTH = 0.25, 0.2
_CORNERS = ((HALF_LENGTH, HALF_WIDTH), (-HALF_LENGTH, HALF_WIDTH), (-HALF_LENGTH, -HALF_WIDTH),
            (HALF_LENGTH, -HALF_WIDTH))
FOUR = OmniGeometry(mounting_angle=tuple(math.atan2(y, x) for x, y in _CORNERS),
                    centre_distance=math.hypot(HALF_LENGTH, HALF_WIDTH),
                    drive_angle=(-math.pi / 4, math.pi / 4, -math.pi / 4, math.pi / 4))


def test_friction_wrench_of_even_wheels_is_the_plants_closed_form():
    # plant docstring ("Reduction"): sliding along x gives sqrt(3) c along x (wheel 1 at
    # rest), along y c (0, 2, R), in yaw 3 R c; a linear map of exact sums: 1e-12.
    c, d = 10.0, 0.7
    w = WheelNominal(coulomb=c, damping=d)
    np.testing.assert_allclose(w.friction_wrench([1.0, 0.0, 0.0]), [math.sqrt(3) * c + 1.5 * d, 0, 0],
                               atol=1e-12)
    np.testing.assert_allclose(w.friction_wrench([0.0, 1.0, 0.0]), [0, 2 * c + 1.5 * d, c * R], atol=1e-12)
    np.testing.assert_allclose(w.friction_wrench([0.0, 0.0, 1.0]), [0, 0, 3 * R * c + 3 * d * R**2],
                               atol=1e-12)
    np.testing.assert_allclose(w.equivalent_coulomb, [math.sqrt(3) * c, 2 * c, 3 * R * c], rtol=1e-12)
    np.testing.assert_allclose(w.body_damping, np.diag([1.5 * d, 1.5 * d, 3 * d * R**2]), atol=1e-12)


def test_validation_names_parameter_value_and_rule():
    with pytest.raises(ParameterError, match=r"coulomb\[1\] = -1"):
        WheelNominal(coulomb=(1.0, -1.0, 1.0))
    with pytest.raises(ParameterError, match="3 values"):
        WheelNominal(coulomb=(1.0, 1.0))
    with pytest.raises(ParameterError, match="deadband"):
        WheelNominal(coulomb=1.0, deadband=0.0)
    with pytest.raises(ParameterError, match="release"):
        WheelNominal(coulomb=1.0, release="yes")
    with pytest.raises(ParameterError, match="4 values"):
        WheelNominal(coulomb=(1.0, 1.0, 1.0), geometry=FOUR)
    with pytest.raises(ParameterError, match="wheel_nominal"):
        ControllerConfig(wheel_nominal=(1.0, 1.0, 1.0))
    with pytest.raises(ParameterError, match="wheel_nominal.geometry"):  # one base, one geometry
        ControllerConfig(wheel_nominal=WheelNominal(coulomb=1.0, geometry=FOUR))


def test_design_checks_use_the_wheel_models_per_axis_equivalents():
    # nominal_axes: masses of `nominal`, damping and Coulomb of (W1); eq. (34) with the
    # conservative real = nominal then needs F_c,d > 0, which Table IV has.
    w = WheelNominal(coulomb=12.0, damping=1.0)
    config = ControllerConfig(wheel_nominal=w)
    n = config.nominal_axes
    assert n.x.mass == config.nominal.x.mass and n.phi.mass == config.nominal.phi.mass
    assert n.y.coulomb == pytest.approx(24.0, rel=1e-12) and n.phi.damping == pytest.approx(3 * R**2, rel=1e-12)
    # a real base below the wheel model's friction by more than the desired friction fails (34)
    weak = RobotParams(AxisParams(36.5, 2.0, 10.0), AxisParams(36.5, 2.0, 30.0), AxisParams(0.7, 0.2, 8.0))
    with pytest.raises(ParameterError, match="x: desired coulomb"):
        ControllerConfig(wheel_nominal=w, real=weak)


def test_on_even_wheels_along_x_and_yaw_it_is_the_decoupled_controller_with_the_equivalent_nominal():
    # Along x (wheel 1 at rest, release: its translational rim speed is J_1x vx = 0) and in
    # yaw (all wheels slide alike), (W1) is exactly F_c,n sgn(v) with the per-axis
    # equivalents, so the fixed controller must reproduce the decoupled controller given
    # nominal_axes. The per-wheel ramp acts on the rim speed |J_jx| vx, so its deadband is
    # scaled by |J_jx| = cos 30 deg (x), by R (yaw) to make the ramps identical. Measured:
    # 3e-15 m, 6e-15 rad; the forces to 3e-13 N. Budget 1e-9 m, 1e-6 N (the rounding room of
    # the omni-versus-decoupled loop test in tests/test_coupling.py).
    base = cp.coupled_base()
    wheels = base.params_obj.wheels
    for load, deadband, index in ((cp.translational_push(0.0), 0.01 * math.cos(math.pi / 6), 0),
                                  (cp.twist_push(1.0), 0.05 * R, 2)):
        w = WheelNominal(coulomb=[x.coulomb for x in wheels], damping=[x.damping for x in wheels],
                         deadband=deadband)
        fixed = ControllerConfig(wheel_nominal=w).without_safety()
        decoupled = dataclasses.replace(fixed, wheel_nominal=None, nominal=fixed.nominal_axes)
        a = simulate(None, load, 4.0, fixed, plant=base)
        b = simulate(None, load, 4.0, decoupled, plant=base)
        assert np.max(np.abs(a.position - b.position)) < 1e-9
        assert np.max(np.abs(a.force - b.force)) < 1e-6
        assert abs(a.position[-1, index]) > 0.1  # it moved (2.0 m, 1.3 rad measured)


def test_without_a_wheel_model_the_kernel_is_unchanged():
    # wheel_nominal=None packs zeros into the new columns and takes the per-axis branch;
    # the old per-axis path must give the same loop as before the change: the decoupled
    # plant with Table I (tests/test_felt.py holds its felt numbers to eq. (28)).
    config = ControllerConfig()
    P = config.kernel_params()
    assert P.dtype == PARAMS and P.shape == (1,)
    assert not P["wheel_model"][0] and not P["wheel_release"][0] and np.all(P["damping_cross"] == 0.0)
    # the per-axis model's wheel table holds only the wheel ceiling's levels (control/assist.py):
    # the front wheels carry x, c_0 = c_2 = F_x / sqrt(3), the rear one the rest of y,
    # c_1 = F_y - F_x / sqrt(3) (derived in tests/test_letgo.py); to 1e-9: the code solves for
    # them numerically (rounding 1e-12 relative)
    fx, fy = config.nominal.x.coulomb, config.nominal.y.coulomb
    levels = [fx / math.sqrt(3), fy - fx / math.sqrt(3), fx / math.sqrt(3)]
    assert config.wheel_table()["coulomb_nominal"] == pytest.approx(levels, rel=1e-9)
    # the whole-aid mass ratio of eq. (5), M_n / M_d: Table III over Table IV (33/18, 0.669/0.3);
    # 1e-15: the kernel forms it as M_n / (M_n + 1 (M_d - M_n)), one rounding from the quotient
    assert np.allclose(P["mass_ratio"][0], [33.0 / 18.0, 33.0 / 18.0, 0.669 / 0.3], rtol=1e-15, atol=0)


def _rim_jacobian(corners, drive_angles):
    """J (n, 3) written from the rigid body, independently of ropod.kinematics: the rim speed
    of a wheel at (x, y) driving along (cos b, sin b) is (cos b, sin b) . (v + w_z x (x, y))."""
    return np.array([[math.cos(b), math.sin(b), -y * math.cos(b) + x * math.sin(b)]
                     for (x, y), b in zip(corners, drive_angles)])


def test_a_four_wheel_bases_friction_compensation_is_the_sum_over_its_wheels():
    # (W1) on four wheels: the observer, at a constant twist with no output (law "off", F_in = 0),
    # settles on F_hat = sum_j J_j^T c_j sgn(J_j nu) (damping 0). An off-axis twist with every
    # wheel moving faster than the deadband, so the signs are +-1 and release (W2) plays no part.
    coulomb = (6.0, 9.0, 12.0, 7.5)
    J = _rim_jacobian(_CORNERS, FOUR.drive_angle)
    np.testing.assert_allclose(FOUR.twist_to_rim, J, atol=1e-15)  # the same base
    nu = np.array([0.3, -0.2, 0.4])
    rim = J @ nu
    assert np.all(np.abs(rim) > 0.05)  # five deadbands (0.01 m/s) and more
    expected = J.T @ (np.array(coulomb) * np.sign(rim))
    config = ControllerConfig(law="off", geometry=FOUR, wheel_nominal=WheelNominal(coulomb=coulomb, geometry=FOUR))
    c = CompliantController(config)
    c.activate()
    for k in range(5000):  # 5 s: the 1 Hz first-order Q has settled to exp(-2 pi 5) = 2e-14
        c.update(k * SAMPLE_TIME, nu * (k * SAMPLE_TIME))
    assert not c.in_safe_state, c.reason
    # 1e-9 N: the settled filters' residue (2e-14 relative) and the encoder velocity's rounding
    # (positions of ~2 m differenced over 1 ms: 2e-16 x 2 / 1e-3 = 4e-13 m/s, times c / deadband)
    np.testing.assert_allclose(c.f_ext_hat, expected, atol=1e-9)
    assert np.all(c.output == 0.0) and c.wheel_forces.shape == (4,)


def test_a_four_wheel_bases_allocation_meets_the_wheel_limits():
    # Seeded pushes up to 500 N (and 100 N m) in all directions on a decoupled Table I base with
    # the four-wheel allocation and no fade or acceleration limit: the aid must be cut by the
    # wheel limits, 103 N and 150 W per wheel at every sample, and the applied wrench is what
    # the four wheels produce (J^T f; 1e-9 N: the rounding of four products).
    rng = np.random.default_rng(11)
    config = ControllerConfig(geometry=FOUR, max_speed=(20.0, 20.0, 60.0), speed_fade=None, yaw_rate_fade=None,
                              sustain=None, accel_limit=None, yaw_accel_limit=None)
    worst_force = worst_power = 0.0
    for trial in range(6):
        f, angle, torque = rng.uniform(200.0, 500.0), rng.uniform(0.0, 2 * math.pi), rng.uniform(-100.0, 100.0)
        steps = [op.step("x", f * math.cos(angle), 0.2, 1.2), op.step("y", f * math.sin(angle), 0.2, 1.2),
                 op.step("phi", torque, 0.2, 0.6)]
        r = simulate(TABLE_I.value, op.free_push(lambda t, steps=steps: sum(s(t) for s in steps)), 2.0, config)
        assert r.wheel_force.shape[1] == 4
        np.testing.assert_allclose(r.wheel_force @ _rim_jacobian(_CORNERS, FOUR.drive_angle), r.force, atol=1e-9)
        rim = r.velocity @ FOUR.twist_to_rim.T
        worst_force = max(worst_force, np.abs(r.wheel_force).max())
        worst_power = max(worst_power, np.abs(r.wheel_force * rim).max())
    # 1e-12: the allocation's scale is shrunk by 8 ulps so the limits hold after rounding
    assert worst_force <= MAX_WHEEL_FORCE * (1 + 1e-12)
    assert worst_power <= MAX_WHEEL_POWER * (1 + 1e-12)
    # a limit was reached, so it acted (the 150 W rating binds first: four wheels share the force)
    assert max(worst_force / MAX_WHEEL_FORCE, worst_power / MAX_WHEEL_POWER) > 0.95, (worst_force, worst_power)
