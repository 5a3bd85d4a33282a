"""Closed loops three ways: sympy from the block diagram, python-control from the
controller's own blocks, and the time-domain kernel measured by simulation."""

import math

import control as ct
import numpy as np
import pytest
import sympy as sp

from ropod.analysis.frequency import frictionless, measure_frequency_response
from ropod.analysis.loops import (
    STRATEGIES,
    closed_loop,
    frequency_response,
    ideal_closed_loop,
    position_loop,
)
from ropod.control import ControllerConfig
from ropod.params import TABLE_I, AxisParams, RobotParams

s = sp.Symbol("s")
Gr, Gn, Qo, Qv, Cp, Gd, K, k, c, Fd = sp.symbols("G_r G_n Q_o Q_v C_p G_d K k c F_d")
x, F, Fh = sp.symbols("x F Fhat")

# Block diagrams (friction off, x_ref = 0). Observer: F_hat = Q_o (G_n^-1 x - F_in),
# Q_o its filter (ours: Q L), Q_v the filter on the velocity the law uses (ours: L).
LOOPS = {
    # Fig. 6: impedance law (5) on the observer without its feedback loop
    "impedance": [sp.Eq(x, Gr * (F + Fd)), sp.Eq(Fh, Qo * (x / Gn - F)),
                  sp.Eq(F, (k - 1) * Fh + c * Qv * s * x)],
    # Fig. 7: admittance (6) + position loop on the observer with its feedback loop
    "admittance": [sp.Eq(x, Gr * (F + Fd)), sp.Eq(Fh, Qo * (x / Gn - F)),
                   sp.Eq(F, Cp * (Gd * Fh - x) - Fh)],
    # Fig. 8: force feedback on the observer without its feedback loop
    "force-feedback": [sp.Eq(x, Gr * (F + Fd)), sp.Eq(Fh, Qo * (x / Gn - F)), sp.Eq(F, K * Fh)],
}


def derived(strategy):
    sol = sp.solve(LOOPS[strategy], [x, F, Fh], dict=True)[0]
    return sp.simplify(sol[x] / Fd)


Q = sp.Symbol("Q")
PRINTED = {
    "impedance": Gr * Gn * ((k - 1) * Q**2 + 1)
    / (Gn + Q**2 * (Gn - Gr) * (k - 1) - Gr * Gn * Q * c * s),                       # (17)
    "admittance": Gr * Gn * (1 - Q**2 + Cp * Gd * Q**2)
    / ((Gr - Gn - Cp * Gr * Gd + Cp * Gd * Gn) * Q**2 + Gn + Cp * Gr * Gn),          # (22)
    "force-feedback": Gr * (K * Gn * Q**2 + Gn) / (Gn - K * Gr * Q**2 + K * Gn * Q**2),  # (25)
}


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_printed_closed_loops_are_the_block_diagram_with_q_squared(strategy):
    # docs/theory.md: the printed (17), (22), (25) are exactly the block
    # diagrams with an observer filter Q_o = Q^2 and, for impedance, the
    # velocity filtered by Q_v = Q. With the single Q of Section V they
    # would read Q where they print Q^2 (checked below).
    assert sp.simplify(derived(strategy).subs({Qo: Q**2, Qv: Q}) - PRINTED[strategy]) == 0
    assert sp.simplify(derived(strategy).subs({Qo: Q, Qv: 1}) - PRINTED[strategy]) != 0


