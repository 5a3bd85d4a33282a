"""The online mass check (C2): the real mass over the nominal one, read through the motors' force.

References: a pure mass M_r under the motors' wrench and a slow push, integrated exactly in
this file (x'' = (F + P) / M_r per period), for which (C2) reads M_r / M_n; the undocking of
a cart from under its docked model in the contact plant (the dangerous case: eq. (20)'s
felt mass M_r - M_n + M_d < 0), and docked runs on the right model (no false fallback).
"""

import math

import numpy as np
import pytest

from ropod.control import CompliantController, ControllerConfig
from ropod.control.faults import Fault
from ropod.control.mass_check import MassCheck
from ropod.params import TABLE_I, AxisParams, ParameterError, RobotParams
from ropod.plant.castor import OmniWheels
from ropod.plant.omni import fit_wheels
from ropod.sim.docked import pair_model, simulate_docked, slab_cart
from ropod.analysis.felt import felt_walk
from ropod.sim.operator import walk

BASE = OmniWheels()
OWN = fit_wheels(TABLE_I.value).equivalent  # the base's own model, per axis (what it is without its cart)


def _pure_mass_ratio(real_mass, nominal_mass, seconds=3.0):
    """mu after ``seconds`` on a frictionless pure mass that nobody pushes, driven by the law's
    reference: v_ref = 0.4 + 0.1 sin(2 pi 2 t) m/s along x (the motors' wrench alone moves it).
    The desired mass is the nominal one (M_n / M_d = 1): the loop is stable on any real mass; its
    damping (100 N s/m) holds the mass to the reference."""
    nominal = RobotParams(AxisParams(nominal_mass, 0.5, 0.5), AxisParams(nominal_mass, 0.5, 0.5),
                          AxisParams(5.0, 0.1, 0.1))
    desired = RobotParams(AxisParams(nominal_mass, 100.0, 0.5), AxisParams(nominal_mass, 100.0, 0.5),
                          AxisParams(5.0, 0.5, 0.1))
    ctl = CompliantController(ControllerConfig(nominal=nominal, desired=desired, geometry=None, sustain=None,
                                               accel_limit=None, mass_check=MassCheck(ratio=0.01)))
    ctl.activate()
    dt, x, v = 1e-3, 0.0, 0.4  # moving at the reference's mean speed
    omega = 2 * math.pi * 2.0
    for k in range(int(seconds / dt)):
        t = k * dt
        v_ref = np.array([0.4 + 0.1 * math.sin(omega * t), 0.0, 0.0])
        a_ref = np.array([0.1 * omega * math.cos(omega * t), 0.0, 0.0])
        a = ctl.update(t, np.array([x, 0.0, 0.0]), v_ref, a_ref)[0] / real_mass  # held over the period: exact
        x += v * dt + 0.5 * a * dt * dt
        v += a * dt
    return float(ctl.kernel_state[0]["mc_ratio"]), v


@pytest.mark.parametrize("real, nominal", [(50.0, 50.0), (50.0, 100.0), (100.0, 50.0)])
def test_on_a_pure_mass_the_check_reads_the_real_over_the_nominal_mass(real, nominal):
    # nobody pushes, no friction: the motors' wrench alone accelerates the mass, M_r a = F, and
    # (C2) reads M_r / M_n. Tolerance 2 %: the check's backward differences against the exact
    # motion of a wrench held over each period (a half-period shift of y2 against y1: at the
    # 2 Hz of the reference cos(omega dt / 2) - 1 = -8e-5) and the law's sum over the band
    mu, v = _pure_mass_ratio(real, nominal)
    assert v > 0.1  # it moved (the check judges only a moving base)
    assert mu == pytest.approx(real / nominal, rel=0.02)


def test_undocked_mid_walk_the_base_falls_back_to_its_own_model_within_half_a_second():
    cart = slab_cart(300.0, 0.5)
    nominal, axle = pair_model(BASE, cart)
    config = ControllerConfig(nominal=nominal, axle=axle, mass_check=MassCheck(fallback=OWN))
    run = simulate_docked(cart, walk("x", 0.8, hold=6.0), 8.0, config, noise_counts=0.5, undock=2.5)
    t, v = run.response.timepts, run.response.velocity
    speed = np.hypot(v[:, 0], v[:, 1])
    assert 0.0 < run.fallback_time - run.undock <= 0.5  # the requirement (measured 0.36 s)
    assert speed[t >= run.undock].max() <= 1.25  # never above the speed fade's end (measured 1.01 m/s)
    assert run.response.first_fault == 0
    # no oscillation once on its own model: from 1 s after the fallback the base follows the
    # person's 0.8 m/s within 5 % (the hand's tracking, as docked)
    settled = (t > run.fallback_time + 1.0) & (t < 6.5)
    assert np.abs(v[settled, 0] - 0.8).max() < 0.04


