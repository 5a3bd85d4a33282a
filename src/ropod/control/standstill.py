"""The standstill aid: a push on a standing base, seen in the drive train's pre-sliding deflection.

The thesis's observer sees a push only once the wheels turn, so from rest "the
user has to overcome the robot's static friction themselves" (its conclusion).
A real drive train deflects elastically before it slides (pre-sliding, the
LuGre bristles of ``ropod.plant.presliding``): under a force ``F`` below
breakaway the encoders read ``F / sigma0``. The standstill aid reads that
deflection, from the encoders only, with the bristle stiffness ``sigma0`` and
the breakaway ``F_b`` identified by the slow force ramp
(``ropod.identify.presliding``), and supplies a share of it.

Per axis, with ``x_f`` the encoder position through a first-order low-pass
(``filter_time``: it averages encoder noise) and ``x_0`` the rest position
(the anchor):

    F_br(d) = F_b (1 - exp(-sigma0 d / F_b)) sgn(x_f - x_0)                       (S1)
    F_aid  -> c F_br(max(|x_f - x_0| - x_engage, 0)), at most ``rate`` F_b per second  (S2)
    c       = 1 - r F_c,d / F_b                                                   (S3)

(S1) is the quasi-static pre-sliding curve of a slow push from rest,
``x = -(F_b / sigma0) ln(1 - F / F_b)`` (P1 of ``ropod.identify.presliding``),
read backwards: a linear spring ``sigma0 x`` would read the curve's
logarithmic growth near breakaway as more push, a positive feedback that
starts the base at a fraction of a newton. In a quasi-static pre-sliding the
bristles carry the push and the aid, ``F_br(|x - x_0|) = F_push + F_aid``,
so with (S2) settled (and ``x_engage`` small) ``F_aid = c (F_push +
F_aid)``: the bristle force reaches ``F_b`` (the base slides) at ``F_push =
(1 - c) F_b = r F_c,d``, the *felt breakaway*, ``felt_ratio`` ``r`` times the
felt Coulomb friction, plus ``c sigma0 x_engage`` (the deflection the aid
does not trust). The loop gain is ``c`` (< 1): with an identified ``sigma0``
off by a factor ``e`` it is about ``c e``, stable while ``e < 1 / c`` (1.23
on Table I's x axis with the default ratio; the identification is within a
few per cent). The aid alone is at most ``c F_b < F_b``: it cannot start a
base whose static friction is the identified breakaway.

(S2) reads the deflection less ``x_engage``, the least deflection the reading
allows: with a plain ``c F_br(|x_f - x_0|)`` a quantised reading has fixed
points with no push (``n`` counts read while the aid alone deflects ``c n``
counts, for ``n <= 1 / (2 (1 - c))``), an aid that would stay after a push
is released.

Engagement: ``x_engage = max(q / 2, 4 sigma_f)`` with ``q`` the encoder count
and ``sigma_f`` the encoder noise through the low-pass (white noise of
standard deviation ``sigma``: ``sigma sqrt((1 - a) / (1 + a))``, ``a`` the
pole): half a count is the first change a noise-free encoder shows, four
filtered standard deviations what noise does not reach (a 3e-5 chance per
sample).

Phases (:class:`Phase`), per axis:

- ``MOVING``: the laws act; the aid decays at its rate; the anchor follows
  ``x_f``. When ``x_f`` stays within ``stop_band = F_b / sigma0 + 2 q`` (the
  largest bristle spring-back, and two counts) for ``stop_time``, the base
  has stopped: ``SETTLING``.
- ``SETTLING``: the laws are held off (their friction compensation would
  answer the bristles' spring-back with a stick-slip cycle), no aid; when
  ``x_f`` stays within ``x_engage`` for ``settle_time``, the anchor is taken:
  ``REST``.
- ``REST``: the laws held off, the aid (S1-S2) acts; the anchor forgets a
  constant deflection over ``forget_time`` (a push that was already there
  when the base came to rest does not stay as an offset). When the deflection
  exceeds ``x_slide = max(3 F_b / sigma0, 2 q)`` (95 % of ``F_b`` on the
  quasi-static pre-sliding curve, ``ropod.identify.presliding`` (P1)), the
  base slides: ``MOVING``.

The handover (S4), in ``MOVING`` after a start from ``REST``: while the
speed is within the friction deadband (where the laws' friction
compensation is a ramp, ``sgn(v) = v / v_d``) the observer is fed the
bristle force the start reached as the base's friction, and the aid is
``F_aid,0 (1 - |sgn(v)|)``: it gives way to the laws as their compensation
ramps up, and comes back if the speed falls into the deadband again. The
start is over (nominal friction, no aid until the next rest) once the speed
stayed out of the deadband for ``stop_time``: encoder noise takes the speed
estimate out of it for a few periods while the base only creeps, and a
handover then left the creeping base to the deadband's ramp, under which it
stood again (docs/theory.md).

"Held off" is a factor on the laws' aid (the Section IX-A fade's alpha),
moved by at most ``1 / handover_time`` per second, so the laws come in and go
out without a step; while they are held off the observer is fed (S1) as the
base's friction, so that its estimate is the push at the handover.

With the felt friction along the motion (``ControllerConfig.planar_friction``: the felt
Coulomb friction is ``F_c,d`` in every direction of the plane) the felt breakaway follows
it (S5). The decoupled plant's static friction is a box, each axis at its own ``F_b``, so a
push ``P`` at an angle meets it on both axes at once; with the per-axis share (S3) axis i
breaks away at ``P u_i = r F_c,d`` (``u`` the push's unit direction), a diagonal push at
``sqrt(2) r F_c,d``. With x and y both at rest the shares are taken from the push's
direction instead,

    c_i = 1 - r F_c,d u_i / F_b,i,   u = (p_x, p_y) / |p|,   p_i = F_br,i - F_aid,i         (S5)

(``p`` the bristles' force less the aid's own: the person's push), clipped to
``[0, SHARE_LIMIT]``: settled, axis i's bristles carry ``P u_i / (1 - c_i) = P F_b,i / (r
F_c,d)``, which reaches ``F_b,i`` on both axes at ``P = r F_c,d`` whatever the direction. Along
an axis (``u = (1, 0)``) it is (S3). The engagement offsets ``c_i sigma0 x_engage`` stay per
axis and add along a diagonal (they are what the reading allows), and an axis pushed at less
than ``1 - SHARE_LIMIT`` of the felt breakaway keeps the limit (the loop gain's margin).

Where the physics hides the push: on the quasi-static curve (P1) the first
count shows at ``F_1 = F_b (1 - exp(-sigma0 q / (2 F_b)))``, below ``F_b``
but only beyond 95 % of it where ``sigma0 q / 2 > 3 F_b``: there no reading
changes in time and the aid cannot act (``ropod.analysis.breakaway``,
docs/theory.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from ..params import ParameterError, PerAxis, check_positive, per_axis

# Engagement at this many standard deviations of the filtered encoder noise.
NOISE_SIGMAS = 4.0
# The handover to the laws: the deflection at 95 % of F_b on the quasi-static curve, 3 F_b / sigma0.
SLIDE_DEFLECTIONS = 3.0
# The largest share c (the aid's loop gain): a 5 % error of the identified stiffness stays stable.
SHARE_LIMIT = 0.95


class Phase(IntEnum):
    """The standstill aid's phase of one axis (the zeroed state is MOVING: the laws act)."""

    MOVING = 0    # the laws act, no aid
    SETTLING = 1  # stopped: laws held off, waiting for the bristles to settle
    REST = 2      # at rest: laws held off, the aid reads the deflection


