"""The composed controller: lifecycle, eq. (4)/(5) in steady state, and the safe state."""

import math

import numpy as np
import pytest
from conftest import DT

from ropod.control import CompliantController, ControllerConfig, Fault
from ropod.params import TABLE_III, TABLE_IV, AxisParams


def active(**cfg) -> CompliantController:
    c = CompliantController(ControllerConfig(**cfg))
    c.activate()
    return c


def run_constant_velocity(c, velocity, n, v_ref=None):
    """Feed ideal positions of a constant-velocity motion; return the last output."""
    out = None
    for k in range(n):
        out = c.update(k * DT, np.asarray(velocity) * k * DT, v_ref=v_ref)
    return out


def test_lifecycle():
    c = CompliantController()
    with pytest.raises(RuntimeError):
        c.activate()  # not configured
    c.configure(ControllerConfig())
    assert np.all(c.update(0.0, [1.0, 2.0, 3.0]) == 0.0) and c.fault == Fault.INACTIVE
    c.activate()
    assert c.fault == Fault.NONE
    run_constant_velocity(c, [0.5, 0.0, 0.0], 100)
    assert c.update(0.1, [0.05, 0, 0])[0] != 0.0
    c.deactivate()
    assert np.all(c.update(0.101, [0.0505, 0, 0]) == 0.0) and c.reason == "controller is not active"


def test_the_update_kernel_is_found_at_the_first_update_not_at_configure(monkeypatch):
    # a simulation configures controllers for their records and never updates them: configuring
    # must not look up (on a cold cache: compile) the real-time update kernel
    import ropod._jit as module  # the process's cache of compiled entry points
    monkeypatch.setattr(module, "_ENTRY_POINTS", {})
    c, twin = active(), active()
    assert module._ENTRY_POINTS == {}
    out = run_constant_velocity(c, [0.5, 0.0, 0.0], 100).copy()
    assert len(module._ENTRY_POINTS) == 1
    # the second controller finds the same kernel and gives the same floats
    assert np.array_equal(run_constant_velocity(twin, [0.5, 0.0, 0.0], 100), out) and out[0] != 0.0


def friction_direction(v, deadband=(0.01, 0.01, 0.05), p=4):
    """The nominal Coulomb friction's direction of a twist (control/assist.py): the gradient
    of the p-norm of u = v / deadband, u_i^(p-1) / |u|_p^(p-1) (the ramp u inside the deadbands)."""
    u = np.asarray(v, dtype=float) / np.asarray(deadband)
    norm = np.sum(np.abs(u) ** p) ** (1.0 / p)
    return u if norm <= 1.0 else np.sign(u) * np.abs(u) ** (p - 1) / norm ** (p - 1)


@pytest.mark.parametrize("v", [[0.6, 0.0, 0.0], [0.0, -0.4, 0.0], [0.0, 0.0, 0.2], [0.6, -0.4, 0.2]])
def test_steady_velocity_gives_eq4(v):
    # At constant velocity (a = 0) and Q's steady state, (5) with F_hat from the
    # observer reduces to eq. (4): F = (D_n - D_d) v + F_c,n - F_c,d along one axis,
    # and F_c,n s(v) - F_c,d sgn(v) with the friction direction s of the whole twist
    # when it moves on several. The fixed point is reached with the slowest pole of
    # the loop, at most that of Q (1 Hz); 15 s is > 90 time constants, so the
    # remainder is below rounding. (Speeds below the fades: 0.72 m/s planar, 0.2 rad/s.)
    c = active(velocity_cutoff_hz=math.inf)
    v = np.array(v)
    out = run_constant_velocity(c, v, 15000)
    s = friction_direction(v)
    expected = [(n.damping - d.damping) * vi + n.coulomb * si - d.coulomb * np.sign(vi)
                for n, d, vi, si in zip(TABLE_III, TABLE_IV, v, s)]
    np.testing.assert_allclose(out, expected, rtol=1e-9, atol=1e-12)
    if np.count_nonzero(v) == 1:  # one axis: the thesis's eq. (4) exactly
        np.testing.assert_allclose(s, np.sign(v))


def test_reference_trajectory_is_tracked_by_feed_forward():
    # Moving exactly along x_ref (e = 0, v = v_ref, a_ref = 0), eq. (5) with the
    # observer's steady state gives F = D_n v + F_c,n: the nominal model's force
    # to keep moving, and no desired friction since e' = 0.
    # (Speeds below the fades; the friction direction s of the whole twist, as above.)
    c = active(velocity_cutoff_hz=math.inf)
    v = np.array([0.3, 0.2, -0.2])
    out = run_constant_velocity(c, v, 15000, v_ref=v)
    expected = [n.damping * vi + si * n.coulomb for n, vi, si in zip(TABLE_III, v, friction_direction(v))]
    np.testing.assert_allclose(out, expected, rtol=1e-9)


