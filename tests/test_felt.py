"""Felt dynamics (Section VIII protocol) against eq. (28): the issue's acceptance."""

import math

import pytest

import numpy as np

import ropod.analysis.felt as felt_module
from ropod.analysis.felt import (
    FELT_MASS_TOLERANCE,
    FeltDynamics,
    check_felt,
    expected_bounds,
    expected_felt,
    felt_walk_least_duration,
    measure_felt,
    window_mean,
)
from ropod.analysis.fit import Estimate, LineFit, fit_line
from ropod.control import ControllerConfig
from ropod.params import AXES, TABLE_I, TABLE_III, TABLE_IV
from ropod.report.reproduce import ENCODERS


@pytest.fixture(scope="module")
def felts():
    config = ControllerConfig().without_safety()  # Section VIII: no safety features
    return {a: measure_felt(TABLE_I.value, config, a, encoders=ENCODERS) for a in AXES}


def test_eq28_expected_values_match_table_v():
    # Table V prints 21.5 kg and 0.360 kg m^2; eq. (28) gives 18 + 36.5 - 33 = 21.5
    # and 0.3 + 0.73 - 0.669 = 0.361 (the thesis rounds to 0.360: erratum, docs/theory.md).
    assert expected_felt(TABLE_I.value.x, TABLE_III.x, TABLE_IV.x).mass == pytest.approx(21.5, abs=1e-12)
    assert expected_felt(TABLE_I.value.phi, TABLE_III.phi, TABLE_IV.phi).mass == pytest.approx(0.361, abs=1e-12)


@pytest.mark.parametrize("axis", AXES)
def test_felt_mass_within_5_percent_of_eq28(felts, axis):
    # Issue acceptance: felt mass/inertia within 5 % of eq. (28).
    expected = expected_felt(TABLE_I.value.axis(axis), TABLE_III.axis(axis), TABLE_IV.axis(axis))
    assert abs(felts[axis].mass.value - expected.mass) <= 0.05 * expected.mass


@pytest.mark.parametrize("axis", AXES)
def test_felt_mass_includes_the_observer_lag_term(felts, axis):
    # docs/theory.md: expanding the closed loop to first order in s with
    # Q L ~ 1 - tau s gives M_felt = M_e + tau (1 - M_d/M_n) D_d, with
    # tau = 1/g + 1/omega_v (Q at 1 Hz, L at 20 Hz) plus half a period for the
    # backward-difference velocity. The measurement must find that term:
    # within 0.1 % (second-order terms in s are (tau omega)^2 ~ 1e-3 here).
    config = ControllerConfig()
    n, d = TABLE_III.axis(axis), TABLE_IV.axis(axis)
    tau = 1 / config.observer.g + 1 / (2 * math.pi * config.velocity_cutoff_hz) + config.dt / 2
    expected = expected_felt(TABLE_I.value.axis(axis), n, d).mass + tau * (1 - d.mass / n.mass) * d.damping
    assert felts[axis].mass.value == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize("axis", AXES)
def test_felt_damping_and_friction_inside_table_i_bounds(felts, axis):
    # Issue acceptance: felt damping and Coulomb friction inside the bounds that
    # Table I's 95 % intervals give through eq. (28).
    lo, hi = expected_bounds(TABLE_I, axis, TABLE_III.axis(axis), TABLE_IV.axis(axis))
    f = felts[axis]
    assert lo.damping <= f.damping.value <= hi.damping
    assert lo.coulomb <= f.coulomb.value <= hi.coulomb


@pytest.mark.parametrize("axis", AXES)
def test_felt_damping_and_friction_equal_eq28(felts, axis):
    # At constant speed Q's steady state is exact (unit DC gain), so with the
    # real robot = Table I's central values the fit recovers eq. (28) itself;
    # what remains is encoder flicker averaged over 8 s Hann windows: the fit's own
    # 95 % interval must contain the eq. (28) value, and be narrow (< 1 %).
    e = expected_felt(TABLE_I.value.axis(axis), TABLE_III.axis(axis), TABLE_IV.axis(axis))
    f = felts[axis]
    for est, value in ((f.damping, e.damping), (f.coulomb, e.coulomb)):
        assert est.lower - 1e-3 * abs(value) <= value <= est.upper + 1e-3 * abs(value)
        assert est.half_width < 0.01 * abs(value)


@pytest.fixture(scope="module")
def admittance_felt():
    """x and y of the admittance law by the protocol, and again with every window 0.1 and 0.2 s
    later (a different phase of the ring)."""
    config = ControllerConfig(law="admittance").without_safety()
    out = {}
    for shift in (0.0, 0.1, 0.2):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(felt_module, "SETTLE", felt_module.SETTLE + shift)
            out[shift] = {a: measure_felt(TABLE_I.value, config, a) for a in ("x", "y")}
    return out


