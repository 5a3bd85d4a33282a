"""Stability maps: batched characteristic polynomials and Routh-Hurwitz against sympy,
python-control and a closed form."""

import numpy as np
import pytest
import sympy as sp
from test_loops import Cp, Gd, Gn, Gr, K, Qo, Qv, c, derived, k, s

from ropod.analysis.frequency import frictionless
from ropod.analysis.loops import closed_loop
from ropod.analysis.maps import STRATEGIES, characteristic, hurwitz, stability_map
from ropod.control import ControllerConfig
from ropod.params import TABLE_I

pr, pn, pd, qn, qd, vn, vd, cn, cd = sp.symbols("p_r p_n p_d q_n q_d v_n v_d c_n c_d")
CHAR = {  # as printed in ropod.analysis.maps, with the numerator that goes with it
    "impedance": (pr * qd * vd + (k - 1) * pr * qn * vd - (k - 1) * qn * pn * vd - c * s * vn * qd,
                  (qd + (k - 1) * qn) * vd),
    "admittance": (pr * pd * cd * qd + cn * qn * pr - cn * qn * pn + cn * pd * qd - pr * pd * cd * qn
                   + pn * pd * cd * qn, pd * cd * qd + cn * qn - pd * cd * qn),
    "force-feedback": (K * qn * pr + pr * qd - K * qn * pn, K * qn + qd),
}


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_characteristic_polynomials_derive_from_the_block_diagrams(strategy):
    sub = {Gr: 1 / pr, Gn: 1 / pn, Gd: 1 / pd, Cp: cn / cd, Qo: qn / qd, Qv: vn / vd}
    char, num = CHAR[strategy]
    assert sp.simplify(derived(strategy).subs(sub) - num / char) == 0


def test_routh_hurwitz_matches_roots():
    # polynomials built from random roots, half of them with one root in the
    # right half plane: the batched test must classify each exactly as np.roots does
    rng = np.random.default_rng(1)
    n, deg = 4000, 7
    polys, truth = [], []
    for i in range(n):
        re = -rng.uniform(0.01, 100.0, deg)
        if i % 2:
            re[rng.integers(deg)] *= -1
        polys.append(np.poly(re) * rng.uniform(0.1, 10) * rng.choice([-1, 1]))
        truth.append(np.all(re < 0))
    np.testing.assert_array_equal(hurwitz(np.array(polys)), np.array(truth))
    # complex pairs: (s^2 + 2 z w s + w^2) with z of either sign
    z = rng.uniform(-1, 1, 2000)
    w = rng.uniform(0.1, 10, 2000)
    quad = np.stack([np.ones_like(z), 2 * z * w, w * w], axis=-1)
    np.testing.assert_array_equal(hurwitz(quad), z > 0)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_characteristic_roots_are_python_control_poles(strategy):
    # Every root of the batched polynomial is a pole of the python-control loop
    # built from the blocks (which also keeps the blocks' own cancelled poles);
    # relative root error 1e-5 (high-order polynomial roots, clustered at -g).
    cfg = ControllerConfig(law=strategy)
    real = frictionless(TABLE_I.value).y
    poly = characteristic(strategy, real.mass, real.damping, cfg.nominal.y.mass, cfg.nominal.y.damping,
                          cfg.desired.y.mass, cfg.desired.y.damping, 1.0,
                          position_controller=cfg.position_controller[1])
    lin = ControllerConfig(law=strategy, nominal=frictionless(cfg.nominal), desired=frictionless(cfg.desired))
    poles = closed_loop(strategy, real, lin, "y", reduce=False).poles()
    for r in np.roots(poly):
        assert np.min(np.abs(poles - r)) <= 1e-5 * max(abs(r), 1.0)


def test_impedance_map_equals_closed_form():
    # Order-1 Q without the velocity filter: the characteristic polynomial over s is
    # M_r s^2 + (D_r - D_n + k D_d + g k M_e) s + g k D_e (docs/theory.md), stable
    # iff both lower coefficients are positive (second order). Exact agreement on
    # the whole grid (points on the boundary itself are measure zero).
    masses, ratios, bands = np.linspace(36, 500, 40), np.linspace(0.5, 1.5, 41), np.logspace(-1, 1, 30)
    m = stability_map("impedance", masses, ratios, bands, damping_per_kg=1.126 / 36.5,
                      mass_desired=18.0, damping_desired=1.5, velocity_cutoff_hz=np.inf)
    M, R, B = np.meshgrid(masses, ratios, bands, indexing="ij")
    D = 1.126 / 36.5 * M
    Mn, Dn, g = R * M, R * D, 2 * np.pi * B
    kk = Mn / 18.0
    Me, De = M - Mn + 18.0, D - Dn + 1.5
    expected = (D - Dn + kk * 1.5 + g * kk * Me > 0) & (g * kk * De > 0)
    np.testing.assert_array_equal(m.stable, expected)
    assert 0.2 < m.stable.mean() < 0.9  # both regions present


def test_map_boundary_follows_eq20_at_high_bandwidth():
    # As g grows the real-Q boundary tends to the ideal (20): nominal/real < 1 + M_d/M_r.
    masses = np.linspace(36, 500, 30)
    ratios = np.linspace(0.5, 1.5, 2001)
    m = stability_map("impedance", masses, ratios, [50.0], damping_per_kg=1.126 / 36.5,
                      mass_desired=18.0, damping_desired=1.5)
    for i, M in enumerate(masses):
        last_stable = ratios[m.stable[i, :, 0]].max()
        assert last_stable == pytest.approx(1 + 18.0 / M, abs=0.01)
