"""Let go and it stops: a person pushes the base and lets go; the safety layer must bring it to rest.

100 seeded bases with +-30 % wheel unevenness (``analysis.coupling.coupled_base``),
a 12 N translational push of 2 s in a uniformly drawn body direction (off-axis,
``translational_push``), every law, both configurations (x, y, yaw compliant;
x, y only), the default configuration (safety layer on). After the release
(t = 2.2 s) the base must be at rest (planar speed < 1 cm/s, yaw rate < 0.02
rad/s) within 3 s and stay there for the next second, and its yaw rate never
exceeds 1 rad/s. The runs use the generic compiled kernel (a few ms each).

The whole criterion (100 bases x 3 laws x 2 configurations, about 40 s) is
``-m slow``; the default suite runs the 12 bases of those 100 that kept pivoting
about their stuck wheels before the wheel ceiling and the sustain rule's ramp of
(0.6, 1.0) (docs/safety.md), the hardest of the set, and 2 that stopped already.
"""

import math

import numpy as np
import pytest

from ropod.analysis import coupling as cp
from ropod.control.assist import wheel_ceiling_levels
from ropod.sim.closed_loop import simulate

LAWS = ("impedance", "admittance", "force-feedback")
N_BASES, SPREAD, SEED = 100, 0.3, 14
# of the 100: the bases that kept pivoting after the release before the wheel ceiling
# (0, 6, 9, 13, 21, 23, 24, 42, 43, 52, 77, 95) and two that always stopped (1, 2)
HARD_BASES = (0, 1, 2, 6, 9, 13, 21, 23, 24, 42, 43, 52, 77, 95)
RELEASE = 0.2 + 2.0  # translational_push: starts at 0.2 s, lasts 2 s
WITHIN, STAY = 3.0, 1.0  # s to come to rest after the release; s it must stay at rest
REST_SPEED, REST_YAW_RATE = 0.01, 0.02  # m/s, rad/s (the "at rest")
PEAK_YAW_RATE = 1.0  # rad/s


def drawn(seed=SEED):
    """The let-go set of ``seed``: wheel factors (N_BASES, 3) and push directions (N_BASES,) (rad)."""
    rng = np.random.default_rng(seed)
    factors = rng.uniform(1.0 - SPREAD, 1.0 + SPREAD, size=(N_BASES, 3))
    return factors, rng.uniform(-math.pi, math.pi, size=N_BASES)


def let_go_runs(which, seed=SEED, laws=LAWS):
    """(law, configuration) -> arrays over the bases ``which`` of the set of ``seed``: stopped
    (bool), peak |yaw rate| (rad/s)."""
    factors, directions = drawn(seed)
    bases = [cp.coupled_base(factors[b]) for b in which]
    out = {}
    for law in laws:
        for configuration in cp.CONFIGURATIONS:
            config = cp.coupling_config(configuration, law=law)
            stopped, peak = [], []
            for base, b in zip(bases, which):
                r = simulate(None, cp.translational_push(float(directions[b])), RELEASE + WITHIN + STAY, config,
                             plant=base, record_every=10)
                after = r.timepts >= RELEASE + WITHIN
                v = r.velocity
                stopped.append(bool(np.all(np.hypot(v[after, 0], v[after, 1]) < REST_SPEED)
                                    and np.all(np.abs(v[after, 2]) < REST_YAW_RATE)))
                peak.append(float(np.abs(v[:, 2]).max()))
            out[(law, configuration)] = np.array(stopped), np.array(peak)
    return out


@pytest.fixture(scope="module")
def hard_bases():
    return let_go_runs(HARD_BASES)


@pytest.fixture(scope="module")
def all_bases():
    return let_go_runs(range(N_BASES))


CASES = [(law, configuration) for law in LAWS for configuration in cp.CONFIGURATIONS]


@pytest.mark.parametrize("law, configuration", CASES)
def test_hard_bases_stop_within_three_seconds_and_turn_below_one_radian_per_second(hard_bases, law,
                                                                                  configuration):
    # Issue acceptance on the representative subset (module docstring). Before the wheel ceiling
    # these 12 bases kept pivoting at 0.1-0.2 m/s, 0.3-0.4 rad/s with yaw compliant.
    stopped, peak = hard_bases[(law, configuration)]
    assert stopped.all(), f"{np.count_nonzero(stopped)} of {len(HARD_BASES)} at rest"
    assert peak.max() <= PEAK_YAW_RATE


@pytest.mark.slow
@pytest.mark.parametrize("law, configuration", CASES)
def test_all_hundred_bases_stop_within_three_seconds_and_turn_below_one_radian_per_second(all_bases, law,
                                                                                         configuration):
    # Issue acceptance, the whole criterion. Measured: 100 of 100 at rest for every law and
    # configuration (before the wheel ceiling: impedance 69 / 97, admittance 78 / 100 for
    # x, y, yaw / x, y); peak yaw rate 0.54-0.56 rad/s with yaw compliant, 0.11-0.17 held.
    stopped, peak = all_bases[(law, configuration)]
    assert stopped.all(), f"{np.count_nonzero(stopped)} of {N_BASES} at rest"
    assert peak.max() <= PEAK_YAW_RATE