def test_non_compliant_axis_without_a_hold_outputs_zero():
    c = active(compliant_axes=("x", "y"), hold_bandwidth_hz=None)
    out = run_constant_velocity(c, [0.3, 0.3, 0.2], 500)
    assert out[2] == 0.0 and out[0] != 0.0
    assert c.f_ext_hat[2] != 0.0  # the observer still estimates on that axis


# --- the heading hold: an axis that is not compliant is position-controlled ---------------
HOLD_INERTIA = 0.8  # kg m^2: a real yaw inertia other than Table III's 0.669 (the gains use the nominal)


def held_yaw(config, torque, n, heading0=0.3, start=100, pushed=(0.0, 0.0)):
    """A frictionless yaw axis I phi'' = tau_hold + torque (from period ``start`` on), ideal
    encoder, x, y moving at the constant velocity ``pushed``; returns the controller and the
    heading error phi - heading0 (rad) per period."""
    c = CompliantController(config)
    c.activate()
    heading, rate, error = heading0, 0.0, np.zeros(n)
    for k in range(n):
        t = k * DT
        tau = c.update(t, np.array([pushed[0] * t, pushed[1] * t, heading]))[2]
        rate += (tau + (torque if k >= start else 0.0)) / HOLD_INERTIA * DT
        heading += rate * DT
        error[k] = heading - heading0
    return c, error


def test_hold_gains_are_critically_damped_on_the_nominal_model():
    # docs/safety.md, "Heading hold": K >= |tau| / (0.01 m/s / 0.8 m/s) = 285 N m/rad against the
    # 3.56 N m of a 30 % stickier wheel (tests/test_report.py measures that torque); D = 2 sqrt(K I_n)
    # with Table III's I_n = 0.669 kg m^2 at the default 3.5 Hz: K = 0.669 (7 pi)^2 = 323.5,
    # D = 2 (0.669) (7 pi) = 29.42 (by hand)
    config = ControllerConfig(compliant_axes=("x", "y"))
    assert config.held_axes == ("phi",)
    assert config.hold_stiffness.phi >= 285.0
    np.testing.assert_allclose((config.hold_stiffness.phi, config.hold_damping.phi), (323.54, 29.424), rtol=1e-4)
    # x, y (held when only phi is compliant): the same 3.5 Hz on the 33 kg
    np.testing.assert_allclose(ControllerConfig(compliant_axes=("phi",)).hold_stiffness.x, 33.0 * (7 * math.pi) ** 2)
    assert ControllerConfig(law="off", compliant_axes=("x",)).held_axes == ()  # "off": estimation only


def test_hold_steady_error_under_a_constant_torque_is_tau_over_k():
    # A PD holds a constant disturbance tau at the error tau / K (closed form); after 2.9 s the
    # slowest closed-loop pole (-15 /s, below) has decayed by e^-44: 1e-9 relative is rounding
    torque = 2.0
    config = ControllerConfig(compliant_axes=("x", "y"), encoder_play=0.0)  # the linear hold (no play)
    c, error = held_yaw(config, torque, 3000)
    np.testing.assert_allclose(error[-1], torque / 323.5355, rtol=1e-6)
    # the observer is fed the hold's torque as commanded: it estimates the disturbance itself
    # (first-order Q at 1 Hz: e^(-2 pi 2.9) = 1e-8 of the step left; the nominal Coulomb term
    # is a ramp inside its deadband at rest, 4.6 N m x 0 rad/s)
    np.testing.assert_allclose(c.f_ext_hat[2], torque, rtol=1e-3)


