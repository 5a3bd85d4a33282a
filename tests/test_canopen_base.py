"""CiA 402 drives over CANopen on an in-process virtual CAN bus: boot, state machine, units, the
runtime end to end against the simulated base, and every drive fault to the safe state.

The drives are :class:`ropod.hardware.sim_drive.SimulatedDrives` (LocalNodes from the shipped EDS)
on their own connection to a ``virtual`` python-can bus, moving the simulator's wheel base; the
master is :class:`ropod.hardware.canopen.Cia402WheelBase` on another connection. Runs use the
runtime's virtual clock and ``read_wait`` (the base waits for the answer to its SYNC), so the
loop is in lockstep with the drives however loaded the machine is: behaviour, not timing.
"""

import itertools
import time

import numpy as np
import pytest

canopen = pytest.importorskip("canopen", reason="the hardware extra (canopen, python-can) is not installed")
can = pytest.importorskip("can", reason="the hardware extra (python-can) is not installed")

from ropod.analysis.coupling import coupled_base  # noqa: E402
from ropod.control import CompliantController, ControllerConfig  # noqa: E402
from ropod.control.faults import FAULT_BASE, FAULT_NONE, FAULT_STALE  # noqa: E402
from ropod.hardware.canopen import (  # noqa: E402
    Cia402Config,
    DRIVE_FAULT_REASONS,
    Cia402WheelBase,
    DriveFault,
    DriveFaultError,
    DriveRefusedError,
)
from ropod.hardware.cia402 import DriveUnits, PowerState  # noqa: E402
from ropod.hardware.sim_drive import EDS_PATH, SimulatedDrives  # noqa: E402
from ropod.interface import WheelBase  # noqa: E402
from ropod.params import TABLE_IV, ParameterError  # noqa: E402
from ropod.runtime.runner import Runner, RunnerConfig, VirtualClock  # noqa: E402
from ropod.sim.operator import walk  # noqa: E402
from ropod.sim.wheel_base import SimulatedWheelBase  # noqa: E402

DT = 1e-3
NODES = (1, 2, 3)
# 4096 counts per motor turn, 1:20 gear, the geometry's 0.06 m wheel, 0.5 N m rated:
# 1 count = 7.67e-5 rad at the wheel, 1 per mille = 1/6 N at the rim
UNITS = DriveUnits(counts_per_revolution=4096, gear_ratio=20.0, wheel_radius=0.06, rated_torque=0.5)
# lockstep: read waits up to 2 s of real time for the drives' answer to the last SYNC (a loaded
# machine stalls for tens of ms, never seconds); enabling may take a numba compile of the plant
CONFIG = Cia402Config(read_wait=2.0, enable_timeout=5.0)
# a person walking the base diagonally in the body frame (x and y at once: off-axis)
WALK = walk("y", 0.3, accel=0.6, hold=0.6, start=0.1)
_channels = itertools.count()


class Rig:
    """A virtual bus with simulated drives on one connection and the master on another."""

    def __init__(self, plant=None, units=UNITS, config=CONFIG, drive_units=None, node_ids=NODES,
                 drives_type=SimulatedDrives, **base_kw):
        self.channel = channel = f"ropod-test-{next(_channels)}"
        self.plant = plant or SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), angle_resolution=0.0)
        self.plant.read()
        self.drive_net, self.master_net = canopen.Network(), canopen.Network()
        for net in (self.drive_net, self.master_net):
            net.NOTIFIER_CYCLE = 0.02  # the receive thread's poll (1 s by default: each disconnect waits it)
            net.connect(interface="virtual", channel=channel)
        self.drives = drives_type(self.drive_net, self.plant, NODES, drive_units or units)
        self.base = None
        try:
            self.base = Cia402WheelBase(self.master_net, node_ids, self.plant.geometry, units, config, **base_kw)
        except BaseException:
            self.close()
            raise

    def close(self):
        if self.base is not None:
            self.base.close()
        self.drives.close()
        self.master_net.disconnect()
        self.drive_net.disconnect()


@pytest.fixture(scope="module", autouse=True)
def _warm_kernels():
    """Compile (or load) the plant's kernel with this operator once, in this thread: the drives
    step the plant in the bus's receive thread, which must not stall for seconds at first use."""
    SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), WALK).write(np.zeros(3))


