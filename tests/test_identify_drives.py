"""The per-drive identification of a castor base: each wheel's rolling friction and each bearing's, from power.

References, built here independently of the code under test: the runs' wheel speeds and pivot rates
written out from the drive's kinematics (castors trailing: the axle centre does not slide sideways,
``n . v_p = e w``, so a drive rolls at ``sqrt(|v_p|^2 - (e w)^2) -+ h w``; a drive whose pivot is the
turn's centre stands on the floor, its bearing turning at ``-w``), and the power balance (I3) as the
plant's own friction parameters give it.
"""

import math

import numpy as np
import pytest

from ropod.analysis.castor import castor_config, let_go, uneven_base
from ropod.identify.common import IdentificationError
from ropod.identify.drives import drive_runs, fit_drives, identify_drives_on
from ropod.kinematics import CastorGeometry, castor_jacobian
from ropod.params import ParameterError
from ropod.plant.castor import CastorBase, OmniWheels
from ropod.sim.contact_base import ContactWheelBase

GEOMETRY = CastorGeometry()
R = np.array(GEOMETRY.positions)
H, E = GEOMETRY.distance / 2, GEOMETRY.offset


def pivot_velocities(twist):
    return twist[:2] + twist[2] * np.column_stack([-R[:, 1], R[:, 0]])


def regressors_by_hand(twist):
    """(I3)'s regressors of a steady run at body ``twist``: |s|, s^2 per wheel, |beta'|, beta'^2 per drive."""
    s, rate = [], []
    for v_p in pivot_velocities(twist):
        if np.linalg.norm(v_p) < 1e-12:  # the turn's centre: the drive stands, its bearing turns
            s += [0.0, 0.0]
            rate.append(-twist[2])
        else:
            along = math.sqrt(v_p @ v_p - (E * twist[2]) ** 2)
            s += [along - H * twist[2], along + H * twist[2]]
            rate.append(0.0)
    s, rate = np.array(s), np.array(rate)
    return np.concatenate([np.abs(s), s**2, np.abs(rate), rate**2])


def synthetic_runs(speeds=(0.35, 0.15)):
    return np.array([regressors_by_hand(twist * v) for twist in drive_runs(GEOMETRY) for v in speeds])


def test_every_run_rolls_its_fastest_wheel_at_one_metre_per_second():
    # the castors trailing (n . v_p = e w) at the angles that make it so, on the library's J(beta)
    for twist in drive_runs(GEOMETRY):
        angles, fastest = [], 0.0
        for v_p in pivot_velocities(twist):
            speed = np.linalg.norm(v_p)
            if speed < 1e-12:
                angles.append(0.0)
                continue
            # u at angle a behind v_p's direction: n . v_p = |v_p| sin a = e w
            heading = math.atan2(v_p[1], v_p[0]) - math.asin(E * twist[2] / speed)
            angles.append(heading)
        J = castor_jacobian(R, angles, GEOMETRY.distance, GEOMETRY.offset)
        rims = J @ twist
        for j, v_p in enumerate(pivot_velocities(twist)):
            u = np.array([math.cos(angles[j]), math.sin(angles[j])])
            n = np.array([-u[1], u[0]])
            if np.linalg.norm(v_p) > 1e-12:
                assert n @ v_p == pytest.approx(E * twist[2], abs=1e-12)  # trailing: no sideways slide
                assert u @ v_p > 0.0  # rolling forwards
                fastest = max(fastest, abs(rims[2 * j]), abs(rims[2 * j + 1]))
        assert fastest == pytest.approx(1.0, rel=1e-12)


def test_the_power_balance_recovers_uneven_wheels_and_bearings_exactly():
    rng = np.random.default_rng(3)
    coulomb = rng.uniform(2.3, 4.4, 8)
    bearing = rng.uniform(0.03, 0.07, 4)
    damping, bearing_damping = 0.23, 0.01
    rows = synthetic_runs()
    theta = np.concatenate([coulomb, np.full(8, damping), bearing, np.full(4, bearing_damping)])
    found = fit_drives(rows, rows @ theta, GEOMETRY)
    # exact data: the fit is exact to rounding (the design's condition is about 1e3)
    assert [e.value for e in found.coulomb] == pytest.approx(coulomb, abs=1e-9)
    assert [e.value for e in found.bearing_coulomb] == pytest.approx(bearing, abs=1e-11)
    assert found.damping[3].value == pytest.approx(damping, abs=1e-9)
    assert found.bearing_damping[0].value == pytest.approx(bearing_damping, abs=1e-11)
    assert found.residual_std < 1e-9
    nominal = found.nominal("value")
    assert nominal.coulomb == pytest.approx(tuple(coulomb), abs=1e-9)
    assert nominal.geometry == GEOMETRY


def test_per_wheel_dampings_are_not_identifiable_by_steady_twists():
    # the reason the viscous parts are shared: the opposite drives' |v_p|^2 sum is the same on
    # both diagonals of the square for every twist, so one direction of the 24 per-wheel
    # unknowns changes no run's power; with the dampings shared all 14 are determined
    rows = synthetic_runs()
    assert np.linalg.matrix_rank(rows) == 23
    shared = np.column_stack([rows[:, :8], rows[:, 8:16].sum(axis=1), rows[:, 16:20], rows[:, 20:].sum(axis=1)])
    assert np.linalg.matrix_rank(shared) == 14


