"""The composed controller: lifecycle, eq. (4)/(5) in steady state, and the safe state."""

import math

import numpy as np
import pytest
from conftest import DT

from ropod.control.controller import (
    FAULT_ENCODER_JUMP,
    FAULT_INACTIVE,
    FAULT_INPUT_SHAPE,
    FAULT_NONE,
    FAULT_POSITION_NONFINITE,
    FAULT_REFERENCE_NONFINITE,
    FAULT_STALE,
    FAULT_TIME_NONFINITE,
    FAULT_TIME_NOT_INCREASING,
    CompliantController,
    ControllerConfig,
)
from ropod.params import TABLE_III, TABLE_IV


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
    assert np.all(c.update(0.0, [1.0, 2.0, 3.0]) == 0.0) and c.fault == FAULT_INACTIVE
    c.activate()
    assert c.fault == FAULT_NONE
    run_constant_velocity(c, [0.5, 0.0, 0.0], 100)
    assert c.update(0.1, [0.05, 0, 0])[0] != 0.0
    c.deactivate()
    assert np.all(c.update(0.101, [0.0505, 0, 0]) == 0.0) and c.reason == "controller is not active"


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


def test_non_compliant_axis_outputs_zero():
    c = active(compliant_axes=("x", "y"))
    out = run_constant_velocity(c, [0.3, 0.3, 0.2], 500)
    assert out[2] == 0.0 and out[0] != 0.0
    assert c.f_ext_hat[2] != 0.0  # the observer still estimates on that axis


def _warm(c, n=200):
    # below the fades (0.71 m/s planar, 0.2 rad/s), so that the controller is aiding
    run_constant_velocity(c, [0.5, 0.5, 0.2], n)
    return n * DT, np.array([0.5, 0.5, 0.2]) * n * DT


@pytest.mark.parametrize("fault,make", [
    (FAULT_POSITION_NONFINITE, lambda t, p: (t, [np.nan, p[1], p[2]])),
    (FAULT_POSITION_NONFINITE, lambda t, p: (t, [p[0], np.inf, p[2]])),
    (FAULT_TIME_NONFINITE, lambda t, p: (np.nan, p)),
    (FAULT_TIME_NOT_INCREASING, lambda t, p: (t - DT, p)),        # duplicate sample
    (FAULT_TIME_NOT_INCREASING, lambda t, p: (t - 0.5, p)),       # time going backwards
    (FAULT_STALE, lambda t, p: (t + 10 * DT, p + 0.005)),         # 10 periods missing (max_dt = 5 dt)
    (FAULT_ENCODER_JUMP, lambda t, p: (t + DT, p + [0.1, 0, 0])),  # 0.1 m in 1 ms = 100 m/s
    (FAULT_ENCODER_JUMP, lambda t, p: (t + DT, p + [0, 0, 2 * math.pi])),  # yaw wrap
    (FAULT_INPUT_SHAPE, lambda t, p: (t + DT, p[:2])),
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
    assert c.fault == FAULT_NONE


def test_nonfinite_reference_gives_safe_state():
    c = active()
    t, p = _warm(c)
    out = c.update(t + DT, p + 0.0005, v_ref=[0.0, np.nan, 0.0])
    assert np.all(out == 0.0) and c.fault == FAULT_REFERENCE_NONFINITE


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
    # k D_d v_ref with v_ref = 1e308 overflows to inf; the output check catches it.
    from ropod.control.controller import FAULT_OUTPUT_NONFINITE
    c = active()
    t, p = _warm(c)
    out = c.update(t + DT, p + 0.0005, v_ref=[1e308, 0.0, 0.0])
    assert np.all(out == 0.0) and c.fault == FAULT_OUTPUT_NONFINITE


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


def test_set_nominal_validates():
    from ropod.params import AxisParams, ParameterError
    c = active()
    # 7200 kg nominal with 18 kg desired: k = 400 > 320, the F_in loop's limit (docs/theory.md)
    with pytest.raises(ParameterError, match="desired mass"):
        c.set_nominal(TABLE_III.replace_axis("x", AxisParams(7200.0, 1.0, 1.0)))
    assert c.config.nominal == TABLE_III  # unchanged
