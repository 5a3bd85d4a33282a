"""The online mass check: does the base accelerate under its motors as the nominal mass says?

The impedance law multiplies the observer's estimate by ``M_n / M_d - 1``. On a base
lighter than its nominal model by more than the desired mass, eq. (20)'s felt mass
``M_r - M_n + M_d`` is negative and the loop is unstable: a base that has just lost a
300 kg cart, still run on the cart's model. The observer cannot see it (it reads the
excess acceleration as a push), but the motors' own wrench can: its fast part moves the
base by ``M_r^-1``, the person's push and the friction hardly have a fast part.

With ``Delta`` the backward difference and ``L`` a first-order low-pass of bandwidth
``bandwidth_hz`` (per axis, on the raw encoder position ``x`` and the wrench ``F`` the
motors applied over the last period):

    y1 = Delta L^3 F,   y2 = Delta^3 L^3 x            (N/s, m/s^3 ... : M y2 = y1 for a mass M)
    mu = sum_k lambda^k y1' M_n^-1 y1 / sum_k lambda^k y1' y2                         (C2)

``mu`` is the real mass over the nominal one, measured through the motors' force:
about ``1 - M_d / M_n`` on the nominal base (the law's wrench follows the push, whose
fast part moves the base too) and ``M_r / M_n`` times that on a lighter one. The
regression puts the encoder's quantisation in ``y2`` only (the reverse regression:
noise in the regressor would bias ``mu`` towards zero, a false alarm). It judges
only while the motors' wrench has a fast part, ``sum lambda^k y1' M_n^-1 y1`` at
least ``excitation`` (N^2/(kg s^2) ...: a base at rest, quiet, never reaches it),
and latches a mismatch where ``mu < ratio``. The controller then falls back to
``fallback`` (the base's own nominal model, its docked axle dropped; not bumplessly: the
offset would hold the pair's wrench on the lighter base), or without one enters the safe
state (``Fault.MASS_MISMATCH``). A gap of lost periods is stepped period by period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..params import ParameterError, RobotParams, check_positive


@dataclass(frozen=True)
class MassCheck:
    """The online mass check (C2).

    ratio: ``mu`` below which the base is judged lighter than its nominal (1). 0.4 by
    default: on the nominal base ``mu`` is 0.8-1.05 walking (measured, 20-300 kg carts
    docked; 0.49 at worst while a person brakes a 136 kg pair at 0.5 m/s^2), a Table I
    base run on a 100 kg cart's model reads 0.23-0.33, on a 300 kg cart's 0.10-0.14.
    bandwidth_hz: of the low-pass L (Hz); 8 Hz: above the person's push and the observer's
    1 Hz, below the encoder's quantisation noise. forget_time: of the sums (s).
    excitation: least ``sum y1' M_n^-1 y1`` (N^2 kg^-1 s^-2) the check judges on.
    warmup: s after activation before it judges (the filters settle). speed: the least
    planar speed (m/s) it judges at: a base that starts or stops meets its friction's
    breakaway or stick, as fast a force as the motors' (0.1 m/s: a stop from walking speed
    reaches it about 0.2 s before the base stands). moving: how long (s) the base must
    have moved above ``speed`` before it judges (a person's first shove from rest is as
    fast as the motors' wrench: judged, it read 0.22-0.43 on the nominal model). persist:
    how long (s) from a ``mu`` below the ratio, with none judged above it since, latches.
    fallback: the nominal model to fall back to (the base without its cart); None: the
    safe state instead.
    """

    ratio: float = 0.4
    bandwidth_hz: float = 8.0
    forget_time: float = 0.3
    excitation: float = 1.0
    warmup: float = 0.5
    speed: float = 0.1
    moving: float = 0.5
    persist: float = 0.1
    fallback: RobotParams | None = None

    def __post_init__(self) -> None:
        for name in ("ratio", "bandwidth_hz", "forget_time", "excitation", "warmup", "speed", "moving",
                     "persist"):
            check_positive(name, getattr(self, name))
        if not self.ratio < 1.0:
            raise ParameterError(field="ratio", value=self.ratio, rule="must be < 1 (a mass below the nominal)")
        if self.fallback is not None and not isinstance(self.fallback, RobotParams):
            raise ParameterError(field="fallback", value=self.fallback, rule="must be a RobotParams or None")

    def pole(self, dt: float) -> float:
        """a of L: exp(-2 pi bandwidth dt)."""
        return math.exp(-2.0 * math.pi * self.bandwidth_hz * dt)

    def forget(self, dt: float) -> float:
        """lambda: exp(-dt / forget_time)."""
        return math.exp(-dt / self.forget_time)


__all__ = ["MassCheck"]
