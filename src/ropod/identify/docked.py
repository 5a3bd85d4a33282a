"""Dock, identify, push: the controller re-tuned to a cart it has just docked under.

The flow a pod follows after docking (Section VII-A's quick mass procedure, along the
fixed wheels): a person walks the pair on the base's own model with the axle declared
(heavy: eq. (28)'s felt mass is the desired one plus the cart's); the person lets go;
the quick mass procedure runs along x on the docked pair; the controller, active at
rest, is re-tuned bumplessly (``set_config``) to the identified pair, with the thesis's
assistance ratio (``proportional_desired``); the person walks it again.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..control import CompliantController, ControllerConfig
from ..params import AxisParams, RobotParams
from ..plant.castor import Cart, OmniWheels
from ..sim.docked import DockedBase
from ..sim.incline import largest_force_step
from ..sim.operator import person_wrench, walk
from .procedures import proportional_desired
from .quick_mass import QuickMassResult, quick_mass

REST = 1.0    # s at rest after the person lets go, and before the re-tuned walk
SWITCH = 0.5  # s from the controller's reactivation at rest to its re-tuning


@dataclass(frozen=True)
class DockedFlow:
    """The flow's time series and what it found.

    timepts (N,) s; velocity (N, 3) the true body twist; push (N, 3) the person's push; force (N, 3)
    the wrench the drives applied (the controller's or the procedure's); phase (N,) 0 walked on
    the base's model, 1 the quick mass procedure, 2 at rest and re-tuned at ``switch_time``, 3
    walked on the identified model. quick: the procedure's result; nominal: the identified pair's
    model; switch_step: the largest change of the commanded wrench's planar force in one period
    within 0.1 s of the switch (N); walk_push_before, walk_push_after: the person's push RMS
    along x while holding the walking speed (N).
    """

    timepts: np.ndarray
    velocity: np.ndarray
    push: np.ndarray
    force: np.ndarray
    phase: np.ndarray
    quick: QuickMassResult
    nominal: RobotParams
    switch_time: float
    switch_step: float
    walk_push_before: float
    walk_push_after: float


class _Recorded(DockedBase):
    """A :class:`DockedBase` that keeps, per period, the time, twist, push and applied wrench."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.rows: list[tuple] = []
        self.phase = 0

    def write(self, force) -> None:
        applied = np.asarray(force, float) if self.enabled else np.zeros(3)
        super().write(force)
        self.rows.append((self._k * self.dt, *self.plant.state[0].twist, *self.push, *applied, self.phase))


def _walked(docked: _Recorded, controller: CompliantController, speed: float, hold: float) -> float:
    """A person walks the pair along x at ``speed`` for ``hold`` s and stops it; then REST s at rest.
    Returns the push RMS (N) along x while the speed is held."""
    person = walk("x", speed, hold=hold, start=0.0)
    n = int(round((2 * abs(speed) / 0.5 + hold + REST) / docked.dt))
    t0 = docked.read()[0]
    timepts = t0 + np.arange(n) * docked.dt
    scripted, target = person.sample(timepts - t0)
    hand, state = person.kernel_params(), np.zeros(3)
    held = []
    for k in range(n):
        t, position = docked.read()
        out = controller.update(t, position)
        person_wrench(hand, state, scripted[k], target[k], docked.plant.state[0].twist, docked.dt, True, docked.push)
        docked.write(out)
        if abs(target[k, 0] - speed) < 1e-12:
            held.append(docked.push[0])
    docked.push[:] = 0.0
    return float(np.sqrt(np.mean(np.square(held))))


def _rest(docked: _Recorded, controller: CompliantController, seconds: float) -> None:
    for _ in range(int(round(seconds / docked.dt))):
        t, position = docked.read()
        docked.write(controller.update(t, position))


def dock_identify_push(cart: Cart, config: ControllerConfig, *, base: OmniWheels | None = None,
                       speed: float = 0.6, hold: float = 3.0, noise_counts: float = 0.5,
                       seed: int = 0) -> DockedFlow:
    """Run the flow on ``cart`` docked under ``base`` (Table I's omni base by default).

    config: the controller before docking, with the cart's axle declared (its nominal the base's
    own). The identified nominal: the quick mass procedure's mass on x and y (one rigid body),
    ``config``'s nominal damping and friction, and its yaw inertia (not identified along the
    fixed wheels; below the pair's, the stable side of eq. (20)).
    """
    docked = _Recorded(cart, base, config.dt, noise_counts=noise_counts, seed=seed)
    docked.enable()
    controller = CompliantController(config)
    controller.activate()
    before = _walked(docked, controller, speed, hold)
    docked.phase = 1
    controller.deactivate()
    quick = quick_mass(docked, "x")
    docked.enable()  # the procedure leaves the drives off
    docked.phase = 2
    mass = quick.mass if quick.ok else config.nominal.x.mass
    nominal = RobotParams(AxisParams(mass, config.nominal.x.damping, config.nominal.x.coulomb),
                          AxisParams(mass, config.nominal.y.damping, config.nominal.y.coulomb), config.nominal.phi)
    controller.activate()
    _rest(docked, controller, SWITCH)
    switch_time = docked.read()[0]
    controller.set_config(dataclasses.replace(config, nominal=nominal, desired=proportional_desired(nominal)))
    _rest(docked, controller, REST)
    docked.phase = 3
    after = _walked(docked, controller, speed, hold)
    rows = np.array(docked.rows)
    t, force = rows[:, 0], rows[:, 7:10]
    return DockedFlow(t, rows[:, 1:4], rows[:, 4:7], force, rows[:, 10].astype(int), quick, nominal,
                      switch_time, largest_force_step(t, force, switch_time, 0.1), before, after)


__all__ = ["DockedFlow", "dock_identify_push"]