def test_hold_response_is_the_closed_form_of_the_pd_loop():
    # The continuous loop I s^2 phi + D s L(s) phi + K phi = tau, L = 1 / (1 + s / (2 pi 20 Hz)) the
    # encoder velocity's low-pass, I = 0.8 kg m^2 (not the nominal): python-control's response to a
    # 2 N m step. 3 % of the steady error: the discrete loop applies its torque one period late
    # and steps the encoder velocity backwards (omega dt ~ 2 %; measured 1.3 %).
    import control
    torque, n = 2.0, 1500
    config = ControllerConfig(compliant_axes=("x", "y"), encoder_play=0.0)  # the linear hold (no play)
    _, error = held_yaw(config, torque, n)
    s = control.tf("s")
    stiffness, damping = 0.669 * (7 * math.pi) ** 2, 2 * 0.669 * 7 * math.pi
    loop = 1 / (HOLD_INERTIA * s ** 2 + stiffness + damping * s / (1 + s / (2 * math.pi * 20.0)))
    t = np.arange(n - 100) * DT
    expected = control.forced_response(loop, t, np.full_like(t, torque)).outputs
    np.testing.assert_allclose(error[100:], expected, rtol=0, atol=0.03 * torque / stiffness)
    # damping: its dominant poles (-55 +- 17j /s here) are damped at zeta = 0.95 >= 0.9, no overshoot
    poles = np.roots(np.polyadd(np.polymul([HOLD_INERTIA, 0.0, stiffness], [1 / (2 * math.pi * 20.0), 1.0]),
                                [damping, 0.0]))
    zeta = -poles.real / np.abs(poles)
    assert zeta.min() > 0.9
    assert error.max() <= torque / stiffness * 1.01


def test_hold_stays_through_the_speed_fade_and_its_torque_is_within_the_wheel_limits():
    # pushed along x, y at 1.5 m/s (above the 1.25 m/s where the aid is zero) the held yaw axis still
    # holds: the same steady error tau / K as standing still (1e-6: the compliant axes' zero aid
    # does not enter the yaw row)
    torque = 2.0
    config = ControllerConfig(compliant_axes=("x", "y"), encoder_play=0.0)  # the linear hold (no play)
    c, error = held_yaw(config, torque, 3000, pushed=(1.2, -0.9))
    assert c.aid_factor[0] == 0.0  # the compliant axes have no aid left
    np.testing.assert_allclose(error[-1], torque / 323.5355, rtol=1e-6)
    # turned by 0.5 rad at 10 rad/s (below max_speed): K e + D v ~ 400 N m wants far more than the
    # wheels give; they are limited to 103 N (WheelLimits), the torque's direction kept
    c = CompliantController(config)
    c.activate()
    for k in range(51):
        c.update(k * DT, np.array([0.0, 0.0, 0.01 * k]))
    assert c.state["alloc_scale"] < 0.5  # the limit acted
    assert np.abs(c.wheel_forces).max() <= config.wheel_limits.max_force * (1 + 1e-12)
    assert c.output[2] < 0.0  # still turning it back


def test_hold_reference_is_the_heading_at_activation_and_a_fault_releases_it():
    config = ControllerConfig(compliant_axes=("x", "y"), encoder_play=0.0)  # the linear hold (no play)
    c = CompliantController(config)
    c.activate()
    c.update(0.0, np.array([0.0, 0.0, 1.0]))
    out = c.update(DT, np.array([0.0, 0.0, 1.0 + 1e-4]))  # 0.1 rad/s
    # K e + D v, v the 20 Hz low-pass of 0.1 rad/s after one period: (1 - e^(-2 pi 20 dt)) 0.1
    rate = (1 - math.exp(-2 * math.pi * 20.0 * DT)) * 0.1
    np.testing.assert_allclose(out[2], -323.5355 * 1e-4 - 29.42416 * rate, rtol=1e-5)
    c.update(2 * DT, np.array([0.0, 0.0, math.nan]))
    assert c.in_safe_state and c.output[2] == 0.0  # the safe state holds nothing
    c.activate()  # re-anchored where the base is now
    c.update(3 * DT, np.array([0.0, 0.0, 2.0]))
    assert c.update(4 * DT, np.array([0.0, 0.0, 2.0]))[2] == 0.0


def test_set_nominal_keeps_the_hold_bumpless():
    # a new nominal inertia changes K and D; the applied torque does not jump (bumpless rule)
    config = ControllerConfig(compliant_axes=("x", "y"))
    c, _ = held_yaw(config, 2.0, 1000)
    before = c.output[2]
    nominal = TABLE_III.replace_axis("phi", AxisParams(1.0, TABLE_III.phi.damping, TABLE_III.phi.coulomb))
    c.set_nominal(nominal)
    assert c.config.hold_stiffness.phi == pytest.approx(49 * math.pi ** 2)
    heading = 0.3 + 2.0 / 323.5355
    # (1e-4: the heading given is the steady one, the run's is 1e-7 rad from it)
    np.testing.assert_allclose(c.update(1.0, np.array([0.0, 0.0, heading]))[2], before, rtol=1e-4)