def test_wheel_ceiling_levels_are_the_least_norm_levels_that_carry_each_axis():
    # On the default base (rows J_j = (-0.866, 0.5, 0.2), (0, -1, 0.2), (0.866, 0.5, 0.2)) the
    # x axis is carried by the front wheels only: c_0 = c_2 = F_x / (2 cos 30 deg) = F_x / sqrt(3);
    # y then needs the rear wheel's c_1 = F_y - (c_0 + c_2) sin 30 deg = F_y - F_x / sqrt(3);
    # yaw is then carried with room to spare, R (c_0 + c_1 + c_2) = 8.18 > 4.61 N m. Least norm:
    # moving mass from c_1 to c_0 + c_2 keeps y but costs 2 c_0 - c_1 > 0 per unit. 1e-9:
    # the solver's tolerance (ftol 1e-14 on the squared norm) and the 1e-12 margin.
    config = cp.coupling_config("xyphi")
    f_x, f_y, f_phi = (a.coulomb for a in config.nominal)
    J = np.asarray(config.geometry.twist_to_rim)
    c = wheel_ceiling_levels(J, (f_x, f_y, f_phi))
    expected = (f_x / math.sqrt(3.0), f_y - f_x / math.sqrt(3.0), f_x / math.sqrt(3.0))
    np.testing.assert_allclose(c, expected, rtol=1e-9)
    carried = np.abs(J).T @ c
    assert np.all(carried >= (f_x, f_y, f_phi))  # never acts on a motion along an axis
    np.testing.assert_allclose(config.wheel_table()["coulomb_nominal"], expected, rtol=1e-9)


def test_set_nominal_moves_the_wheel_ceiling_with_the_nominal():
    # The ceiling is derived from the nominal: a new nominal (set_nominal) brings its own.
    import dataclasses
    from ropod.control.controller import CompliantController
    from ropod.params import RobotParams
    config = cp.coupling_config("xyphi")
    heavier = RobotParams(*(dataclasses.replace(a, coulomb=1.1 * a.coulomb) for a in config.nominal))
    controller = CompliantController(config)
    controller.set_nominal(heavier)
    np.testing.assert_allclose(controller.wheels["coulomb_nominal"],
                               1.1 * config.wheel_table()["coulomb_nominal"], rtol=1e-9)


# felt walk x on the even base with the safety layer on, measured on the tree before the
# safety layer (its fades for every law, yaw-rate fade, sustain rule, twist friction), fitted
# then per sample; the fit on each segment's speed slope reads the same run within 0.3 % (mass,
# Coulomb) and 0.9 % (damping): the difference of the two fits, not of the runs (today's tree
# fitted per sample: the same to 1e-5)
FELT_BEFORE = {"impedance": (21.5686, 2.2165, 5.5614), "force-feedback": (20.0031, 1.4103, 13.7126)}


def test_felt_walk_along_y_on_the_even_base_is_the_closed_form():
    # Along y the even omni base's wheels have more friction than the nominal's (2 x 15.51 N against
    # Table III's 25.74 N; body damping 2.087 against 0.748 N s/m). A straight walk feels (4), the
    # desired plus what the law does not cancel: D = 1.5 + 2.087 - 0.748 = 2.839 N s/m,
    # F_c = 5 + 31.03 - 25.74 = 10.29 N, and the same mass as along x (the same masses).
    # 2 %: the tolerance (measured +0.25 %, -1.6 %, +0.22 %). (Without the friction along the
    # twist the base turns up to 0.6 rad/s in this walk and slides 0.1 m/s sideways: the fit then
    # gave 9.42 N s/m and 7.36 N, which are not a y walk's figures; docs/safety.md.)
    from ropod.analysis.felt import felt_walk, fit_felt_run
    base = cp.coupled_base()
    p = base.params_obj
    real_coulomb_y = sum(w.coulomb * abs(j[1]) for w, j in zip(p.wheels, p.geometry.twist_to_rim))
    nominal = cp.coupling_config("xyphi").nominal.y
    r = simulate(None, felt_walk("y", 40.0), 40.0, cp.coupling_config("xyphi"), plant=base)
    felt = fit_felt_run(r.timepts, r.velocity, r.push, "y")
    expected = (FELT_BEFORE["impedance"][0], 1.5 + p.body_damping[1, 1] - nominal.damping,
                5.0 + real_coulomb_y - nominal.coulomb)
    np.testing.assert_allclose((felt.mass, felt.damping, felt.coulomb), expected, rtol=0.02)
    assert np.abs(r.velocity[:, 2]).max() < 0.2  # it walked straight (measured 0.17 rad/s)


