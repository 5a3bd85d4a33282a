"""The thesis's three-axis instability reproduced on the omni-wheel plant (issue 6 part 2).

Numbers quoted in the comments were measured with this code (seeded, numba,
1 ms period); tolerances are stated where each assertion is made.
"""

import math

import numpy as np
import pytest

from ropod.analysis import coupling as cp
from ropod.params import TABLE_I, ParameterError
from ropod.plant.omni import OmniPlant
from ropod.sim.closed_loop import simulate
from ropod.sim.operator import free_push, step

X, Y = 0.0, math.pi / 2
STICKY_FRONT = (1.3, 1.0, 1.0)  # front-left wheel 30 % stickier


# --- the closed loop on the omni plant ---------------------------------------

@pytest.mark.parametrize("safety", [False, True])
def test_even_base_pushed_along_x_matches_the_decoupled_loop(safety):
    # Along x, equal wheels reduce exactly to eq. (1) with the equivalent
    # parameters (plant test: 2e-13), so the whole closed loop must agree:
    # measured 1.3e-12 m, identical forces; 1e-9 m leaves rounding room.
    base = cp.coupled_base((1.0, 1.0, 1.0))
    config = cp.coupling_config("xyphi", safety)
    op = cp.translational_push(X)
    omni = simulate(None, op, 6.0, config, plant=base)
    decoupled = simulate(base.params_obj.equivalent_decoupled(), op, 6.0, config)
    assert np.max(np.abs(omni.position - decoupled.position)) < 1e-9
    assert np.max(np.abs(omni.force - decoupled.force)) < 1e-6
    # no rotation: the world pose is the body-axis position (exact, yaw 1e-12)
    assert np.max(np.abs(omni.world_pose[:, :2] - omni.position[:, :2])) < 1e-9
    assert omni.position[-1, 0] > 1.5  # it did move (1.80 / 1.72 m measured)
    assert decoupled.world_pose is None


def test_simulate_accepts_omni_params_and_leaves_a_given_plant_alone():
    base = cp.coupled_base(STICKY_FRONT)
    op = free_push(step("x", 40.0, 0.0, 0.5))
    a = simulate(None, op, 1.0, plant=base)
    b = simulate(None, op, 1.0, plant=base.params_obj)
    np.testing.assert_array_equal(a.position, b.position)  # same kernel, same inputs: bit-identical
    assert np.all(base.state == 0.0)
    cols = a.signals()
    assert {"world_X_m", "world_Y_m", "world_yaw_rad"} <= set(cols)


def test_simulate_plant_validation():
    base = cp.coupled_base()
    op = free_push(step("x", 1.0))
    with pytest.raises(ParameterError, match="real"):
        simulate(TABLE_I.value, op, 0.1, plant=base)
    with pytest.raises(ParameterError, match="friction"):
        simulate(None, op, 0.1, plant=base, friction={})
    with pytest.raises(ParameterError, match="plant"):
        simulate(None, op, 0.1, plant="omni")
    with pytest.raises(ParameterError, match="dt"):
        simulate(None, op, 0.1, plant=OmniPlant(base.params_obj, dt=2e-3))
    with pytest.raises(ParameterError, match="RobotParams"):
        simulate(None, op, 0.1)


def test_coupled_base_is_at_least_table_I_on_every_axis():
    # the scale keeps eq. (20)'s real >= nominal on every axis (module docstring)
    for u in [(1.0, 1.0, 1.0), STICKY_FRONT, (0.7, 1.3, 0.8)]:
        base = cp.coupled_base(u)
        eq = base.params_obj.equivalent_decoupled()
        for r, e in zip(TABLE_I.value, eq):
            assert e.damping >= r.damping * (1 - 1e-12) and e.coulomb >= r.coulomb * (1 - 1e-12)
        assert base.scale >= 1.0
    with pytest.raises(ParameterError, match="unevenness"):
        cp.coupled_base((1.0, -1.0, 1.0))


# --- reproduction: one stickier wheel, a pure push along x --------------------

def test_three_axes_compliant_diverge_in_yaw_under_a_pure_x_push():
    # Measured: |yaw rate| grows at 8.8 1/s, exceeds 3 rad/s at 1.23 s and
    # reaches 9.5 rad/s; the base turns 2.5 rad per metre (pivots on its
    # stuck wheels). Bounds: growth > 5 1/s, instability before 2 s.
    _, m = cp.run(cp.coupled_base(STICKY_FRONT), cp.translational_push(X), "xyphi", safety=False)
    assert m.unstable and m.time_to_instability < 2.0
    assert m.growth_rate > 5.0
    assert m.max_yaw_rate > 2 * cp.YAW_RATE_UNSTABLE
    assert m.rotation_per_metre > 2.0