def _walked_with_lost_periods(cart, config, share, seed, undock=math.inf, seconds=7.0):
    """The docked pair walked along x at 0.5 m/s while the controller misses a share of its
    periods, as a runtime that wakes late does: no read, no update, the drives hold the last
    wrench (ropod.runtime.runner); the cart comes off at ``undock`` s. The controller."""
    from ropod.sim.docked import DockedBase
    from ropod.sim.operator import person_wrench
    rng = np.random.default_rng(seed)
    docked = DockedBase(cart, dt=config.dt, noise_counts=0.5, seed=seed)
    docked.enable()
    person = walk("x", 0.5, hold=6.0, start=0.5)
    hand, hand_state = person.kernel_params(), np.zeros(3)
    ctl = CompliantController(config)
    ctl.activate()
    n = int(round(seconds / config.dt))
    scripted, target = person.sample(np.arange(n) * config.dt)
    out = np.zeros(3)
    for k in range(n):
        if k * config.dt >= undock and docked.plant.cart is not None:
            docked.undock()
        if k < 10 or rng.random() >= share:  # this period runs
            out = ctl.update(*docked.read()).copy()
        person_wrench(hand, hand_state, scripted[k], target[k], docked.plant.state[0].twist, config.dt,
                      person.tracking, docked.push)
        docked.write(out)
    return ctl


@pytest.mark.parametrize("seed", [0, 2])
def test_lost_periods_neither_fake_nor_hide_an_undocking(seed):
    # 2 % of the periods lost: the check's third differences across a two-period step read the
    # walk's acceleration as a jerk unless the gap is stepped period by period (before, the
    # walk of seed 0 fell back with its cart on); the real undocking is still found within 0.5 s
    cart = slab_cart(150.0, 0.45)
    nominal, axle = pair_model(BASE, cart)
    config = ControllerConfig(nominal=nominal, axle=axle, mass_check=MassCheck(fallback=OWN))
    assert not _walked_with_lost_periods(cart, config, 0.02, seed).fell_back
    undocked = _walked_with_lost_periods(cart, config, 0.02, seed, undock=2.5, seconds=4.0)
    assert undocked.fell_back and 0.0 < undocked.mismatch_time - 2.5 <= 0.5  # measured 0.36 s


def test_without_a_fallback_the_mismatch_is_the_safe_state():
    cart = slab_cart(300.0, 0.5)
    nominal, axle = pair_model(BASE, cart)
    config = ControllerConfig(nominal=nominal, axle=axle, mass_check=MassCheck())
    run = simulate_docked(cart, walk("x", 0.8, hold=6.0), 4.0, config, undock=2.5)
    assert run.response.first_fault == Fault.MASS_MISMATCH
    tripped = np.flatnonzero(run.response.fault == Fault.MASS_MISMATCH)[0]
    assert 0.0 < run.response.timepts[tripped] - 2.5 <= 0.5
    assert not run.response.force[tripped + 1:].any()  # zero wrench from then on


@pytest.mark.parametrize("mass, axle, com", [(60.0, 0.3, (0.0, 0.0)), (180.0, 0.6, (-0.2, 0.03)),
                                             (300.0, 0.8, (-0.3, -0.05))])
def test_docked_on_the_right_model_the_felt_walk_never_falls_back(mass, axle, com):
    # Section VIII's walk of holds and ramps: the check judges (it is excited) and holds
    cart = slab_cart(mass, axle, com)
    nominal, axle_ = pair_model(BASE, cart)
    config = ControllerConfig(nominal=nominal, axle=axle_, mass_check=MassCheck(fallback=OWN))
    run = simulate_docked(cart, felt_walk("x", 12.0), 12.0, config, noise_counts=0.5, seed=int(mass))
    assert math.isnan(run.fallback_time)
    judged = run.mass_ratio[np.isfinite(run.mass_ratio) & (run.response.timepts > 1.0)]
    assert judged.size and judged.min() > MassCheck().ratio


def test_a_false_fallback_leaves_the_pair_on_the_stable_side():
    # a person braking a 300 kg cart at 0.5 m/s^2 at the end of a walk reads, for 0.1 s, as a base
    # lighter than its model (measured: 1 of 48 walks falls back, this one). The fallback model is
    # lighter than the pair, eq. (20)'s felt mass M_r - M_n + M_d > 0: heavier to push, never unstable
    cart = slab_cart(300.0, 0.8, (-0.3, -0.05))
    nominal, axle = pair_model(BASE, cart)
    config = ControllerConfig(nominal=nominal, axle=axle, mass_check=MassCheck(fallback=OWN))
    run = simulate_docked(cart, walk("x", 0.8, hold=3.0), 12.0, config, noise_counts=0.5, seed=300)
    assert run.fallback_time < 6.0  # it fell back (the case this test is about)
    assert nominal.x.mass - OWN.x.mass < nominal.x.mass  # real minus fallback plus desired > 0
    assert run.response.first_fault == 0
    # at rest 6 s after the walk (the person holds a 318 kg felt pair still: it coasts, it does not ring)
    assert np.abs(run.response.velocity[-500:, 0]).max() < 0.01


def test_a_bad_mass_check_is_refused_by_name():
    with pytest.raises(ParameterError, match="ratio"):
        MassCheck(ratio=1.0)
    with pytest.raises(ParameterError, match="bandwidth_hz"):
        MassCheck(bandwidth_hz=0.0)
    with pytest.raises(ParameterError, match="fallback"):
        MassCheck(fallback=36.5)
    with pytest.raises(ParameterError, match="mass_check"):
        ControllerConfig(mass_check=0.5)
