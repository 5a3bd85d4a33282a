"""Named worlds for the runtime: what ``ropod run --sim/--loopback`` puts behind the protocol.

Each scenario is a base (:func:`ropod.analysis.coupling.coupled_base`: omni
wheels fitted to Table I, even by default, scaled so that every axis's friction
is at least Table I's; or, with castor drives or a docked cart, the contact plant:
:class:`ropod.sim.contact_base.ContactWheelBase`) and a person (an
:class:`ropod.sim.operator.Operator`).
:func:`world` builds one; :func:`factory` returns it as a picklable callable
for the loopback server's process.
"""

from __future__ import annotations

import functools

from ..analysis.coupling import coupled_base
from ..kinematics import CastorGeometry
from ..analysis.felt import felt_walk
from ..params import ParameterError, check_positive
from ..sim.operator import Operator, walk
from ..plant.castor import Cart, CastorBase, OmniWheels
from ..sim.contact_base import ContactWheelBase
from ..sim.wheel_base import DEFAULT_ANGLE_RESOLUTION, SimulatedWheelBase

SCENARIOS = {
    "idle": "nobody touches the robot (standstill with encoder noise)",
    "walk": "a person walks it at 0.5 m/s along x for 4 s, then stops it",
    "felt": "the felt-dynamics walk along x: two speeds, ramps at 0.1-0.3 m/s^2 (fit_felt_run)",
}


def operator_for(name: str, duration: float) -> Operator:
    if name == "idle":
        return Operator()
    if name == "walk":
        return walk("x", 0.5, accel=0.5, hold=4.0, start=0.5)
    if name == "felt":
        return felt_walk("x", duration)
    raise ParameterError(f"scenario = {name!r}: must be one of {sorted(SCENARIOS)}")


def world(name: str, duration: float, *, unevenness=(1.0, 1.0, 1.0), noise_counts: float = 0.0,
          seed: int = 0, dt: float = 1e-3, castor: CastorGeometry | None = None,
          cart: Cart | None = None) -> SimulatedWheelBase | ContactWheelBase:
    """The simulated base of scenario ``name`` for a run of ``duration`` s.

    noise_counts: encoder noise in counts (standard deviation, seeded). castor: a base on these
    smart-wheel castor drives (a ``CastorBase`` of Table I's mass and rolling friction, pivots at
    0) instead of the omni wheels (``unevenness`` is the omni wheels'). cart: a cart docked on
    the base (:class:`ropod.plant.castor.Cart`); on the omni base then the contact plant's
    Table I wheels (``OmniWheels``, even). Both on the contact plant
    (:class:`ropod.sim.contact_base.ContactWheelBase`).
    """
    check_positive("duration", duration)
    if castor is not None:
        base = CastorBase.on(castor)
    elif cart is None:
        return SimulatedWheelBase(coupled_base(unevenness, dt=dt), operator_for(name, duration), dt=dt,
                                  noise_std=noise_counts * DEFAULT_ANGLE_RESOLUTION, seed=seed)
    elif tuple(unevenness) != (1.0, 1.0, 1.0):
        raise ParameterError(field="unevenness", value=unevenness,
                             rule="is the omni plant's; a docked cart is simulated on the contact plant's "
                                  "even Table I wheels")
    else:
        base = OmniWheels()
    return ContactWheelBase(base, operator_for(name, duration), cart=cart, dt=dt, noise_counts=noise_counts, seed=seed)


def factory(name: str, duration: float, **kwargs):
    """:func:`world` as a picklable zero-argument callable (for the loopback server)."""
    operator_for(name, duration)  # validate the name here, not in the server process
    return functools.partial(world, name, duration, **kwargs)


__all__ = ["SCENARIOS", "factory", "operator_for", "world"]