def test_ideal_forms_eq19_and_eq26():
    # Q = 1 reduces (17) to (19) and (25) to (26); admittance to (19) as C_p -> inf.
    Mr, Dr, Mn, Dn, Md, Dd = sp.symbols("M_r D_r M_n D_n M_d D_d", positive=True)
    sub = {Gr: 1 / (Mr * s**2 + Dr * s), Gn: 1 / (Mn * s**2 + Dn * s), Gd: 1 / (Md * s**2 + Dd * s),
           k: Mn / Md, c: Dn - Dd * Mn / Md, Qo: 1, Qv: 1}
    eq19 = 1 / ((Mr - Mn + Md) * s**2 + (Dr - Dn + Dd) * s)
    assert sp.simplify(derived("impedance").subs(sub) - eq19) == 0
    assert sp.simplify(sp.limit(derived("admittance").subs(sub), Cp, sp.oo) - eq19) == 0
    eq26 = (K + 1) / ((Mr - K * Mn + K * Mr) * s**2 + (Dr - K * Dn + K * Dr) * s)
    assert sp.simplify(derived("force-feedback").subs(sub) - eq26) == 0
    # (27) the pole and the stability condition printed after it (erratum)
    pole = sp.solve(sp.denom(sp.together(eq26)) / s, s)[0]
    assert sp.simplify(pole + ((Dr - Dn) * K + Dr) / ((Mr - Mn) * K + Mr)) == 0


def _sympy_numeric(strategy, real: AxisParams, config: ControllerConfig, axis: str):
    """The derived closed loop with the config's numbers, as a cancelled rational in s."""
    n, d = config.nominal.axis(axis), config.desired.axis(axis)
    g = config.observer.g
    wv = 2 * math.pi * config.velocity_cutoff_hz
    pc = config.position_controller[("x", "y", "phi").index(axis)]
    wz, wp = 2 * math.pi * pc.zero_hz, 2 * math.pi * pc.pole_hz
    L = wv / (s + wv)
    sub = {Gr: 1 / (real.mass * s**2 + real.damping * s), Gn: 1 / (n.mass * s**2 + n.damping * s),
           Gd: 1 / (d.mass * s**2 + d.damping * s), Cp: pc.gain * (1 + s / wz) / (1 + s / wp),
           k: n.mass / d.mass, c: n.damping - d.damping * n.mass / d.mass, K: config.force_gain,
           Qo: (g / (s + g)) ** config.observer.order * L, Qv: L}
    num, den = sp.fraction(sp.cancel(sp.together(derived(strategy).subs(sub))))
    return np.array(sp.Poly(num, s).all_coeffs(), float), np.array(sp.Poly(den, s).all_coeffs(), float)


FIG9 = ControllerConfig(nominal=TABLE_I.value,
                        desired=RobotParams(*(AxisParams(a.mass / 2, a.damping / 2, a.coulomb / 2)
                                              for a in TABLE_I.value)))


@pytest.mark.parametrize("strategy", STRATEGIES)
@pytest.mark.parametrize("nominal_scale", [1.0, 0.75])
def test_sympy_equals_python_control(strategy, nominal_scale):
    # Same rational function, coefficient by coefficient: python-control's
    # loop is the unreduced product of the blocks (it keeps the pole-zero
    # pairs the algebra creates), sympy's is cancelled exactly, so compare
    # num_c den_s and num_s den_c: equal to 1e-9 of the largest coefficient.
    # Fig. 9 (nominal = real) and Fig. 10 (0.75 real), K = 1, half-nominal desired.
    real = TABLE_I.value
    nominal = RobotParams(*(a.scaled(nominal_scale) for a in real))
    config = ControllerConfig(nominal=nominal, desired=FIG9.desired, law=strategy)
    num_s, den_s = _sympy_numeric(strategy, real.y, config, "y")
    sys = closed_loop(strategy, real.y, config, "y", reduce=False)
    num_c, den_c = np.asarray(sys.num[0][0], float), np.asarray(sys.den[0][0], float)
    lhs, rhs = np.polymul(num_c, den_s), np.polymul(num_s, den_c)
    scale = max(np.abs(lhs).max(), np.abs(rhs).max())
    assert np.abs(np.polysub(lhs, rhs)).max() <= 1e-9 * scale


