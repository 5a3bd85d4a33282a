"""Safety and actuation (Section IX, II-B): speed fade, acceleration limit, wheel limits."""

import math

import numpy as np
import pytest
from conftest import DT

from ropod.control.allocation import MAX_WHEEL_FORCE, MAX_WHEEL_POWER
from ropod.control.assist import fade
from ropod.control import CompliantController, ControllerConfig
from ropod.kinematics import OmniGeometry
from ropod.sim import operator as op
from ropod.sim.closed_loop import simulate

NO_LIMITS = dict(geometry=None, accel_limit=None, yaw_accel_limit=None)


def steady_aid(config, velocity, n=8000):
    """Controller output after n periods of ideal constant-velocity encoder positions."""
    c = CompliantController(config)
    c.activate()
    for k in range(n):
        out = c.update(k * DT, np.asarray(velocity) * k * DT)
    return out.copy(), c


@pytest.mark.parametrize("speed", np.linspace(0.0, 1.5, 31)[1:])
def test_aid_follows_the_half_cosine(speed):
    # Issue acceptance: aid within 1 % of full aid of alpha(v) x full aid. With
    # the desired parameters moved linearly (control/assist.py), eq. (4) makes
    # this exact in steady state: measured error ~1e-13. 8 s = 50 tau_Q.
    faded_out, _ = steady_aid(ControllerConfig(**NO_LIMITS), [speed, 0, 0])
    full, _ = steady_aid(ControllerConfig(**NO_LIMITS, speed_fade=None), [speed, 0, 0])
    alpha = fade(speed, 0.75, 1.25)
    assert abs(faded_out[0] - alpha * full[0]) <= 0.01 * abs(full[0])
    if speed >= 1.25:
        assert faded_out[0] == 0.0  # no aid at all above the upper limit


def test_fade_is_continuous_at_both_limits():
    # the half cosine meets 1 and 0 with zero slope: |alpha(v_lim +- e) - alpha(v_lim)| ~ (pi e / 0.5)^2 / 4
    for v, level in ((0.75, 1.0), (1.25, 0.0)):
        for e in (1e-3, 1e-6):
            assert abs(fade(v + e, 0.75, 1.25) - level) <= (math.pi * e / 0.5) ** 2 / 4 + 1e-15
            assert abs(fade(v - e, 0.75, 1.25) - level) <= (math.pi * e / 0.5) ** 2 / 4 + 1e-15


@pytest.mark.parametrize("heading", np.radians([0.0, 30.0, 45.0, 90.0, 135.0, 200.0]))
def test_fade_does_not_depend_on_heading(heading):
    # planar speed = |(vx, vy)|: the same 1.0 m/s in any direction fades by alpha(1.0) = 0.5
    v = 1.0 * np.array([math.cos(heading), math.sin(heading), 0.0])
    _, c = steady_aid(ControllerConfig(**NO_LIMITS), v)
    np.testing.assert_allclose(c.aid_factor[:2], 0.5, atol=1e-9)


def test_acceleration_limit_caps_the_observed_acceleration():
    # Issue acceptance: the observed push never implies an acceleration above the
    # limit. Encoder positions of a 2 m/s^2 acceleration along 30 degrees: the
    # observer's raw acceleration reaches ~2, the one it uses stays <= 0.5 in norm.
    c = CompliantController(ControllerConfig(geometry=None))
    c.activate()
    direction = np.array([math.cos(0.5), math.sin(0.5), 0.0])
    used = []
    for k in range(3000):
        t = k * DT
        c.update(t, direction * 0.5 * 2.0 * t * t)
        used.append(np.hypot(*c.state["acc_used"][:2]))
    assert np.hypot(*c.state["acc"][:2]) > 1.9
    assert max(used) <= 0.5 * (1 + 1e-12)
    np.testing.assert_allclose(c.state["acc_used"][:2] / np.linalg.norm(c.state["acc_used"][:2]),
                               direction[:2], atol=1e-9)  # direction kept


