"""An inclined floor: gravity's wrench on the base, and a passive base on it as the textbook says.

The references are the inclined plane's closed forms: below the breakaway slope
asin(F_c / (m g)) a base with exact stick-slip stays exactly at rest; above it,
m v' = m g sin(theta) - F_c - D v from rest gives v(t) = (F/D) (1 - exp(-D t / m)),
F = m g sin(theta) - F_c.
"""

import math

import numpy as np
import pytest

from ropod.params import STANDARD_GRAVITY as G, TABLE_I, ParameterError
from ropod.plant.decoupled import DecoupledPlant
from ropod.plant.floor import Floor
from ropod.plant.omni import OmniPlant

DT = 1e-3
REAL = TABLE_I.value


def test_wrench_closed_forms():
    floor = Floor(slope=math.radians(4.8), downhill=0.0)
    f = floor.wrench(36.5, (0.0, 0.0, 0.0))
    assert f == pytest.approx([36.5 * G * math.sin(math.radians(4.8)), 0.0, 0.0], abs=1e-12)
    # turned 90 deg left, the descent is on the base's right: -y; a centre of mass 0.1 m ahead
    # turns the base about its centre by c_x F_y
    f = floor.wrench(36.5, (5.0, -3.0, math.pi / 2), com=(0.1, 0.0))
    fy = -36.5 * G * math.sin(math.radians(4.8))
    assert f == pytest.approx([0.0, fy, 0.1 * fy], abs=1e-12)


def test_a_ramp_profile_is_linear_between_its_points_along_the_descent():
    floor = Floor(downhill=math.pi / 2, profile=((2.0, 0.0), (2.5, 0.08)))
    # s = Y for a descent along world +y; X does not matter
    assert floor.slope_at(100.0, [0.0, 2.0, 2.25, 2.5, 9.0]) == pytest.approx([0.0, 0.0, 0.04, 0.08, 0.08])


@pytest.mark.parametrize("kwargs, field", [
    (dict(slope=0.5), "slope"),
    (dict(slope=float("nan")), "slope"),
    (dict(profile=((1.0, 0.0), (1.0, 0.05))), "profile[1].s"),
    (dict(profile=((0.0, 0.0), (1.0, 0.9))), "profile[1].slope"),
    (dict(profile=(1.0, 2.0)), "profile"),
])
def test_bad_floors_are_named(kwargs, field):
    with pytest.raises(ParameterError) as err:
        Floor(**kwargs)
    assert err.value.field == field


def _slide(plant, floor, mass, n, pose_of):
    speeds = np.empty((n, 3))
    for k in range(n):
        plant.step(floor.wrench(mass, pose_of(plant)))
        speeds[k] = plant.velocity
    return speeds


@pytest.mark.parametrize("downhill, axis", [(0.0, 0), (math.pi / 2, 1)])
def test_a_passive_decoupled_base_sticks_below_breakaway_and_slides_as_the_textbook_above(downhill, axis):
    ax = REAL.x if axis == 0 else REAL.y
    breakaway = math.asin(ax.coulomb / (ax.mass * G))  # 4.31 deg along x, 4.19 deg along y
    below, above = breakaway - math.radians(0.3), math.radians(6.0)
    plant = DecoupledPlant(REAL, dt=DT)
    plant.reset()
    heading_zero = lambda p: (0.0, 0.0, p.position[2])  # noqa: E731 - a constant slope: X, Y do not matter
    v = _slide(plant, Floor(slope=below, downhill=downhill), ax.mass, 3000, heading_zero)
    assert np.all(v == 0.0)  # exact stick-slip: not a micrometre of creep
    plant.reset()
    n = 2000
    v = _slide(plant, Floor(slope=above, downhill=downhill), ax.mass, n, heading_zero)
    t = DT * np.arange(1, n + 1)
    force = ax.mass * G * math.sin(above) - ax.coulomb
    expected = force / ax.damping * (1.0 - np.exp(-ax.damping * t / ax.mass))
    # the plant's sliding step is the closed form itself: equal to rounding over 2000 steps
    assert v[:, axis] == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert np.all(v[:, 1 - axis] == 0.0) and np.all(v[:, 2] == 0.0)