def test_position_loop_crossover_16_2_hz():
    # Section VI-D: "a lead-lag filter with pole and zero at 0.01 Hz and 20 Hz
    # respectively and a gain of 300. This results in a bandwidth of 16.2 Hz."
    # Reading that gives 16.2 Hz: DC gain 300 N/m, zero 0.01 Hz, pole 20 Hz.
    gm, pm, wg, wc = ct.margin(position_loop(TABLE_I.value.y, FIG9, "y"))
    assert wc / (2 * math.pi) == pytest.approx(16.2, abs=0.2)
    assert pm == pytest.approx(51.0, abs=0.5)  # atan(1618) - atan(16.2/20) = 51.0 deg
    assert np.all(np.real(ct.feedback(position_loop(TABLE_I.value.y, FIG9, "y"), 1).poles()) < 0)


FREQS = np.array([0.05, 0.1, 0.3, 1.0, 3.0, 10.0, 20.0, 50.0])


@pytest.fixture(scope="module")
def measured():
    return {st: measure_frequency_response(st, TABLE_I.value, FIG9, "y", FREQS) for st in STRATEGIES}


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_time_domain_equals_discrete_loop(measured, strategy):
    # The discrete python-control loop is what the kernel computes, so the
    # simulated response must equal it; what remains is the residue of the
    # slow transient after 5 time constants (e^-5 of a response starting near
    # steady state) and fit rounding: 0.01 dB and 0.05 degrees.
    lin = ControllerConfig(nominal=frictionless(FIG9.nominal), desired=frictionless(FIG9.desired), law=strategy)
    ref = frequency_response(closed_loop(strategy, TABLE_I.value.y, lin, "y", discrete=True), 2 * np.pi * FREQS)
    ratio = measured[strategy].response / ref
    assert np.abs(20 * np.log10(np.abs(ratio))).max() < 0.01
    assert np.abs(np.degrees(np.angle(ratio))).max() < 0.05


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_time_domain_matches_continuous_analysis(measured, strategy):
    # The bound: 1 dB and 5 degrees from 0.05 to 50 Hz at 1 kHz. The
    # zero-order hold on the push and the motor force adds a lag of w T / 2
    # (9 degrees at 50 Hz) that no continuous model has, so the phase bound is
    # 5 degrees plus w T / 2 (measured worst: 10.6 degrees at 50 Hz, admittance).
    lin = ControllerConfig(nominal=frictionless(FIG9.nominal), desired=frictionless(FIG9.desired), law=strategy)
    ref = frequency_response(closed_loop(strategy, TABLE_I.value.y, lin, "y"), 2 * np.pi * FREQS)
    ratio = measured[strategy].response / ref
    assert np.abs(20 * np.log10(np.abs(ratio))).max() < 1.0
    zoh_deg = np.degrees(2 * np.pi * FREQS * FIG9.dt / 2)
    assert np.all(np.abs(np.degrees(np.angle(ratio))) < 5.0 + zoh_deg)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_low_frequency_equals_ideal_form(strategy):
    # Section VI-D: at low frequency all three equal the desired system
    # (nominal = real), and with 0.75 nominal the gain follows (19)/(26).
    for scale in (1.0, 0.75):
        nominal = RobotParams(*(a.scaled(scale) for a in TABLE_I.value))
        cfg = ControllerConfig(nominal=nominal, desired=FIG9.desired, law=strategy)
        w = 2 * np.pi * np.array([0.002])
        full = frequency_response(closed_loop(strategy, TABLE_I.value.y, cfg, "y"), w)
        ideal = frequency_response(ideal_closed_loop(strategy, TABLE_I.value.y, cfg, "y"), w)
        # at 0.002 Hz the observer (1 Hz) and position loop (16 Hz) are ideal
        # to first order in f/f_Q: 0.2 %, i.e. 0.02 dB
        assert abs(20 * np.log10(abs(full[0] / ideal[0]))) < 0.02


# Fig. 15's hand: a PI on the true speed, firm on x (sim.operator's parameters of report.safety)
HAND_KP, HAND_KI = 1500.0, 2000.0


