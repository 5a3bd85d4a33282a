"""The omni base with a docked cart, closed loop: the declared axle against the undeclared controller.

References: the axle's reaction to the controller's wrench on the pair's true mass matrix
(the plant's, not the controller's), the fixed wheels' grip (mu times their share of the
cart's weight, the plant's contact records), and the desired felt dynamics (Table IV),
measured with the felt-walk fit of Section VIII along the fixed wheels.
"""

import math

import numpy as np
import pytest

from ropod.analysis.felt import felt_walk, felt_walk_least_duration, fit_felt_run
from ropod.control import ControllerConfig
from ropod.params import TABLE_IV
from ropod.plant.castor import OmniWheels
from ropod.sim.docked import pair_model, simulate_docked, slab_cart
from ropod.sim.operator import held_wrench

BASE = OmniWheels()


@pytest.mark.parametrize("mass, axle, com", [(20.0, 0.3, (0.0, 0.0)), (300.0, 0.8, (-0.3, 0.05))])
def test_with_the_axle_declared_the_drives_push_nothing_into_it_while_the_pair_turns(mass, axle, com):
    # 60 N sideways at the base's centre: the pair turns about the fixed axle. Undeclared, the
    # observer reads the axle's reaction as a push and the laws amplify it into the axle
    cart = slab_cart(mass, axle, com)
    nominal, declared = pair_model(BASE, cart)
    held = {}
    for name, axle_ in (("undeclared", None), ("declared", declared)):
        run = simulate_docked(cart, held_wrench((0.0, 60.0, 0.0)), 4.0, ControllerConfig(nominal=nominal, axle=axle_))
        assert run.response.first_fault == 0
        held[name] = float(np.sqrt(np.mean(run.held ** 2)))
        if axle_ is not None:
            w = run.response.velocity[:, 2]
            assert np.abs(w).max() > 0.05  # it turned (rad/s)
    assert held["undeclared"] > 2.0  # N RMS: the failure the declaration removes (measured 6.7 and 30 N)
    assert held["declared"] < 1.0  # the requirement; measured 0.000: the nominal is the pair's own


def test_pushed_along_the_docked_pair_feels_the_desired_mass():
    cart = slab_cart(20.0, 0.3)
    nominal, axle = pair_model(BASE, cart)
    duration = felt_walk_least_duration("x")
    run = simulate_docked(cart, felt_walk("x", duration), duration, ControllerConfig(nominal=nominal, axle=axle))
    felt = fit_felt_run(run.response.timepts, run.response.velocity, run.response.push, "x")
    # within 5 % of Table IV's 18 kg (the requirement; the observer's lag term adds +0.6 %,
    # docs/theory.md, measured 18.2 kg), the felt Coulomb friction within 10 % of its 5 N
    assert felt.mass == pytest.approx(TABLE_IV.x.mass, rel=0.05)
    assert felt.coulomb == pytest.approx(TABLE_IV.x.coulomb, rel=0.1)
    assert np.sqrt(np.mean(run.held ** 2)) < 1.0


def test_no_fixed_wheel_slides_under_a_60_n_push_in_any_direction():
    # the lightest cart has the least grip: mu m g / 4 = 39 N a fixed wheel for 20 kg
    cart = slab_cart(20.0, 0.3)
    nominal, axle = pair_model(BASE, cart)
    config = ControllerConfig(nominal=nominal, axle=axle)
    for angle in np.arange(8) * math.pi / 4:
        run = simulate_docked(cart, held_wrench((60.0 * math.cos(angle), 60.0 * math.sin(angle), 0.0)), 4.0, config)
        assert not run.sliding.any(), f"a fixed wheel slid under a push at {math.degrees(angle):.0f} deg"
        assert run.response.first_fault == 0


def test_the_base_alone_runs_the_same_loop():
    # no cart: the pair model is refused (no axle), the loop runs the base; its geometry must be the base's
    run = simulate_docked(None, held_wrench((40.0, 0.0, 0.0)), 2.0)
    assert run.axle is None and not run.held.any()
    assert run.response.velocity[:, 0].max() > 0.1
    from ropod.kinematics import OmniGeometry
    from ropod.params import ParameterError
    with pytest.raises(ParameterError, match="geometry"):
        simulate_docked(None, held_wrench((40.0, 0.0, 0.0)), 1.0,
                        ControllerConfig(geometry=OmniGeometry(centre_distance=0.3)))