def test_the_fit_refuses_what_it_cannot_separate():
    rows = synthetic_runs()
    with pytest.raises(ParameterError, match="separate"):
        fit_drives(rows[:20], rows[:20].sum(axis=1), GEOMETRY)  # translations only: no drive apart
    with pytest.raises(ParameterError, match="regressors"):
        fit_drives(rows[:, :10], rows.sum(axis=1), GEOMETRY)
    found = fit_drives(rows, rows.sum(axis=1) + 1e-3 * np.sin(np.arange(len(rows))), GEOMETRY)
    with pytest.raises(ParameterError, match="bound"):
        found.nominal("upper")


def test_the_procedure_refuses_a_base_without_castor_drives_and_bad_speeds():
    with pytest.raises(ParameterError, match="castor base"):
        identify_drives_on(ContactWheelBase(OmniWheels()))
    for speeds in ((0.2,), (0.2, 0.2), (0.2, -0.1), (0.2, math.nan)):
        with pytest.raises(ParameterError, match="speeds"):
            identify_drives_on(ContactWheelBase(CastorBase()), speeds=speeds)


class Stale(ContactWheelBase):
    """A castor base whose clock stops after ``after`` reads."""

    def __init__(self, after, **kwargs):
        super().__init__(CastorBase(), **kwargs)
        self.after, self.reads, self.writes = after, 0, []

    def read(self):
        t, angle = super().read()
        self.reads += 1
        return (min(t, self.after * self.dt), angle)

    def write(self, f):
        self.writes.append(np.array(f, float))
        super().write(f)


def test_a_stale_clock_a_blocked_base_and_a_nan_pivot_abort_and_leave_the_base_disabled():
    stale = Stale(after=300)
    with pytest.raises(IdentificationError, match="did not advance"):
        identify_drives_on(stale)
    assert not stale.enabled and not stale.writes[-1].any()
    # a base that cannot move (the drives give at most 0.1 N): the loop's error grows past its limit
    blocked = Stale(after=10**9, max_wheel_force=0.1)
    with pytest.raises(IdentificationError, match="does not follow"):
        identify_drives_on(blocked)
    assert not blocked.enabled and not blocked.writes[-1].any()
    assert blocked.reads < 3000  # it stopped within the first run

    class NanPivot(Stale):
        def _read_pivots(self):  # the base's pivot encoders (read_pivots is bound to it)
            p = super()._read_pivots()
            if self.reads > 100:
                p[2] = math.nan
            return p
    nan = NanPivot(after=10**9)
    with pytest.raises(IdentificationError, match="finite"):
        identify_drives_on(nan)
    assert not nan.enabled


@pytest.mark.slow
def test_an_unseen_uneven_base_is_identified_and_its_nominal_lets_it_rest_straight():
    # a base none of the development runs used (seed 11), wheels 0.7-1.3 times even, half a count
    # of encoder noise. Measured on seven other bases: every Coulomb level within 2.5 %, bearings
    # within 28 %: a window's power is known to about 2-3 mW of 2-10 W (the fit's residual), a
    # few hundredths of a newton on a wheel's level; a bearing's power is 5-25 mW of its runs,
    # so it is known to a tenth and its Coulomb part shares its four runs with its damping.
    # 3 % and 35 % leave room for the draw
    base = uneven_base(np.random.default_rng(11))
    farthest = [0.0]

    class Tracked(ContactWheelBase):  # how far the procedure takes the base from where it began
        def write(self, f):
            super().write(f)
            farthest[0] = max(farthest[0], float(np.hypot(*self.plant.state[0].pose[:2])))
    found = identify_drives_on(Tracked(base, noise_counts=0.5, seed=11))
    # a triangle's leg is one direction's two runs, 0.35 m/s for 3.5 s and 0.15 m/s for 3.5 s
    # (ramps halved): 1.76 m; the turns stay within the base's own 0.5 m: within 2 m of the start
    assert farthest[0] < 2.0, farthest
    coulomb = np.array([c for d in base.drives for c in d.coulomb])
    damping = np.array([c for d in base.drives for c in d.damping])
    assert np.array([e.value for e in found.coulomb]) == pytest.approx(coulomb, rel=0.03)
    assert np.array([e.value for e in found.bearing_coulomb]) == pytest.approx(
        [d.bearing_coulomb for d in base.drives], rel=0.35)
    assert found.damping[0].value == pytest.approx(damping.mean(), rel=0.15)  # the wheels' mean, shared
    assert found.residual_std < 0.01  # W
    # the controller on the identified nominal (lower bounds) lets the base go straight from
    # castors along the push, as on the plant's own friction (the omni base's criterion)
    config = castor_config(base, wheels=found.nominal())
    for direction in (0.7, 2.0):
        metrics, _ = let_go(base, config, direction, np.full(4, direction))
        assert metrics.at_rest
        assert metrics.rotation_per_metre <= 0.06