def _settle(r, timeout=5.0):
    """Wait (real time) until the drives have handled every SYNC the master sent."""
    end = time.monotonic() + timeout
    while r.drives.syncs < r.base.syncs and time.monotonic() < end:
        time.sleep(0.001)
    assert r.drives.syncs == r.base.syncs


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def _sdo(rig, node_id, index, sub=None):
    """The drive's object over SDO (sub None: a VAR)."""
    node = rig.base.nodes[NODES.index(node_id)]
    return node.sdo[index].raw if sub is None else node.sdo[index][sub].raw


# --- boot -----------------------------------------------------------------------------------

def test_boot_reads_identity_maps_the_pdos_and_sets_cyclic_synchronous_torque(rig):
    assert isinstance(rig.base, WheelBase)
    # the shipped EDS's identity: product code 0x402, revision 1.0
    assert rig.base.identity == [{"vendor": 0, "product": 0x402, "revision": 0x10000}] * 3
    for node_id in NODES:
        assert _sdo(rig, node_id, 0x6061) == 10  # cyclic synchronous torque, checked back
        # the mappings as the drive holds them: index << 16 | sub << 8 | bits
        assert [_sdo(rig, node_id, 0x1600, s) for s in range(3)] == [2, 0x60400010, 0x60710010]
        assert [_sdo(rig, node_id, 0x1A00, s) for s in range(4)] == [3, 0x60410010, 0x60640020, 0x60770010]
        assert [_sdo(rig, node_id, 0x1A01, s) for s in range(2)] == [1, 0x606C0020]
        for comm in (0x1400, 0x1800, 0x1801):
            assert _sdo(rig, node_id, comm, 2) == 1  # synchronous, every SYNC
        assert _sdo(rig, node_id, 0x1017) == 50  # heartbeat producer, ms


def test_the_eds_ships_in_the_package():
    od = canopen.import_od(str(EDS_PATH), 5)
    assert od[0x1400][1].default == 0x205  # $NODEID + 0x200 resolved
    assert all(i in od for i in (0x6040, 0x6041, 0x6060, 0x6061, 0x6064, 0x606C, 0x6071, 0x6076, 0x6077))


def test_rated_torque_that_differs_from_the_drive_is_a_clear_error():
    # the drives report 0x6076 = 500 mN m; the master is told 0.4 N m
    with pytest.raises(ParameterError, match=r"units\[0\].rated_torque = 0.4 N m.*0x6076 = 500 mN m"):
        Rig(units=DriveUnits(4096, 20.0, 0.06, 0.4), drive_units=UNITS)


def test_identity_that_differs_is_a_clear_error():
    with pytest.raises(DriveRefusedError, match="node 1: identity 0x1018 product = 1026, expected 4660"):
        Rig(identity={"product": 0x1234})


class _NoTorqueMode(SimulatedDrives):
    """Drives that take 0x6060 but stay in another mode (0x6061 shows 8: cyclic synchronous position)."""

    def _on_write(self, index, subindex, od, data):
        if index == 0x6060:
            for d in self.drives:
                d.node.data_store.setdefault(0x6061, {})[0] = bytes([8])


def test_a_drive_that_does_not_take_the_torque_mode_is_a_clear_error():
    with pytest.raises(DriveRefusedError, match="node 1: 0x6061 shows mode 8 after 0x6060 = 10"):
        Rig(drives_type=_NoTorqueMode)


def test_a_node_that_is_not_on_the_bus_is_a_clear_error():
    with pytest.raises(DriveRefusedError, match="node 9: could not read 0x6040"):
        Rig(node_ids=(1, 2, 9), config=Cia402Config(read_wait=2.0, sdo_timeout=0.05))


@pytest.mark.parametrize("kwargs, field", [(dict(heartbeat_timeout=0.01), "heartbeat_timeout"),
                                           (dict(tpdo_timeout=1e-4), "tpdo_timeout"),
                                           (dict(torque_refused_periods=0), "torque_refused_periods"),
                                           (dict(read_wait=-1.0), "read_wait")])
def test_bad_config_names_the_field(kwargs, field):
    with pytest.raises(ParameterError, match=field):
        Cia402Config(**kwargs)


# --- the power state machine through the bus -------------------------------------------------

def _states(rig):
    return [d.state for d in rig.drives.drives]


def test_enable_walks_the_state_machine_disable_and_fault_reset(rig):
    assert _states(rig) == [PowerState.SWITCH_ON_DISABLED] * 3
    rig.base.enable()  # shutdown -> switch on -> enable operation, observed in the statusword
    assert _states(rig) == [PowerState.OPERATION_ENABLED] * 3
    rig.base.disable()
    _settle(rig)
    assert _states(rig) == [PowerState.SWITCH_ON_DISABLED] * 3
    # a drive fault that clears: enable resets it (fault reset on the rising edge of bit 7)
    rig.base.enable()
    rig.drives.fail(2)
    rig.base.write(np.zeros(3))
    _settle(rig)
    assert rig.drives.drives[1].state == PowerState.FAULT_REACTION_ACTIVE
    rig.drives.drives[1].fault = False
    rig.base.enable()
    assert _states(rig) == [PowerState.OPERATION_ENABLED] * 3