@dataclass(frozen=True)
class StandstillAid:
    """The standstill aid's settings (module docstring, S1-S3).

    stiffness: identified bristle stiffness sigma0 per axis (N/m, N/m, N m/rad), > 0.
    breakaway: identified breakaway force F_b per axis (N, N, N m), > 0.
    resolution: encoder count per axis (m, m, rad), > 0.
    noise_std: encoder position noise per axis (m, m, rad), >= 0.
    felt_ratio: the felt breakaway over the felt Coulomb friction F_c,d (1), > 0.
    rate: the aid's largest change per second as a fraction of F_b (1/s), > 0.
    filter_time: the position low-pass's time constant (s), > 0.
    stop_time, settle_time, handover_time, forget_time: s, > 0 (module docstring).
    """

    stiffness: PerAxis | tuple | float
    breakaway: PerAxis | tuple | float
    resolution: PerAxis | tuple | float
    noise_std: PerAxis | tuple | float = 0.0
    felt_ratio: float = 1.0
    rate: float = 2.0
    filter_time: float = 0.05
    stop_time: float = 0.1
    settle_time: float = 0.3
    handover_time: float = 0.1
    forget_time: float = 20.0

    def __post_init__(self) -> None:
        for name in ("stiffness", "breakaway", "resolution"):
            object.__setattr__(self, name, per_axis(f"standstill.{name}", getattr(self, name), check_positive))
        object.__setattr__(self, "noise_std", per_axis("standstill.noise_std", self.noise_std))
        for name in ("felt_ratio", "rate", "filter_time", "stop_time", "settle_time", "handover_time",
                     "forget_time"):
            object.__setattr__(self, name, check_positive(f"standstill.{name}", getattr(self, name)))

    def _axis(self, name: str, axis: int) -> float:
        return tuple(getattr(self, name))[axis]

    def share(self, coulomb_desired: float, axis: int) -> float:
        """(S3) c = 1 - r F_c,d / F_b (0 when the felt breakaway is above F_b: no aid needed)."""
        return max(0.0, 1.0 - self.felt_ratio * coulomb_desired / self._axis('breakaway', axis))

    def engage(self, axis: int, dt: float) -> float:
        """x_engage = max(q / 2, 4 sigma_f) (m or rad)."""
        a = self.filter_pole(dt)
        filtered_noise = self._axis('noise_std', axis) * math.sqrt((1.0 - a) / (1.0 + a))
        return max(0.5 * self._axis('resolution', axis), NOISE_SIGMAS * filtered_noise)

    def slide(self, axis: int) -> float:
        """x_slide = max(3 F_b / sigma0, 2 q) (m or rad): the base slides beyond it."""
        return max(SLIDE_DEFLECTIONS * self._axis('breakaway', axis) / self._axis('stiffness', axis), 2.0 * self._axis('resolution', axis))

    def stop_band(self, axis: int) -> float:
        """F_b / sigma0 + 2 q (m or rad): a base staying within it for stop_time has stopped."""
        return self._axis('breakaway', axis) / self._axis('stiffness', axis) + 2.0 * self._axis('resolution', axis)

    def filter_pole(self, dt: float) -> float:
        """a = exp(-dt / filter_time): the position low-pass's pole per period."""
        return math.exp(-check_positive("dt", dt) / self.filter_time)

    def check_for(self, coulomb_desired) -> None:
        """The loop gain c must stay below 1 with margin for sigma0's identification error."""
        for i, f in enumerate(coulomb_desired):
            if not self.share(f, i) < SHARE_LIMIT:
                raise ParameterError(
                    f"standstill.felt_ratio = {self.felt_ratio!r}: the aid's share c = 1 - r F_c,d / F_b = "
                    f"{self.share(f, i):.4g} on axis {('x', 'y', 'phi')[i]} must be < {SHARE_LIMIT:g} (its loop gain; a 5 % error of "
                    "the identified stiffness would make it unstable)")


__all__ = ["NOISE_SIGMAS", "Phase", "SHARE_LIMIT", "SLIDE_DEFLECTIONS", "StandstillAid"]
