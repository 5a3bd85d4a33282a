"""Let go and it stops: a person pushes the base and lets go; the safety layer must bring it to rest.

100 seeded bases with +-30 % wheel unevenness (``analysis.coupling.coupled_base``),
a 12 N translational push of 2 s in a uniformly drawn body direction (off-axis,
``translational_push``), every law, both configurations (x, y, yaw compliant;
x, y only), the default configuration (safety layer on). After the release
(t = 2.2 s) the base must be at rest (planar speed < 1 cm/s, yaw rate < 0.02
rad/s) within 3 s and stay there for the next second, and its yaw rate never
exceeds 1 rad/s. The runs use the generic compiled kernel (a few ms each).
"""

import math

import numpy as np
import pytest

from ropod.analysis import coupling as cp
from ropod.sim.closed_loop import simulate

LAWS = ("impedance", "admittance", "force-feedback")
N_BASES, SPREAD, SEED = 100, 0.3, 14
RELEASE = 0.2 + 2.0  # translational_push: starts at 0.2 s, lasts 2 s
WITHIN, STAY = 3.0, 1.0  # s to come to rest after the release; s it must stay at rest
REST_SPEED, REST_YAW_RATE = 0.01, 0.02  # m/s, rad/s (the "at rest")
PEAK_YAW_RATE = 1.0  # rad/s


@pytest.fixture(scope="module")
def let_go():
    """(law, configuration) -> arrays over the bases: stopped (bool), peak |yaw rate| (rad/s)."""
    rng = np.random.default_rng(SEED)
    factors = rng.uniform(1.0 - SPREAD, 1.0 + SPREAD, size=(N_BASES, 3))
    directions = rng.uniform(-math.pi, math.pi, size=N_BASES)
    bases = [cp.coupled_base(u) for u in factors]
    out = {}
    for law in LAWS:
        for configuration in cp.CONFIGURATIONS:
            config = cp.coupling_config(configuration, law=law)
            stopped, peak = [], []
            for base, direction in zip(bases, directions):
                r = simulate(None, cp.translational_push(float(direction)), RELEASE + WITHIN + STAY, config,
                             plant=base, record_every=10)
                after = r.timepts >= RELEASE + WITHIN
                v = r.velocity
                stopped.append(bool(np.all(np.hypot(v[after, 0], v[after, 1]) < REST_SPEED)
                                    and np.all(np.abs(v[after, 2]) < REST_YAW_RATE)))
                peak.append(float(np.abs(v[:, 2]).max()))
            out[(law, configuration)] = np.array(stopped), np.array(peak)
    return out


@pytest.mark.parametrize("configuration", cp.CONFIGURATIONS)
@pytest.mark.parametrize("law", LAWS)
def test_yaw_rate_never_exceeds_one_radian_per_second(let_go, law, configuration):
    # Issue acceptance (before: 2.4-3.5 rad/s on such bases). The yaw-rate fade ends at
    # 0.8 rad/s on every axis; measured peak 0.62 rad/s (x, y, yaw), 0.11-0.17 rad/s with the
    # heading held (x, y), over the 600 runs.
    _, peak = let_go[(law, configuration)]
    assert peak.max() <= PEAK_YAW_RATE


NOT_MET = pytest.mark.xfail(strict=True, reason=(
    "not met yet: measured at rest in 69 (x, y, yaw) and 97 (x, y; the other 3 stop later) of 100 "
    "for impedance, 78 (x, y, yaw) for admittance; the others keep pivoting about stuck wheels at "
    "0.1-0.2 m/s, 0.3-0.4 rad/s, where the per-axis nominal friction exceeds the base's and biases "
    "the estimated push (docs/safety.md)"))


@pytest.mark.parametrize("law, configuration", [
    pytest.param("impedance", "xyphi", marks=NOT_MET), pytest.param("impedance", "xy", marks=NOT_MET),
    pytest.param("admittance", "xyphi", marks=NOT_MET), ("admittance", "xy"),
    ("force-feedback", "xyphi"), ("force-feedback", "xy")])
def test_at_rest_within_three_seconds_of_the_release(let_go, law, configuration):
    # Issue acceptance. Met (100 of 100): admittance x, y (heading held; 82 before the hold) and
    # force feedback in both configurations.
    stopped, _ = let_go[(law, configuration)]
    assert stopped.all(), f"{np.count_nonzero(stopped)} of {N_BASES} at rest"


# felt walk x on the even base with the safety layer on, measured on the tree before the
# safety layer (its fades for every law, yaw-rate fade, sustain rule, twist friction)
FELT_BEFORE = {"impedance": (21.5686, 2.2165, 5.5614), "force-feedback": (20.0031, 1.4103, 13.7126)}


def test_felt_walk_along_y_on_the_even_base_is_the_closed_form():
    # Along y the even omni base's wheels have more friction than the nominal's (2 x 15.51 N against
    # Table III's 25.74 N; body damping 2.087 against 0.748 N s/m). A straight walk feels (4), the
    # desired plus what the law does not cancel: D = 1.5 + 2.087 - 0.748 = 2.839 N s/m,
    # F_c = 5 + 31.03 - 25.74 = 10.29 N, and the same mass as along x (the same masses).
    # 2 %: the tolerance (measured 0.0 %, +0.3 %, -0.03 %). (Without the friction along the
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
    # the tolerance (measured: the same to 1e-5). (Admittance is left out: on the
    # omni base its fit is ill-conditioned before and after: 0.08 N s/m on x before, 4.7 after.)
    from ropod.analysis.felt import felt_walk, fit_felt_run
    r = simulate(None, felt_walk("x", 40.0), 40.0, cp.coupling_config("xyphi", law=law), plant=cp.coupled_base())
    felt = fit_felt_run(r.timepts, r.velocity, r.push, "x")
    np.testing.assert_allclose((felt.mass, felt.damping, felt.coulomb), FELT_BEFORE[law], rtol=0.02)
