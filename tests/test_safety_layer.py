"""One safety layer for every law: each law x each feature, and the default config carries it.

The laws return a wrench (control/step.py ``law_wrench``); the layer around
them fades the aid (Section IX-A: planar speed and the sustain rule on x and y, yaw
rate on every axis),
limits the acceleration the observer uses (IX-B), scales the wrench to the wheel
limits (direction kept) and enters the safe state on a fault. Each test below
runs every law through one feature and asserts the feature acts.
"""

import dataclasses
import math

import numpy as np
import pytest
from conftest import DT

from ropod.config import load_config
from ropod.control.allocation import MAX_WHEEL_FORCE, MAX_WHEEL_POWER
from ropod.control import CompliantController, ControllerConfig, Fault
from ropod.kinematics import OmniGeometry
from ropod.sim import operator as op
from ropod.params import TABLE_I, TABLE_III, TABLE_IV
from ropod.sim.closed_loop import simulate

LAWS = ("impedance", "admittance", "force-feedback")
HEADING = math.radians(30.0)  # off-axis: the planar features act on the norm, not per axis


def _walk_off_axis(speed, accel=0.5, hold=3.0, start=0.5):
    """A hand that walks the base to ``speed`` along HEADING (both planar axes at once)."""
    c, s = math.cos(HEADING), math.sin(HEADING)
    t_acc = speed / accel
    times = [start, start + t_acc, start + t_acc + hold]

    def target(t):
        v = np.interp(t, times, [0.0, speed, speed])
        return np.column_stack([c * v, s * v, np.zeros_like(v)])
    return op.Operator(target_velocity=target, kp=(600.0, 600.0, 8.0)), times[-1]


@pytest.mark.parametrize("law", LAWS)
def test_speed_fade_gives_no_aid_above_the_upper_speed(real, law):
    # Issue acceptance (the new user's report: the admittance base aided at 1.80 m/s):
    # a hand walks the base to 1.8 m/s along 30 deg. Wherever the controller's planar
    # speed is above the fade's upper end (1.25 m/s) the aid factor of x and y is 0 and
    # their force exactly zero; while the hand holds 1.8 m/s it is zero throughout (yaw
    # has its own fade, of the yaw rate; here the base does not turn).
    hand, end = _walk_off_axis(1.8)
    config = ControllerConfig(law=law, accel_limit=None)
    assert config.speed_fade == (0.75, 1.25)
    r = simulate(real, hand, end, config)
    speed = np.hypot(r.velocity[:, 0], r.velocity[:, 1])
    holding = r.timepts > end - 2.0
    assert np.all(speed[holding] > 1.7)  # the hand does walk it at 1.8 m/s
    assert np.all(r.force[holding, :2] == 0.0) and np.all(r.aid_factor[holding, :2] == 0.0)
    assert np.all(r.force[r.aid_factor[:, 0] == 0.0, :2] == 0.0)
    # below the fade the law does aid (the feature is a fade, not an off switch)
    slow = (speed > 0.3) & (speed < 0.7)
    assert np.max(np.abs(r.force[slow, :2])) > 1.0


@pytest.mark.parametrize("law", LAWS)
def test_yaw_rate_fade_gives_no_aid_above_the_upper_rate(law):
    # ideal encoder positions of a base turning at 1.2 rad/s (above the yaw-rate fade's
    # upper end, 1.0 rad/s) while translating slowly: no aid on any axis
    c = CompliantController(ControllerConfig(law=law))
    c.activate()
    twist = np.array([0.2, 0.1, 1.2])
    for k in range(3000):
        out = c.update(k * DT, twist * k * DT)
    assert np.all(out == 0.0) and np.all(c.aid_factor == 0.0)


@pytest.mark.parametrize("law", LAWS)
def test_acceleration_limit_caps_what_the_law_is_given(law):
    # encoder positions of 2 m/s^2 along 30 deg and 5 rad/s^2 of yaw: the observer's raw
    # accelerations exceed the limits (0.5 m/s^2 planar norm, 1.5 rad/s^2), the ones the
    # law's estimated push is built from never do (to rounding, 1e-12 relative)
    c = CompliantController(ControllerConfig(law=law, geometry=None))
    c.activate()
    accel = np.array([2.0 * math.cos(HEADING), 2.0 * math.sin(HEADING), 5.0])
    planar, yaw = [], []
    for k in range(1500):
        t = k * DT
        c.update(t, 0.5 * accel * t * t)
        planar.append(np.hypot(*c.state["acc_used"][:2]))
        yaw.append(abs(c.state["acc_used"][2]))
    assert np.hypot(*c.state["acc"][:2]) > 1.0 and abs(c.state["acc"][2]) > 2.0
    assert max(planar) <= 0.5 * (1 + 1e-12) and max(yaw) <= 1.5 * (1 + 1e-12)