@pytest.mark.parametrize("law", sorted(FELT_BEFORE))
def test_felt_dynamics_on_the_even_base_are_kept(law):
    # Issue acceptance: the rules that stop a released base must not change what a
    # person feels while walking it: the felt walk (two speeds, ramps of 0.1-0.3 m/s^2 up
    # and down, so easing off is in it) on the even base, fitted by fit_felt_run. 2 %:
    # the tolerance (measured, mass / damping / Coulomb: +0.20 / -0.85 / +0.14 % and
    # +0.26 / -0.81 / +0.03 %, the two fits' difference). (Admittance is left out: its figure
    # before was fitted per sample, which could not fit this law: 0.08 N s/m on x.)
    from ropod.analysis.felt import felt_walk, fit_felt_run
    r = simulate(None, felt_walk("x", 40.0), 40.0, cp.coupling_config("xyphi", law=law), plant=cp.coupled_base())
    felt = fit_felt_run(r.timepts, r.velocity, r.push, "x")
    np.testing.assert_allclose((felt.mass, felt.damping, felt.coulomb), FELT_BEFORE[law], rtol=0.02)


# --- the admittance reference model's friction (control/admittance.py) ---------------------

def test_held_out_bases_come_to_rest_under_the_admittance_law():
    # The same let-go on three other seeds' 100 bases (outside the seed the safety layer was tuned
    # on): every admittance run, both configurations, at rest within 3 s of the release. With the
    # reference model's Coulomb friction a ramp in motion too, seed 16's base 42 (wheel 1 at 0.715
    # of even, rolling alone, the ceiling crediting it with its nominal 15.2 N) crept at (0.0090,
    # -0.0052) m/s, -0.026 rad/s to the end: its phantom push, below the felt friction, moved the
    # reference at F_hat / (D_d + F_c,d / deadband) (docs/safety.md). (The impedance law coasts
    # base 42 to rest 3.24 s after the release, over the 3 s: docs/safety.md.)
    for seed in (15, 16, 17):
        for (law, configuration), (stopped, _) in let_go_runs(range(N_BASES), seed, ("admittance",)).items():
            assert stopped.all(), (seed, configuration, np.flatnonzero(~stopped))


def test_after_the_let_go_the_admittance_law_leaves_no_force_on_the_standing_base():
    # At standstill the law commands u - F_hat and the observer, blind to static friction, reads
    # F_hat = -F_motor: u = 0 with any F_hat is an equilibrium. The reference model's ramp at
    # standstill bleeds it; with the friction exact there too, seed 16's base 42 stood with the
    # motors pushing 5 N into its static friction for good. Measured: at rest from 4.85 s, the
    # force at most 2.8 mN from 5 s after the release and 1.0 mN from 8 s (the bleed goes with the
    # observer's 1 Hz Q); 0.05 N from 8 s bounds it with margin, a hundredth of the 5 N.
    factors, directions = drawn(16)
    r = simulate(None, cp.translational_push(float(directions[42])), 10.0, cp.coupling_config("xyphi", law="admittance"),
                 plant=cp.coupled_base(factors[42]), record_every=10)
    late = r.timepts >= 8.0
    assert np.all(r.velocity[late] == 0.0)
    assert np.abs(r.force[late]).max() < 0.05, np.abs(r.force[late]).max(axis=0)


def test_the_reference_model_sticks_slides_and_stops_as_coulomb_friction_while_the_base_moves():
    # (6) for one axis, M_d 18 kg, D_d 1.5 N s/m, F_c,d 5 N, 1 ms, x_ref' = 0. Moving: below F_c,d
    # it stays at rest exactly; above it, it slides as the semi-implicit Euler recursion of
    # M v' = F - D v - F_c from rest, v_n = (F - F_c)/D (1 - (1 - T D/M)^n); released, it stops at
    # exactly zero within one period of where the friction brings it to rest (no reversal, no
    # creep). At standstill (not moving) the ramp: 3 N moves it at 3 N / (D + F_c / deadband).
    from ropod.control.admittance import reference_model_step

    m, d, fc, dt, band = 18.0, 1.5, 5.0, 1e-3, 0.01

    def run(force, n, moving, v=0.0):
        x = 0.0
        for _ in range(n):
            sgn = max(-1.0, min(1.0, v / band))
            x, v = reference_model_step(x, v, force, 0.0, m, d, fc, sgn, moving, dt)
        return x, v

    assert run(4.99, 1000, True) == (0.0, 0.0)
    n = 500
    _, v = run(20.0, n, True)
    assert v == pytest.approx((20.0 - fc) / d * (1.0 - (1.0 - dt * d / m) ** n), rel=1e-12)
    x, v = run(0.0, 3000, True, v=0.1)  # 0.1 m/s released: friction stops it in 0.1 m/s M / F_c = 0.36 s
    assert v == 0.0
    # the distance of M v' = -F_c - D v from 0.1 m/s to rest, (M/D) (v0 - (F_c/D) ln(1 + D v0/F_c))
    # = 17.65 mm, within one period's travel at the start speed (0.1 mm: the recursion's lag)
    assert x == pytest.approx(m / d * (0.1 - fc / d * math.log1p(d * 0.1 / fc)), abs=0.1 * dt)
    _, v = run(3.0, 3000, False)
    assert v == pytest.approx(3.0 / (d + fc / band), rel=1e-6)  # the ramp's creep (0.6 cm/s)
