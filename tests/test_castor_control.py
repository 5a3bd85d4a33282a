"""The compliant controller on the smart-wheel castor base.

References, built here independently of the code under test: the castor drive's
wheel rows written out from the geometry (pivot at r, rolling direction u, axle e
behind the pivot, wheels h either side; a wheel rolls at (u -+ (h/e) n) . v_p when
the tyres do not slip sideways), the least-norm split as numpy's pseudo-inverse,
(W1)'s damping matrix as J^T diag(d) J in numpy; and Section VIII's felt walk against
Table IV's desired dynamics.
"""

import math

import numpy as np
import pytest

from ropod.analysis.felt import felt_walk, felt_walk_least_duration, felt_walk_profile, fit_felt_run
from ropod.control import CompliantController, ControllerConfig
from ropod.control.faults import Fault
from ropod.control.wheel_nominal import WheelNominal
from ropod.kinematics import CastorGeometry, least_norm_rows, same_base
from ropod.params import TABLE_IV, AxisParams, ParameterError, RobotParams
from ropod.plant.castor import CastorBase, CastorDrive
from ropod.sim.docked import simulate_docked

BASE = CastorBase()
GEOMETRY = BASE.geometry
DRIVE = CastorDrive()
# the nominal per wheel: the plant's own rolling friction (what the per-drive identification
# would give on this even base); the masses Table I's base and its drives turning with it
WHEELS = WheelNominal(coulomb=DRIVE.coulomb[0], damping=DRIVE.damping[0], geometry=GEOMETRY)
NOMINAL = RobotParams(AxisParams(36.5, 0.0, 0.0), AxisParams(36.5, 0.0, 0.0),
                      AxisParams(BASE.inertia + 4 * BASE.pivot_inertia, 0.0, 0.0))


def rows_by_hand(angles):
    """J(beta) (8, 3) from the drive's geometry, wheel by wheel (left, right per drive)."""
    lever = BASE.distance / 2 / BASE.offset
    out = []
    for (rx, ry), beta in zip(BASE.positions, angles):
        u, n = np.array([math.cos(beta), math.sin(beta)]), np.array([-math.sin(beta), math.cos(beta)])
        for sign in (-1.0, 1.0):
            a = u + sign * lever * n  # rolling speed per pivot velocity
            out.append([a[0], a[1], rx * a[1] - ry * a[0]])  # v_p = v + w z x r: the yaw lever r x a
    return np.array(out)


def config(**kw):
    return ControllerConfig(nominal=NOMINAL, geometry=GEOMETRY, wheel_nominal=WHEELS, **kw)


def test_the_castor_layout_is_the_drives_geometry_and_its_least_norm_split():
    angles = (0.3, 2.0, -1.2, 3.0)
    g = GEOMETRY.at(angles)
    J = rows_by_hand(angles)
    assert g.twist_to_rim == pytest.approx(J, abs=1e-15)
    assert g.wrench_to_force == pytest.approx(np.linalg.pinv(J).T, abs=1e-12)
    out = np.empty_like(J)
    least_norm_rows(np.ascontiguousarray(J), out)
    assert out == pytest.approx(np.linalg.pinv(J).T, abs=1e-12)
    assert J.T @ out == pytest.approx(np.eye(3), abs=1e-12)  # the split makes the wrench
    assert same_base(g, GEOMETRY) and not same_base(g, CastorGeometry(offset=0.02))
    with pytest.raises(ParameterError, match="positions"):
        CastorGeometry(positions=((0.1, 0.0), (0.1, 0.0)))  # every pivot at one point: no yaw lever


def test_the_controller_s_wheel_rows_and_damping_follow_the_pivots_it_reads():
    c = CompliantController(config())
    c.activate()
    angles = np.array([0.4, -2.5, 1.1, 2.9])
    c.update(0.0, np.zeros(3), pivots=angles)
    J = rows_by_hand(angles)
    assert c.wheels["twist_to_rim"] == pytest.approx(J, abs=1e-14)
    assert c.wheels["wrench_to_force"] == pytest.approx(np.linalg.pinv(J).T, abs=1e-12)
    damping = J.T @ np.diag(np.full(8, DRIVE.damping[0])) @ J
    assert c.params[0]["damping_cross"] == pytest.approx(damping, abs=1e-12)
    assert c.params[0]["damping_nominal"] == pytest.approx(np.diag(damping), abs=1e-12)
    assert c.params[0]["coulomb_nominal"] == pytest.approx(np.abs(J).T @ np.full(8, DRIVE.coulomb[0]), abs=1e-12)
    assert c.fault == Fault.NONE


@pytest.mark.parametrize("pivots", [None, np.array([0.0, 0.0, np.nan, 0.0]), np.zeros(3), 1.0, "north"])
def test_a_castor_controller_without_valid_pivot_readings_enters_its_safe_state(pivots):
    c = CompliantController(config())
    c.activate()
    c.update(0.0, np.zeros(3), pivots=np.zeros(4))
    out = c.update(0.001, np.array([1e-3, 0.0, 0.0]), pivots=pivots)
    assert c.fault == Fault.PIVOTS_INVALID and not np.any(out)
    assert "pivot" in c.reason


def test_a_castor_base_needs_its_friction_per_wheel():
    with pytest.raises(ParameterError, match="wheel_nominal"):
        ControllerConfig(geometry=GEOMETRY)
    with pytest.raises(ParameterError, match="wheel_nominal.geometry"):
        ControllerConfig(geometry=GEOMETRY, wheel_nominal=WheelNominal(coulomb=1.0))


# castor angles drawn once: whatever the pivots' start, the felt walk once moving
STARTS = np.random.default_rng(21).uniform(-math.pi, math.pi, size=(2, 4))


def felt_once_moving(axis, angles, cfg):
    """The felt walk's fit from the moment the base moves (the castors' breakaway from their
    start angles is a start from rest, not the felt dynamics): its first speed's half."""
    duration = felt_walk_least_duration(axis)
    run = simulate_docked(None, felt_walk(axis, duration), duration, cfg, base=BASE, angles=angles).response
    i = ("x", "y", "phi").index(axis)
    breaks = felt_walk_profile(axis, duration)[0]
    low = (0.1, 0.1, 0.3)[i]
    breaks[1] = max(breaks[1], run.timepts[np.flatnonzero(np.abs(run.velocity[:, i]) > low / 2)[0]])
    return fit_felt_run(run.timepts, run.velocity, run.push, axis, breaks=breaks), run


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("start", range(len(STARTS)))
def test_felt_mass_damping_and_friction_on_the_castor_base_are_table_iv(axis, start):
    felt, run = felt_once_moving(axis, STARTS[start], config())
    desired = TABLE_IV.axis(axis)
    # the observer's 1 Hz lag adds to the felt mass (docs/theory.md: +1-2 % on the omni base);
    # 5 % is the criterion. Damping and Coulomb: the fit's spread over castor starts (+-0.4 N s/m,
    # +-0.3 N measured) inside +-0.6 N s/m and 10 % of the desired
    assert felt.mass == pytest.approx(desired.mass, rel=0.05)
    assert felt.damping == pytest.approx(desired.damping, abs=0.6)
    assert felt.coulomb == pytest.approx(desired.coulomb, rel=0.1)
    assert run.first_fault == Fault.NONE
