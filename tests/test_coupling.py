"""The thesis's three-axis instability on the omni-wheel plant (issue 6 part 2), and its fix (part 3).

Numbers quoted in the comments were measured with this code (seeded, numba,
1 ms period); tolerances are stated where each assertion is made.
"""

import dataclasses
import math

import numpy as np
import pytest

from ropod.analysis import coupling as cp
from ropod.analysis.felt import expected_felt
from ropod.control.wheel_nominal import WheelNominal
from ropod.identify.wheels import fixed_config, identified_nominal, identify_wheels
from ropod.params import AXES, TABLE_I, TABLE_III, TABLE_IV, ParameterError
from ropod.report.reproduce import ENCODERS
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
    assert omni.position[-1, 0] > 1.5  # it did move (1.80 / 1.67 m measured)
    assert decoupled.world_pose is None


def test_simulate_accepts_omni_params_and_leaves_a_given_plant_alone():
    base = cp.coupled_base(STICKY_FRONT)
    op = free_push(step("x", 40.0, 0.0, 0.5))
    a = simulate(None, op, 1.0, plant=base)
    b = simulate(None, op, 1.0, plant=base.params_obj)
    np.testing.assert_array_equal(a.position, b.position)  # same kernel, same inputs: bit-identical
    assert base.state.tobytes() == bytes(base.state.nbytes)  # not moved: every field still zero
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


def test_safety_layer_stops_the_reproduction_case_after_the_release():
    # The report's case (front wheel 30 % stickier, 12 N push along x for 2 s): with the
    # safety layer as it was (fade on translation only) both configurations kept circling
    # at about 2.3 rad/s to the end of the run. Now the yaw-rate fade (all axes), the
    # friction along the twist and the sustain rule bring it to rest. Measured: max yaw
    # rate 0.037 (x, y, yaw) and 0.145 rad/s (x, y), at rest, no fault. Bound: the
    # issue's 1 rad/s, at rest at the end (10 s run).
    for configuration in cp.CONFIGURATIONS:
        _, m = cp.run(cp.coupled_base(STICKY_FRONT), cp.translational_push(X), configuration, safety=True)
        assert not m.unstable and m.fault == "ok"
        assert m.max_yaw_rate < 1.0 and m.at_rest, configuration


def test_push_along_y_turns_even_wheels_and_three_axes_amplify_it():
    # Along y even wheels drag a torque c R (plant docstring), so the base
    # pivots at 2.5 rad/m with its yaw compliant, and diverges (4.2 rad/s at 1.75 s,
    # 6.9 1/s). x, y only, the heading hold resists that torque: measured 6e-4 rad/m,
    # peak 0.09 rad/s (bound: the report's 1e-3 rad/m); without the hold it pivoted at
    # 2.5 rad/m (max 1.89 rad/s). It still slides on (0.8 m/s at the end, off the y axis:
    # the per-axis Coulomb compensation of x and y exceeds the wheels' friction on the
    # diagonal) until the safety layer's sustain rule stops it (test_letgo.py).
    base = cp.coupled_base()
    _, xy = cp.run(base, cp.translational_push(Y), "xy", safety=False)
    _, xyphi = cp.run(base, cp.translational_push(Y), "xyphi", safety=False)
    assert not xy.unstable and xy.rotation_per_metre < 1e-3 and xy.max_yaw_rate < 0.2
    _, xy_unheld = cp.run(base, cp.translational_push(Y), "xy", safety=False, hold_bandwidth_hz=None)
    assert xy_unheld.at_rest and cp.classify(xy_unheld) == "rotation"
    assert xyphi.unstable and xyphi.time_to_instability < 2.5 and xyphi.growth_rate > 4.0


# --- the seeded sweep -----------------------------------------------------------

@pytest.fixture(scope="module")
def swept():
    return cp.sweep(100, seed=0)


