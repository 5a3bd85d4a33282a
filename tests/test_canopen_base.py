"""CiA 402 drives over CANopen on an in-process virtual CAN bus (and vcan0 where the system has
one): boot, state machine, units, the runtime end to end against the simulated base, the felt
dynamics and `ropod run --base canopen-sim` with its traffic, a flooded bus, and every drive fault
to the safe state.

The drives are :class:`ropod.hardware.sim_drive.SimulatedDrives` (LocalNodes from the shipped EDS)
on their own connection to a ``virtual`` python-can bus, moving the simulator's wheel base; the
master is :class:`ropod.hardware.canopen.Cia402WheelBase` on another connection. Runs use the
runtime's virtual clock and ``read_wait`` (the base waits for the answer to its SYNC), so the
loop is in lockstep with the drives however loaded the machine is: behaviour, not timing.
"""

import itertools
import json
import time

import numpy as np
import pytest
from typer.testing import CliRunner

canopen = pytest.importorskip("canopen", reason="the hardware extra (canopen, python-can) is not installed")
can = pytest.importorskip("can", reason="the hardware extra (python-can) is not installed")

from ropod.analysis.coupling import coupled_base  # noqa: E402
from ropod.analysis.felt import fit_felt_run  # noqa: E402
from ropod.cli import EXIT_USAGE, app  # noqa: E402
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
from ropod.hardware.bus_traffic import frame_bits  # noqa: E402
from ropod.hardware.canopen_sim import LOCKSTEP, SimulatedCanopenBase, lockstep_config  # noqa: E402
from ropod.hardware.cia402 import DriveUnits, PowerState  # noqa: E402
from ropod.hardware.sim_drive import EDS_PATH, SimulatedDrives  # noqa: E402
from ropod.interface import WheelBase  # noqa: E402
from ropod.params import TABLE_IV, ParameterError  # noqa: E402
from ropod.runtime.runner import F_REPEATED, Runner, RunnerConfig, VirtualClock  # noqa: E402
from ropod.runtime.scenarios import world  # noqa: E402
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


def _vcan():
    """Why socketcan's vcan0 cannot be used here, or None if it can."""
    try:
        can.Bus(interface="socketcan", channel="vcan0").shutdown()
    except (OSError, can.CanError, ImportError) as err:
        return (f"no socketcan vcan0 on this machine ({err}); on Linux with the vcan module: "
                "ip link add dev vcan0 type vcan && ip link set up vcan0")
    return None


VCAN_MISSING = _vcan()
# the bus the tests that run on both use: python-can's virtual bus in this process, and a vcan0
BUSES = [pytest.param("virtual", id="virtual"),
         pytest.param("socketcan", id="vcan0", marks=pytest.mark.skipif(VCAN_MISSING is not None,
                                                                       reason=str(VCAN_MISSING)))]


class Rig:
    """A bus with simulated drives on one connection and the master on another (the virtual
    interface on a channel of its own, or socketcan on vcan0)."""

    def __init__(self, plant=None, units=UNITS, config=CONFIG, drive_units=None, node_ids=NODES,
                 drives_type=SimulatedDrives, interface="virtual", **base_kw):
        self.channel = channel = f"ropod-test-{next(_channels)}" if interface == "virtual" else "vcan0"
        self.interface = interface
        self.plant = plant or SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), angle_resolution=0.0)
        self.plant.read()
        self.drive_net, self.master_net = canopen.Network(), canopen.Network()
        for net in (self.drive_net, self.master_net):
            net.NOTIFIER_CYCLE = 0.02  # the receive thread's poll (1 s by default: each disconnect waits it)
            net.connect(interface=interface, channel=channel)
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


@pytest.mark.parametrize("interface", BUSES)
def test_enable_walks_the_state_machine_disable_and_fault_reset(interface):
    rig = Rig(interface=interface)
    try:
        _walk_the_state_machine(rig)
    finally:
        rig.close()


def _walk_the_state_machine(rig):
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

