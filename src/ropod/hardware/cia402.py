"""The CiA 402 drive profile apart from its transport: power state machine, objects, units.

Nothing here knows CAN: CANopen (:mod:`ropod.hardware.canopen`) and, later,
CoE over EtherCAT carry the same objects, so the same code decodes their
statusword, picks the next controlword and converts their units.

Power state machine (CiA 402 / IEC 61800-7-201, figure "state machine"): the
drive's state is read from the statusword 0x6041 through a mask
(:data:`STATUS_PATTERNS`); the master moves it with the controlword 0x6040
commands of :class:`Command`. Transition numbers below are the standard's.

Units, one wheel (:class:`DriveUnits`): the drive counts encoder increments at
the motor (0x6064 position actual, counts; 0x606C velocity actual, counts/s)
and takes a torque in per mille of the motor's rated torque (0x6071 target,
0x6077 actual, 0x6076 rated torque in mN m). Through the gear (motor turns
per wheel turn) and the wheel radius r::

    wheel angle (rad)  = polarity * counts * 2 pi / (counts_per_revolution * gear_ratio)
    rim travel (m)     = r * wheel angle
    motor torque (N m) = per_mille / 1000 * rated_torque
    wheel force (N)    = polarity * motor torque * gear_ratio / r

(gear losses are not modelled: the observer sees them as friction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from ..params import ParameterError, check_positive

# --- the objects (index, subindex) --------------------------------------------------------
CONTROLWORD = (0x6040, 0)          # UNSIGNED16
STATUSWORD = (0x6041, 0)           # UNSIGNED16
MODES_OF_OPERATION = (0x6060, 0)   # INTEGER8
MODES_DISPLAY = (0x6061, 0)        # INTEGER8
POSITION_ACTUAL = (0x6064, 0)      # INTEGER32, counts
VELOCITY_ACTUAL = (0x606C, 0)      # INTEGER32, counts/s
TARGET_TORQUE = (0x6071, 0)        # INTEGER16, per mille of rated torque
RATED_TORQUE = (0x6076, 0)         # UNSIGNED32, mN m
TORQUE_ACTUAL = (0x6077, 0)        # INTEGER16, per mille of rated torque
IDENTITY_VENDOR = (0x1018, 1)      # UNSIGNED32
IDENTITY_PRODUCT = (0x1018, 2)     # UNSIGNED32
IDENTITY_REVISION = (0x1018, 3)    # UNSIGNED32
IDENTITY_SERIAL = (0x1018, 4)      # UNSIGNED32

# the cyclic process data, master -> drive: CONTROLWORD, TARGET_TORQUE; drive -> master:
# STATUSWORD, POSITION_ACTUAL, VELOCITY_ACTUAL and, where the drive has it, TORQUE_ACTUAL
# every object the base needs from a drive (identity, process data, mode, rated torque)
REQUIRED_OBJECTS = (CONTROLWORD, STATUSWORD, MODES_OF_OPERATION, MODES_DISPLAY, POSITION_ACTUAL,
                    VELOCITY_ACTUAL, TARGET_TORQUE, RATED_TORQUE, IDENTITY_VENDOR, IDENTITY_PRODUCT)

MODE_CYCLIC_SYNC_TORQUE = 10       # 0x6060 value of cyclic synchronous torque mode (CST)
PER_MILLE_LIMIT = 32767            # INTEGER16 range of 0x6071


class PowerState(IntEnum):
    """The states of the CiA 402 power state machine."""

    NOT_READY_TO_SWITCH_ON = 0
    SWITCH_ON_DISABLED = 1
    READY_TO_SWITCH_ON = 2
    SWITCHED_ON = 3
    OPERATION_ENABLED = 4
    QUICK_STOP_ACTIVE = 5
    FAULT_REACTION_ACTIVE = 6
    FAULT = 7


# statusword bits 0 ready to switch on, 1 switched on, 2 operation enabled, 3 fault,
# 5 quick stop (0 = active), 6 switch on disabled: (mask, value) per state
STATUS_PATTERNS = {
    PowerState.NOT_READY_TO_SWITCH_ON: (0x4F, 0x00),
    PowerState.SWITCH_ON_DISABLED: (0x4F, 0x40),
    PowerState.READY_TO_SWITCH_ON: (0x6F, 0x21),
    PowerState.SWITCHED_ON: (0x6F, 0x23),
    PowerState.OPERATION_ENABLED: (0x6F, 0x27),
    PowerState.QUICK_STOP_ACTIVE: (0x6F, 0x07),
    PowerState.FAULT_REACTION_ACTIVE: (0x4F, 0x0F),
    PowerState.FAULT: (0x4F, 0x08),
}
STATUS_FAULT_BIT = 0x0008
STATUS_VOLTAGE_ENABLED = 0x0010


class Command(IntEnum):
    """Controlword 0x6040 values (bits 0 switch on, 1 enable voltage, 2 quick stop
    (0 = stop), 3 enable operation, 7 fault reset on its rising edge)."""

    SHUTDOWN = 0x0006
    SWITCH_ON = 0x0007
    ENABLE_OPERATION = 0x000F
    DISABLE_VOLTAGE = 0x0000
    QUICK_STOP = 0x0002
    FAULT_RESET = 0x0080


def decode_statusword(statusword: int) -> PowerState:
    """The power state a statusword shows (CiA 402's masks); ParameterError if it matches none."""
    if not (isinstance(statusword, (int, np.integer)) and 0 <= statusword <= 0xFFFF):
        raise ParameterError(f"statusword = {statusword!r}: must be an UNSIGNED16 (0..0xFFFF)")
    for state, (mask, value) in STATUS_PATTERNS.items():
        if statusword & mask == value:
            return state
    raise ParameterError(f"statusword = 0x{statusword:04X}: shows no CiA 402 power state")


def statusword_of(state: PowerState) -> int:
    """The statusword a drive in ``state`` reports: the state's bits, voltage-enabled bit 4
    where the power stage has voltage (ready to switch on and above, quick stop, fault
    reaction), quick-stop bit 5 high where the state's mask leaves it free."""
    mask, value = STATUS_PATTERNS[state]
    word = value
    if mask == 0x4F and state != PowerState.SWITCH_ON_DISABLED and state != PowerState.NOT_READY_TO_SWITCH_ON:
        word |= 0x20
    if state in (PowerState.READY_TO_SWITCH_ON, PowerState.SWITCHED_ON, PowerState.OPERATION_ENABLED,
                 PowerState.QUICK_STOP_ACTIVE, PowerState.FAULT_REACTION_ACTIVE):
        word |= STATUS_VOLTAGE_ENABLED
    return word


def _is(controlword: int, command: Command) -> bool:
    """Whether a controlword carries a command (CiA 402's "xxxx" don't-care bits left out)."""
    bits = controlword & 0x8F
    if command == Command.SHUTDOWN:          # 0xxx x110
        return bits & 0x87 == 0x06
    if command == Command.SWITCH_ON:         # 0xxx 0111
        return bits & 0x8F == 0x07
    if command == Command.ENABLE_OPERATION:  # 0xxx 1111
        return bits & 0x8F == 0x0F
    if command == Command.DISABLE_VOLTAGE:   # 0xxx xx0x
        return bits & 0x82 == 0x00
    if command == Command.QUICK_STOP:        # 0xxx x01x
        return bits & 0x86 == 0x02
    raise ParameterError(f"command = {command!r}: not a state-machine command")


def drive_transition(state: PowerState, controlword: int, previous_controlword: int) -> PowerState:
    """The drive's side: the state after it sees ``controlword`` (transitions 2-12, 15).

    Fault reset (15) acts on the rising edge of bit 7, so the previous controlword
    is needed. Not ready to switch on -> switch on disabled (1) and the fault
    reaction's end (14) are the drive's own, see :func:`drive_autonomous`.
    Quick stop active leaves only by disable voltage (12; quick-stop option code 2,
    the common default: after the stop the drive goes to switch on disabled).
    """
    S = PowerState
    if state == S.FAULT:
        return S.SWITCH_ON_DISABLED if (controlword & 0x80 and not previous_controlword & 0x80) else state
    if state in (S.NOT_READY_TO_SWITCH_ON, S.FAULT_REACTION_ACTIVE):
        return state
    if state == S.SWITCH_ON_DISABLED:
        return S.READY_TO_SWITCH_ON if _is(controlword, Command.SHUTDOWN) else state        # 2
    if state == S.READY_TO_SWITCH_ON:
        if _is(controlword, Command.DISABLE_VOLTAGE) or _is(controlword, Command.QUICK_STOP):
            return S.SWITCH_ON_DISABLED                                                    # 7
        if _is(controlword, Command.SWITCH_ON) or _is(controlword, Command.ENABLE_OPERATION):
            return S.SWITCHED_ON                                                           # 3
        return state
    if state == S.SWITCHED_ON:
        if _is(controlword, Command.DISABLE_VOLTAGE) or _is(controlword, Command.QUICK_STOP):
            return S.SWITCH_ON_DISABLED                                                    # 10
        if _is(controlword, Command.SHUTDOWN):
            return S.READY_TO_SWITCH_ON                                                    # 6
        if _is(controlword, Command.ENABLE_OPERATION):
            return S.OPERATION_ENABLED                                                     # 4
        return state
    if state == S.OPERATION_ENABLED:
        if _is(controlword, Command.DISABLE_VOLTAGE):
            return S.SWITCH_ON_DISABLED                                                    # 9
        if _is(controlword, Command.QUICK_STOP):
            return S.QUICK_STOP_ACTIVE                                                     # 11
        if _is(controlword, Command.SHUTDOWN):
            return S.READY_TO_SWITCH_ON                                                    # 8
        if _is(controlword, Command.SWITCH_ON):
            return S.SWITCHED_ON                                                           # 5
        return state
    # quick stop active
    return S.SWITCH_ON_DISABLED if _is(controlword, Command.DISABLE_VOLTAGE) else state    # 12


def drive_autonomous(state: PowerState, fault: bool) -> PowerState:
    """The drive's own transitions: 0/1 after power-up, 13 on a fault, 14 after its reaction."""
    if fault and state not in (PowerState.FAULT_REACTION_ACTIVE, PowerState.FAULT):
        return PowerState.FAULT_REACTION_ACTIVE                                            # 13
    if state == PowerState.FAULT_REACTION_ACTIVE:
        return PowerState.FAULT                                                            # 14
    if state == PowerState.NOT_READY_TO_SWITCH_ON:
        return PowerState.SWITCH_ON_DISABLED                                               # 1
    return state


def command_towards_operation(state: PowerState) -> Command | None:
    """The master's side: the next controlword on the way to operation enabled.

    None while the drive must act on its own (not ready to switch on, fault reaction
    active) and once it is there (then the master keeps sending enable operation).
    """
    S = PowerState
    return {S.FAULT: Command.FAULT_RESET, S.SWITCH_ON_DISABLED: Command.SHUTDOWN,
            S.READY_TO_SWITCH_ON: Command.SWITCH_ON, S.SWITCHED_ON: Command.ENABLE_OPERATION,
            S.QUICK_STOP_ACTIVE: Command.DISABLE_VOLTAGE}.get(state)


# --- units ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class DriveUnits:
    """One wheel's drive: how its counts and per mille become rad, m, N m and N.

    counts_per_revolution: encoder counts per motor revolution (> 0; e.g. 4096
        for a 1024-line quadrature encoder); gear_ratio: motor revolutions per
        wheel revolution (> 0); wheel_radius: m (> 0); rated_torque: the motor's
        rated torque in N m (> 0), which 0x6076 reports in mN m (checked at boot);
    polarity: +1 or -1, the sign from the drive's positive direction to the
        wheel's drive direction of :class:`ropod.kinematics.OmniGeometry`.
    """

    counts_per_revolution: float
    gear_ratio: float
    wheel_radius: float
    rated_torque: float
    polarity: int = 1

    def __post_init__(self) -> None:
        for name in ("counts_per_revolution", "gear_ratio", "wheel_radius", "rated_torque"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        if isinstance(self.polarity, bool) or self.polarity not in (1, -1):
            raise ParameterError(f"polarity = {self.polarity!r}: must be +1 or -1")

    @property
    def rad_per_count(self) -> float:
        """Wheel angle per encoder count, rad (the position quantum)."""
        return 2.0 * math.pi / (self.counts_per_revolution * self.gear_ratio)

    @property
    def newton_per_mille(self) -> float:
        """Rim force per per mille of rated torque, N (the force quantum)."""
        return self.rated_torque * 1e-3 * self.gear_ratio / self.wheel_radius

    def wheel_angle(self, counts):
        """Encoder counts (0x6064) -> wheel angle, rad."""
        return self.polarity * np.asarray(counts, dtype=float) * self.rad_per_count

    def counts(self, wheel_angle):
        """Wheel angle (rad) -> the encoder count that shows it (nearest integer)."""
        return np.rint(self.polarity * np.asarray(wheel_angle, dtype=float) / self.rad_per_count).astype(np.int64)

    def rim_travel(self, counts):
        """Encoder counts -> rim travel along the drive direction, m."""
        return self.wheel_angle(counts) * self.wheel_radius

    def wheel_speed(self, counts_per_s):
        """Velocity actual (0x606C, counts/s) -> wheel angular speed, rad/s."""
        return self.polarity * np.asarray(counts_per_s, dtype=float) * self.rad_per_count

    def motor_torque(self, per_mille):
        """Torque in per mille of rated (0x6071, 0x6077) -> motor torque, N m."""
        return np.asarray(per_mille, dtype=float) * 1e-3 * self.rated_torque

    def wheel_force(self, per_mille):
        """Torque in per mille of rated -> force at the rim along the drive direction, N."""
        return self.polarity * np.asarray(per_mille, dtype=float) * self.newton_per_mille

    def per_mille(self, wheel_force):
        """Force at the rim (N) -> target torque 0x6071, per mille of rated (nearest integer).

        ParameterError if it does not fit the object's INTEGER16."""
        p = np.rint(self.polarity * np.asarray(wheel_force, dtype=float) / self.newton_per_mille)
        if not np.all(np.abs(p) <= PER_MILLE_LIMIT):
            raise ParameterError(f"wheel_force = {wheel_force!r} N: beyond the target torque's range "
                                 f"(+-{PER_MILLE_LIMIT} per mille = +-{PER_MILLE_LIMIT * self.newton_per_mille:.6g} N)")
        return p.astype(np.int64)


__all__ = ["Command", "DriveUnits", "MODE_CYCLIC_SYNC_TORQUE", "PowerState", "REQUIRED_OBJECTS",
           "STATUS_PATTERNS", "command_towards_operation",
           "decode_statusword", "drive_autonomous", "drive_transition", "statusword_of"]
