"""The CiA 402 layer without a bus: statusword decoding, the power state machine, units.

Expected values are the standard's tables (IEC 61800-7-201 / CiA 402 statusword masks and
controlword commands) and unit conversions computed by hand in the comments.
"""

import math

import numpy as np
import pytest

from ropod.hardware.cia402 import (
    Command,
    DriveUnits,
    PowerState,
    command_towards_operation,
    decode_statusword,
    drive_autonomous,
    drive_transition,
    statusword_of,
)
from ropod.params import ParameterError

S = PowerState

# statuswords as drives send them (with the manufacturer / remote / target-reached bits set
# that the state masks must ignore: bit 9 remote, bit 10 target reached, bit 7 warning)
STATUSWORDS = [(0x0000, S.NOT_READY_TO_SWITCH_ON), (0x0250, S.SWITCH_ON_DISABLED),
               (0x0231, S.READY_TO_SWITCH_ON), (0x0233, S.SWITCHED_ON), (0x0637, S.OPERATION_ENABLED),
               (0x0617, S.QUICK_STOP_ACTIVE), (0x021F, S.FAULT_REACTION_ACTIVE), (0x0218, S.FAULT),
               (0x02B7, S.OPERATION_ENABLED), (0x0008, S.FAULT)]


@pytest.mark.parametrize("word, state", STATUSWORDS)
def test_statusword_decodes_per_the_standard(word, state):
    assert decode_statusword(word) is state


@pytest.mark.parametrize("state", list(S))
def test_the_statusword_a_drive_reports_decodes_to_its_state(state):
    assert decode_statusword(statusword_of(state)) is state


def test_statusword_outside_every_pattern_is_a_clear_error():
    # 0x0003: ready + switched on with bit 6 low, bit 5 low: no state's mask matches
    with pytest.raises(ParameterError, match="0x0003.*no CiA 402 power state"):
        decode_statusword(0x0003)
    with pytest.raises(ParameterError, match="UNSIGNED16"):
        decode_statusword(0x10000)


# (from, controlword, to, transition number of the standard)
TRANSITIONS = [
    (S.SWITCH_ON_DISABLED, Command.SHUTDOWN, S.READY_TO_SWITCH_ON, 2),
    (S.READY_TO_SWITCH_ON, Command.SWITCH_ON, S.SWITCHED_ON, 3),
    (S.READY_TO_SWITCH_ON, Command.ENABLE_OPERATION, S.SWITCHED_ON, "3 (enable op. first switches on)"),
    (S.SWITCHED_ON, Command.ENABLE_OPERATION, S.OPERATION_ENABLED, 4),
    (S.OPERATION_ENABLED, Command.SWITCH_ON, S.SWITCHED_ON, 5),
    (S.SWITCHED_ON, Command.SHUTDOWN, S.READY_TO_SWITCH_ON, 6),
    (S.READY_TO_SWITCH_ON, Command.QUICK_STOP, S.SWITCH_ON_DISABLED, 7),
    (S.READY_TO_SWITCH_ON, Command.DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED, 7),
    (S.OPERATION_ENABLED, Command.SHUTDOWN, S.READY_TO_SWITCH_ON, 8),
    (S.OPERATION_ENABLED, Command.DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED, 9),
    (S.SWITCHED_ON, Command.DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED, 10),
    (S.SWITCHED_ON, Command.QUICK_STOP, S.SWITCH_ON_DISABLED, 10),
    (S.OPERATION_ENABLED, Command.QUICK_STOP, S.QUICK_STOP_ACTIVE, 11),
    (S.QUICK_STOP_ACTIVE, Command.DISABLE_VOLTAGE, S.SWITCH_ON_DISABLED, 12),
    (S.FAULT, Command.FAULT_RESET, S.SWITCH_ON_DISABLED, 15),
    # commands a state does not accept leave it where it is
    (S.SWITCH_ON_DISABLED, Command.ENABLE_OPERATION, S.SWITCH_ON_DISABLED, "none"),
    (S.QUICK_STOP_ACTIVE, Command.ENABLE_OPERATION, S.QUICK_STOP_ACTIVE, "none (option code 2)"),
    (S.FAULT, Command.ENABLE_OPERATION, S.FAULT, "none"),
]


@pytest.mark.parametrize("start, command, end, number", TRANSITIONS)
def test_every_controlword_transition(start, command, end, number):
    assert drive_transition(start, int(command), 0) is end