@pytest.mark.parametrize("interface", BUSES)
def test_runner_over_the_bus_moves_the_base_as_the_simulated_base_does(interface):
    duration = 1.5
    plant = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), WALK, angle_resolution=0.0)
    r = Rig(plant=plant, interface=interface)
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


# --- the felt dynamics over the bus, and `ropod run --base canopen-sim` ------------------------

def _felt_mass(res):
    """The run command's felt-mass fit: one row per hardware sample, the plant's truth."""
    q = res.record
    fresh = np.isfinite(q.t_hw) & ((q.flags & F_REPEATED) == 0)
    return fit_felt_run(q.t_hw[fresh], q.truth_velocity[fresh], q.truth_push[fresh], "x").mass


def _lockstep_run(base, duration):
    return Runner(base, CompliantController(ControllerConfig()), RunnerConfig(realtime=False),
                  clock=VirtualClock()).run(duration)


@pytest.mark.slow  # end-to-end: 6 s of the felt walk over the bus and in-process
def test_felt_mass_over_the_bus_is_the_in_process_one():
    # what `ropod run --base canopen-sim --scenario felt` runs, through the library and short:
    # the felt walk's first 6 s (the hold at 0.1 m/s, then 2 s of the 0.1 m/s^2 ramp that the
    # fit uses), the same world once behind the bus and once in-process
    duration = 6.0
    ref = _felt_mass(_lockstep_run(world("felt", duration), duration))
    with SimulatedCanopenBase(world("felt", duration), config=lockstep_config(DT, 0.02)) as base:
        res = _lockstep_run(base, duration)
        base.settle()
        traffic = base.traffic_summary()
    assert res.first_fault == FAULT_NONE, res.reason
    assert res.repeated_samples == 0 and traffic["tpdo_lost"] == 0 and traffic["tpdo_late"] == 0
    # The bus's only change to the loop is the torque quantum (1/6 N per wheel; the encoder
    # counts pass the simulator's readings on exactly). 2 % is the acceptance bound, well above
    # the fit's own scatter: the same 6 s fit in-process with half a count of encoder noise
    # gave 21.12, 21.22, 21.16, 21.06 kg for seeds 0-3 (std 0.3 %). Measured: -0.18 % here
    # (21.283 kg against 21.322 kg), and 21.629 against 21.622 kg (+0.03 %) for the whole 35 s
    # walk of the command (the slow test below).
    assert _felt_mass(res) == pytest.approx(ref, rel=0.02)


def _run_cli(*args):
    return CliRunner().invoke(app, ["run", *args, "--no-live", "--json"])


def test_run_over_the_bus_prints_the_traffic_per_sync():
    res = _run_cli("--base", "canopen-sim", "--duration", "0.5")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["base"] == "canopen-sim" and out["clock"] == LOCKSTEP
    assert out["periods"] == 500 and out["first_fault"] == 0
    syncs = out["bus_syncs"]
    assert syncs >= 502  # the run's 500 SYNCs, the closing zero write and disable
    # per SYNC by hand: 1 SYNC (0 bytes), 3 RPDOs (4 bytes), 3 TPDO1 (8) and 3 TPDO2 (4): 10
    # frames; heartbeats (3 per 50 ms of real time) come on top. A frame of n bytes is
    # 47 + 8 n bits before stuffing: 47 + 3 * 79 + 3 * 111 + 3 * 79 = 854 bits per 1 ms at
    # 1 Mbit/s = 85.4 %; worst-case stuffing adds floor((34 + 8 n - 1) / 4) per frame:
    # 55 + 3 * 95 + 3 * 135 + 3 * 95 = 1030 bits = 103.0 %. A heartbeat is 55 bits (65 stuffed).
    assert out["bus_tpdo_frames_per_sync"] == pytest.approx(6.0, abs=1e-12)
    assert out["bus_other_frames_per_sync"] == 0.0
    # per SYNC: 3 heartbeats per 50 ms of *real* time, which the lockstep clock does not set (a
    # loaded machine takes longer per SYNC, so their number is not bounded here); what is fixed is
    # that they, and nothing else, come on top of the 10
    heartbeats = out["bus_heartbeat_frames_per_sync"]
    assert heartbeats >= 0.0
    assert out["bus_frames_per_sync"] == pytest.approx(10.0 + heartbeats, abs=1e-12)
    assert out["bus_load_percent"] == pytest.approx(85.4 + heartbeats * 5.5, abs=1e-9)
    assert out["bus_load_worst_stuffing_percent"] == pytest.approx(103.0 + heartbeats * 6.5, abs=1e-9)
    assert out["bus_bitrate_bit_per_s"] == 1e6
    for key in ("tpdo_late", "tpdo_lost", "rejected_frames", "bus_emcy_frames"):
        assert out[key] == 0, key