def test_a_drive_that_refuses_to_enable_is_a_clear_error_at_enable():
    r = Rig(config=Cia402Config(read_wait=2.0, enable_timeout=0.3))
    try:
        r.drives.fail(3)  # a fault that does not clear: fault reset leads back to fault
        # the state it is caught in cycles (fault -> reset -> switch on disabled -> fault reaction)
        with pytest.raises(DriveRefusedError, match="node 3 in (fault|switch on disabled)") as err:
            r.base.enable()
        assert "node 1" not in str(err.value) and "node 2" not in str(err.value)
    finally:
        r.close()


# --- units through the bus -------------------------------------------------------------------

def test_forces_and_angles_cross_the_bus_quantised_by_the_drives_units(rig):
    rig.base.enable()
    q = UNITS.newton_per_mille  # 1/6 N
    force = np.array([40.0, -25.3, 12.34])
    rig.base.write(force)
    rig.base.read()
    # the plant applied what the drives made of the per mille: round(f / q) q, by hand
    # 40 / (1/6) = 240, -25.3 * 6 = -151.8 -> -152, 12.34 * 6 = 74.04 -> 74
    np.testing.assert_allclose(rig.plant.truth.applied_wheel_force, np.array([240, -152, 74]) * q, rtol=1e-15)
    for _ in range(200):  # a period each: read (waits for the answer), write
        rig.base.read()
        rig.base.write(force)
    t, angle = rig.base.read()
    _, true_angle = rig.plant.read()  # the plant's exact wheel angles (no encoder of its own)
    assert np.max(np.abs(true_angle)) > 100 * UNITS.rad_per_count  # it did turn
    # the drive's encoder rounds to the nearest count: half a count at most (+ float rounding)
    np.testing.assert_allclose(angle, true_angle, rtol=0, atol=0.5 * UNITS.rad_per_count + 1e-12)
    assert t == pytest.approx(rig.base.syncs * DT, abs=1e-12)  # the hardware clock is the SYNC count
    # velocity actual: the count difference over the last period, counts/s -> rad/s; against the
    # true wheel speed at its end: two roundings of half a count over dt, plus the change of speed
    # over half a period (wheel acceleration here < 40 rad/s^2: 0.02 rad/s)
    _settle(rig)
    time.sleep(0.05)  # the velocity's own TPDO follows the one read waited for
    true_speed = rig.plant.geometry.twist_to_wheel @ rig.plant.truth.velocity
    assert np.max(np.abs(true_speed)) > 1.0
    np.testing.assert_allclose(rig.base.velocity, true_speed, rtol=0, atol=UNITS.rad_per_count / DT + 0.02)


# --- the runtime over the bus against the simulated base ------------------------------------

def test_runner_over_the_bus_moves_the_base_as_the_simulated_base_does():
    duration = 1.5
    plant = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), WALK, angle_resolution=0.0)
    r = Rig(plant=plant)
    try:
        r.base.enable()  # before the run: its SYNCs moved the plant s0 periods (zero force)
        s0 = r.base.syncs
        res = Runner(r.base, CompliantController(ControllerConfig()), RunnerConfig(realtime=False),
                     clock=VirtualClock()).run(duration)
        can_truth = r.plant.truth
    finally:
        r.close()
    # the same world on the simulated base, its encoder the drives' count, stepped s0 periods first
    ref_base = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), WALK, angle_resolution=UNITS.rad_per_count)
    for _ in range(s0):
        ref_base.write(np.zeros(3))  # disabled: zero force, time goes on
    ref = Runner(ref_base, CompliantController(ControllerConfig()), RunnerConfig(realtime=False),
                 clock=VirtualClock()).run(duration)
    assert res.first_fault == FAULT_NONE and ref.first_fault == FAULT_NONE
    assert res.periods == ref.periods == round(duration / DT)
    assert res.repeated_samples == 0  # lockstep: every SYNC answered before the next read
    np.testing.assert_allclose(res.record.t_hw, ref.record.t_hw, rtol=0, atol=1e-12)
    # The only difference is the torque's quantum: each wheel force is rounded to 1/6 N, off by
    # at most q/2, so the body wrench by at most |J^T| q/2 per axis. The compliant law makes the
    # base feel M_d (Table IV: 18 kg, 0.3 kg m^2) to any force it does not command, so an error
    # held for the whole run moves the base by at most dF T^2 / (2 M_d).
    geometry = ref_base.geometry
    df = np.abs(geometry.force_to_wrench) @ np.full(3, 0.5 * UNITS.newton_per_mille)
    m_d = np.array([TABLE_IV.x.mass, TABLE_IV.y.mass, TABLE_IV.phi.mass])
    bound = df * duration ** 2 / (2 * m_d) + UNITS.rad_per_count * geometry.wheel_radius  # + one count
    # (measured: 1.2e-4 m on y against a bound of 1.0e-2 m; the rounding errors do not add up)
    travel = can_truth.position
    assert abs(travel[1]) > 0.1  # it walked (0.3 m/s for part of the run)
    np.testing.assert_array_less(np.abs(travel - ref_base.truth.position), bound)
    # and so did what the controller saw, period by period (its encoder positions)
    np.testing.assert_array_less(np.max(np.abs(res.record.position - ref.record.position), axis=0), bound)


