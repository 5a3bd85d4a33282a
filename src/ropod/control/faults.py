"""Fault codes of the controller and the runtime around it, each with the reason it prints.

A fault puts the controller in its safe state (zero force and torque on every
axis), latched until ``activate()``. The code is an ``int`` everywhere (the
kernel's return value, the run record, the MCAP log); :class:`Fault` names it
and says why. Inside numba kernels use the members themselves (``Fault.STALE``,
a compile-time constant); ``int(Fault.STALE)`` does not compile there.
"""

from __future__ import annotations

from enum import IntEnum


class Fault(IntEnum):
    """Why the controller is in its safe state (``NONE``: it is not)."""

    def __new__(cls, code: int, reason: str):
        member = int.__new__(cls, code)
        member._value_ = code
        member.reason = reason
        return member

    NONE = 0, "ok"
    TIME_NONFINITE = 1, "timestamp is NaN or infinite"
    TIME_NOT_INCREASING = 2, "timestamp did not increase (duplicate sample or time going backwards)"
    STALE = 3, "time step longer than max_dt (stale or missing encoder samples)"
    POSITION_NONFINITE = 4, "encoder position is NaN or infinite"
    ENCODER_JUMP = 5, "encoder jumped: implied speed above max_speed (wrap or glitch)"
    REFERENCE_NONFINITE = 6, "reference velocity or acceleration is NaN or infinite"
    OUTPUT_NONFINITE = 7, "computed force was not finite (overflow)"
    INACTIVE = 8, "controller is not active"
    INPUT_SHAPE = 9, "time, position or reference is not a number / three numbers"
    # raised by the runtime (ropod.runtime.runner) through CompliantController.trip
    DEADLINE = 10, "no control period finished on time for longer than the drive timeout"
    BASE = 11, "the base did not answer (read failed or timed out)"
    # entered on request (the ROS 2 node's ~/set_mode/safe), latched like the others
    SAFE_REQUESTED = 12, "safe state requested by the operator"
    # the IMU of slope compensation (control/gravity.py)
    IMU_NONFINITE = 13, "IMU reading is NaN or infinite"
    IMU_SATURATED = 14, "IMU reading at the part's full scale (saturated)"
    IMU_FROZEN = 15, "IMU reading repeated unchanged (frozen part or bus)"
    IMU_MISSING = 16, "slope compensation is configured but the update had no IMU reading"
    SLOPE_TOO_STEEP = 17, "gravity on the slope is more than the wheels can hold"
    # the online mass check without a fallback (control/mass_check.py)
    MASS_MISMATCH = 18, "the base accelerates as a much lighter one than its nominal model (a lost load?)"
    PIVOTS_INVALID = 19, "castor pivot angles missing, of the wrong count or not finite"


# code -> reason, for readers of plain int codes (logs, run records); keys are the members
FAULT_REASONS = {fault: fault.reason for fault in Fault}

# The members under flat names, as the runtime, the log and their tests import them
# (they compare plain int codes); new code uses Fault.<NAME>.
(FAULT_NONE, FAULT_TIME_NONFINITE, FAULT_TIME_NOT_INCREASING, FAULT_STALE, FAULT_POSITION_NONFINITE,
 FAULT_ENCODER_JUMP, FAULT_REFERENCE_NONFINITE, FAULT_OUTPUT_NONFINITE, FAULT_INACTIVE, FAULT_INPUT_SHAPE,
 FAULT_DEADLINE, FAULT_BASE, FAULT_SAFE_REQUESTED) = tuple(Fault)[:13]

__all__ = ["FAULT_BASE", "FAULT_DEADLINE", "FAULT_ENCODER_JUMP", "FAULT_INACTIVE", "FAULT_INPUT_SHAPE", "FAULT_NONE",
           "FAULT_OUTPUT_NONFINITE", "FAULT_POSITION_NONFINITE", "FAULT_REASONS", "FAULT_REFERENCE_NONFINITE",
           "FAULT_SAFE_REQUESTED", "FAULT_STALE", "FAULT_TIME_NONFINITE", "FAULT_TIME_NOT_INCREASING", "Fault"]