def test_fault_reset_acts_on_the_rising_edge_only():
    assert drive_transition(S.FAULT, 0x80, 0x80) is S.FAULT  # bit 7 held high: no new edge
    assert drive_transition(S.FAULT, 0x80, 0x06) is S.SWITCH_ON_DISABLED


def test_autonomous_transitions_0_1_13_14():
    assert drive_autonomous(S.NOT_READY_TO_SWITCH_ON, False) is S.SWITCH_ON_DISABLED  # 1
    for state in (S.SWITCH_ON_DISABLED, S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE):
        assert drive_autonomous(state, True) is S.FAULT_REACTION_ACTIVE  # 13, from any state
    assert drive_autonomous(S.FAULT_REACTION_ACTIVE, True) is S.FAULT  # 14
    assert drive_autonomous(S.OPERATION_ENABLED, False) is S.OPERATION_ENABLED


def test_master_reaches_operation_enabled_from_every_state():
    # the master's command, fed to the drive's transitions, reaches operation enabled from
    # every state in at most 5 steps (fault -> SOD -> RTSO -> SO -> OE, plus one autonomous)
    for start in S:
        state, previous = start, 0
        for _ in range(6):
            state = drive_autonomous(state, False)
            command = command_towards_operation(state)
            if command is None:
                break
            state = drive_transition(state, int(command), previous)
            previous = int(command)
        assert state is S.OPERATION_ENABLED, start


# a drive as on the thesis-like base: 4096 counts/motor rev, 1:20 gear, r = 0.06 m, 0.5 N m rated
UNITS = DriveUnits(counts_per_revolution=4096, gear_ratio=20.0, wheel_radius=0.06, rated_torque=0.5)


def test_position_counts_to_rad_and_metres_by_hand():
    # 81920 counts = 20 motor turns = 1 wheel turn = 2 pi rad; rim 2 pi 0.06 = 0.37699 m
    assert UNITS.wheel_angle(81920) == pytest.approx(2 * math.pi, rel=1e-15)
    assert UNITS.rim_travel(81920) == pytest.approx(0.3769911184307752, rel=1e-15)
    # one count: 2 pi / 81920 = 7.6699e-5 rad
    assert UNITS.rad_per_count == pytest.approx(7.669903939428206e-05, rel=1e-15)
    assert UNITS.counts(math.pi / 2) == 20480  # a quarter wheel turn
    assert UNITS.counts(-1.5 * UNITS.rad_per_count + 1e-12) == -1  # nearest count
    # velocity: 81920 counts/s = 1 wheel turn per second = 2 pi rad/s
    assert UNITS.wheel_speed(81920) == pytest.approx(2 * math.pi, rel=1e-15)


def test_torque_per_mille_to_newton_metres_and_newtons_by_hand():
    # 1000 per mille = 0.5 N m at the motor = 10 N m at the wheel = 10 / 0.06 = 166.67 N at the rim
    assert UNITS.motor_torque(1000) == pytest.approx(0.5, rel=1e-15)
    assert UNITS.wheel_force(1000) == pytest.approx(166.66666666666666, rel=1e-15)
    assert UNITS.newton_per_mille == pytest.approx(0.16666666666666666, rel=1e-15)
    # 103 N (the drives' limit) -> 103 / 0.16667 = 618 per mille
    assert UNITS.per_mille(103.0) == 618
    np.testing.assert_array_equal(UNITS.per_mille([-50.0, 0.0, 0.0833]), [-300, 0, 0])


def test_polarity_flips_both_directions_and_roundtrips():
    flipped = DriveUnits(4096, 20.0, 0.06, 0.5, polarity=-1)
    assert flipped.wheel_angle(81920) == pytest.approx(-2 * math.pi, rel=1e-15)
    assert flipped.per_mille(103.0) == -618
    assert flipped.wheel_force(-618) == pytest.approx(103.0, abs=0.5 * flipped.newton_per_mille)
    assert flipped.counts(flipped.wheel_angle(12345)) == 12345


@pytest.mark.parametrize("field, value", [("counts_per_revolution", 0), ("gear_ratio", -2.0),
                                          ("wheel_radius", math.nan), ("rated_torque", 0.0),
                                          ("polarity", 0)])
def test_bad_units_name_the_field(field, value):
    kwargs = dict(counts_per_revolution=4096, gear_ratio=20.0, wheel_radius=0.06, rated_torque=0.5)
    kwargs[field] = value
    with pytest.raises(ParameterError, match=field):
        DriveUnits(**kwargs)


def test_force_beyond_the_integer16_is_a_clear_error():
    with pytest.raises(ParameterError, match="target torque's range"):
        UNITS.per_mille(1e4)  # 60000 per mille > 32767