def test_sweep_counts(swept):
    # Measured (seed 0, 100 bases, wheels +-30 %, pushes in all directions):
    #   xyphi raw: 86 unstable, 13 not at rest, 1 rotation, 0 ok
    #   xyphi safe: 0 unstable, 24 not at rest, 54 rotation, 22 ok
    #   xy raw: 0 unstable, 78 not at rest, 0 rotation, 22 ok
    #   xy safe: 0 unstable, 0 not at rest, 2 rotation, 98 ok
    # (safe: the safety layer's yaw-rate fade, friction along the twist and sustain rule;
    # before them 99 and 96 of 100 kept circling; the bases now stop, most after turning.
    # xy: the heading hold on yaw; before it, raw 21 unstable, 77 not at rest, 2 rotation
    # and safe 17 not at rest, 71 rotation: the held base does not turn, and without the
    # safety layer the per-axis Coulomb compensation keeps it sliding off-axis)
    # Bounds a few cases wide (a borderline case may flip with rounding elsewhere).
    assert len(swept.direction) == 100
    raw3, raw2 = swept.failures("xyphi", False), swept.failures("xy", False)
    safe3, safe2 = swept.failures("xyphi", True), swept.failures("xy", True)
    assert raw3["unstable"] >= 80
    assert raw2["unstable"] == 0 and raw2["rotation"] <= 3  # the heading hold
    assert raw3["unstable"] >= raw2["unstable"] + 50  # three axes diverge far more often
    assert safe3["unstable"] <= 2 and safe2["unstable"] <= 3  # safety bounds the yaw rate
    assert safe3["not at rest"] <= 30 and safe2["not at rest"] <= 3  # and most bases stop
    assert safe2["ok"] >= 95  # held and stopped
    assert raw2["not at rest"] >= 70  # the per-axis model sustains off-axis motion without the layer


def test_sweep_is_seeded(swept):
    again = cp.sweep(3, seed=0)
    np.testing.assert_array_equal(again.unevenness, swept.unevenness[:3])
    with pytest.raises(ParameterError, match="spread"):
        cp.sweep(1, spread=1.5)


# --- the fix: per-wheel nominal (W1) with stiction release (W2), identified per wheel ---

def test_fixed_controller_on_the_reproduction_case_goes_straight_and_stops():
    # The case that diverges above (1.23 s, 9.5 rad/s): with the identified per-wheel
    # nominal all three axes compliant, it goes straight and coasts to rest. Measured:
    # 2.2 m (safety on: 2.0 m), 8e-4 rad/m, peak yaw rate 0.018 rad/s. Bounds: the sweep's
    # rotation bound, and at least the 1.5 m the even base travels under the decoupled loop
    # (first test).
    base = cp.coupled_base(STICKY_FRONT)
    for safety in (False, True):
        _, m = cp.run(base, cp.translational_push(X), "xyphi", safety, wheel_nominal=identified_nominal(base))
        assert cp.classify(m) == "ok" and m.rotation_per_metre < cp.ROTATION_PER_METRE_BOUND
        assert m.path_length > 1.5


def test_fixed_controller_pushed_along_y_on_even_wheels_does_not_pivot():
    # Along y even wheels drag the torque c R (plant docstring) and the bare base pivots on its
    # two front wheels (2.5 rad/m, the kinematic pivot 1/(2R)); both configurations of the
    # decoupled controller pivot too (test above). (W1) predicts the torque and (W2) releases
    # the held wheels: measured 0.002 rad/m over 2.2 m (what is left comes from the
    # nominal at the identification's lower bounds, a few mN below each wheel). Bound: a
    # tenth of ROTATION_PER_METRE_BOUND, i.e. 1250 times below the pivot.
    base = cp.coupled_base()
    _, m = cp.run(base, cp.translational_push(Y), "xyphi", False, wheel_nominal=identified_nominal(base))
    assert cp.classify(m) == "ok" and m.rotation_per_metre < 0.01 and m.path_length > 1.5


@pytest.fixture(scope="module")
def swept_fixed():
    # the same seeded bases and push directions as `swept`, plus a twist per base
    return cp.sweep(100, seed=0, configurations=("xyphi",), controllers=cp.CONTROLLERS,
                    loads=cp.LOADS, nominal_for=identified_nominal)


