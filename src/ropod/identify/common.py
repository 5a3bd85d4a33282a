"""What every identification procedure shares: its status, the safe stop, the drive loop.

A procedure is a compiled per-period kernel ``force = step(P, S, position)``:
``P`` its parameters and ``S`` its state, each a one-element NumPy structured
array of the record type declared beside the kernel, and the encoder position
of the identified axis. The state's ``status`` field (a :class:`Status`) is
RUNNING, DONE or why the procedure stopped. :func:`drive` runs such a kernel
against any :class:`ropod.interface.Base`, one ``read`` and one ``write`` per
period; the batch runners of :mod:`ropod.identify.batch` run the *same*
kernels against the plant kernel for sweeps over many simulated robots.

Safe stop: whatever ends a procedure (success, a failure the kernel detects,
an exception in the caller's base), the last thing written is zero force; on
failure the base is also disabled.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from .._jit import entry_point, njit, njit_inline
from ..params import AXES, ParameterError

class Status(IntEnum):
    """A procedure's progress, the ``status`` field of its state: running, done or why it stopped.

    Every code from FORCE_LIMIT on is a failure (:attr:`failed`); its words are in :data:`REASONS`.
    """

    RUNNING = 0
    DONE = 1
    FORCE_LIMIT = 2      # force limit reached before breakaway
    NO_REST = 3          # never came to rest after a step of the procedure
    NO_MOTION = 4        # no motion measured at the excitation
    AMPLITUDE = 5        # force limit leaves no sine amplitude that dominates friction
    NOT_CERTIFIED = 6    # over-compensation (the guarantee's condition) never verified
    TRAVEL = 7           # travel limit exceeded (the robot ran away)
    TIMEOUT = 8          # the procedure took longer than its own upper bound
    TRACKING = 9         # tracking controller lost the reference (blocked or force limit)
    NOT_LEVEL = 10       # the base's IMU measured the floor off level: refused before moving

    @property
    def failed(self) -> bool:
        return self >= Status.FORCE_LIMIT


REASONS = {
    Status.FORCE_LIMIT: "force limit reached before breakaway (blocked, e.g. against a wall, or "
                        "static friction above the force limit)",
    Status.NO_REST: "the axis did not come to rest after the force was removed",
    Status.NO_MOTION: "no motion measured at the excitation frequency (blocked, or below the "
                      "encoder resolution)",
    Status.AMPLITUDE: "force limit: the sine amplitude left next to the friction feed-forward "
                      "cannot dominate the friction",
    Status.NOT_CERTIFIED: "the friction feed-forward was never measured to over-compensate the "
                          "friction, so the estimate is not guaranteed below the true mass",
    Status.TRAVEL: "travel limit exceeded",
    Status.TIMEOUT: "the procedure exceeded its time limit",
    Status.TRACKING: "the tracking controller lost the reference (force limit reached or "
                     "no motion: blocked?)",
    Status.NOT_LEVEL: "the floor is not level: gravity would enter the fit as a push",
}

# Off the level, gravity's in-plane part m g sin(theta) acts on the base like a constant push
# that the procedures would fit as friction (and a steep floor rolls the base away). Level means
# within the slope estimate's accuracy after the IMU's level calibration: 0.5 deg (docs/theory.md,
# "Gravity on a slope"); m g sin(0.5 deg) is 3.1 N on the 36 kg base, 12 % of its x Coulomb friction.
LEVEL_SLOPE = math.radians(0.5)
LEVEL_PERIODS = 200  # periods at rest the check averages: 0.2 s at 1 kHz, 0.2 mg of the part's noise


class IdentificationError(RuntimeError):
    """A procedure could not succeed; the base was stopped (zero force, disabled).

    axis: the axis being identified; reason: what went wrong, in words;
    code: the failure (a :class:`Status`), if a procedure's kernel found it.
    """

    def __init__(self, axis: str, reason: str, code: Status | None = None):
        super().__init__(f"{axis}: {reason}")
        self.axis = axis
        self.reason = reason
        self.code = code


def axis_index(axis: str) -> int:
    if axis not in AXES:
        raise ParameterError(f"axis = {axis!r}: must be one of {AXES}")
    return AXES.index(axis)


class ProtocolReader:
    """One period's reading of a base through the drive protocol, for the procedure ``name``:
    ``pace()`` first (a robot's clock wait; None for a simulated base), then ``base.read()``
    (and ``base.read_pivots()`` with ``pivots``). A read that fails (TimeoutError, OSError) or
    a sample time that does not advance aborts with :class:`IdentificationError`: the
    procedure's speeds would be wrong. ``started``: a sample was read."""

    def __init__(self, base, name: str, pace=None, pivots: bool = False):
        self.base, self.name, self.pace, self.pivots = base, name, pace, pivots
        self.last = math.nan

    @property
    def started(self) -> bool:
        return not math.isnan(self.last)

    def __call__(self):
        """(t, wheel angles, pivot angles or None)."""
        if self.pace is not None:
            self.pace()
        try:
            t, angle = self.base.read()
            pivots = np.asarray(self.base.read_pivots(), dtype=np.float64) if self.pivots else None
        except (TimeoutError, OSError) as err:
            raise IdentificationError(self.name, f"the base did not answer ({err})") from None
        if self.started and not t > self.last:
            raise IdentificationError(self.name, f"sample time {t!r} did not advance")
        self.last = t
        return t, angle, pivots


def safe_stop(base, disable: bool) -> None:
    """Write zero force (and disable the drives if asked)."""
    try:
        base.write(np.zeros(3))
    finally:
        if disable:
            base.disable()


def check_level(base, axis: str, level=None, tolerance: float = LEVEL_SLOPE) -> float | None:
    """Refuse to identify off the level: the floor's slope (rad) as the base's IMU measures it at rest.

    A base without an IMU (no ``read_imu``, :class:`ropod.interface.Base`) cannot be checked:
    None. Otherwise the base, disabled, is read for :data:`LEVEL_PERIODS` periods with zero
    force written (the periods pace a simulated base), and the mean accelerometer reading,
    less ``level``'s offsets (a :class:`ropod.control.gravity.SlopeCompensation` from the
    level calibration; None: none, so an uncalibrated part's offset, +-20 mg for the
    ICM-42688-P, reads as up to 1.2 deg), gives the slope ``atan2(|f_xy|, f_z)``. (A base that
    rolls while the check reads has an in-plane reading of its friction over its mass: still
    off the level.) Raises :class:`IdentificationError` (code ``NOT_LEVEL``) naming the
    measured slope when it exceeds ``tolerance`` (rad).
    """
    read_imu = getattr(base, "read_imu", None)
    if not callable(read_imu):
        return None
    offset = np.zeros(3) if level is None else np.asarray(level.accel_offset, float)
    zero = np.zeros(base.geometry.n_wheels if hasattr(base, "geometry") else 3)
    total = np.zeros(3)
    for _ in range(LEVEL_PERIODS):
        base.read()
        total += np.asarray(read_imu(), float)[:3]
        base.write(zero)
    f = total / LEVEL_PERIODS - offset
    slope = math.atan2(math.hypot(f[0], f[1]), f[2])
    if not slope <= tolerance:
        hint = "" if level is not None else "; with an uncalibrated IMU, calibrate it on the level first"
        raise IdentificationError(axis, f"the floor is not level: the IMU measures a slope of "
                                        f"{math.degrees(slope):.2f} deg (identification needs <= "
                                        f"{math.degrees(tolerance):.2f} deg; gravity would enter the fit as a "
                                        f"push){hint}", Status.NOT_LEVEL)
    return slope


def drive(base, axis: str, step, P: np.ndarray, S: np.ndarray, max_periods: int,
          progress=None, progress_every: int = 1000, level=None) -> tuple[int, np.ndarray]:
    """Run kernel ``step`` on ``axis`` of ``base`` until it stops; returns (periods, positions).

    ``P`` and ``S``: the kernel's parameter and state records (one-element structured
    arrays); ``positions`` are the encoder readings of the axis, one per period. The
    kernel is given only the encoder position; the base sees only the force.
    Stops after ``max_periods`` in any case. Whatever happens, the last write
    is zero force; on a failure (or an exception) the base is disabled. First, on a base
    with an IMU, :func:`check_level` (``level``: its calibration): off the level it raises
    before anything moves.
    """
    i = axis_index(axis)
    check_level(base, axis, level)
    # the kernel's compiled entry for P, S and a float: a quick mass period is 0.2 us, the
    # dispatcher's typing of a recarray 5 us (benchmarks/README.md)
    call = entry_point(step, P, S, 0.0)
    status = S["status"]  # a view: the kernel's writes show
    # plain ints: a numpy integer compared with an IntEnum member costs 10 us
    running, done = int(Status.RUNNING), int(Status.DONE)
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
            force[i] = call(P, S, x)
            base.write(force)
            n += 1
            if progress is not None and n % progress_every == 0:
                progress()
            if status[0] != running:
                break
        ok = status[0] == done
    finally:
        safe_stop(base, disable=not ok)
    return n, positions[:n]


def record_array(dtype: np.dtype) -> np.ndarray:
    """A zeroed one-element array of the record type ``dtype``: a kernel's parameters or state.

    A ``np.recarray``: without numba the kernels run as plain Python, and ``S[0].field``
    then reads and writes the field as the compiled kernels do (numba types it as an
    ordinary array of records).
    """
    return np.zeros(1, dtype).view(np.recarray)


# The fields of a block of readings at rest, in every state that waits for rest
# (m or rad as the axis; counts in readings). Declared once: each procedure's state
# dtype includes them, and rest_block reads them by name.
REST_FIELDS = [
    ("rest_n", np.int64),      # readings in the current block
    ("rest_sum", np.float64),  # their sum (m or rad)
    ("rest_min", np.float64),  # their least (m or rad)
    ("rest_max", np.float64),  # their largest (m or rad)
    ("rest_prev", np.float64), # the previous block's mean (m or rad); NaN before the first
    ("wait", np.int64),        # readings waited for rest in all
]


@njit_inline
def rest_block(s, x, steps):
    """Accumulate one encoder reading ``x`` into the block at rest of state record ``s``.

    ``s`` has the :data:`REST_FIELDS`; a block is ``steps`` readings.
    Returns (block complete, |mean - previous mean|, max - min); a complete
    block starts the next one (its mean becomes the previous).
    """
    if s.rest_n == 0:
        s.rest_min = x
        s.rest_max = x
        s.rest_sum = 0.0
    s.rest_sum += x
    s.rest_min = min(s.rest_min, x)
    s.rest_max = max(s.rest_max, x)
    s.rest_n += 1
    s.wait += 1
    if s.rest_n < steps:
        return False, 0.0, 0.0
    mean = s.rest_sum / s.rest_n
    moved = abs(mean - s.rest_prev)  # NaN for the first block (prev NaN): never "steady"
    s.rest_prev = mean
    s.rest_n = 0
    return True, moved, s.rest_max - s.rest_min


@njit
def fail(s, code, end_phase):
    """Stop the procedure with failure ``code`` (a :class:`Status`): its state enters
    ``end_phase`` (the procedure's own ``Phase.END``, zero force); returns that force, 0.0."""
    s.status = code
    s.phase = end_phase
    return 0.0


@njit_inline
def start_rest(s):
    """Begin waiting for rest: a new block, no previous mean, no readings waited."""
    s.wait = 0
    s.rest_n = 0
    s.rest_prev = np.nan


__all__ = ["LEVEL_PERIODS", "LEVEL_SLOPE", "REASONS", "REST_FIELDS", "IdentificationError", "ProtocolReader", "Status",
           "axis_index", "check_level", "drive", "fail", "record_array", "rest_block", "safe_stop", "start_rest"]