def _least_damped(loop, f_lo_hz=0.3, f_hi_hz=60.0):
    """(frequency Hz, damping ratio) of the least-damped z-plane pole pair between f_lo and f_hi."""
    s = np.log(loop.poles.astype(complex)) / loop.dt
    f, zeta = np.abs(s) / (2 * math.pi), -s.real / np.abs(s)
    keep = (f > f_lo_hz) & (f < f_hi_hz) & (s.imag > 0)
    k = np.argmin(np.where(keep, zeta, np.inf))
    return float(f[k]), float(zeta[k])


def _ripple(r, t0=2.5, t1=8.0):
    """Dominant frequency (Hz) and RMS (m/s) of the x speed about its trend on [t0, t1) s."""
    t = r.timepts
    m = (t >= t0) & (t < t1)
    v = r.velocity[m, 0] - np.polyval(np.polyfit(t[m], r.velocity[m, 0], 1), t[m])
    spec = np.abs(np.fft.rfft(v * np.hanning(len(v))))
    f = np.fft.rfftfreq(len(v), t[1] - t[0])
    return float(f[np.argmax(np.where(f > 0.5, spec, 0.0))]), float(np.sqrt(np.mean(v ** 2)))


def test_a_firm_hand_rings_the_admittance_base_where_the_hand_loop_has_its_pole():
    from ropod.analysis.loops import hand_loop
    from ropod.report.safety import fig15_operator
    from ropod.sim.closed_loop import simulate
    config = ControllerConfig(law="admittance").without_safety()
    f_pole, zeta = _least_damped(hand_loop("admittance", TABLE_I.value.x, config, "x", HAND_KP, HAND_KI))
    # the base's 1 Hz observer inside its position loop: v/F_dist ~ Q/(M_d s + D_d), a phase near
    # -180 deg at 3 Hz, where the firm hand crosses over (measured: 3.08 Hz, zeta -0.025)
    assert zeta < 0.0 and 2.0 < f_pole < 5.0
    r = simulate(TABLE_I.value, fig15_operator(), 8.0, config)
    f_run, rms = _ripple(r)
    # an FFT of 5.5 s resolves 1 / 5.5 = 0.18 Hz; the limit cycle (the hand saturates at 250 N, friction)
    # may sit a few % off the linear pole (measured 3.09 Hz)
    assert f_run == pytest.approx(f_pole, abs=0.2)
    assert rms > 0.05  # m/s: a sustained ring, not a decaying transient (measured 0.137 m/s)


@pytest.mark.parametrize("strategy", ["impedance", "force-feedback"])
def test_the_same_hand_around_impedance_and_force_feedback_is_well_damped(strategy):
    from ropod.analysis.loops import hand_loop
    loop = hand_loop(strategy, TABLE_I.value.x, ControllerConfig(law=strategy), "x", HAND_KP, HAND_KI)
    # stable but for the position, z = 1: the hand and the law see speeds only, nothing holds x
    radius = np.sort(np.abs(loop.poles))
    assert radius[-1] < 1.0 + 1e-9 and radius[-2] < 1.0 - 1e-6, radius[-2:]
    f, zeta = _least_damped(loop)
    assert zeta > 0.5, (f, zeta)  # measured 1.0 (impedance), 0.985 (force feedback)


def test_the_hand_loop_return_ratio_closes_to_its_poles():
    # the loop broken at the push, closed by negative feedback, has the closed loop's poles
    from ropod.analysis.loops import hand_loop
    loop = hand_loop("impedance", TABLE_I.value.y, ControllerConfig(), "y", 400.0, 2000.0)
    closed = ct.feedback(ct.ss(loop.open.A, loop.open.B, -loop.open.C, -loop.open.D, loop.dt), 1)
    a, b = np.sort_complex(np.linalg.eigvals(closed.A)), np.sort_complex(loop.poles)
    assert np.max(np.abs(a - b)) < 1e-6