@pytest.mark.parametrize("args, words", [(["--base", "can"], ["--base", "can"]),
                                         (["--sim", "--base", "canopen-sim"], ["--base", "canopen-sim and sim"]),
                                         ([], ["--base", "none", "--sim or --loopback"])])
def test_run_needs_one_base(args, words):
    res = CliRunner().invoke(app, ["run", *args, "--duration", "0.5"])
    assert res.exit_code == EXIT_USAGE, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ropod: error: "), res.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])


@pytest.mark.slow
def test_run_felt_over_the_bus_within_2_percent_of_in_process():
    # the acceptance run: the whole felt walk (35 s), `--base canopen-sim` against `--base sim`
    # (real time, in-process); 2 %: see test_felt_mass_over_the_bus_is_the_in_process_one.
    # (In-process: on a loaded 2-core machine a period can come later than the
    # default 20 ms watchdog, which ends the run unfitted; 0.5 s lets the reference run finish,
    # the lockstep bus run has no wall-clock deadline)
    over_bus = json.loads(_run_cli("--base", "canopen-sim", "--scenario", "felt", "--duration", "35").stdout)
    in_process = json.loads(_run_cli("--base", "sim", "--scenario", "felt", "--duration", "35",
                                     "--drive-timeout", "0.5").stdout)
    for name, run in (("over the bus", over_bus), ("in process", in_process)):
        assert run["first_fault"] == 0 and "felt_mass_x_kg" in run, (name, run)
    assert over_bus["tpdo_lost"] == 0
    assert over_bus["felt_mass_x_kg"] == pytest.approx(in_process["felt_mass_x_kg"], rel=0.02)


# --- faults to the safe state ----------------------------------------------------------------

def _run_with_fault(inject, code, node_id, at=200, duration=2.0, config=CONFIG, runtime_faults=(FAULT_BASE,),
                    on_rig=None, operator=WALK):
    """A walk over the bus; ``inject(drives)`` at period ``at`` (``on_rig(rig)`` first, if given);
    returns (result, base fault, time of the injection)."""
    plant = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), operator, angle_resolution=0.0)
    r = Rig(plant=plant, config=config)
    try:
        if on_rig is not None:
            on_rig(r)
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


def test_a_drive_fault_while_the_base_stands_untouched_is_seen_at_the_next_write():
    # Untouched at rest (the person walks only after the run), the controller commands exactly
    # zero. The faulted drive is disabled at once either way; the runner must learn of it at the
    # next write too, not only once the controller pushes (it did not, before: a zero write to a
    # faulted base returned silently, so the fault stayed unreported while the base stood)
    res, fault, t0 = _run_with_fault(lambda d: setattr(d.drives[1], "fault", True), DriveFault.STATUSWORD_FAULT, 2,
                                     operator=walk("y", 0.3, start=10.0))
    assert np.all(res.record.wheel_force[:round(t0 / DT)] == 0.0)  # zero commanded throughout
    _assert_within_timeout(res, t0, 2)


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
    # heartbeat every 10 ms, lost after 40 ms of bus time (real time, whatever the lockstep's
    # pace): the master hears, like the test, each frame's receive timestamp
    cfg = Cia402Config(read_wait=2.0, enable_timeout=5.0, heartbeat_period=0.01, heartbeat_timeout=0.04)
    heartbeats, answers = [], {n: [] for n in NODES}

    def listen(r):
        r.master_net.subscribe(0x703, lambda cob, data, ts: heartbeats.append(ts))
        for n in NODES:  # the k-th TPDO1 of a drive answers SYNC k
            r.master_net.subscribe(0x180 + n, lambda cob, data, ts, n=n: answers[n].append(ts))
    res, fault, t0 = _run_with_fault(lambda d: d.stop_heartbeat(3), DriveFault.HEARTBEAT_LOST, 3,
                                     duration=30.0, config=cfg, on_rig=listen)
    assert res.periods < 30000  # it ended at the fault, not after the run's duration
    # the first SYNC whose answers came more than the timeout after the last heartbeat: the
    # fault is judged at the write after that sample is read, so within 2 periods of it
    n = min(len(a) for a in answers.values())
    newest = np.max([a[:n] for a in answers.values()], axis=0)  # per SYNC, its last answer
    first_late = int(np.flatnonzero(newest - heartbeats[-1] > cfg.heartbeat_timeout)[0]) + 1
    k_fault = int(np.flatnonzero(res.record.fault != FAULT_NONE)[0])
    sample = round(res.record.t_hw[k_fault] / DT)  # the SYNC of the sample the fault was judged on
    assert first_late <= sample <= first_late + 2, (first_late, sample)
    assert "before the drives' newest answer" in fault[2]