# --- faults to the safe state ----------------------------------------------------------------

def _run_with_fault(inject, code, node_id, at=200, duration=2.0, config=CONFIG, runtime_faults=(FAULT_BASE,)):
    """A walk over the bus; ``inject(drives)`` at period ``at``; returns (result, base fault, history)."""
    plant = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), WALK, angle_resolution=0.0)
    r = Rig(plant=plant, config=config)
    try:
        def hook(k, rec):
            if k == at:
                inject(r.drives)
        runner = Runner(r.base, CompliantController(ControllerConfig()),
                        RunnerConfig(realtime=False, callback_every=1), clock=VirtualClock())
        res = runner.run(duration, on_period=hook)
        _settle(r)
        fault = r.base.fault
        states = [d.state for d in r.drives.drives]
        history = [d.history for d in r.drives.drives]
        final_plant = r.plant.truth
    finally:
        r.close()
    assert res.first_fault in runtime_faults, res.reason
    assert fault[0] == code and fault[1] == node_id, fault
    if res.first_fault == FAULT_BASE:  # the run's result names the drive and its fault
        assert res.base_error.startswith(f"drive at node {node_id}: {DRIVE_FAULT_REASONS[code]}"), res.base_error
        assert res.summary()["base_error"] == res.base_error
    # the other drives were sent quick stop: each went from operation enabled to quick stop
    # active, and the run's closing disable left every drive without voltage
    for j, n in enumerate(NODES):
        if n != node_id:
            assert history[j][-3:] == [PowerState.OPERATION_ENABLED, PowerState.QUICK_STOP_ACTIVE,
                                       PowerState.SWITCH_ON_DISABLED], (n, history[j])
    assert all(s in (PowerState.SWITCH_ON_DISABLED, PowerState.FAULT, PowerState.FAULT_REACTION_ACTIVE)
               for s in states), states
    # the safe state: zero wheel forces from the fault on, in the record and on the plant
    k_fault = int(np.flatnonzero(res.record.fault != FAULT_NONE)[0])
    assert np.all(res.record.wheel_force[k_fault:] == 0.0)
    assert np.all(final_plant.applied_wheel_force == 0.0)
    return res, fault, at * DT


def _assert_within_timeout(res, t_inject, periods):
    # the fault reached the controller within `periods` SYNCs of the injection (virtual clock)
    assert res.fault_time - t_inject <= periods * DT + 1e-9, (res.fault_time, t_inject)


def test_statusword_fault_bit_is_a_named_fault_and_quick_stops_the_others():
    res, fault, t0 = _run_with_fault(lambda d: setattr(d.drives[1], "fault", True),
                                     DriveFault.STATUSWORD_FAULT, 2)
    _assert_within_timeout(res, t0, 2)  # seen in the next answer, judged at the next write


def test_emcy_is_a_named_fault():
    res, fault, t0 = _run_with_fault(lambda d: d.send_emcy(3, 0x4210), DriveFault.EMCY, 3)
    assert "0x4210" in fault[2]
    # an EMCY is not tied to a SYNC: it is judged at the first write after it arrives; the bus
    # delivers it within a few ms of real time, which in lockstep is a few periods
    _assert_within_timeout(res, t0, 22)


