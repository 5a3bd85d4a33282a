"""Bristle stiffness and breakaway from a slow force ramp, on bases the procedure has not seen.

The true values are the simulated base's own (LuGre plant, ropod.plant.presliding);
the procedure sees only encoder readings and its own force (the protocol).
"""

import math

import numpy as np
import pytest

from ropod.identify.common import IdentificationError
from ropod.identify.presliding import MIN_COUNTS, RampConfig, fit_presliding, measure_presliding
from ropod.params import AxisParams, ParameterError, RobotParams
from ropod.plant.decoupled import FrictionCurve
from ropod.plant.presliding import Bristles
from ropod.plant.sensors import DEFAULT_RESOLUTION, Encoders
from ropod.sim.base import SimulatedBase

# an unseen base: heavier, stickier than Table I, with a Stribeck peak on x and y
UNSEEN = RobotParams(AxisParams(48.0, 2.4, 31.0), AxisParams(48.0, 1.6, 29.5), AxisParams(0.95, 0.15, 5.3))


def base_with(axis, stiffness, ratio, static, noise=0.0):
    ax = UNSEEN.axis(axis)
    curve = FrictionCurve(static=static, bristles=Bristles.with_damping_ratio(stiffness, ratio, ax.mass))
    return SimulatedBase(UNSEEN, {axis: curve}, encoders=Encoders(noise_std=noise, seed=11))


# Tolerances. The fit neglects the bristle damping force sigma1 dz/dt of the ramp: with
# dz/dt = rate / (sigma0 (1 - F/F_b)) it is at most 2 zeta rate sqrt(m / sigma0) / (1 - WINDOW)
# at the window's end (1.2 N on x here, 4 % of F_b) and 20x less over most of the window, so
# it biases sigma0 and F_b by about a per cent; the quantisation (half a count against the
# 20-70 counts of pre-sliding, averaged over thousands of samples) adds less. Hence 3 % on
# sigma0 and 1.5 % on F_b.
CASES = [
    ("x", 4.3e4, 0.4, 35.0, 0.0),
    ("y", 7.0e4, 0.15, None, 0.5 * DEFAULT_RESOLUTION[1]),   # half a count of noise
    ("phi", 2.2e3, 0.8, 5.8, 0.0),
]


@pytest.mark.parametrize("axis,stiffness,ratio,static,noise", CASES)
def test_recovers_stiffness_and_breakaway(axis, stiffness, ratio, static, noise):
    i = "x y phi".split().index(axis)
    resolution = DEFAULT_RESOLUTION[i]
    rate = 0.4 if axis == "phi" else 2.0  # slow: ~15 s to breakaway on every axis
    travel = 50 * resolution
    fit = measure_presliding(base_with(axis, stiffness, ratio, static, noise), axis, resolution,
                             RampConfig(rate=rate, max_force=3 * UNSEEN.axis(axis).coulomb, travel=travel),
                             direction=-1 if axis == "y" else 1)
    breakaway = static if static is not None else UNSEEN.axis(axis).coulomb  # g(0), the static level
    assert fit.resolved and fit.counts > MIN_COUNTS
    assert fit.stiffness == pytest.approx(stiffness, rel=0.03)
    assert fit.breakaway == pytest.approx(breakaway, rel=0.015)


def test_sub_count_stiffness_is_a_lower_bound():
    """1.5e6 N/m puts 31 N at 0.45 count: not resolvable; the bound must not exceed the truth."""
    fit = measure_presliding(base_with("x", 1.5e6, 0.5, None), "x", DEFAULT_RESOLUTION[0],
                             RampConfig(travel=50 * DEFAULT_RESOLUTION[0]))
    assert not fit.resolved
    assert fit.stiffness <= 1.5e6
    assert fit.stiffness == pytest.approx(3 * fit.breakaway / (MIN_COUNTS * DEFAULT_RESOLUTION[0]))
    # breakaway: the force at detection, above the static level 31 N by at most the sliding
    # mass's overshoot over the travel, (6 M travel rate^2)^(1/3) = 1.38 N
    overshoot = (6 * 48.0 * 50 * DEFAULT_RESOLUTION[0] * 2.0 ** 2) ** (1 / 3)
    assert 31.0 <= fit.breakaway <= 31.0 + overshoot


def test_closed_form_samples_are_fitted_exactly():
    """(P1) evaluated at known parameters, unquantised, is fitted to rounding of the grid."""
    force = np.linspace(0.0, 30.0, 3000)
    fb, sigma0 = 30.5, 6.0e4
    disp = -(fb / sigma0) * np.log1p(-force / fb)
    fit = fit_presliding(force, disp, resolution=4.6e-5)
    assert fit.breakaway == pytest.approx(fb, rel=1e-4)
    assert fit.stiffness == pytest.approx(sigma0, rel=1e-3)


def test_blocked_axis_fails_named_and_stops():
    base = base_with("x", 1e5, 0.5, None)
    base.block("x")
    with pytest.raises(IdentificationError, match="force limit"):
        measure_presliding(base, "x", DEFAULT_RESOLUTION[0], RampConfig(max_force=40.0))
    assert not base.enabled and not base.applied_force.any()


def test_bad_input_is_named():
    with pytest.raises(ParameterError, match="rate"):
        RampConfig(rate=0.0)
    with pytest.raises(ParameterError, match="direction"):
        measure_presliding(base_with("x", 1e5, 0.5, None), "x", 4.6e-5, direction=2)
    with pytest.raises(ParameterError, match="finite"):
        fit_presliding(np.full(20, math.nan), np.zeros(20), 4.6e-5)
