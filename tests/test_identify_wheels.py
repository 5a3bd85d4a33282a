"""Per-wheel friction identification (I1) from encoders and commanded forces (issue 6)."""

import numpy as np
import pytest

from ropod.analysis import coupling as cp
from ropod.identify.wheels import fixed_config, identified_nominal, identify_wheels
from ropod.params import ParameterError


@pytest.mark.parametrize("unevenness", [(1.0, 1.0, 1.0), (1.3, 1.0, 1.0), (0.7, 1.25, 0.9)])
def test_each_wheels_coulomb_and_damping_are_recovered(unevenness):
    # (I1) holds exactly at constant rim speed; what remains is encoder quantisation over
    # 1 s windows and the PD's settling. Measured: Coulomb within 0.03 %, damping within
    # 0.9 % (the damping is a slope over 0.4 m/s of speed: 0.6 N of force). Budgets
    # 0.2 % and 3 %, and the 95 % interval of the Coulomb fit must hold the true value.
    base = cp.coupled_base(unevenness)
    ident = identify_wheels(base)
    true_c = np.array([w.coulomb for w in base.params_obj.wheels])
    true_d = np.array([w.damping for w in base.params_obj.wheels])
    np.testing.assert_allclose(ident.coulomb, true_c, rtol=2e-3)
    np.testing.assert_allclose(ident.damping, true_d, rtol=3e-2)
    for fit, c in zip(ident.fits, true_c):
        assert fit.intercept.lower - 1e-3 * c <= c <= fit.intercept.upper + 1e-3 * c
    # the nominal takes the lower bounds (real >= nominal, eq. (34)), never above the truth by
    # more than the fit's own rounding
    nominal = ident.nominal()
    assert np.all(np.array(nominal.coulomb) <= true_c * (1 + 1e-3))
    assert ident.nominal("value").coulomb == pytest.approx(tuple(ident.coulomb))


def test_identification_leaves_the_given_plant_alone_and_is_reproducible():
    base = cp.coupled_base((1.2, 0.8, 1.0))
    a, b = identify_wheels(base), identify_wheels(base.params_obj)
    np.testing.assert_array_equal(a.forces, b.forces)  # same kernel, same inputs: bit-identical
    assert base.state.tobytes() == bytes(base.state.nbytes)  # not moved: every field still zero
    assert identified_nominal(base) == a.nominal()
    config = fixed_config(base, safety=False, identification=a)
    assert config.wheel_nominal == a.nominal() and config.geometry is None
    assert config.compliant_axes == ("x", "y", "phi")


def test_validation():
    base = cp.coupled_base()
    with pytest.raises(ParameterError, match="speeds"):
        identify_wheels(base, speeds=[0.2])
    with pytest.raises(ParameterError, match="speeds"):
        identify_wheels(base, speeds=[-0.1, 0.2, 0.3])
    with pytest.raises(ParameterError, match="base"):
        identify_wheels("base")
    with pytest.raises(ParameterError, match="bound"):
        identify_wheels(base).nominal("upper")


def test_through_the_drive_protocol_it_finds_the_same_wheels():
    # The procedure driven through WheelBase (wheel encoders 8192 counts/rev, wheel
    # forces) on a simulated base with wheels 30 % uneven. Measured: Coulomb within
    # 1.1e-4 of the truth and of the compiled run; damping within 0.8 % of the truth
    # (roller damping folded in, as documented) and 0.9 % of the compiled run, whose
    # encoders quantise the body axes instead. Bounds: 0.1 % and 2 %.
    from ropod.analysis.coupling import coupled_base
    from ropod.identify.wheels import identify_wheels_on
    from ropod.sim.wheel_base import SimulatedWheelBase

    plant = coupled_base((1.3, 1.0, 0.7))
    wheels = plant.params_obj.wheels
    compiled = identify_wheels(plant)
    sim = SimulatedWheelBase(plant)
    protocol = identify_wheels_on(sim)
    for j, w in enumerate(wheels):
        assert protocol.coulomb[j] == pytest.approx(w.coulomb, rel=1e-3)
        assert protocol.coulomb[j] == pytest.approx(compiled.coulomb[j], rel=1e-3)
        assert protocol.damping[j] == pytest.approx(w.damping, rel=0.02)
        assert protocol.damping[j] == pytest.approx(compiled.damping[j], rel=0.02)
    assert not sim.enabled  # left disabled, after a zero write


def test_through_the_drive_protocol_a_lost_sample_aborts_safely():
    from ropod.analysis.coupling import coupled_base
    from ropod.identify.common import IdentificationError
    from ropod.identify.wheels import identify_wheels_on
    from ropod.sim.faults import Fault, FaultyBase
    from ropod.sim.wheel_base import SimulatedWheelBase

    sim = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)))
    with pytest.raises(IdentificationError, match="did not answer"):
        identify_wheels_on(FaultyBase(sim, [Fault("drop", 500, 501)]))
    assert not sim.enabled
    assert np.all(sim.truth.applied_wheel_force == 0.0)


def test_four_wheel_base_each_wheels_coulomb_and_damping_within_the_stated_bounds():
    # Four omni wheels at 90 deg, uneven, no roller damping (which (I2) does not separate):
    # no twist turns one wheel alone, so the joint fit of (I2) over translations and turns
    # must recover each wheel. (I2) holds exactly at constant twist; encoder quantisation and
    # the PD's settling remain, so the truth must lie in each 95 % interval (widened by 0.1 %
    # of the value for the deterministic settling bias), and each value near the truth:
    # budgets 1 % (Coulomb) and 5 % (damping, a slope over 0.4 m/s of rim speed).
    import math

    from ropod.kinematics import OmniGeometry
    from ropod.params import TABLE_I
    from ropod.plant.omni import OmniParams, WheelFriction

    geometry = OmniGeometry(0.06, 0.25, tuple(math.radians(a) for a in (0.0, 90.0, 180.0, 270.0)))
    wheels = tuple(WheelFriction(d, c) for d, c in ((6.0, 9.0), (8.0, 12.0), (5.0, 7.5), (7.0, 10.0)))
    real = TABLE_I.value
    ident = identify_wheels(OmniParams(real.x.mass, real.phi.mass, wheels, geometry))
    true_c = np.array([w.coulomb for w in wheels])
    true_d = np.array([w.damping for w in wheels])
    np.testing.assert_allclose(ident.coulomb, true_c, rtol=1e-2)
    np.testing.assert_allclose(ident.damping, true_d, rtol=5e-2)
    for fit, c, d in zip(ident.fits, true_c, true_d):
        assert fit.intercept.lower - 1e-3 * c <= c <= fit.intercept.upper + 1e-3 * c
        assert fit.slope.lower - 1e-3 * d <= d <= fit.slope.upper + 1e-3 * d
    assert ident.speeds.shape[0] == 4 and np.all(np.abs(ident.speeds) > 0.0)  # every wheel slid
