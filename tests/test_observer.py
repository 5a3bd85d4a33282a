"""Disturbance observer (Section V) against eqs. (12), (14), (16) and Fig. 5's feedback variant."""

import math

import numpy as np
import pytest
from conftest import settled
from scipy.signal import lfilter

from ropod.control import ControllerConfig
from ropod.observer import filter_pole
from ropod.params import TABLE_III, ObserverParams
from ropod.plant.sensors import IDEAL, Encoders
from ropod.sim import operator as op
from ropod.sim.closed_loop import simulate

TAU_Q = 1.0 / (2 * math.pi * 1.0)  # time constant of the 1 Hz Q (Section VIII)
PUSH_N, T_ON, T_OFF = 40.0, 0.5, 3.5  # the 40 N push held 3 s on x


def push_response(real, nominal, law="off", encoders=IDEAL, **cfg):
    config = ControllerConfig(nominal=nominal, law=law, **cfg)
    return simulate(real, op.free_push(op.step("x", PUSH_N, T_ON, T_OFF)), 4.0, config,
                    encoders=encoders)


def test_push_estimated_with_exact_model(real):
    # (12): Q = 1 and G_n = G_r give F_hat = F_dist. After 5 time constants of
    # Q the first-order transient is e^-5 = 0.7 % of the step, and the discrete
    # observer is exact in steady state (unit DC gain of Q_1 and L), so 2 %
    # (the bound) holds pointwise with ideal encoders.
    r = push_response(real, real)
    w = settled(r.timepts, T_ON + 5 * TAU_Q, T_OFF)
    err = np.abs(r.f_ext_hat[w, 0] - PUSH_N) / PUSH_N
    assert err.max() < 0.02
    assert np.all(r.push[w, 0] == PUSH_N)  # the true push really was held


def test_push_estimated_through_encoder_quantisation(real):
    # One-count quantisation (4.6e-5 m) is differentiated twice by the inertial
    # term M_n D(z)^2: measured pointwise noise about 0.4 N rms at the 20 Hz
    # velocity filter. Averaged over 50 ms (what any 1 Hz-bandwidth use of the
    # estimate sees) the estimate stays inside the same 2 %.
    r = push_response(real, real, encoders=Encoders())
    w = settled(r.timepts, T_ON + 5 * TAU_Q, T_OFF)
    avg = np.convolve(r.f_ext_hat[w, 0], np.ones(50) / 50, mode="valid")
    assert np.abs(avg - PUSH_N).max() / PUSH_N < 0.02


def _true_bias(r, real, nominal):
    """(16) in the time domain with friction: (M_n-M_r) a + (D_n-D_r) v + (F_c,n-F_c,r) sgn v."""
    v = r.velocity[:, 0]
    a = np.append(np.diff(v) / np.diff(r.timepts), 0.0)  # mean acceleration of each period
    R, N = real.x, nominal.x
    return (N.mass - R.mass) * a + (N.damping - R.damping) * v + (N.coulomb - R.coulomb) * np.sign(v)


def test_bias_with_table_iii_nominal_follows_eq16(real):
    # (16), Q = 1: F_hat - F_dist = (G_r - G_n)/G_n F_in + (G_r/G_n - 1) F_dist, which
    # for the bare observer (F_in = 0) is the model mismatch times the motion.
    # After 10 time constants Q's lag on the slowly varying bias (d/dt about
    # 0.2 N/s times tau_Q = 0.16 s, about 1.5 % of the 2 N bias) stays below 2 %.
    r = push_response(real, TABLE_III)
    bias = r.f_ext_hat[:, 0] - r.push[:, 0]
    predicted = _true_bias(r, real, TABLE_III)
    w = settled(r.timepts, T_ON + 10 * TAU_Q, T_OFF)
    assert np.abs(predicted[w]).min() > 1.5  # a bias worth measuring: about 2 N
    assert np.abs(bias[w] - predicted[w]).max() / np.abs(predicted[w]).min() < 0.02


def test_bias_with_real_filter_follows_eq14(real):
    # (14) keeps Q: F_hat = Q L (G_n^-1 x - F_in) = Q L (F_dist + bias). Filtering
    # push plus true bias with the observer's own discrete Q_1 and L (poles a,
    # a_v) must reproduce the estimate. Not at breakaway: below the friction
    # deadband (0.01 m/s, the first ~30 ms) the observer's friction sign is a
    # ramp while the plant's is full, a ~2 N transient that then decays with Q;
    # after 5 tau_Q what remains is the difference between the plant's mean
    # acceleration per period and D(z)^2 x, measured at 0.02 % of the bias.
    config = ControllerConfig(nominal=TABLE_III, law="off")
    r = push_response(real, TABLE_III)
    a = filter_pole(config.observer, config.dt)
    a_v = math.exp(-2 * math.pi * config.velocity_cutoff_hz * config.dt)
    bias = _true_bias(r, real, TABLE_III)
    predicted = lfilter([1 - a], [1, -a], lfilter([1 - a_v], [1, -a_v], r.push[:, 0] + bias))
    w = settled(r.timepts, T_ON + 5 * TAU_Q, T_OFF)
    assert np.abs(r.f_ext_hat[w, 0] - predicted[w]).max() / np.abs(bias[w]).min() < 0.02


def test_feedback_variant_rejects_the_push(real):
    # Fig. 5 with its feedback loop, eq. (9): inside Q's bandwidth the push is
    # rejected (G_dist->x = 0). A 60 N push (above the 26.87 N static friction)
    # held 3 s: the motor's counter-force -F_hat grows until friction can hold
    # the rest, the robot sticks, and from then on the observer sees no motion
    # and its estimate freezes (Section V: it observes forces only in motion):
    # push - F_hat is then carried by static friction, |.| <= F_s = 26.87 N.
    open_loop = simulate(real, op.free_push(op.step("x", 60.0, T_ON, T_OFF)), 3.5,
                         ControllerConfig(nominal=real, law="off"), encoders=IDEAL)
    r = simulate(real, op.free_push(op.step("x", 60.0, T_ON, T_OFF)), 3.5,
                 ControllerConfig(nominal=real, law="rejection"), encoders=IDEAL)
    assert r.position[-1, 0] < 0.05 * open_loop.position[-1, 0]
    w = settled(r.timepts, T_ON + 10 * TAU_Q, T_OFF)
    assert np.all(r.velocity[w, 0] == 0.0)  # stuck, and stays stuck
    assert np.all(np.abs(60.0 - r.f_ext_hat[w, 0]) <= real.x.coulomb)
    assert np.ptp(r.f_ext_hat[w, 0]) < 1e-9  # frozen estimate at standstill
    assert np.abs(r.force[w, 0] + r.f_ext_hat[w, 0]).max() < 1e-12  # F = -F_hat


@pytest.mark.parametrize("order", [2, 3, 4])
def test_higher_order_filter_is_exact_in_steady_state(real, order):
    # Q^n has unit DC gain for any n, so the steady-state estimate is exact;
    # the n-stage transient decays like a Gamma(n) tail: after 10 tau_Q the
    # residual is below 1e-2 of the step for n <= 4 (sum_{j<n} 10^j/j! e^-10).
    r = push_response(real, real, observer=ObserverParams(order=order))
    w = settled(r.timepts, T_ON + 10 * TAU_Q + (order - 1) * TAU_Q, T_OFF)
    assert np.abs(r.f_ext_hat[w, 0] - PUSH_N).max() / PUSH_N < 0.02