def test_a_write_the_bus_refuses_is_the_safe_state_at_once():
    # the CAN controller refuses the frames (bus off, transmit buffer full): the write fails,
    # the runtime's FAULT_BASE at once, with the bus's reason; nobody can be commanded, the run ends
    plant = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0)), WALK, angle_resolution=0.0)
    r = Rig(plant=plant)
    send = r.master_net.bus.send

    def refuse(msg, timeout=None):
        raise can.CanOperationError("Transmit buffer full")
    try:
        def hook(k, rec):
            if k == 200:
                r.master_net.bus.send = refuse
        res = Runner(r.base, CompliantController(ControllerConfig()),
                     RunnerConfig(realtime=False, callback_every=1), clock=VirtualClock()).run(2.0, on_period=hook)
    finally:
        r.master_net.bus.send = send
        r.close()
    assert res.first_fault == FAULT_BASE, res.reason
    assert res.base_error == "CAN bus: Transmit buffer full"
    # refused from period 201 on (the hook runs after period 200): the fault is that period's
    assert res.fault_time == pytest.approx(201 * DT, abs=1e-9) and res.periods == 201
    assert np.all(res.record.wheel_force[200:] == 0.0)


# a classic CAN frame of n data bytes with an 11-bit id: 47 + 8 n bits before stuffing (ISO 11898-1)
def _bits(n):
    return 47 + 8 * n


def test_frame_lengths_in_bits_by_hand():
    # 8 bytes, 11-bit id: 47 + 64 = 111 bits; worst-case stuffing over SOF..CRC (34 + 64 = 98
    # bits): one per 4 after the first, (98 - 1) // 4 = 24 more. 29-bit id: 67 + 64 = 131,
    # stuffing over 54 + 64 = 118 bits: 29 more. An empty frame (SYNC): 47, 8 stuffed.
    assert [frame_bits(8), frame_bits(8, stuffed=True)] == [111, 135]
    assert [frame_bits(8, extended=True), frame_bits(8, extended=True, stuffed=True)] == [131, 160]
    assert [frame_bits(0), frame_bits(0, stuffed=True)] == [47, 55]
    with pytest.raises(ParameterError, match="data_bytes = 9: must be an integer 0..8"):
        frame_bits(9)


