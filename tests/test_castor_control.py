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

from ropod.analysis.castor import (castor_config, direction_change, felt_force_over_direction, felt_once_moving,
                                   internal_force, let_go, uneven_base)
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
    # any sequence of four numbers: float32, read-only, a list (the compiled rows take one array type)
    for k, other in enumerate((angles.astype(np.float32), np.array(angles[::-1]), list(angles))):
        if isinstance(other, np.ndarray) and other.dtype == np.float64:
            other.setflags(write=False)
        c.update(0.001 * (k + 1), np.zeros(3), pivots=other)
        assert c.wheels["twist_to_rim"] == pytest.approx(rows_by_hand(np.asarray(other, float)), abs=1e-6)
    assert c.fault == Fault.NONE


def test_the_per_wheel_levels_change_on_a_configured_controller_its_layout_does_not():
    # a new identification of the wheels' friction (ropod.identify.drives) applied live: each
    # wheel's level and the damping the castor rows' (W1) terms take from the next period
    import dataclasses
    c = CompliantController(config())
    c.activate()
    angles = np.array([0.4, -2.5, 1.1, 2.9])
    c.update(0.0, np.zeros(3), pivots=angles)
    coulomb, damping = tuple(3.0 + 0.1 * j for j in range(8)), tuple(0.2 + 0.01 * j for j in range(8))
    c.set_config(ControllerConfig(nominal=NOMINAL, geometry=GEOMETRY, wheel_nominal=WheelNominal(
        coulomb=coulomb, damping=damping, geometry=GEOMETRY)), bumpless=False)
    c.update(0.001, np.zeros(3), pivots=angles)
    J = rows_by_hand(angles)
    assert c.wheels["coulomb_nominal"] == pytest.approx(coulomb, abs=1e-15)
    assert c.params[0]["damping_cross"] == pytest.approx(J.T @ np.diag(damping) @ J, abs=1e-12)
    assert c.params[0]["coulomb_nominal"] == pytest.approx(np.abs(J).T @ np.array(coulomb), abs=1e-12)
    # active and bumpless: the switch period's per-axis levels are already the new wheels' (the
    # rows' terms written again after the levels), as a controller configured with them reads
    c.set_config(config(), bumpless=True)
    c.update(0.002, np.zeros(3), pivots=angles)
    assert c.params[0]["coulomb_nominal"] == pytest.approx(np.abs(J).T @ np.full(8, DRIVE.coulomb[0]), abs=1e-12)
    assert c.wheels["coulomb_nominal"] == pytest.approx(np.full(8, DRIVE.coulomb[0]), abs=1e-15)
    # the same layout read at other pivot angles is the same base: its levels may change too
    c.set_config(ControllerConfig(nominal=NOMINAL, geometry=GEOMETRY, wheel_nominal=WheelNominal(
        coulomb=coulomb, geometry=GEOMETRY.at(angles))))
    for change in (dict(deadband=0.02), dict(release=False)):
        with pytest.raises(ParameterError, match="wheel_nominal"):
            c.set_config(ControllerConfig(nominal=NOMINAL, geometry=GEOMETRY,
                                          wheel_nominal=dataclasses.replace(WHEELS, **change)))
    with pytest.raises(ParameterError, match="geometry"):  # the omni base's layout
        c.set_config(ControllerConfig(nominal=NOMINAL))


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


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("start", range(len(STARTS)))
def test_felt_mass_and_friction_on_the_castor_base_are_table_iv(axis, start):
    felt, run = felt_once_moving(BASE, axis, STARTS[start], config())
    desired = TABLE_IV.axis(axis)
    # the observer's 1 Hz lag adds to the felt mass (docs/theory.md: +1-2 % on the omni base);
    # 5 % is the criterion. Coulomb: within 10 % (measured +1.8 to +4.2 %). The damping is not
    # asserted: its fit spreads over 0.09-2.3 N s/m for Table IV's 1.5 over castor starts
    # (docs/theory.md, "The controller on the castor base")
    assert felt.mass == pytest.approx(desired.mass, rel=0.05)
    assert felt.coulomb == pytest.approx(desired.coulomb, rel=0.1)
    assert run.response.first_fault == Fault.NONE