def test_abrupt_push_limited_steady_motion_untouched(real):
    # Fig. 15: an abrupt strong push, then constant speed. During the push the aid is
    # below what it would be without the limit; in steady motion they agree to < 1 %.
    hand = op.Operator(target_velocity=op.piecewise("x", [0.5, 0.7, 6.0], [0.0, 0.8, 0.8]),
                       kp=(1500.0, 400.0, 8.0), max_force=(250.0, 150.0, 30.0))
    r = simulate(real, hand, 6.0, ControllerConfig(geometry=None))
    push = (r.timepts > 0.5) & (r.timepts < 0.9)
    assert np.max(r.force_unlimited[push, 0] - r.force[push, 0]) > 5.0  # the limit bites
    steady = r.timepts > 4.0
    assert np.all(np.abs(r.force[steady, 0] - r.force_unlimited[steady, 0])
                  <= 0.01 * np.abs(r.force_unlimited[steady, 0]))


@pytest.mark.parametrize("fade_and_accel", [True, False])
def test_wheels_never_exceed_force_or_power_limits(real, fade_and_accel):
    # Issue acceptance: seeded randomised pushes up to 500 N (and twists up to
    # 100 N m) in all directions: no wheel force above 103 N, no wheel power
    # above 150 W, at any sample. Rim speeds from the true velocity. With the
    # fade and acceleration limit on, the aid itself stays small; without them
    # the aid ((k-1) x 500 N) must be cut by the wheel limits.
    extra = {} if fade_and_accel else dict(speed_fade=None, yaw_rate_fade=None, sustain=None, accel_limit=None,
                                              yaw_accel_limit=None)
    rng = np.random.default_rng(5)
    g = OmniGeometry()
    worst_force = worst_power = 0.0
    for trial in range(40):
        f = rng.uniform(50.0, 500.0)
        angle = rng.uniform(0.0, 2 * math.pi)
        torque = rng.uniform(-100.0, 100.0)
        steps = [op.step("x", f * math.cos(angle), 0.2, 1.2), op.step("y", f * math.sin(angle), 0.2, 1.2),
                 op.step("phi", torque, 0.2, 0.6)]
        push = lambda t, steps=steps: sum(s(t) for s in steps)  # noqa: E731
        r = simulate(real, op.free_push(push), 3.0, ControllerConfig(max_speed=(20.0, 20.0, 60.0), **extra))
        rim = r.velocity @ g.twist_to_rim.T
        worst_force = max(worst_force, np.abs(r.wheel_force).max())
        worst_power = max(worst_power, np.abs(r.wheel_force * rim).max())
        # the applied wrench is what the wheels produce
        np.testing.assert_allclose(r.wheel_force @ g.force_to_wrench.T, r.force, atol=1e-9)
    assert worst_force <= MAX_WHEEL_FORCE * (1 + 1e-12)
    # the kernel judges power on a rim speed predicted 1.5 periods ahead, so the
    # plant's true speed during the period never makes it exceed the rating
    assert worst_power <= MAX_WHEEL_POWER * (1 + 1e-12)
    if not fade_and_accel:
        # the sweep really saturated (measured 100.5 N: the 150 W rating binds first in most trials)
        assert worst_force > 0.95 * MAX_WHEEL_FORCE


def test_wheel_forces_zero_in_safe_state():
    c = CompliantController(ControllerConfig())
    c.activate()
    for k in range(100):
        c.update(k * DT, [0.001 * k, 0, 0])
    assert np.any(c.wheel_forces != 0.0)
    c.update(0.1, [np.nan, 0, 0])
    assert np.all(c.wheel_forces == 0.0) and c.in_safe_state


def _wheel_extremes(r):
    rim = r.velocity @ OmniGeometry().twist_to_rim.T
    return np.abs(r.wheel_force).max(), np.abs(r.wheel_force * rim).max()


def test_wheel_limits_hold_in_every_closed_loop_scenario(real):
    # Issue acceptance: over every scenario of the suite (test_sim's pushes on each
    # axis, Figs. 14 and 15) the wheels stay within 103 N and 150 W with the default
    # controller (safety on); the wheel forces are recorded every period.
    from test_sim import PUSH, SCENARIOS

    from ropod.report.safety import fig14_response, fig15_response
    responses = [simulate(real, make(axis, *PUSH[axis]), 20.0) for make in SCENARIOS.values() for axis in PUSH]
    responses += [fig14_response(), fig15_response()]
    for r in responses:
        f, p = _wheel_extremes(r)
        assert f <= MAX_WHEEL_FORCE * (1 + 1e-12) and p <= MAX_WHEEL_POWER * (1 + 1e-12)
