"""Dock, identify, push: the quick mass procedure on a docked pair and the bumpless re-tuning.

References: the pair's true mass (the plant's: base and cart), Section VII-A's guarantee that
the quick mass estimate never exceeds it, and the person's push holding a walking speed before
and after (eq. (28): the felt mass and friction fall once the nominal is the pair's).
"""

import numpy as np

from ropod.control import ControllerConfig
from ropod.identify.docked import dock_identify_push
from ropod.params import TABLE_I
from ropod.plant.castor import Cart, OmniWheels
from ropod.plant.omni import fit_wheels
from ropod.sim.docked import pair_model


def test_docked_the_pair_is_identified_and_re_tuned_without_a_step():
    cart = Cart(mass=150.0, inertia=18.6, fixed=((-0.45, 0.3), (-0.45, -0.3)), casters=((0.45, 0.3), (0.45, -0.3)))
    pair, axle = pair_model(OmniWheels(), cart)
    own = fit_wheels(TABLE_I.value).equivalent  # the base's model before docking
    flow = dock_identify_push(cart, ControllerConfig(nominal=own, axle=axle))
    assert flow.quick.ok, flow.quick.reason
    # never above the true mass, and within the procedure's 15 % below it (measured -1.3 %)
    assert 0.85 * pair.x.mass <= flow.nominal.x.mass <= pair.x.mass
    assert flow.nominal.y.mass == flow.nominal.x.mass  # one rigid body
    assert flow.switch_step <= 5.0  # the requirement, N per period at the switch (measured 0.000)
    # on the pair's model the person holds 0.6 m/s with less push (measured 29.8 -> 19.3 N RMS)
    assert flow.walk_push_after < 0.8 * flow.walk_push_before
    assert set(np.unique(flow.phase)) == {0, 1, 2, 3}
    assert np.abs(flow.velocity[-200:, 0]).max() < 0.02  # the person has stopped the pair (m/s)