@pytest.mark.parametrize("law", LAWS)
def test_wheels_within_force_and_power_limits(real, law):
    # seeded pushes of 100-500 N in any direction and twists up to 80 N m, safety features
    # off so that the aid itself is large: no wheel above 103 N or 150 W at any sample
    # (power on the true rim speed; the kernel judges it 1.5 periods ahead), and the
    # wheel forces reproduce the applied wrench (direction kept, to 1e-9 N)
    rng = np.random.default_rng(11)
    g = OmniGeometry()
    worst_force = worst_power = 0.0
    for _ in range(6):
        f, angle, torque = rng.uniform(100.0, 500.0), rng.uniform(0.0, 2 * math.pi), rng.uniform(-80.0, 80.0)
        steps = [op.step("x", f * math.cos(angle), 0.2, 1.0), op.step("y", f * math.sin(angle), 0.2, 1.0),
                 op.step("phi", torque, 0.2, 0.5)]
        push = lambda t, steps=steps: sum(s(t) for s in steps)  # noqa: E731
        config = ControllerConfig(law=law, max_speed=(20.0, 20.0, 60.0), speed_fade=None, yaw_rate_fade=None,
                                  sustain=None, accel_limit=None, yaw_accel_limit=None)
        r = simulate(real, op.free_push(push), 2.0, config)
        rim = r.velocity @ g.twist_to_rim.T
        worst_force = max(worst_force, np.abs(r.wheel_force).max())
        worst_power = max(worst_power, np.abs(r.wheel_force * rim).max())
        np.testing.assert_allclose(r.wheel_force @ g.force_to_wrench.T, r.force, atol=1e-9)
    assert worst_force <= MAX_WHEEL_FORCE * (1 + 1e-12)
    assert worst_power <= MAX_WHEEL_POWER * (1 + 1e-12)
    assert worst_force > 0.9 * MAX_WHEEL_FORCE  # the limit was reached, so it acted


FAULTS = [
    (Fault.POSITION_NONFINITE, lambda t, p: (t, [np.nan, p[1], p[2]])),
    (Fault.TIME_NONFINITE, lambda t, p: (np.inf, p)),
    (Fault.TIME_NOT_INCREASING, lambda t, p: (t - DT, p)),
    (Fault.STALE, lambda t, p: (t + 10 * DT, p)),
    (Fault.ENCODER_JUMP, lambda t, p: (t + DT, p + [0.1, 0.0, 0.0])),
]


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("fault,make", FAULTS)
def test_every_fault_gives_the_safe_state(law, fault, make):
    # a person walks the base at 0.3 m/s along 30 deg, turning at 0.2 rad/s (the aid
    # acts), then one bad sample: zero wrench, zero wheel forces, the fault latched
    c = CompliantController(ControllerConfig(law=law))
    c.activate()
    twist = np.array([0.3 * math.cos(HEADING), 0.3 * math.sin(HEADING), 0.2])
    n = 2000
    for k in range(n):
        out = c.update(k * DT, twist * k * DT)
    assert np.any(out != 0.0)
    t, p = n * DT, twist * n * DT
    out = c.update(*make(t, p))
    assert np.all(out == 0.0) and np.all(c.wheel_forces == 0.0)
    assert c.fault == fault and c.in_safe_state
    assert np.all(c.update(t + 5 * DT, p + twist * 5 * DT) == 0.0) and c.fault == fault


DEFAULT_TOML = """\
# the configuration file of the module docstring of ropod.config, every field at its default
law = "{law}"
dt = 0.001
force_gain = 1.0
velocity_cutoff_hz = 20.0
compliant_axes = ["x", "y", "phi"]
friction_deadband = [0.01, 0.01, 0.05]
max_speed = [5.0, 5.0, 15.0]
max_dt = 0.005
[observer]
bandwidth_hz = 1.0
order = 1
"""


