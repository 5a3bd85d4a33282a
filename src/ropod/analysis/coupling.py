"""Axis coupling on a real (omni-wheel) base: the thesis's three-axis instability.

Section VIII: compliance works per axis, but "during certain movements, uneven
friction in the omni-wheels can create a net torque, which causes the robot
to rotate. [...] the disturbance observer sees this as a user input and thus
the compliant control will react to this incorrect observation. In certain
scenarios this can lead to instability of the system. [...] This issue is not
present when compliant control is active in only the xy direction."

This module reproduces that with the decoupled controller (Table III nominal,
Table IV desired) closed around :class:`ropod.plant.omni.OmniPlant`, and
measures it. Inputs: a base (:func:`coupled_base`), a purely translational
push (:func:`translational_push`), a controller configuration
(:func:`coupling_config`). Outputs: :class:`CouplingMetrics` per run,
:class:`SweepResult` over a seeded random set of bases.

The base. The wheels are fitted to Table I (:func:`ropod.plant.omni.fit_wheels`),
made uneven by a factor per wheel, then all scaled by the smallest common
factor >= 1 that puts every axis's equivalent damping and Coulomb friction
(:meth:`OmniParams.equivalent_decoupled`) at or above Table I. Why: with
per-wheel Coulomb friction along the drives only, the fit cannot match all
three axes (x comes out 34 % below Table I), and a base whose friction lies
*below* the controller's nominal friction is driven by the compensation
itself, on one axis, with or without coupling (eq. (20)'s real >= nominal
rule, which the thesis satisfies by taking Table III at the lower bounds).
Scaling up keeps that rule on every axis, so what fails here fails through
the coupling.

The push. A person pushes with a constant force along a fixed direction of
the *body* frame (a hand on the robot's handle turns with the robot), for a
few seconds, then lets go; the robot should coast to rest. Pure translation:
no torque in the push. Everything rotational is the base's doing.

The twist (:func:`twist_push`): a pure torque, the person turning the robot
on the spot, so that all three axes are exercised.

Metrics (:func:`measure`): path length in the world frame, net rotation and
rotation per metre, largest yaw rate, the fitted exponential growth rate of
|yaw rate| while it rises, time to instability (first |yaw rate| above
:data:`YAW_RATE_UNSTABLE`, or the first fault), whether the robot comes to
rest. :func:`classify` turns them into a failure reason.

The fix (docs/theory.md, "the fix"): the same controller with the
nominal friction and damping per wheel (:class:`ropod.control.wheel_nominal.WheelNominal`,
eq. W1, with the stiction release W2), each wheel's levels identified on the
base by :func:`ropod.identify.wheels.identify_wheels` (encoders and commanded
forces only; :func:`ropod.identify.wheels.fixed_config` builds the whole
configuration). ``run(..., wheel_nominal=...)`` and
``sweep(controllers=("decoupled", "wheel"), nominal_for=...)`` run it side by
side with the decoupled controller; identification sits above analysis, so
it is passed in, not imported.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..control.controller import ControllerConfig
from ..control.wheel_nominal import WheelNominal
from ..params import TABLE_I, ParameterError, RobotParams
from ..plant.omni import OmniParams, OmniPlant
from ..plant.sensors import Encoders
from .felt import FeltDynamics, measure_felt
from ..sim.closed_loop import simulate
from ..sim.response import Response
from ..sim.operator import Operator

# |yaw rate| (rad/s) above which a run counts as unstable: above the upper end
# of the yaw-rate fade (2.5 rad/s, where the safety features stop all aid), so
# a run with safety on that exceeds it is not being helped there by design,
# and 4x the yaw rate a person gives a base when turning it deliberately
# (about 0.75 rad/s, Fig. 13's range midpoint).
YAW_RATE_UNSTABLE = 3.0
# net rotation per metre of path (rad/m) above which an intended translation
# counts as "drifted into rotation": 0.1 rad/m = 5.7 deg per metre. Why this
# value: the passive base (no controller) with one wheel 30 % stickier turns
# 0.13 rad per metre pushed along x (tests/test_omni.py), so a controller
# inside the bound turns a straight push less than the bare wheels would; and
# it is half of 0.2 rad/m (11.5 deg per metre), the turn a person pushing
# straight would have to correct by hand every metre. The fixed controller
# measures at most 0.08 rad/m on the 100-base sweep (tests/test_coupling.py).
ROTATION_PER_METRE_BOUND = 0.1
# at rest: planar speed (m/s) and |yaw rate| (rad/s) at the end of the run below these
REST_SPEED, REST_YAW_RATE = 0.01, 0.05
# window of |yaw rate| (rad/s) over which its exponential growth is fitted:
# above the encoder-quantisation floor, below the saturation of any limit
GROWTH_WINDOW = (0.05, 1.0)

CONFIGURATIONS = ("xyphi", "xy")  # all three axes compliant; x and y only
AXES_OF = {"xyphi": ("x", "y", "phi"), "xy": ("x", "y")}
CONTROLLERS = ("decoupled", "wheel")  # Table III per axis; per-wheel nominal identified on the base
LOADS = ("push", "twist")  # translational push; pure torque


def coupled_base(unevenness=None, real: RobotParams = TABLE_I.value, *,
                 dt: float = 1e-3, **kwargs) -> OmniPlant:
    """An omni-wheel base fitted to ``real``, made uneven, scaled to >= ``real`` on every axis.

    unevenness: factor per wheel on drive damping, Coulomb and static friction
    (wheel 0 front left, 1 rear, 2 front right in the default layout); None: even.
    kwargs go to :meth:`OmniPlant.from_decoupled` (geometry, coriolis, ...).
    The common scale applied is kept as ``plant.scale`` (module docstring).
    """
    geometry = kwargs.get("geometry")
    n = 3 if geometry is None else geometry.n_wheels
    factors = np.ones(n) if unevenness is None else np.asarray(unevenness, dtype=float)
    if factors.shape != (n,) or not np.all(np.isfinite(factors)) or np.any(factors <= 0.0):
        raise ParameterError(f"unevenness = {unevenness!r}: must be {n} finite factors > 0, one per wheel")
    trial = OmniPlant.from_decoupled(real, unevenness=tuple(factors), dt=dt, **kwargs)
    eq = trial.params_obj.equivalent_decoupled()
    ratios = [getattr(r, q) / getattr(e, q) for r, e in zip(real, eq) for q in ("damping", "coulomb")
              if getattr(r, q) > 0.0]
    scale = max(1.0, max(ratios))
    plant = OmniPlant.from_decoupled(real, unevenness=tuple(scale * factors), dt=dt, **kwargs)
    plant.scale = scale
    return plant


def translational_push(direction: float, force: float = 12.0, duration: float = 2.0,
                       start: float = 0.2, breakaway: float = 40.0,
                       breakaway_time: float = 0.2) -> Operator:
    """Body-frame push along ``direction`` (rad from body x): ``breakaway`` N for
    ``breakaway_time`` s, then ``force`` N until ``duration`` s after ``start``.

    The controller cannot help before the base moves (encoders only), so the
    person first overcomes static friction (the base of :func:`coupled_base`
    holds up to 27 N along x, 23 N along y) with 40 N for 0.2 s, then pushes
    12 N: on the felt base of Table IV (18 kg, 5 N Coulomb) about 0.8 m/s, a
    walking push; after letting go it coasts to rest within about 3 s.
    """
    c, s = math.cos(direction), math.sin(direction)

    def push(t):
        on = (t >= start) & (t < start + duration)
        level = np.where(t < start + breakaway_time, breakaway, force) * on
        return np.column_stack([c * level, s * level, np.zeros_like(level)])
    return Operator(push=push, label=f"push {force:g} N at {math.degrees(direction):.0f} deg")


def twist_push(sign: float = 1.0, torque: float = 1.0, duration: float = 1.0, start: float = 0.2,
               breakaway: float = 12.0, breakaway_time: float = 0.05) -> Operator:
    """A person turning the robot on the spot: ``breakaway`` N m for ``breakaway_time`` s,
    then ``torque`` N m until ``duration`` s after ``start``; ``sign`` +1 counter-clockwise.

    The bases of :func:`coupled_base` hold up to 6.4..8 N m in yaw (0.6 x the
    smallest wheel's static level), so 12 N m starts them turning; then
    1 N m, just above the felt 0.9 N m Coulomb of Table IV. With the fixed
    controller the yaw rate peaks at 1.2 rad/s on the sweep's bases (2.3 rad/s
    with its Coulomb nominal 5 % too high), below YAW_RATE_UNSTABLE: a run
    that exceeds it has run away. The felt yaw friction is only 10 % of the
    bases' (0.9 of about 9 N m), so twists are the load most sensitive to the
    nominal friction: eq. (34) on yaw fails once it is about 10 % too high.
    """
    if sign not in (-1.0, 1.0, -1, 1):
        raise ParameterError(f"sign = {sign!r}: must be +1 or -1")

    def push(t):
        on = (t >= start) & (t < start + duration)
        level = sign * np.where(t < start + breakaway_time, breakaway, torque) * on
        zero = np.zeros_like(level)
        return np.column_stack([zero, zero, level])
    return Operator(push=push, label=f"twist {sign * torque:+g} N m")


def coupling_config(configuration: str, safety: bool = True, **kwargs) -> ControllerConfig:
    """The decoupled controller (Table III nominal, Table IV desired) on "xyphi" or "xy" axes.

    safety False: :meth:`ControllerConfig.without_safety` (no fade, no
    acceleration limit, no wheel limits: the Section VIII experiments).
    """
    if configuration not in AXES_OF:
        raise ParameterError(f"configuration = {configuration!r}: must be one of {CONFIGURATIONS}")
    config = ControllerConfig(compliant_axes=AXES_OF[configuration], **kwargs)
    return config if safety else config.without_safety()


@dataclass(frozen=True)
class CouplingMetrics:
    """What one run did. Lengths m, angles rad, rates rad/s, times s.

    path_length: world-frame distance travelled; rotation: net yaw at the end
    (signed); rotation_per_metre: |rotation| / path_length; max_yaw_rate:
    largest |yaw rate|; growth_rate: least-squares slope of ln|yaw rate| (1/s)
    over the first rise through GROWTH_WINDOW (nan if it never rises through
    it); time_to_instability: first time |yaw rate| > YAW_RATE_UNSTABLE or a
    fault trips (nan if neither); at_rest: planar speed and yaw rate at the
    end below REST_SPEED, REST_YAW_RATE; fault: the controller's first fault
    reason ("ok" if none).
    """

    path_length: float
    rotation: float
    rotation_per_metre: float
    max_yaw_rate: float
    growth_rate: float
    time_to_instability: float
    at_rest: bool
    fault: str

    @property
    def unstable(self) -> bool:
        return not math.isnan(self.time_to_instability)


def _growth_rate(timepts: np.ndarray, rate: np.ndarray) -> float:
    lo, hi = GROWTH_WINDOW
    above = np.nonzero(rate > lo)[0]
    if above.size == 0:
        return math.nan
    k0 = above[0]
    over = np.nonzero(rate[k0:] > hi)[0]
    if over.size == 0:
        return math.nan
    k1 = k0 + over[0]
    if k1 - k0 < 3:
        return math.nan
    t, y = timepts[k0:k1], np.log(np.maximum(rate[k0:k1], 1e-300))
    return float(np.polyfit(t, y, 1)[0])


def measure(response: Response) -> CouplingMetrics:
    """:class:`CouplingMetrics` of an omni-plant response (needs ``world_pose``)."""
    if response.world_pose is None:
        raise ParameterError("response: has no world_pose (simulate with plant=an omni base)")
    pose, t = response.world_pose, response.timepts
    path = float(np.sum(np.hypot(np.diff(pose[:, 0]), np.diff(pose[:, 1]))))
    rotation = float(pose[-1, 2] - pose[0, 2])
    rate = np.abs(response.velocity[:, 2])
    over = np.nonzero(rate > YAW_RATE_UNSTABLE)[0]
    t_unstable = float(t[over[0]]) if over.size else math.nan
    faulted = np.nonzero(response.fault != 0)[0]
    if faulted.size and (math.isnan(t_unstable) or t[faulted[0]] < t_unstable):
        t_unstable = float(t[faulted[0]])
    v_end = response.velocity[-1]
    at_rest = bool(math.hypot(v_end[0], v_end[1]) < REST_SPEED and abs(v_end[2]) < REST_YAW_RATE)
    return CouplingMetrics(path_length=path, rotation=rotation,
                           rotation_per_metre=abs(rotation) / path if path > 0.0 else math.nan,
                           max_yaw_rate=float(rate.max()), growth_rate=_growth_rate(t, rate),
                           time_to_instability=t_unstable, at_rest=at_rest, fault=response.reason)


def classify(m: CouplingMetrics, load: str = "push") -> str:
    """"ok", or the first failure: "unstable", "not at rest", "rotation".

    A twist (load "twist") is meant to rotate the base: only "unstable" and
    "not at rest" apply to it.
    """
    if load not in LOADS:
        raise ParameterError(f"load = {load!r}: must be one of {LOADS}")
    if m.unstable:
        return "unstable"
    if not m.at_rest:
        return "not at rest"
    if load == "push" and not m.rotation_per_metre <= ROTATION_PER_METRE_BOUND:
        return "rotation"
    return "ok"


def run(base: OmniPlant | OmniParams, operator: Operator, configuration: str, safety: bool = True,
        duration: float = 10.0, record_every: int = 10, *,
        wheel_nominal: WheelNominal | None = None, **config_fields) -> tuple[Response, CouplingMetrics]:
    """One closed-loop run on ``base``; its response and metrics.

    wheel_nominal None: the decoupled controller; else the fixed controller
    with that per-wheel nominal (e.g. ``identify_wheels(base).nominal()``).
    config_fields: other :class:`ControllerConfig` fields (e.g. ``hold_bandwidth_hz``).
    """
    config = coupling_config(configuration, safety, wheel_nominal=wheel_nominal, **config_fields)
    response = simulate(None, operator, duration, config, plant=base, record_every=record_every)
    return response, measure(response)


@dataclass(frozen=True)
class SweepResult:
    """A seeded sweep: per base b, its wheel factors (B, 3), push direction (B,) rad and
    twist sign (B,); identified (B, 3) the per-wheel Coulomb levels the fixed controller
    uses (N; nan if it was not run); metrics[(controller, configuration, safety, load)]
    a list of B :class:`CouplingMetrics`."""

    unevenness: np.ndarray
    direction: np.ndarray
    twist_sign: np.ndarray
    identified: np.ndarray
    metrics: dict[tuple[str, str, bool, str], list[CouplingMetrics]]

    def _key(self, configuration, safety, controller, load):
        key = (controller, configuration, safety, load)
        if key not in self.metrics:
            raise ParameterError(f"(controller, configuration, safety, load) = {key!r}: not in this sweep")
        return key

    def failures(self, configuration: str, safety: bool, controller: str = "decoupled",
                 load: str = "push") -> dict[str, int]:
        """Counts per failure reason (and "ok") of one configuration."""
        counts = {"ok": 0, "unstable": 0, "not at rest": 0, "rotation": 0}
        for m in self.metrics[self._key(configuration, safety, controller, load)]:
            counts[classify(m, load)] += 1
        return counts

    def failed(self, configuration: str, safety: bool, controller: str = "decoupled",
               load: str = "push") -> int:
        key = self._key(configuration, safety, controller, load)
        return len(self.metrics[key]) - self.failures(configuration, safety, controller, load)["ok"]

    def max_rotation_per_metre(self, configuration: str, safety: bool, controller: str = "decoupled") -> float:
        """Largest rotation per metre over the translational pushes (rad/m)."""
        return max(m.rotation_per_metre for m in self.metrics[self._key(configuration, safety, controller, "push")])


def sweep(n_bases: int = 100, seed: int = 0, spread: float = 0.3, *, duration: float = 10.0,
          force: float = 12.0, configurations=CONFIGURATIONS, safety=(False, True),
          controllers=("decoupled",), loads=("push",),
          nominal_for: Callable[[OmniPlant], WheelNominal] | None = None) -> SweepResult:
    """Bases with wheel factors uniform in [1 - spread, 1 + spread], pushes in uniform
    directions, twists of random sign.

    Each base then gets the common scale of :func:`coupled_base`; each is run
    with every controller, configuration and safety setting on the same push
    (and twist). The fixed controller ("wheel") gets ``nominal_for(base)`` once
    per base (e.g. :func:`ropod.identify.wheels.identified_nominal`). The random draws are in the order factors,
    directions, twist signs, so a sweep's first bases do not depend on n_bases
    nor on which loads run.
    """
    if int(n_bases) != n_bases or n_bases < 1:
        raise ParameterError(f"n_bases = {n_bases!r}: must be an integer >= 1")
    if not 0.0 <= spread < 1.0:
        raise ParameterError(f"spread = {spread!r}: must be in [0, 1)")
    for name, values, allowed in (("controllers", controllers, CONTROLLERS), ("loads", loads, LOADS),
                                  ("configurations", configurations, CONFIGURATIONS)):
        if not values or any(v not in allowed for v in values):
            raise ParameterError(f"{name} = {values!r}: must be a non-empty subset of {allowed}")
    if "wheel" in controllers and not callable(nominal_for):
        raise ParameterError(f"nominal_for = {nominal_for!r}: the 'wheel' controller needs a callable "
                             "base -> WheelNominal")
    n = int(n_bases)
    rng = np.random.default_rng(seed)
    factors = rng.uniform(1.0 - spread, 1.0 + spread, size=(n, 3))
    directions = rng.uniform(-math.pi, math.pi, size=n)
    signs = np.where(np.random.default_rng([seed, 1]).uniform(size=n) < 0.5, -1.0, 1.0)
    identified = np.full((n, 3), math.nan)
    metrics: dict[tuple[str, str, bool, str], list[CouplingMetrics]] = {
        (k, c, s, load): [] for k in controllers for c in configurations for s in safety for load in loads}
    for b, (u, d) in enumerate(zip(factors, directions)):
        base = coupled_base(u)
        operators = {"push": translational_push(float(d), force), "twist": twist_push(float(signs[b]))}
        for k in controllers:
            nominal = None
            if k == "wheel":
                nominal = nominal_for(base)
                identified[b] = nominal.coulomb
            for c in configurations:
                for s in safety:
                    for load in loads:
                        metrics[(k, c, s, load)].append(
                            run(base, operators[load], c, s, duration, wheel_nominal=nominal)[1])
    return SweepResult(factors, directions, signs, identified, metrics)


# A shorter Section VIII protocol for the omni base (three speeds and three
# accelerations per axis instead of 12 + 4: a line through three points still
# has 95 % bounds; the full protocol changes the fixed controller's numbers by
# < 0.1 %, measured on the even base).
FELT_SPEEDS = {"x": (0.2, 0.6, 1.0), "y": (0.2, 0.6, 1.0), "phi": (0.5, 1.5, 2.5)}
FELT_ACCELS = {"x": (0.25, 0.5, 1.0), "y": (0.25, 0.5, 1.0), "phi": (1.0, 2.0, 4.0)}


def felt_on_base(base: OmniPlant | OmniParams, config: ControllerConfig,
                 encoders: Encoders | None = None) -> dict[str, FeltDynamics]:
    """Felt dynamics per axis (x, y, phi) of ``config`` on an omni base, short protocol.

    The hand holds the two other body axes at rest (:func:`ropod.analysis.felt.measure_felt`).
    """
    return {a: measure_felt(None, config, a, speeds=FELT_SPEEDS[a], accels=FELT_ACCELS[a],
                            encoders=encoders, plant=base) for a in ("x", "y", "phi")}


__all__ = [
    "CONFIGURATIONS",
    "CONTROLLERS",
    "LOADS",
    "ROTATION_PER_METRE_BOUND",
    "YAW_RATE_UNSTABLE",
    "CouplingMetrics",
    "SweepResult",
    "classify",
    "coupled_base",
    "coupling_config",
    "felt_on_base",
    "measure",
    "run",
    "sweep",
    "translational_push",
    "twist_push",
]