@pytest.mark.parametrize("seed, direction", [(1, 0.7), (2, -2.3)])
def test_uneven_wheels_followed_by_the_castor_jacobian_do_not_turn_the_pushed_base(seed, direction):
    # castors along the push, wheels 0.7-1.3 times even, the nominal per wheel: the per-wheel
    # friction on J(beta) is the base's own, so the uneven wheels' torque is predicted, not pushed
    # against: the omni base's let-go criterion, at rest and <= 0.06 rad per metre (0.000-0.001
    # measured on 20 such bases, benchmarks/castor.py)
    base = uneven_base(np.random.default_rng(seed))
    m, _ = let_go(base, castor_config(base), direction, np.full(4, direction))
    assert m.at_rest and m.path_length > 1.0
    assert m.rotation_per_metre <= 0.06


@pytest.mark.parametrize("seed", [3, 4])
def test_from_random_castor_angles_the_pushed_base_still_comes_to_rest(seed):
    # the castors' swing from a random start turns the base (docs/theory.md: 0.07-2.4 rad per
    # metre measured, the open point); it must still stop when the hand lets go, and never fault
    rng = np.random.default_rng(seed)
    base = uneven_base(rng)
    m, _ = let_go(base, castor_config(base), float(rng.uniform(-math.pi, math.pi)), rng.uniform(-math.pi, math.pi, 4))
    assert m.at_rest and m.fault == "ok"


def test_a_steady_walk_along_aligned_castors_feels_the_desired_friction_and_damping():
    # before the direction change: 0.5 m/s held along x with the castors trailing: the push is
    # D_d v + F_c,d = 5.75 N (Table IV), so the deviation from the felt base stays below 1 N (the
    # hand's own ripple); and the least-norm split leaves no internal force on the drives as they
    # are (below 1 %: the encoders' angles differ from the true ones by up to half a count)
    change = direction_change(BASE, config(), turn=1.0)
    assert change.steady < 1.0
    before = change.run.response.timepts < 3.0
    r = change.run.response
    assert np.abs(r.push[before][-1000:, 0] - (1.5 * 0.5 + 5.0)).max() < 0.5
    internal = internal_force(change.run, BASE)
    assert np.nanmax(internal) < 0.01


def test_the_runtime_on_a_simulated_castor_base_is_the_in_process_closed_loop():
    # the drive protocol (wheel and pivot encoders in, 8 wheel forces out) through the fixed-rate
    # runner on a virtual clock against simulate_docked's loop on the same plant, person and
    # controller: the same arithmetic in another order of calls, so the same trajectory to
    # rounding (the runtime records the true twist at the start of a period, the loop after it)
    from ropod.runtime.runner import Runner, RunnerConfig, VirtualClock
    from ropod.sim.contact_base import ContactWheelBase
    from ropod.sim.operator import walk

    angles = np.array([0.3, -1.0, 2.0, 1.2])
    person = walk("y", 0.5, hold=1.0)
    cfg = castor_config(BASE)
    run = Runner(ContactWheelBase(BASE, person, angles=angles), CompliantController(cfg),
                 RunnerConfig(realtime=False), clock=VirtualClock()).run(3.0)
    ref = simulate_docked(None, person, 3.0, cfg, base=BASE, angles=angles).response
    assert run.record.truth_velocity[1:] == pytest.approx(ref.velocity[:-1], abs=1e-12)
    assert run.record.force == pytest.approx(ref.force, abs=1e-9)
    assert ref.velocity[-1, 1] > 0.2  # it was walked


class _PivotsLost:
    """A castor base whose pivot encoders stop answering after ``after`` reads."""

    def __init__(self, inner, after):
        self.inner, self.after, self.reads = inner, after, 0
        self.dt, self.geometry = inner.dt, inner.geometry

    def read(self):
        return self.inner.read()

    def read_pivots(self):
        self.reads += 1
        if self.reads > self.after:
            raise TimeoutError("pivot encoder bus")
        return self.inner.read_pivots()

    def write(self, f):
        self.inner.write(f)

    def enable(self):
        self.inner.enable()

    def disable(self):
        self.inner.disable()


def test_the_runtime_enters_the_safe_state_when_the_pivot_encoders_go():
    from ropod.runtime.runner import Runner, RunnerConfig, VirtualClock
    from ropod.sim.contact_base import ContactWheelBase
    from ropod.sim.operator import walk

    base = _PivotsLost(ContactWheelBase(BASE, walk("x", 0.5, hold=1.0)), after=1500)
    controller = CompliantController(castor_config(BASE))
    run = Runner(base, controller, RunnerConfig(realtime=False), clock=VirtualClock()).run(2.0)
    assert controller.fault == Fault.PIVOTS_INVALID
    after = run.record.timepts > 1.502
    assert not np.any(run.record.wheel_force[after])  # zero wheel forces from the next period on
    with pytest.raises(ParameterError, match="read_pivots"):
        Runner(_NoPivots(ContactWheelBase(BASE)), CompliantController(castor_config(BASE)))


