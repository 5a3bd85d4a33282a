"""The controller's per-wheel nominal model (W1, W2) and its place in the kernel (issue 6)."""

import dataclasses
import math

import numpy as np
import pytest

from ropod.analysis import coupling as cp
from ropod.control.controller import (
    C_MASS_RATIO,
    C_WHEEL_MODEL,
    C_WHEEL_RELEASE,
    N_CONTROLLER_PARAMS,
    ControllerConfig,
)
from ropod.control.wheel_nominal import WheelNominal
from ropod.kinematics import OmniGeometry
from ropod.params import AxisParams, ParameterError, RobotParams
from ropod.sim.closed_loop import simulate

R = OmniGeometry().centre_distance[0]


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
    four = OmniGeometry(mounting_angle=(0.0, 1.5, 3.0, 4.5))
    with pytest.raises(ParameterError, match="exactly 3 wheels"):
        WheelNominal(coulomb=1.0, geometry=four)
    with pytest.raises(ParameterError, match="wheel_nominal"):
        ControllerConfig(wheel_nominal=(1.0, 1.0, 1.0))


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
    assert P.shape == (3, N_CONTROLLER_PARAMS) and np.all(P[:, C_WHEEL_MODEL:C_WHEEL_RELEASE + 1] == 0.0)
    # the whole-aid mass ratio of eq. (5), M_n / M_d: Table III over Table IV (33/18, 0.669/0.3);
    # 1e-15: the kernel forms it as M_n / (M_n + 1 (M_d - M_n)), one rounding from the quotient
    assert np.allclose(P[:, C_MASS_RATIO], [33.0 / 18.0, 33.0 / 18.0, 0.669 / 0.3], rtol=1e-15, atol=0)