@pytest.mark.slow  # the 100-base sweep of the fixed controller
def test_fixed_sweep_all_stable_at_rest_and_straight(swept_fixed):
    # Issue acceptance: >= 100 seeded bases, wheels +-30 %, pushes in all directions plus
    # twists; all three axes compliant. Measured (seed 0): 100/100 ok for pushes and twists,
    # with and without the safety features; largest rotation 0.072 rad/m (safety off) and
    # 0.074 rad/m (on), against the bound 0.1 rad/m (ROTATION_PER_METRE_BOUND: below the
    # bare base's 0.13 rad/m; 0.075 rad/m with the safety layer); twists peak at
    # 1.19 rad/s (off) / 0.61 rad/s (on, the yaw-rate fade), below the
    # 3 rad/s instability level, and move the centre at most 0.006 m (bound 0.02 m).
    assert len(swept_fixed.direction) == 100
    for safety in (False, True):
        for load in cp.LOADS:
            assert swept_fixed.failures("xyphi", safety, "wheel", load)["ok"] == 100, (safety, load)
        assert swept_fixed.max_rotation_per_metre("xyphi", safety, "wheel") < cp.ROTATION_PER_METRE_BOUND
        twists = swept_fixed.metrics[("wheel", "xyphi", safety, "twist")]
        assert max(m.max_yaw_rate for m in twists) < cp.YAW_RATE_UNSTABLE
        assert max(m.path_length for m in twists) < 0.02
    # every base was identified, each wheel within the +-30 % spread times the common scale
    assert np.all(np.isfinite(swept_fixed.identified)) and np.all(swept_fixed.identified > 0.0)


@pytest.mark.slow  # the 100-base sweep of the fixed controller
def test_decoupled_failures_on_the_same_sweep(swept_fixed, swept):
    # For comparison, same bases and loads, all three axes compliant. Measured (seed 0, the
    # default 4-count encoder play; without it 22 ok / 24 / 54 with safety, 1 ok / 79 / 20 twist):
    #   push,  safety off: 86 unstable, 13 not at rest, 1 rotation  (as `swept`)
    #   push,  safety on:   0 unstable, 0 not at rest, 79 rotation, 21 ok
    #   twist, safety off: 80 unstable, 10 not at rest, 10 ok
    #   twist, safety on:   100 ok (the yaw-rate fade; before it 99 did not come to rest)
    # Bounds a few cases wide, as test_sweep_counts.
    np.testing.assert_array_equal(swept_fixed.unevenness, swept.unevenness)
    np.testing.assert_array_equal(swept_fixed.direction, swept.direction)
    for safety in (False, True):
        assert swept_fixed.failures("xyphi", safety) == swept.failures("xyphi", safety)
    assert swept_fixed.failures("xyphi", False, load="twist")["unstable"] >= 65
    assert swept_fixed.failed("xyphi", False, load="twist") >= 85
    assert swept_fixed.failed("xyphi", True, load="twist") <= 2


def test_why_each_part_is_needed():
    # Design by measurement (docs/theory.md), the first 30 bases of the sweep, pushes,
    # safety off. Measured on all 100: identified wheels without the release (W1 alone):
    # 0 unstable, 0 not at rest, but 66 pivot (rotation > bound); the release with one
    # level for all wheels (the mean of the identified ones, i.e. no per-wheel
    # identification): 19 not at rest, 32 rotation. On these 30: 20 and 15 failures.
    # Bounds: at least a third of the bases fail without either part.
    def no_release(base):
        return dataclasses.replace(identified_nominal(base), release=False)

    def even(base):
        ident = identify_wheels(base)
        return WheelNominal(float(np.mean(ident.coulomb)), float(np.mean(ident.damping)))

    for nominal_for in (no_release, even):
        s = cp.sweep(30, seed=0, configurations=("xyphi",), safety=(False,), controllers=("wheel",),
                     nominal_for=nominal_for)
        assert s.failed("xyphi", False, "wheel") >= 10
    _, m = cp.run(cp.coupled_base(), cp.translational_push(Y), "xyphi", False,
                  wheel_nominal=no_release(cp.coupled_base()))
    assert m.rotation_per_metre > 2.0  # W1 alone: even wheels along y still pivot (2.5 rad/m)