def test_xy_only_stays_bounded_on_the_same_base_and_push():
    # Measured: max |yaw rate| 1.26 rad/s, no fault, 1.08 rad/m. But it does
    # not come to rest: the x/y friction compensation (21 N) exceeds the real
    # friction of the pivoting motion (rear wheel stuck), and the observer's
    # phantom push (about 6 N > the felt 5 N) sustains a circle at 0.75 m/s,
    # 1 rad/s. Bounded, not at rest: the thesis's "stable" holds only as bounded.
    _, m = cp.run(cp.coupled_base(STICKY_FRONT), cp.translational_push(X), "xy", safety=False)
    assert not m.unstable and m.fault == "ok"
    assert m.max_yaw_rate < 0.5 * cp.YAW_RATE_UNSTABLE
    assert not m.at_rest


def test_even_wheels_pushed_along_x_do_not_turn_in_either_configuration():
    base = cp.coupled_base()
    for configuration in cp.CONFIGURATIONS:
        for safety in (False, True):
            _, m = cp.run(base, cp.translational_push(X), configuration, safety)
            assert cp.classify(m) == "ok" and abs(m.rotation) < 1e-9  # measured 1e-12 rad


def test_safety_features_bound_the_three_axis_divergence_but_it_keeps_turning():
    # With fade and acceleration limit the yaw rate settles in the yaw fade band
    # (measured max 2.53 rad/s, upper fade end 2.5): never above 3 rad/s, no
    # fault, but the base keeps circling (not at rest, 2.5 rad/m).
    _, m = cp.run(cp.coupled_base(STICKY_FRONT), cp.translational_push(X), "xyphi", safety=True)
    assert not m.unstable
    assert 1.5 < m.max_yaw_rate < cp.YAW_RATE_UNSTABLE
    assert not m.at_rest and m.rotation_per_metre > 2.0


def test_push_along_y_turns_even_wheels_and_three_axes_amplify_it():
    # Along y even wheels drag a torque c R (plant docstring), so the base
    # pivots at 2.5 rad/m in both configurations; xy-only comes to rest
    # (max 1.89 rad/s), all three axes diverge (4.2 rad/s at 1.75 s, 6.9 1/s).
    base = cp.coupled_base()
    _, xy = cp.run(base, cp.translational_push(Y), "xy", safety=False)
    _, xyphi = cp.run(base, cp.translational_push(Y), "xyphi", safety=False)
    assert xy.at_rest and not xy.unstable and cp.classify(xy) == "rotation"
    assert xyphi.unstable and xyphi.time_to_instability < 2.5 and xyphi.growth_rate > 4.0


# --- the seeded sweep -----------------------------------------------------------

@pytest.fixture(scope="module")
def swept():
    return cp.sweep(100, seed=0)


def test_sweep_counts(swept):
    # Measured (seed 0, 100 bases, wheels +-30 %, pushes in all directions):
    #   xyphi raw: 86 unstable, 13 not at rest, 1 rotation, 0 ok
    #   xyphi safe: 0 unstable, 99 not at rest, 1 rotation
    #   xy raw: 21 unstable, 77 not at rest, 2 rotation
    #   xy safe: 1 unstable, 96 not at rest, 3 rotation
    # Bounds a few cases wide (a borderline case may flip with rounding elsewhere).
    assert len(swept.direction) == 100
    raw3, raw2 = swept.failures("xyphi", False), swept.failures("xy", False)
    safe3, safe2 = swept.failures("xyphi", True), swept.failures("xy", True)
    assert raw3["unstable"] >= 80
    assert raw2["unstable"] <= 30
    assert raw3["unstable"] >= raw2["unstable"] + 50  # three axes diverge far more often
    assert safe3["unstable"] <= 2 and safe2["unstable"] <= 3  # safety bounds the yaw rate...
    assert swept.failed("xyphi", True) >= 95  # ...but does not bring the base to rest
    assert swept.failed("xy", False) >= 90  # xy-only is no fix on this plant either


def test_sweep_is_seeded(swept):
    again = cp.sweep(3, seed=0)
    np.testing.assert_array_equal(again.unevenness, swept.unevenness[:3])
    with pytest.raises(ParameterError, match="spread"):
        cp.sweep(1, spread=1.5)
