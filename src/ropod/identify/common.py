"""What every identification procedure shares: failure reasons, the safe stop, the drive loop.

A procedure is a compiled per-period kernel ``force = step(P, S, position)``
(parameters ``P``, state ``S``, the encoder position of the identified axis)
that reports its progress in ``S[0]`` (:data:`RUNNING`, :data:`DONE` or a
failure code). :func:`drive` runs such a kernel against any
:class:`ropod.interface.Base`, one ``read`` and one ``write`` per period; the
batch runners of :mod:`ropod.identify.batch` run the *same* kernels against
the plant kernel for sweeps over many simulated robots.

Safe stop: whatever ends a procedure (success, a failure the kernel detects,
an exception in the caller's base), the last thing written is zero force; on
failure the base is also disabled.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit_inline
from ..params import AXES, ParameterError

RUNNING = 0.0
DONE = 1.0
# failure codes (S[0] >= FAIL_MIN)
FAIL_FORCE_LIMIT = 2.0       # force limit reached before breakaway
FAIL_NO_REST = 3.0           # never came to rest after a step of the procedure
FAIL_NO_MOTION = 4.0         # no motion measured at the excitation
FAIL_AMPLITUDE = 5.0         # force limit leaves no sine amplitude that dominates friction
FAIL_NOT_CERTIFIED = 6.0     # over-compensation (the guarantee's condition) never verified
FAIL_TRAVEL = 7.0            # travel limit exceeded (the robot ran away)
FAIL_TIMEOUT = 8.0           # the procedure took longer than its own upper bound
FAIL_TRACKING = 9.0          # tracking controller lost the reference (blocked or force limit)
FAIL_MIN = FAIL_FORCE_LIMIT

REASONS = {
    FAIL_FORCE_LIMIT: "force limit reached before breakaway (blocked, e.g. against a wall, or "
                      "static friction above the force limit)",
    FAIL_NO_REST: "the axis did not come to rest after the force was removed",
    FAIL_NO_MOTION: "no motion measured at the excitation frequency (blocked, or below the "
                    "encoder resolution)",
    FAIL_AMPLITUDE: "force limit: the sine amplitude left next to the friction feed-forward "
                    "cannot dominate the friction",
    FAIL_NOT_CERTIFIED: "the friction feed-forward was never measured to over-compensate the "
                        "friction, so the estimate is not guaranteed below the true mass",
    FAIL_TRAVEL: "travel limit exceeded",
    FAIL_TIMEOUT: "the procedure exceeded its time limit",
    FAIL_TRACKING: "the tracking controller lost the reference (force limit reached or "
                   "no motion: blocked?)",
}


class IdentificationError(RuntimeError):
    """A procedure could not succeed; the base was stopped (zero force, disabled).

    axis: the axis being identified; reason: what went wrong, in words;
    code: the failure code (one of the ``FAIL_*`` constants).
    """

    def __init__(self, axis: str, reason: str, code: float | None = None):
        super().__init__(f"{axis}: {reason}")
        self.axis = axis
        self.reason = reason
        self.code = code


def axis_index(axis: str) -> int:
    if axis not in AXES:
        raise ParameterError(f"axis = {axis!r}: must be one of {AXES}")
    return AXES.index(axis)


def safe_stop(base, disable: bool) -> None:
    """Write zero force (and disable the drives if asked)."""
    try:
        base.write(np.zeros(3))
    finally:
        if disable:
            base.disable()


def drive(base, axis: str, step, P: np.ndarray, S: np.ndarray, max_periods: int,
          progress=None, progress_every: int = 1000) -> tuple[int, np.ndarray]:
    """Run kernel ``step`` on ``axis`` of ``base`` until it stops; returns (periods, positions).

    ``positions`` are the encoder readings of the axis, one per period. The
    kernel is given only the encoder position; the base sees only the force.
    Stops after ``max_periods`` in any case. Whatever happens, the last write
    is zero force; on a failure (or an exception) the base is disabled.
    """
    i = axis_index(axis)
    force = np.zeros(3)
    positions = np.empty(max_periods + 1)
    n = 0
    ok = False
    base.enable()
    try:
        while n <= max_periods:
            _, position = base.read()
            x = float(position[i])
            positions[n] = x
            force[i] = step(P, S, x)
            base.write(force)
            n += 1
            if progress is not None and n % progress_every == 0:
                progress()
            if S[0] != RUNNING:
                break
        ok = S[0] == DONE
    finally:
        safe_stop(base, disable=not ok)
    return n, positions[:n]


__all__ = [
    "DONE", "FAIL_AMPLITUDE", "FAIL_FORCE_LIMIT", "FAIL_MIN", "FAIL_NOT_CERTIFIED",
    "FAIL_NO_MOTION", "FAIL_NO_REST", "FAIL_TIMEOUT", "FAIL_TRACKING", "FAIL_TRAVEL",
    "IdentificationError", "REASONS", "RUNNING", "axis_index", "drive", "safe_stop",
]


@njit_inline
def rest_block(S, n, total, low, high, prev, wait, x, steps):
    """Accumulate one encoder reading ``x`` of a block of ``steps`` readings at rest.

    S[n], S[total], S[low], S[high]: count, sum, min, max of the block;
    S[prev]: the previous block's mean; S[wait]: readings waited in all.
    Returns (block complete, |mean - previous mean|, max - min); a complete
    block starts the next one (its mean becomes the previous).
    """
    if S[n] == 0.0:
        S[low] = x
        S[high] = x
        S[total] = 0.0
    S[total] += x
    S[low] = min(S[low], x)
    S[high] = max(S[high], x)
    S[n] += 1.0
    S[wait] += 1.0
    if S[n] < steps:
        return False, 0.0, 0.0
    mean = S[total] / S[n]
    moved = abs(mean - S[prev])  # NaN for the first block (prev NaN): never "steady"
    S[prev] = mean
    S[n] = 0.0
    return True, moved, S[high] - S[low]
