"""The base follows a commanded reference (Nav2's cmd_vel): the reference path through the safety layer.

In-process: the controller on the simulated omni-wheel base (ropod.runtime.scenarios.world,
the ROS 2 node's base), run by the runtime's Runner on a virtual clock, the reference
changed in place as the node's callback does. docs/safety.md, "A commanded reference".

Tolerance, from the law (eq. 5 makes the error e = x - x_ref feel the desired system (2),
M_d e'' + D_d e' + F_c,d s(e') = F_dist): what the observer sees in steady state is the model
mismatch dF (the real base's friction and damping less the nominal ones at the reference
speed), and the felt Coulomb friction F_c,d s(e'), a ramp over the friction deadband, holds
it: |e'| = dF deadband / (F_c,d + D_d deadband) < deadband whenever |dF| < F_c,d. So each
case checks that precondition from the parameters and then the speed error against the
deadband (10 mm/s, 10 mm/s, 50 mrad/s); a base that stalls misses it by the whole 0.2.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ropod.control import CompliantController, ControllerConfig
from ropod.control.wheel_nominal import WheelNominal
from ropod.params import AXES, TABLE_III, TABLE_IV
from ropod.runtime.runner import Runner, RunnerConfig, VirtualClock
from ropod.runtime.scenarios import world

DT = 1e-3
SIM = world("idle", 1.0).params
# the nominal model the node's quick identification gives, to within its accuracy: the equivalent
# per-axis model of the simulated base (exact along x and yaw; along y the wheels couple into yaw)
EQUIVALENT = SIM.equivalent_decoupled()
SETTLE = 3.0  # s: the reference ramps at 0.5 m/s^2 (0.4 s) and Q (1 Hz) settles within 1 s after
WINDOW = 1000  # periods judged: the last second


def follow(reference, mode="compliant", duration=SETTLE + 1.0, stale_at=None, nominal=EQUIVALENT, **cfg):
    """Truth velocity (n, 3) in body axes of the simulated base given ``reference`` from rest."""
    config = ControllerConfig(nominal=nominal, **cfg)
    if mode == "reference-only":  # the node's mode: the same law, desired = nominal dynamics
        config = dataclasses.replace(config, desired=config.nominal)
    ref = np.array(reference, dtype=float)

    def on_period(k, rec):
        if stale_at is not None and k * DT >= stale_at:
            ref[:] = 0.0  # what the node's loop does with a cmd_vel older than its timeout
        return False
    res = Runner(world("idle", duration), CompliantController(config),
                 RunnerConfig(realtime=False, callback_every=1), clock=VirtualClock()).run(
        duration, reference=ref, on_period=on_period)
    assert res.first_fault == 0, res.reason
    return res.record.truth_velocity[:res.record.n]


def mismatch(nominal, axis: str, speed: float) -> float:
    """dF: the simulated base's equivalent friction and damping less the nominal model's at ``speed``."""
    real, n = EQUIVALENT.axis(axis), nominal.axis(axis)
    return (real.coulomb - n.coulomb) * np.sign(speed) + (real.damping - n.damping) * speed


DEADBAND = np.array(tuple(ControllerConfig().friction_deadband), dtype=float)  # m/s, m/s, rad/s


@pytest.mark.parametrize("mode", ["compliant", "reference-only"])
@pytest.mark.parametrize("reference, nominal", [
    ((0.2, 0.0, 0.0), EQUIVALENT),
    # Table III (the TURTLE's, the library's default) on the simulated base along x: dF = 0.71 N
    ((0.2, 0.0, 0.0), TABLE_III),
    ((0.0, 0.0, 0.2), EQUIVALENT)], ids=["x", "x-table-iii", "yaw"])
def test_the_base_follows_the_commanded_twist(reference, nominal, mode):
    desired = nominal if mode == "reference-only" else TABLE_IV
    for i, axis in enumerate(AXES):  # the tolerance's premise
        assert abs(mismatch(nominal, axis, reference[i])) < desired.axis(axis).coulomb, axis
    v = follow(reference, mode, nominal=nominal)
    err = np.abs(v[-WINDOW:] - reference).max(axis=0)
    assert np.all(err < DEADBAND), (err, DEADBAND)


def test_along_y_with_the_heading_held_the_base_follows():
    # Along y the three wheels' Coulomb friction (each saturated, whatever its rim speed) has a yaw
    # moment, 0.2 m (-1 + 1 - 1) 15.5 N = -3.1 N m, that the per-axis model does not know: with yaw
    # compliant it exceeds the felt 0.9 N m (Table IV) and the base turns (the premise above fails, as
    # it must: the law yields to it like to a push). Section VIII's configuration holds the heading.
    moment = 0.2 * (-1.0 + 1.0 - 1.0) * SIM.wheels[0].coulomb
    assert abs(moment) > TABLE_IV.phi.coulomb
    v = follow((0.0, 0.2, 0.0), compliant_axes=("x", "y"))
    err = np.abs(v[-WINDOW:] - (0.0, 0.2, 0.0)).max(axis=0)
    assert np.all(err < DEADBAND), (err, DEADBAND)


# the per-wheel nominal model (W1) of the simulated base: its wheels' own levels, so dF = 0 on
# every axis and wheel, the yaw moment of the saturated wheels included
WHEELS = WheelNominal(coulomb=[w.coulomb for w in SIM.wheels], damping=[w.damping for w in SIM.wheels],
                      roller_damping=[w.roller_damping for w in SIM.wheels], geometry=SIM.geometry)


@pytest.mark.parametrize("reference", [(0.0, 0.2, 0.0), (0.2 * 0.6, 0.2 * 0.8, 0.0)], ids=["y", "diagonal"])
def test_with_the_per_wheel_model_the_base_follows_y_with_yaw_compliant(reference):
    # what the per-axis model cannot (the test above): the per-wheel model knows the wheels' yaw
    # moment, so the observer does not read it as a push and the base follows y without turning.
    # From rest, through the sustain rule's alpha = 0 (the base behind the reference): the unaided
    # law's desired friction is (W1) at the error twist, which restores it (measured, largest |e'|
    # over the last second along y: 1.05 mm/s, 0.40 mm/s, 0.56 mrad/s; deadband 10, 10, 50)
    v = follow(reference, nominal=EQUIVALENT, wheel_nominal=WHEELS)
    err = np.abs(v[-WINDOW:] - reference).max(axis=0)
    assert np.all(err < DEADBAND), (err, DEADBAND)


@pytest.mark.parametrize("reference", [(0.0, 0.3, 0.0), (0.4, -0.2, 0.0)], ids=["y", "xy"])
def test_the_unaided_per_wheel_law_renders_the_nominal_model_on_the_error_twist(reference):
    # With no aid (alpha = 0: the speed fade, the base at 1.3 m/s > 1.25) eq. (5) has the desired
    # dynamics equal to the nominal ones, k = 1: F = M_n a_ref + Phi_n(v) - Phi_n(v - v_ref), with
    # (W1)'s Phi_n (Coulomb and damping, the cross damping included) on x and y. Uneven wheels and
    # roller damping make Phi_n couple the axes, so a reference along y alone asks x for force.
    # Reference: WheelNominal.friction_wrench, the python model, not the kernel. The base is moved
    # exactly (positions fed in, no play) at a constant twist for 3 s: the velocity filter and the
    # reference's ramp (0.5 m/s^2) have settled, a_ref = 0; what is left is the rounding of the
    # backward difference (about 1e-12 m/s) through the damping, far below the 1e-6 N asked.
    wheels = WheelNominal(coulomb=(10.0, 15.0, 20.0), damping=(1.0, 2.0, 3.0), roller_damping=(0.5, 0.0, 1.0))
    controller = CompliantController(ControllerConfig(wheel_nominal=wheels, encoder_play=0.0))
    controller.activate()
    v, ref = np.array([1.3, 0.0, 0.0]), np.array(reference)
    for k in range(3001):
        wrench = controller.update(k * DT, v * (k * DT), ref)
    expected = wheels.friction_wrench(v) - wheels.friction_wrench(v - ref)
    # the coupling is there to see: along y alone x gets the cross damping's D_xy v_ref,y = 0.19 N
    # (x's own reference is zero: an unaided x that ignored the other axes' reference gave 0)
    assert abs(expected[0]) > 0.1
    assert controller.fault == 0
    assert wrench[:2] == pytest.approx(expected[:2], abs=1e-6)


def test_a_stale_reference_brings_the_base_to_rest():
    # zero reference at 2 s: the felt friction F_c,d brakes the error (now the velocity) at
    # (F_c,d - |dF|) / M_d >= 5 N / 18 kg = 0.28 m/s^2 (dF = 0 on the equivalent x axis): at
    # rest within 0.2 / 0.28 = 0.72 s; judged over the last 0.5 s of 2 s after
    v = follow((0.2, 0.0, 0.0), duration=4.0, stale_at=2.0)
    assert v[1990, 0] > 0.19  # it was following
    assert np.abs(v[-500:]).max() < 1e-3, np.abs(v[-500:]).max(axis=0)


def test_the_reference_is_limited_to_speed_and_acceleration():
    # the caller's reference is limited (docs/safety.md): planar speed <= the speed fade's lower end
    # 0.75 m/s, yaw rate <= 0.3 rad/s, a change per period <= 0.5 m/s^2 dt (planar norm) and
    # 1.5 rad/s^2 dt; a reference within the limits passes unchanged with its own acceleration
    c = CompliantController(ControllerConfig())
    c.activate()
    c.update(0.0, np.zeros(3))
    ref = np.array([3.0, 4.0, -2.0])  # 5 m/s planar (direction 3:4), 2 rad/s
    for k in range(1, 3001):
        c.update(k * DT, np.zeros(3), v_ref=ref)
        if k == 1:
            first = c.state["ref_vel"].copy()
            np.testing.assert_allclose(first, [0.5 * DT * 0.6, 0.5 * DT * 0.8, -1.5 * DT], rtol=1e-12)
            np.testing.assert_allclose(c.state["ref_acc"], [0.3, 0.4, -1.5], rtol=1e-9)
    np.testing.assert_allclose(c.state["ref_vel"], [0.75 * 0.6, 0.75 * 0.8, -0.3], rtol=1e-12)
    np.testing.assert_allclose(c.state["ref_acc"], 0.0, atol=1e-9)
    inside = np.array([0.1, -0.1, 0.05])
    c.activate()
    c.update(0.0, np.zeros(3))
    c.update(DT, np.zeros(3), v_ref=inside * 1e-3, a_ref=[0.2, 0.0, 0.1])
    assert np.array_equal(c.state["ref_vel"], inside * 1e-3)
    assert np.array_equal(c.state["ref_acc"], [0.2, 0.0, 0.1])