@pytest.mark.parametrize("error", [0.95, 1.05])
def test_fixed_controller_tolerates_5_percent_error_in_the_identified_friction(error):
    # A real base's friction drifts (load, floor, wear) after it was identified. With every
    # wheel's Coulomb nominal 5 % below or above the identified one, all 100 bases still pass
    # (measured: max 0.099 / 0.069 rad/m, twist peaks 0.80 / 2.27 rad/s); -10 % lets one
    # base pivot (0.133 rad/m), +8 % lets twists exceed 3 rad/s and +10 % breaks eq. (34) on
    # yaw (Table IV's 0.9 N m is 10 % of the bases' ~9 N m): 97 of 100 twists never stop.
    # Here the first 30 bases (CI time), pushes and twists, safety off.
    def nominal_for(base):
        n = identified_nominal(base)
        return dataclasses.replace(n, coulomb=tuple(error * c for c in n.coulomb))

    s = cp.sweep(30, seed=0, configurations=("xyphi",), safety=(False,), controllers=("wheel",),
                 loads=cp.LOADS, nominal_for=nominal_for)
    for load in cp.LOADS:
        assert s.failed("xyphi", False, "wheel", load) == 0
    assert s.max_rotation_per_metre("xyphi", False, "wheel") < cp.ROTATION_PER_METRE_BOUND


def test_sweep_validation():
    with pytest.raises(ParameterError, match="nominal_for"):
        cp.sweep(1, controllers=("wheel",))
    with pytest.raises(ParameterError, match="loads"):
        cp.sweep(1, loads=("shove",))
    with pytest.raises(ParameterError, match="not in this sweep"):
        cp.sweep(1, configurations=("xy",), safety=(False,)).failures("xyphi", False)
    with pytest.raises(ParameterError, match="sign"):
        cp.twist_push(0.5)
    with pytest.raises(ParameterError, match="load"):
        cp.classify(cp.CouplingMetrics(1.0, 0.0, 0.0, 0.0, math.nan, math.nan, True, "ok"), "shove")


# --- felt dynamics of the fix on even wheels -------------------------------------

@pytest.fixture(scope="module")
def felt_even():
    base = cp.coupled_base()
    config = fixed_config(base, safety=False)  # Section VIII protocol: no safety features
    return base, config, cp.felt_on_base(base, config, ENCODERS)


@pytest.mark.parametrize("axis", AXES)
def test_fixed_controller_felt_on_even_wheels_is_the_core_issues(felt_even, axis):
    # The core issue's acceptance (tests/test_felt.py) on the even omni base: felt mass within
    # 5 % of eq. (28)'s 21.5 kg / 0.361 kg m^2 (measured 21.61 / 0.366: eq. (28) plus the
    # observer-lag term of test_felt, 0.11 kg / 0.005 kg m^2). Damping and Coulomb equal
    # eq. (28) with this base's per-axis equivalents and the controller's per-axis nominal,
    # inside the fit's 95 % interval plus 1e-3 relative (the criterion of test_felt); with the
    # identified wheels that is Table IV within 1 % (measured 1.503 / 1.500 / 0.0501 and
    # 5.008 / 5.008 / 0.903: identification sits up to 0.9 % high on damping, 0.03 % on
    # Coulomb). cp.FELT_SPEEDS / FELT_ACCELS: three speeds and accelerations per axis.
    base, config, felts = felt_even
    f = felts[axis]
    core = expected_felt(TABLE_I.value.axis(axis), TABLE_III.axis(axis), TABLE_IV.axis(axis))
    assert abs(f.mass.value - core.mass) <= 0.05 * core.mass
    e = expected_felt(base.params_obj.equivalent_decoupled().axis(axis), config.nominal_axes.axis(axis),
                      TABLE_IV.axis(axis))
    for est, value, desired in ((f.damping, e.damping, TABLE_IV.axis(axis).damping),
                                (f.coulomb, e.coulomb, TABLE_IV.axis(axis).coulomb)):
        assert est.lower - 1e-3 * abs(value) <= value <= est.upper + 1e-3 * abs(value)
        assert est.value == pytest.approx(desired, rel=0.01)
