"""A docked cart's fixed axle: the projection (C1) against the constrained dynamics solved directly.

Reference: Newton's equations of the pair with the axle's sideways force as a Lagrange
multiplier, the saddle-point system [[M, -A^T], [A, 0]] [nu', lambda] = [F, 0], solved by
numpy's dense solver. It shares nothing with ``FixedAxle.projection`` but the inputs.
"""

import math

import numpy as np
import pytest

from ropod.control import CompliantController, ControllerConfig
from ropod.control.constraint import FixedAxle
from ropod.params import TABLE_III, AxisParams, ParameterError, RobotParams

# a 100 kg cart on the Table III base: the pair's nominal, its inertia about the base's centre
PAIR = RobotParams(AxisParams(133.0, 3.4, 34.3), AxisParams(133.0, 2.7, 33.7), AxisParams(14.0, 0.1, 4.6))
AXLES = [FixedAxle((-0.4, 0.0)), FixedAxle((-0.8, 0.1), heading=0.3, com=(-0.2, 0.05)),
         FixedAxle((0.3, -0.2), heading=-1.2, com=(0.1, -0.1))]


def _kkt(mass_matrix, a, wrench):
    """(nu', lambda) of M nu' = F + A^T lambda, A nu' = 0."""
    k = np.zeros((4, 4))
    k[:3, :3], k[:3, 3], k[3, :3] = mass_matrix, -a, a
    x = np.linalg.solve(k, np.append(wrench, 0.0))
    return x[:3], x[3]


def _blocked_row(axle):
    """The axle centre's sideways speed of a twist, written out: n . (v + w z x r)."""
    n = np.array([-math.sin(axle.heading), math.cos(axle.heading)])
    r = np.array(axle.centre)
    return np.array([n[0], n[1], n @ np.array([-r[1], r[0]])])


@pytest.mark.parametrize("axle", AXLES)
def test_the_projected_wrench_moves_the_pair_as_the_constrained_dynamics_do(axle):
    m = axle.mass_matrix(PAIR)
    a = _blocked_row(axle)
    assert axle.blocked == pytest.approx(a, abs=1e-15)
    p = axle.projection(PAIR)
    for wrench in np.random.default_rng(0).normal(0.0, 50.0, (20, 3)):
        accel, reaction = _kkt(m, a, wrench)
        # M nu' = P F: the projected wrench alone gives the constrained acceleration (to rounding
        # of a 4x4 solve on entries of 1e2: 1e-12 relative), the rest is what the axle holds
        assert np.linalg.solve(m, p @ wrench) == pytest.approx(accel, rel=1e-10, abs=1e-12)
        assert axle.held(wrench, m) == pytest.approx(reaction, rel=1e-10, abs=1e-10)
        # and the projected wrench asks the axle for nothing
        assert axle.held(p @ wrench, m) == pytest.approx(0.0, abs=1e-10)
    assert p @ p == pytest.approx(p, abs=1e-12)  # a projection
    assert p @ a == pytest.approx(np.zeros(3), abs=1e-12)  # the tyres' reaction A^T lambda is removed


def test_the_mass_matrix_couples_the_axes_through_the_pairs_centre_of_mass():
    # a point mass m at c: kinetic energy m |v + w z x c|^2 / 2, the matrix of that quadratic form
    m, c = 100.0, np.array([-0.2, 0.1])
    point = RobotParams(AxisParams(m, 1.0, 1.0), AxisParams(m, 1.0, 1.0), AxisParams(m * c @ c, 0.1, 1.0))
    jac = np.array([[1.0, 0.0, -c[1]], [0.0, 1.0, c[0]]])  # v + w z x c from (v_x, v_y, w)
    assert FixedAxle(com=tuple(c)).mass_matrix(point) == pytest.approx(m * jac.T @ jac, abs=1e-12)


def test_a_bad_axle_is_refused_by_name():
    with pytest.raises(ParameterError, match="centre"):
        FixedAxle(centre=(1.0,))
    with pytest.raises(ParameterError, match="heading"):
        FixedAxle(heading=math.nan)
    # a centre of mass so far out that the given inertia cannot be about the base's centre
    with pytest.raises(ParameterError, match="com"):
        FixedAxle(com=(1.0, 0.0)).projection(PAIR)
    with pytest.raises(ParameterError, match="axle"):
        ControllerConfig(nominal=PAIR, axle=(-0.4, 0.0))


def test_the_controller_commands_no_wrench_the_axle_holds():
    # a base moving off on its encoders: whatever the laws compute, the applied wrench is P W,
    # and without an axle the same controller's wrench is not (the check can fail)
    axle = AXLES[1]
    outs = {}
    for declared in (None, axle):
        ctl = CompliantController(ControllerConfig(nominal=PAIR, axle=declared))
        ctl.activate()
        wrench = []
        for k in range(400):
            t = k * 1e-3
            ctl.update(t, np.array([0.02 * t * t, 0.01 * t * t, 0.05 * t * t]))
            wrench.append(ctl.output.copy())
        outs[declared] = np.array(wrench)
    m = axle.mass_matrix(PAIR)
    held = axle.held(outs[axle], m)
    free = axle.held(outs[None], m)
    assert np.abs(free).max() > 1.0  # the undeclared controller pushes into the axle
    assert np.abs(held).max() < 1e-9 * np.abs(outs[axle]).max()  # the declared one does not (rounding)
    assert np.abs(outs[axle]).max() > 1.0  # and still acts
    assert ControllerConfig(nominal=PAIR, axle=axle).kernel_params()["projection"][0] == pytest.approx(
        axle.projection(PAIR))
    assert not ControllerConfig(nominal=TABLE_III).kernel_params()["constrained"][0]