def test_a_bus_flooded_to_80_percent_with_garbage_on_the_drives_ids_runs_until_the_drives_stop():
    # another node loads the bus to 80 % with random frames (seeded), and sends frames on the
    # drives' own TPDO COB-IDs that no drive sends: the wrong length, and a statusword of no
    # power state; the controller runs on, every such frame is counted; then the drives fall
    # silent and the base goes to its safe state with the named fault. At 500 Hz: the drives'
    # own traffic, 854 bits per SYNC (test_run_over_the_bus_prints_the_traffic_per_sync), is
    # 42.7 % of the 2000 bits a 1 Mbit/s bus carries in 2 ms (at 1 kHz it alone is 85 %)
    dt, bitrate, silent_at = 2e-3, 1e6, 300
    heartbeat_bits = 3 * _bits(1) * dt / 0.05  # 3 drives, one 1-byte frame every 50 ms each
    flood_bits = 0.8 * bitrate * dt - 854 - heartbeat_bits  # per period: 739 bits
    rng = np.random.default_rng(23)
    plant = SimulatedWheelBase(coupled_base((1.0, 1.0, 1.0), dt=dt), WALK, dt=dt, angle_resolution=0.0)
    config = Cia402Config(dt=dt, read_wait=0.5, enable_timeout=5.0)  # a silent drive's read waits once
    base = SimulatedCanopenBase(plant, units=UNITS, config=config)
    rogue = can.Bus(interface="virtual", channel=base.channel)
    sent = {"bits": 0.0, "garbage": 0}
    before = {}
    try:
        def send(cob, data):
            rogue.send(can.Message(arbitration_id=cob, is_extended_id=False, data=data))
            sent["bits"] += _bits(len(data))

        def hook(k, rec):
            if k == silent_at:
                before.update(base.traffic_summary(), repeated=int(np.count_nonzero(rec.flags[:k] & F_REPEATED)))
                for node in NODES:
                    base.drives.silence(node)
            if k % 5 == 0:  # garbage on one drive's TPDO1 (8 bytes) and TPDO2 (4 bytes)
                node = NODES[k // 5 % 3]
                send(0x180 + node, b"\x01\x02\x03")                             # too short
                send(0x280 + node, bytes(7))                                       # too long
                send(0x180 + node, b"\x03\x00" + rng.bytes(6))                   # 0x0003: no state
                sent["garbage"] += 3
            while sent["bits"] < flood_bits * k:  # the flood: random frames of nodes 64..127
                cob = int(rng.choice([0x180, 0x200, 0x280, 0x300, 0x380, 0x480, 0x580])) + int(rng.integers(64, 128))
                send(cob, rng.bytes(int(rng.integers(0, 9))))
        res = Runner(base, CompliantController(ControllerConfig(dt=dt)), RunnerConfig(realtime=False, callback_every=1),
                     clock=VirtualClock()).run(0.7, on_period=hook)
        base.settle(0.2)
        rejected, fault = base.master.rejected_frames, base.master.fault
    finally:
        rogue.shutdown()
        base.close()
    # the load before the silence, counted on the bus by frame lengths: 80 % within 1 % (the last
    # frames still in flight). The heartbeats follow real time, not SYNCs: the flood was sized for
    # one per 50 ms of the 2 ms period; a loaded machine takes longer per SYNC and sends more per
    # SYNC, which is their measured count's bits on top
    extra = (before["bus_heartbeat_frames_per_sync"] * _bits(1) - heartbeat_bits) / (bitrate * dt)
    assert before["bus_load_percent"] == pytest.approx(80.0 + 100.0 * extra, abs=1.0)
    assert before["bus_other_frames_per_sync"] > 5  # the flood: 739 bits of 79-bit frames on average
    # the controller ran on every sample while the drives answered (none late; "lost" there are
    # the answers to the SYNC just sent, on their way)
    assert before["repeated"] == 0 and before["tpdo_late"] == 0 and before["tpdo_lost"] <= len(NODES)
    assert np.all(res.record.fault[:silent_at] == FAULT_NONE)
    assert rejected == sent["garbage"] > 100
    # silent drives: the safe state with the named fault, within the drive timeout + 2 periods
    assert res.first_fault in (FAULT_BASE, FAULT_STALE), res.reason
    assert fault[0] == DriveFault.TPDO_MISSING, fault
    t_silent = silent_at * dt
    assert t_silent + CONFIG.tpdo_timeout - 1e-9 <= res.fault_time <= t_silent + CONFIG.tpdo_timeout + 2 * dt + 1e-9
    k_fault = int(np.flatnonzero(res.record.fault != FAULT_NONE)[0])
    assert np.all(res.record.wheel_force[k_fault:] == 0.0)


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