class _NoPivots(_PivotsLost):
    read_pivots = None

    def __init__(self, inner):
        super().__init__(inner, 0)


DIRECTIONS = np.array([0.5, 1.2, 2.6])  # rad, off every axis


def test_the_felt_friction_is_the_same_in_every_push_direction_with_planar_friction():
    # castors along the push, 0.5 m/s held: the felt base's push is D_d v + F_c,d e/|e| along the
    # motion, 0.75 + 5 = 5.75 N in every direction (the hand's steady state, to its 0.01 N ripple)
    push = felt_force_over_direction(BASE, castor_config(BASE), DIRECTIONS, turned=0.0, duration=4.0)
    assert push == pytest.approx(np.full(3, 1.5 * 0.5 + 5.0), abs=0.02)
    # per axis (eq. 2) the desired friction pushes across the motion off-axis; the castors' tyres
    # hold what crosses their rolling up to the bearings' grip (tau_c / e per drive), so the person
    # feels between F_c,d and sqrt(2) F_c,d: more than along the axes
    per_axis = felt_force_over_direction(BASE, castor_config(BASE, planar_friction=False), DIRECTIONS[:1],
                                         turned=0.0, duration=4.0)
    assert per_axis[0] > 5.75 + 1.0


def test_planar_friction_needs_the_impedance_law_on_x_and_y_with_one_level():
    with pytest.raises(ParameterError, match="planar_friction"):
        ControllerConfig(law="admittance", planar_friction=True)
    with pytest.raises(ParameterError, match="planar_friction"):
        ControllerConfig(compliant_axes=("x",), planar_friction=True)
    uneven = RobotParams(AxisParams(18.0, 1.5, 5.0), AxisParams(18.0, 1.5, 4.0), TABLE_IV.phi)
    with pytest.raises(ParameterError, match="one desired Coulomb level"):
        ControllerConfig(desired=uneven, planar_friction=True)


def test_the_castor_example_configures_this_controller():
    # examples/castor.toml: the castor section and the per-wheel friction as the file spells them
    from pathlib import Path

    from ropod.config import load_setup

    c = load_setup(Path(__file__).parent.parent / "examples" / "castor.toml").controller
    assert same_base(c.geometry, GEOMETRY) and c.planar_friction
    assert c.wheel_nominal.coulomb == pytest.approx((26.87 / 8,) * 8, rel=1e-3)
    assert c.nominal.phi.mass == pytest.approx(BASE.inertia + 4 * BASE.pivot_inertia)


def test_the_castor_base_over_the_loopback_is_walked_with_its_pivots():
    # the simulated castor base in the loopback server's process, over UDP on the real clock: the
    # pivots come with each sample, the runner walks it (asserting behaviour only: the walk's
    # speed, no fault; timing belongs to benchmarks/runtime.py)
    from ropod.runtime.loopback import LoopbackBase
    from ropod.runtime.runner import Runner, RunnerConfig
    from ropod.runtime.scenarios import factory

    duration = 3.0
    with LoopbackBase(factory("walk", duration, castor=GEOMETRY)) as base:
        assert callable(base.read_pivots)
        res = Runner(base, CompliantController(castor_config(BASE)), RunnerConfig(drive_timeout=0.2)).run(duration)
        pivots = base.read_pivots()
    assert res.first_fault == Fault.NONE, res.reason
    v = res.record.truth_velocity[2000:2900, 0]
    # the walk reaches 0.5 m/s at 1.5 s: the hand holds it within a few % (in-process 0.50)
    assert np.nanmin(v) > 0.45 and np.nanmax(v) < 0.56
    assert pivots.shape == (4,) and np.abs(pivots).max() < 0.05  # the castors trail along x


def test_ropod_run_walks_the_castor_example_through_the_runtime():
    import json
    from pathlib import Path

    from typer.testing import CliRunner

    from ropod.cli import app
    example = Path(__file__).parent.parent / "examples" / "castor.toml"
    res = CliRunner().invoke(app, ["run", "--sim", "--config", str(example), "--duration", "3", "--no-live",
                                   "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    # the walk's 0.5 m/s from 0.5 s (0.5 m/s^2): about 1 m along x by 3 s, no fault, no yaw
    assert summary["first_fault"] == 0 and 0.8 < summary["true_final_x_m"] < 1.2
    assert abs(summary["true_final_yaw_rad"]) < 0.01
