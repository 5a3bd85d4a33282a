"""The smart-wheel castor base against hand-derived cases.

References: the straight roll of a body under constant force with Coulomb and
viscous friction, v(t) = (F - F_c)/D (1 - exp(-D t/m)); the swivel of one drive
on a held base, whose steady rate balances the wheels' couple against their
rolling friction, the tyres' scrub on the offset circle and the bearing,
  beta'* = (s (F - F_c) - tau_c) / (2 D (s/2)^2 + c e^2 + D_p);
a trolley's castors trailing behind their pivots' velocity; and passivity (a
coasting base never gains energy).
"""

import math

import numpy as np
import pytest

from ropod.params import ParameterError
from ropod.plant.castor import CASTOR_OFFSET, WHEEL_DISTANCE, CastorBase, CastorDrive, CastorPlant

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
    plant = CastorPlant()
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
    # a base too heavy to move (1e12 kg, 1e12 kg m^2): drive 0's wheels +-10 N, the others idle
    base = CastorBase(mass=1e12, inertia=1e12)
    plant = CastorPlant(base)
    plant.reset()
    force = np.zeros((4, 2))
    force[0] = (-10.0, 10.0)  # left back, right forward: a positive (counter-clockwise) swivel
    plant.run(force, (0.0, 0.0, 0.0), 300)  # 300 ms: 100 time constants J_p / damping (2.5 ms)
    s, e = WHEEL_DISTANCE, CASTOR_OFFSET
    rate = (s * (10.0 - DRIVE.coulomb[0]) - DRIVE.bearing_coulomb) / (
        2 * DRIVE.damping[0] * (s / 2) ** 2 + base.lateral_damping * e ** 2 + DRIVE.bearing_damping)
    # the base's own motion under the scrub force (46 N on 1e12 kg: 1.4e-11 m/s after 0.3 s) changes
    # the slip e beta' (2.3e-3 m/s) by 6e-9 of it
    assert plant.rates[0] == pytest.approx(rate, rel=1e-6)
    assert np.abs(plant.rates[1:]).max() < 1e-9  # the idle castors follow the base's 1e-11 m/s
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
    plant = CastorPlant(base)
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
        plant = CastorPlant()
        plant.reset(twist=(0.8 * math.cos(trial), 0.8 * math.sin(trial), rng.uniform(-2, 2)),
                    angles=rng.uniform(-math.pi, math.pi, 4))
        energy = [plant.energy]
        for _ in range(400):
            plant.step(np.zeros((4, 2)))
            energy.append(plant.energy)
        # every force is friction or a constraint's regularisation: dissipative, step by step
        assert np.diff(energy).max() <= 1e-12 * energy[0]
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
    plant = CastorPlant()
    with pytest.raises(ParameterError, match="angles"):
        plant.reset(angles=(0.0, 0.0))
    with pytest.raises(ParameterError, match="must be finite"):
        plant.step(np.full((4, 2), np.nan))