def test_a_passive_omni_base_rolls_downhill_in_the_world_and_holds_on_a_gentle_slope():
    plant = OmniPlant.from_decoupled(REAL, dt=DT)
    mass = REAL.x.mass
    yaw = math.radians(30)
    plant.reset(world_pose=(0.0, 0.0, yaw))
    world = lambda p: p.world_pose  # noqa: E731
    # 2 deg: 12.5 N of gravity, half the wheels' breakaway along any direction: at rest exactly
    v = _slide(plant, Floor(slope=math.radians(2.0), downhill=math.radians(-45)), mass, 2000, world)
    assert np.all(v == 0.0)
    plant.reset(world_pose=(0.0, 0.0, yaw))
    downhill = math.radians(-45)
    _slide(plant, Floor(slope=math.radians(8.0), downhill=downhill), mass, 2000, world)
    moved = plant.world_pose
    assert math.hypot(moved[0], moved[1]) > 0.1
    # it goes down the descent. Not straight: sliding off the wheels' symmetry, the three wheels'
    # friction torques do not cancel and turn the base (up to 50 deg over the 1.7 m), which bends
    # the path; measured over 12 headings x descents the travel is 0-5.9 deg off the descent
    assert abs(math.atan2(moved[1], moved[0]) - downhill) < math.radians(10)


def test_a_passive_castor_base_creeps_below_breakaway_and_rolls_as_the_textbook_above():
    # The castor plant takes gravity as it takes a push (its external body wrench). Its castors
    # aligned with the descent (heading 0, descent along world x), the base rolls straight on its
    # eight wheels: F_c = 8 x 3.36 = 26.9 N, D = 8 x 0.23 N s/m, breakaway at asin(F_c / (m g)) =
    # 4.31 deg. Its Coulomb friction is regularised by a ramp (friction_ramp, 1 mm/s), so below
    # breakaway it does not stick exactly: it creeps at the speed where the ramp's F_c v / ramp plus
    # D v balance the held force, v = F / (F_c / ramp + D), less than a millimetre per second.
    from ropod.plant.castor import CastorBase, CastorDrive, ContactPlant

    base, drive = CastorBase(), CastorDrive()
    f_c, d, m = 8 * drive.coulomb[0], 8 * drive.damping[0], base.mass
    breakaway = math.asin(f_c / (m * G))
    plant = ContactPlant(base, dt=DT)
    zero = np.zeros((4, 2))

    def roll(slope, n):
        plant.reset()
        floor = Floor(slope=slope)
        speeds = np.empty((n, 3))
        for k in range(n):
            plant.step(zero, floor.wrench(m, plant.pose))
            speeds[k] = plant.twist
        assert np.all(speeds[:, 1:] == 0.0) and np.all(plant.angles == 0.0)  # straight, castors aligned
        return speeds[:, 0]

    below = breakaway - math.radians(0.3)
    held = m * G * math.sin(below)
    creep = held / (f_c / base.friction_ramp + d)  # 0.93 mm/s
    v = roll(below, 2000)
    # the ramp's time constant m / (F_c / ramp) is 1.4 ms: settled long before 2 s, to rounding
    assert v[-1] == pytest.approx(creep, rel=1e-6) and np.all(v <= creep * (1 + 1e-6))
    n = 2000
    above = math.radians(6.0)
    v = roll(above, n)
    t = DT * np.arange(1, n + 1)
    force = m * G * math.sin(above) - f_c
    expected = force / d * (1.0 - np.exp(-d * t / m))
    # as a push along aligned castors (tests/test_castor.py): the semi-implicit Euler error is 1e-5
    # of the change, the regularised start leaves a deficit of F_c ramp / (2 F) (1.3 mm/s here):
    # twice it bounds both
    assert v == pytest.approx(expected, abs=2 * f_c * base.friction_ramp / (2 * force))