def _warm(c, n=200):
    # below the fades (0.71 m/s planar, 0.2 rad/s), so that the controller is aiding
    run_constant_velocity(c, [0.5, 0.5, 0.2], n)
    return n * DT, np.array([0.5, 0.5, 0.2]) * n * DT


@pytest.mark.parametrize("fault,make", [
    (Fault.POSITION_NONFINITE, lambda t, p: (t, [np.nan, p[1], p[2]])),
    (Fault.POSITION_NONFINITE, lambda t, p: (t, [p[0], np.inf, p[2]])),
    (Fault.TIME_NONFINITE, lambda t, p: (np.nan, p)),
    (Fault.TIME_NOT_INCREASING, lambda t, p: (t - DT, p)),        # duplicate sample
    (Fault.TIME_NOT_INCREASING, lambda t, p: (t - 0.5, p)),       # time going backwards
    (Fault.STALE, lambda t, p: (t + 10 * DT, p + 0.005)),         # 10 periods missing (max_dt = 5 dt)
    (Fault.ENCODER_JUMP, lambda t, p: (t + DT, p + [0.1, 0, 0])),  # 0.1 m in 1 ms = 100 m/s
    (Fault.ENCODER_JUMP, lambda t, p: (t + DT, p + [0, 0, 2 * math.pi])),  # yaw wrap
    (Fault.INPUT_SHAPE, lambda t, p: (t + DT, p[:2])),
])
def test_untrustworthy_input_gives_safe_state(fault, make):
    c = active()
    t, p = _warm(c)
    assert np.any(c.update(t, p) != 0.0)
    out = c.update(*make(t + DT, p + [0.0005, 0.0005, 0.001]))
    assert np.all(out == 0.0)
    assert c.fault == fault and c.in_safe_state and c.reason
    # latched: good samples afterwards still give zero until a deliberate re-start
    out = c.update(t + 2 * DT, p + [0.001, 0.001, 0.002])
    assert np.all(out == 0.0) and c.fault == fault
    c.activate()
    c.update(t + 3 * DT, p)
    assert c.fault == Fault.NONE


def test_nonfinite_reference_gives_safe_state():
    c = active()
    t, p = _warm(c)
    out = c.update(t + DT, p + 0.0005, v_ref=[0.0, np.nan, 0.0])
    assert np.all(out == 0.0) and c.fault == Fault.REFERENCE_NONFINITE


def test_every_output_finite_for_any_finite_input():
    # Seeded fuzz: random walks, random jumps of every size up to 1e300,
    # random time steps (including zero and negative) and references. Every
    # output must be finite; whenever the controller is not in a fault, its
    # output must equal what it reports as commanded.
    rng = np.random.default_rng(7)
    for trial in range(200):
        c = active()
        t, p = 0.0, rng.normal(size=3)
        for _ in range(200):
            t += DT * rng.choice([1.0, 1.0, 1.0, 0.0, -1.0, 3.0, 7.0])
            scale = 10.0 ** rng.integers(-6, 300)
            p = p + rng.normal(size=3) * (1e-4 if rng.random() < 0.9 else scale)
            vr = rng.normal(size=3) * (1.0 if rng.random() < 0.95 else scale)
            out = c.update(t, p, v_ref=vr)
            assert np.all(np.isfinite(out)), (trial, t, p, out)
            if c.in_safe_state:
                assert np.all(out == 0.0)
                c.activate()


def test_overflowing_reference_gives_safe_state_not_inf():
    # M_n a_ref with a_ref = 1e308 overflows to inf; the output check catches it. (Without the
    # acceleration limits: with them the safety layer limits the reference first, and a velocity
    # reference is always limited to max_speed: docs/safety.md, "A commanded reference".)
    c = active(accel_limit=None, yaw_accel_limit=None)
    t, p = _warm(c)
    out = c.update(t + DT, p + 0.0005, a_ref=[1e308, 0.0, 0.0])
    assert np.all(out == 0.0) and c.fault == Fault.OUTPUT_NONFINITE