def test_a_drive_leaving_operation_enabled_is_a_named_fault():
    res, fault, t0 = _run_with_fault(lambda d: d.drop_out(1), DriveFault.LEFT_OPERATION_ENABLED, 1)
    assert "switch on disabled" in fault[2]
    _assert_within_timeout(res, t0, 2)


def test_a_missing_tpdo_beyond_the_drive_timeout_is_a_named_fault():
    # read_wait short: the silent drive's answer never comes; the others' do
    cfg = Cia402Config(read_wait=0.05, enable_timeout=5.0)
    # the runtime sees the same silence as repeated samples: whichever drive-timeout rule fires
    # first, its own (FAULT_STALE) or the base's named fault (FAULT_BASE), the drives are stopped
    res, fault, t0 = _run_with_fault(lambda d: d.silence(2), DriveFault.TPDO_MISSING, 2, config=cfg,
                                     runtime_faults=(FAULT_BASE, FAULT_STALE))
    timeout_periods = round(cfg.tpdo_timeout / DT)
    _assert_within_timeout(res, t0, timeout_periods + 2)  # the drive timeout + 2 periods
    assert res.fault_time - t0 >= timeout_periods * DT - 1e-9  # not before the timeout


def test_a_refused_torque_is_a_named_fault():
    # at 0.9 s the person is walking the base: a target torque that is not zero to refuse
    res, fault, t0 = _run_with_fault(lambda d: d.refuse_torque(1), DriveFault.TORQUE_REFUSED, 1, at=900)
    assert "actual 0 per mille" in fault[2]
    _assert_within_timeout(res, t0, CONFIG.torque_refused_periods + 2)


def test_a_lost_heartbeat_is_a_named_fault():
    # heartbeat every 10 ms, lost after 40 ms of real time: a few hundred lockstep periods at most
    cfg = Cia402Config(read_wait=2.0, enable_timeout=5.0, heartbeat_period=0.01, heartbeat_timeout=0.04)
    res, fault, t0 = _run_with_fault(lambda d: d.stop_heartbeat(3), DriveFault.HEARTBEAT_LOST, 3,
                                     duration=30.0, config=cfg)
    assert res.periods < 30000  # it ended at the fault, not after the run's duration


def test_garbage_and_a_flood_from_another_node_are_counted_not_a_fault():
    # another node floods the bus with random frames on ids no drive uses, and sends frames of
    # the wrong length on the drives' TPDO COB-IDs; seeded
    rng = np.random.default_rng(23)
    plant = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), WALK, angle_resolution=0.0)
    r = Rig(plant=plant)
    rogue = can.Bus(interface="virtual", channel=r.channel)
    sent_garbage = 0
    try:
        def hook(k, rec):
            nonlocal sent_garbage
            for _ in range(5):  # 5 random frames per period on ids 0x400-0x4FF (unused here)
                rogue.send(can.Message(arbitration_id=int(rng.integers(0x400, 0x500)), is_extended_id=False,
                                       data=rng.integers(0, 256, int(rng.integers(0, 9))).astype(np.uint8).tobytes()))
            if k % 10 == 0:  # a 3-byte frame on a drive's TPDO1 (8 bytes) and TPDO2 (4 bytes)
                node = NODES[k // 10 % 3]
                for cob in (0x180 + node, 0x280 + node):
                    rogue.send(can.Message(arbitration_id=cob, is_extended_id=False, data=b"\x01\x02\x03"))
                    sent_garbage += 1
        res = Runner(r.base, CompliantController(ControllerConfig()),
                     RunnerConfig(realtime=False, callback_every=1), clock=VirtualClock()).run(0.6, on_period=hook)
        _settle(r)
        time.sleep(0.05)  # the last garbage frames reach the master's receive thread
        rejected = r.base.rejected_frames
    finally:
        rogue.shutdown()
        r.close()
    assert res.first_fault == FAULT_NONE, res.reason
    assert res.periods == 600
    assert rejected == sent_garbage > 0


def test_write_after_a_fault_raises_and_zero_keeps_the_safe_state(rig):
    rig.base.enable()
    rig.drives.drop_out(2)
    rig.base.write(np.zeros(3))
    rig.base.read()
    with pytest.raises(DriveFaultError, match="node 2: the drive left operation enabled"):
        rig.base.write(np.ones(3))
    rig.base.write(np.zeros(3))  # the safe state: no error
    _settle(rig)
    assert [d.state for d in rig.drives.drives] == [PowerState.QUICK_STOP_ACTIVE, PowerState.SWITCH_ON_DISABLED,
                                                    PowerState.QUICK_STOP_ACTIVE]