@pytest.mark.parametrize("axis", ("x", "y"))
def test_admittance_felt_does_not_depend_on_the_phase_of_the_hands_ring(admittance_felt, axis):
    # The hand and the admittance base ring at 1.5 Hz by +-26 N through each hold
    # (docs/safety.md); a plain 2 s mean read the felt damping as 3.14, 0.22 and -0.76 N s/m
    # for windows 0, 0.1 and 0.2 s later. Under the Hann window of 8 s the ring leaves
    # 26 N / (pi 12 (12^2 - 1)) = 5 mN per hold, 0.5 % of the damping over 0.1-1.2 m/s at
    # most: the three readings agree within 1 %, and with eq. (28) for damping and Coulomb
    # friction (at constant speed Q's steady state is exact, as for impedance). The mass
    # differs from eq. (28) by the law's lag terms: within the 5 % of the Section VIII check.
    e = expected_felt(TABLE_I.value.axis(axis), TABLE_III.axis(axis), TABLE_IV.axis(axis))
    for shift, felts in admittance_felt.items():
        f = felts[axis]
        assert f.damping.value == pytest.approx(e.damping, rel=0.01), shift
        assert f.coulomb.value == pytest.approx(e.coulomb, rel=0.01), shift
        assert abs(f.mass.value - e.mass) <= FELT_MASS_TOLERANCE * e.mass, shift
        base = admittance_felt[0.0][axis]
        assert f.mass.value == pytest.approx(base.mass.value, rel=0.01), shift


def test_window_mean_rejects_a_ring_and_keeps_a_level():
    # independent reference: a 26 N ring at 1.47 Hz (not a whole number of cycles in the
    # window, where both means would be exact) on a 10 N level, 1 kHz over 8 s, at several
    # phases. The Hann window's transform bounds what is left: 26 / (pi fT ((fT)^2 - 1)),
    # 5.1 mN at fT = 11.76; a plain mean leaves up to 26 / (pi fT) = 0.70 N and at one of
    # these phases leaves more than 10 times the bound. A ramp's level is its value at the
    # window's middle, as with the plain mean.
    t = np.arange(8000) * 1e-3
    ft = 1.47 * 8.0
    bound = 26.0 / (math.pi * ft * (ft ** 2 - 1.0))
    plain = []
    for phase in np.linspace(0.0, math.pi, 7):
        x = 10.0 + 26.0 * np.sin(2 * math.pi * 1.47 * t + phase)
        assert abs(window_mean(x) - 10.0) <= bound
        plain.append(abs(np.mean(x) - 10.0))
    assert max(plain) > 10 * bound
    assert window_mean(3.0 + 2.0 * t) == pytest.approx(3.0 + 2.0 * t.mean(), rel=1e-12)


def test_line_fit_bounds_match_textbook():
    # Fit of y = 2x + 1 plus known residuals: slope interval from
    # t_{0.975, n-2} s / sqrt(Sxx) computed by hand.
    x = [0.0, 1.0, 2.0, 3.0]
    y = [1.1, 2.9, 5.1, 6.9]
    fit = fit_line(x, y)
    # residuals of the OLS line (slope 1.96, intercept 1.06): 0.04, -0.12, 0.12, -0.04
    s = math.sqrt((0.04**2 + 0.12**2 + 0.12**2 + 0.04**2) / 2)
    t = 4.302652729911275  # t_{0.975, 2}
    assert fit.slope.value == pytest.approx(1.96, rel=1e-12)
    assert fit.intercept.value == pytest.approx(1.06, rel=1e-12)
    assert fit.slope.half_width == pytest.approx(t * s / math.sqrt(5.0), rel=1e-9)


def _felt(mass, damping, coulomb):
    """Felt dynamics of x with these values (intervals +-1 %; the check uses the values)."""
    def est(v):
        return Estimate(v, 0.99 * v, 1.01 * v)
    return FeltDynamics("x", *([None] * 4), LineFit(est(damping), est(coulomb), 0.0, 12, 0.95),
                        LineFit(est(mass), est(0.0), 0.0, 4, 0.95))


def test_check_felt_bounds_are_eq28_over_table_i():
    # Hand-computed from Tables I, III, IV on x with eq. (28), felt = desired + real - nominal:
    # mass 18 + 36.5 - 33 = 21.5 kg (Table V), +-5 %: 20.425 .. 22.575; damping at Table I's
    # 95 % ends 1.5 + (1.379 .. 2.325) - 1.3795 = 1.4995 .. 2.4455 N s/m; Coulomb
    # 5 + (26.306 .. 27.434) - 26.3055 = 5.0005 .. 6.1285 N. Tolerance 1e-12: sums of the
    # printed decimals, exact up to their binary rounding.
    checks = check_felt(_felt(22.5, 2.0, 5.5), TABLE_I, TABLE_III.x, TABLE_IV.x)
    for name, expected, lo, hi in (("mass", 21.5, 20.425, 22.575), ("damping", 1.9725, 1.4995, 2.4455),
                                   ("coulomb", 5.5645, 5.0005, 6.1285)):
        c = checks[name]
        assert (c.expected, c.bound_lower, c.bound_upper) == pytest.approx((expected, lo, hi), abs=1e-12)
        assert c.passed, name
    # just outside each bound: 22.6 kg > 22.575, 2.45 > 2.4455, 5.0 < 5.0005
    outside = check_felt(_felt(22.6, 2.45, 5.0), TABLE_I, TABLE_III.x, TABLE_IV.x)
    assert not any(c.passed for c in outside.values())
    row = checks["mass"].as_dict()
    assert (row["measured"], row["ci95_lower"], row["ci95_upper"]) == (22.5, 0.99 * 22.5, 1.01 * 22.5)


def test_felt_walk_least_duration_is_one_cycle_of_the_walk():
    # felt_walk_profile: 1 s to the low speed, then per acceleration a (0.1, 0.2, 0.3 m/s^2 on x)
    # two 2 s holds and two ramps of (0.7 - 0.1) / a s: 1 + 3 x 4 + 2 x 0.6 x (10 + 5 + 10/3) = 35 s
    assert felt_walk_least_duration("x") == pytest.approx(35.0, abs=1e-9)