@pytest.mark.parametrize("law", LAWS)
def test_default_config_file_carries_the_fades_for_every_law(tmp_path, law):
    # Issue acceptance: the config path that builds the admittance controller used to
    # drop the fade. The default TOML, one file per law: the fades and the sustain rule
    # read back from the built controller's config and from its kernel parameters.
    path = tmp_path / f"{law}.toml"
    path.write_text(DEFAULT_TOML.format(law=law))
    config, _ = load_config(path)
    assert config.law == law
    assert config.speed_fade == (0.75, 1.25)
    assert config.yaw_rate_fade == ControllerConfig().yaw_rate_fade
    assert config.sustain == ControllerConfig().sustain and config.sustain is not None
    assert config.accel_limit == 0.5 and config.yaw_accel_limit == 1.5
    # read the fade back from what the controller does: at 1.0 m/s planar (half way
    # through the half cosine) the aid factor of x and y is alpha(1.0) = 0.5, yaw keeps 1.
    # (Ideal encoder positions move the base with nobody pushing: the sustain rule, which
    # judges exactly that, is left out here so that the factor is the fade's alone.)
    c = CompliantController(dataclasses.replace(config, sustain=None))
    c.activate()
    v = np.array([math.cos(HEADING), math.sin(HEADING), 0.0])
    for k in range(3000):
        c.update(k * DT, v * k * DT)
    np.testing.assert_allclose(c.aid_factor, [0.5, 0.5, 1.0], atol=1e-6)


# --- above the acceleration limit the aid stays what it was at the limit, every law -------------
# Section IX-B: "accelerating faster than this limit is still possible, however this additional
# force has to be provided entirely by the user". A constant 60 N push along x and along y (a
# scripted force, so no hand loop rings: a PI hand around the admittance base rings at 2-3 Hz,
# docs/safety.md) accelerates the Table I base, once with the 0.5 m/s^2 limit and once without.
# With the observer settled (Q = 1) the push is M_felt a + c(v) without the limit (M_felt of
# eq. (19) for impedance and admittance with its position loop tracking, (26) for force feedback;
# c(v) the felt damping and friction), and with the aid frozen at its value at the limit,
# (M_r - M_felt) a_lim, it is M_r a - (M_r - M_felt) a_lim + c(v). The same push at the same
# speed v gives the acceleration with the limit from the one without:
#     a_lim_run(v) = (M_felt a_free(v) + (M_r - M_felt) a_lim) / M_r.
# (Along 30 deg the decoupled base's per-axis friction meets the twist-direction friction
# compensation, which differs between the two runs' velocity directions: 0.03 m/s^2, not the
# limit's doing; hence the two axes.)
A_LIM, PUSH, DURATION = 0.5, 60.0, 3.0
HEADINGS = {"x": 0.0, "y": math.pi / 2}
SPEEDS = (2.0, 2.5)  # m/s along the push, reached after 1.3-2.2 s: the 1 Hz observer has settled


def felt_mass(law: str) -> float:
    real, nominal, desired = TABLE_I.value.x.mass, TABLE_III.x.mass, TABLE_IV.x.mass  # x and y alike
    if law == "force-feedback":
        k = ControllerConfig().force_gain
        return (real - k * nominal + k * real) / (k + 1.0)  # (26)
    return real - nominal + desired  # (19)


def acceleration_at_speeds(law: str, limit, heading: float) -> np.ndarray:
    c, s = math.cos(heading), math.sin(heading)
    push = op.free_push(lambda t: np.outer(np.ones_like(t), [PUSH * c, PUSH * s, 0.0]), "constant push")
    r = simulate(TABLE_I.value, push, DURATION, ControllerConfig(law=law, accel_limit=limit, speed_fade=None))
    speed = r.velocity[:, 0] * c + r.velocity[:, 1] * s
    out = []
    for v in SPEEDS:  # the slope of the speed over the 0.2 s around the time it passes v
        k = int(np.argmax(speed >= v))
        m = slice(k - 100, k + 100)
        out.append(np.polyfit(r.timepts[m], speed[m], 1)[0])
    return np.array(out)


@pytest.mark.parametrize("axis", sorted(HEADINGS))
@pytest.mark.parametrize("law", LAWS)
def test_above_the_limit_the_aid_stays_what_it_was_at_the_limit(law, axis):
    m_real, m_felt = TABLE_I.value.x.mass, felt_mass(law)
    a_free = acceleration_at_speeds(law, None, HEADINGS[axis])
    a_limited = acceleration_at_speeds(law, A_LIM, HEADINGS[axis])
    assert np.all(a_free > 2 * A_LIM)  # the push is well above the limit
    expected = (m_felt * a_free + (m_real - m_felt) * A_LIM) / m_real
    # 0.01 m/s^2: the 1 Hz observer lags the terms that ramp with the speed (D_n (a_free - a_lim) / g
    # = 1.4 x 0.8 / 6.3 = 0.18 N, 0.005 m/s^2 on 36.5 kg; measured 0.003-0.006); its start has
    # decayed to e^(-2 pi 1.3) = 3e-4. A reference model blind to the hidden push gives
    # (M_felt a_free + M_n a_lim) / (M_r + M_d), 0.36 m/s^2 lower
    np.testing.assert_allclose(a_limited, expected, atol=0.01)