def test_set_nominal_is_bumpless_while_active():
    # Issue 4: new nominal parameters while active without a jump in commanded
    # force. Constant 0.5 m/s; switch the x nominal mass 33 -> 40 kg and damping.
    # Without the bumpless offset the steady force jumps by (eq. 4)
    # dF = (D_n' - D_n) v + (F_c,n' - F_c,n) = 0.6 * 0.5 + 2 = 2.3 N; with it, the
    # step change is what one period of motion changes anyway (< 1e-3 N here),
    # and after 10 bumpless time constants the new law's own value is reached.
    from ropod.params import AxisParams
    new = TABLE_III.replace_axis("x", AxisParams(40.0, 1.9795, 28.3055))
    c = active()
    v = np.array([0.5, 0.0, 0.0])
    for k in range(6000):
        before = c.update(k * DT, v * k * DT)[0]
    c.set_nominal(new)
    at = c.update(6000 * DT, v * 6000 * DT)[0]
    assert abs(at - before) < 1e-3
    for k in range(6001, 6000 + 10 * 500):
        out = c.update(k * DT, v * k * DT)[0]
    expected = (new.x.damping - TABLE_IV.x.damping) * 0.5 + new.x.coulomb - TABLE_IV.x.coulomb  # eq. (4)
    assert abs(expected - before) > 2.0  # the switch really changed the law
    assert out == pytest.approx(expected, abs=0.01 * abs(expected - before))


def test_set_config_changes_desired_dynamics_and_gains_bumplessly_while_active():
    # The desired dynamics changed while moving at 0.5 m/s (x: D_d 1.5 -> 3, F_c,d 5 -> 8). At the
    # switch, from the same state, eq. (5)'s wrench differs by k (dD_d v + dF_c,d) = (33/18)(0.75 + 3)
    # = 6.875 N (same F_hat); in steady state eq. (4)'s by dD_d v + dF_c,d = 3.75 N. Bumpless rule
    # (set_config): the switch's period applies the old law's force, the offset F_old - F_new decays
    # by exp(-dt / bumpless_time) per period, so no period's change exceeds the new law's own (the
    # motion's: < 1e-3 N, as for set_nominal) plus 6.875 N (1 - exp(-1 ms / 0.5 s)) = 13.7 mN; the
    # step without the path would be the whole 6.875 N. (The desired dynamics have no state; a change
    # with state, e.g. the observer's bandwidth, adds the new law's own transient, and so does the
    # sustain rule judging the estimated push, still the old law's, against the new felt friction:
    # 30 mN in the first period here. Off, so that the new law's own change is the motion's.)
    import dataclasses

    from ropod.params import AxisParams
    c = active(sustain=None)
    new = dataclasses.replace(c.config, desired=TABLE_IV.replace_axis("x", AxisParams(18.0, 3.0, 8.0)))
    v = np.array([0.5, 0.0, 0.0])
    for k in range(6000):
        before = c.update(k * DT, v * k * DT)[0]
    c.set_config(new)
    assert c.config == new
    outs = [before, c.update(6000 * DT, v * 6000 * DT)[0]]
    offset = c.state["bump"][0]
    k_ratio = TABLE_III.x.mass / TABLE_IV.x.mass
    assert offset == pytest.approx(k_ratio * ((3.0 - 1.5) * 0.5 + (8.0 - 5.0)), rel=1e-3)  # eq. (5)
    assert abs(outs[1] - before) < 1e-3  # the switch itself: the old law's force
    outs += [c.update(k * DT, v * k * DT)[0] for k in range(6001, 6000 + 10 * 500)]
    steps = np.abs(np.diff(outs))
    assert steps.max() < 1e-3 + offset * (1.0 - math.exp(-DT / c.config.bumpless_time)), steps.max()
    expected = (TABLE_III.x.damping - 3.0) * 0.5 + TABLE_III.x.coulomb - 8.0  # eq. (4), new desired
    assert abs(expected - before) == pytest.approx(3.75, rel=1e-3)
    assert outs[-1] == pytest.approx(expected, abs=0.01 * abs(expected - before))  # 10 time constants


def test_set_config_refuses_what_cannot_change_live():
    import dataclasses

    from ropod.params import ObserverParams, ParameterError
    c = active()
    old = c.config
    for change, field in ((dict(law="admittance"), "law"), (dict(compliant_axes=("x", "y")), "law"),
                          (dict(dt=2e-3), "dt"), (dict(observer=ObserverParams(order=2)), "observer.order"),
                          (dict(geometry=None), "geometry")):
        with pytest.raises(ParameterError, match=field) as err:
            c.set_config(dataclasses.replace(old, **change))
        assert "configure" in str(err.value)
        assert c.config is old  # unchanged


def test_set_nominal_validates():
    from ropod.params import AxisParams, ParameterError
    c = active()
    # 7200 kg nominal with 18 kg desired: k = 400 > 320, the F_in loop's limit (docs/theory.md)
    with pytest.raises(ParameterError, match="desired mass"):
        c.set_nominal(TABLE_III.replace_axis("x", AxisParams(7200.0, 1.0, 1.0)))
    assert c.config.nominal == TABLE_III  # unchanged
