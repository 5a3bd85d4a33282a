"""Simulated CiA 402 drives on a CAN bus, moving a simulated base: the robot on the far side of the bus.

:class:`SimulatedDrives` is one :class:`canopen.LocalNode` per wheel, its object
dictionary read from the shipped EDS (:data:`EDS_PATH`, a generic servo in
cyclic synchronous torque mode), on the drives' own connection to the bus. The
master configures them over SDO (PDO mapping, mode, heartbeat) and NMT like
any drive. Per SYNC, in this order (the order of a real CST drive):

1. each drive takes the controlword and target torque of its last RPDO; the
   controlword moves its power state machine (:func:`ropod.hardware.cia402.drive_transition`);
2. in operation enabled its target torque (per mille of rated) becomes a rim
   force (:class:`ropod.hardware.cia402.DriveUnits`), otherwise zero;
3. the plant (any :class:`ropod.interface.WheelBase`, e.g. the simulator's
   ``SimulatedWheelBase``, enabled here) holds those forces for one period;
4. each drive samples its wheel angle (counts), the velocity over the period
   (counts/s), the torque it applied, and sends its TPDOs; the plant's truth
   after that SYNC is kept (:meth:`truth_at`, for the runtime's record).

Heartbeat: each drive produces its own (0x700 + id, every 0x1017 ms, as the
master set it) like a drive's firmware does, whatever else the process is
doing: a timer thread sends the heartbeats that are due, and so does each SYNC
before its TPDOs. (canopen's producer is a thread of its own that the busy
lockstep threads can starve of the interpreter for longer than a heartbeat
timeout on a loaded machine; then a drive that answers every SYNC would look
dead. A drive's answer is never newer than its heartbeat schedule here.)

Faults for tests (what goes wrong on a robot): :meth:`fail` (a drive fault:
statusword fault bit and an EMCY), :meth:`send_emcy`, :meth:`stop_heartbeat`,
:meth:`silence` (no more TPDOs), :meth:`drop_out` (the drive leaves operation
enabled on its own), :meth:`refuse_torque` (the drive applies zero whatever the
target).
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np

from ..params import ParameterError
from .cia402 import (
    CONTROLWORD,
    MODE_CYCLIC_SYNC_TORQUE,
    MODES_DISPLAY,
    MODES_OF_OPERATION,
    POSITION_ACTUAL,
    STATUSWORD,
    TARGET_TORQUE,
    TORQUE_ACTUAL,
    VELOCITY_ACTUAL,
    DriveUnits,
    PowerState,
    drive_autonomous,
    drive_transition,
    statusword_of,
)

EDS_PATH = Path(__file__).with_name("cia402_servo.eds")
TRUTH_RING = 1024  # SYNCs of the plant's truth kept (a sample is never that far behind)
SYNC_COB_ID = 0x80
# the state byte of a heartbeat per NMT state (CiA 301)
NMT_STATE_CODES = {"INITIALISING": 0, "STOPPED": 4, "OPERATIONAL": 5, "PRE-OPERATIONAL": 127}


class _Drive:
    """One drive's state: power state (and every state it took, in order), last controlword,
    its faults (set by the tests)."""

    def __init__(self, node, units: DriveUnits):
        self.node, self.units = node, units
        self.state = PowerState.NOT_READY_TO_SWITCH_ON
        self.history = [self.state]
        self.previous_controlword = 0
        self.fault = self.silent = self.refusing = False
        self.counts = 0
        self.torque_actual = 0
        self.mapped = False
        self.heartbeat_period = 0.0  # s, 0: off (the producer time 0x1017)
        self.heartbeat_due = math.inf  # time.monotonic() of the next heartbeat


class SimulatedDrives:
    """Simulated CiA 402 drives at ``node_ids`` on ``network``, driving ``plant``.

    network: a connected :class:`canopen.Network` (the drives' side of the bus);
    plant: a :class:`ropod.interface.WheelBase` with one wheel per node id
        (``write`` moves it one period, ``read`` gives its wheel angles, rad);
    units: one :class:`DriveUnits` for every drive, or one per drive;
    eds: the object dictionary (default the shipped generic servo).
    The plant's period is the time between SYNCs the drives assume (counts/s).
    """

    def __init__(self, network, plant, node_ids, units, eds: str | Path = EDS_PATH):
        import canopen

        self.network, self.plant = network, plant
        ids = tuple(node_ids)
        n = plant.geometry.n_wheels
        if len(ids) != n or len(set(ids)) != n or not all(isinstance(i, int) and 1 <= i <= 127 for i in ids):
            raise ParameterError(f"node_ids = {node_ids!r}: must be {n} distinct CANopen node ids 1..127")
        per_drive = (units,) * n if isinstance(units, DriveUnits) else tuple(units)
        if len(per_drive) != n or not all(isinstance(u, DriveUnits) for u in per_drive):
            raise ParameterError(f"units = {units!r}: must be one DriveUnits or one per drive ({n})")
        self._lock = threading.Lock()
        self.drives = []
        for node_id, u in zip(ids, per_drive):
            node = canopen.LocalNode(node_id, canopen.import_od(str(eds), node_id))
            node.data_store.setdefault(0x6076, {})[0] = node.object_dictionary[0x6076].encode_raw(
                round(u.rated_torque * 1e3))  # the motor's rated torque, mN m
            node.add_write_callback(self._on_write)
            network.add_node(node)
            drive = _Drive(node, u)
            # the drive's own heartbeat producer instead of canopen's thread (module docstring)
            node.nmt.start_heartbeat = lambda ms, d=drive: self._set_heartbeat(d, ms * 1e-3)
            node.nmt.stop_heartbeat = lambda d=drive: self._set_heartbeat(d, 0.0)
            self.drives.append(drive)
        self._closed = threading.Event()
        self._beat_changed = threading.Event()
        self._beater = threading.Thread(target=self._beat, name="simulated drives' heartbeats", daemon=True)
        self._beater.start()
        self._force = np.zeros(n)
        self._angle = np.asarray(plant.read()[1], dtype=float).copy()
        for d, a in zip(self.drives, self._angle):
            d.counts = int(d.units.counts(a))
        self.syncs = 0
        self._truths = [None] * TRUTH_RING
        self._truths[0] = plant.truth
        plant.enable()
        network.subscribe(0, self._on_nmt)  # after each node's own NMT handler
        network.subscribe(SYNC_COB_ID, self._on_sync)
        for d in self.drives:
            d.state = drive_autonomous(d.state, False)  # power-up done: switch on disabled
            d.node.nmt.send_command(0x81)  # reset: the boot-up message
            d.node.nmt.send_command(0x80)  # pre-operational (the heartbeat of 0x1017 starts)

    # --- the bus side ----------------------------------------------------------------------
    def _on_nmt(self, can_id, data, timestamp):
        for d in self.drives:
            if d.node.nmt.state == "OPERATIONAL" and not d.mapped:
                d.node.rpdo.read(from_od=False)  # the mapping the master wrote over SDO
                d.node.tpdo.read(from_od=False)
                for m in d.node.tpdo.map.values():  # a drive does not take in frames on its own TPDO
                    if m.cob_id:                     # COB-IDs (another node's garbage would become
                        self.network.unsubscribe(m.cob_id, m.on_message)  # its next answer)
                d.mapped = True
            elif d.node.nmt.state != "OPERATIONAL":
                d.mapped = False

    def _on_write(self, index, subindex, od, data):
        """0x6060: only cyclic synchronous torque is implemented (else SDO abort 0x06090030,
        value range exceeded); 0x6061 shows the mode taken."""
        from canopen.sdo import SdoAbortedError

        if index == MODES_OF_OPERATION[0]:
            if int.from_bytes(data, "little", signed=True) != MODE_CYCLIC_SYNC_TORQUE:
                raise SdoAbortedError(0x06090030)
            for d in self.drives:
                if d.node.object_dictionary[index] is od:
                    d.node.data_store.setdefault(MODES_DISPLAY[0], {})[0] = bytes(data)

    def _set_heartbeat(self, d: _Drive, period: float) -> None:
        with self._lock:
            d.heartbeat_period = period
            d.heartbeat_due = time.monotonic() if period > 0.0 else math.inf  # the first one now
        self._beat_changed.set()

    def _send_due_heartbeats(self) -> float:
        """Send every heartbeat that is due (one per drive, however late); the next one's due time.
        Call with the lock held."""
        now = time.monotonic()
        for d in self.drives:
            if d.heartbeat_due <= now:
                self.network.send_message(0x700 + d.node.id, bytes([NMT_STATE_CODES[d.node.nmt.state]]))
                late = now - d.heartbeat_due
                d.heartbeat_due += d.heartbeat_period * (1 + math.floor(late / d.heartbeat_period))
        return min(d.heartbeat_due for d in self.drives)

    def _beat(self) -> None:
        while not self._closed.is_set():
            with self._lock:
                due = self._send_due_heartbeats()
            self._beat_changed.wait(min(max(due - time.monotonic(), 0.0), 0.1))
            self._beat_changed.clear()

    def _on_sync(self, can_id, data, timestamp):
        with self._lock:
            self._send_due_heartbeats()  # before the answer: never an answer newer than a heartbeat due
            dt = self.plant.dt
            for j, d in enumerate(self.drives):
                controlword, target = self._rpdo(d)
                d.state = drive_autonomous(d.state, d.fault)
                d.state = drive_transition(d.state, controlword, d.previous_controlword)
                d.previous_controlword = controlword
                if d.state != d.history[-1]:
                    d.history.append(d.state)
                mode = d.node.data_store.get(MODES_OF_OPERATION[0], {}).get(0)
                in_cst = mode is not None and int.from_bytes(mode, "little", signed=True) == MODE_CYCLIC_SYNC_TORQUE
                applied = target if (d.state == PowerState.OPERATION_ENABLED and in_cst and not d.refusing) else 0
                d.torque_actual = applied
                self._force[j] = float(d.units.wheel_force(applied))
            self.plant.write(self._force)
            self.syncs += 1
            self._truths[self.syncs % TRUTH_RING] = self.plant.truth
            angle = np.asarray(self.plant.read()[1], dtype=float)
            for j, d in enumerate(self.drives):
                counts = int(d.units.counts(angle[j]))
                velocity = round((counts - d.counts) / dt)  # counts/s over the period
                d.counts = counts
                if d.mapped and not d.silent:
                    self._tpdo(d, velocity)

    def _rpdo(self, d: _Drive) -> tuple[int, int]:
        if not d.mapped:
            return 0, 0
        m = d.node.rpdo.map[1]
        if not m.is_received:
            return d.previous_controlword, 0
        return int(m[CONTROLWORD[0]].raw), int(m[TARGET_TORQUE[0]].raw)

    def _tpdo(self, d: _Drive, velocity: int) -> None:
        values = {STATUSWORD[0]: statusword_of(d.state), POSITION_ACTUAL[0]: d.counts,
                  VELOCITY_ACTUAL[0]: velocity, TORQUE_ACTUAL[0]: d.torque_actual}
        for m in d.node.tpdo.map.values():
            if not (m.enabled and len(m)):
                continue
            for var in m:
                var.raw = values[var.index]
            m.transmit()

    def truth_at(self, sync: int):
        """The plant's truth (:class:`ropod.sim.wheel_base.Truth`) after SYNC number ``sync`` (0:
        before the first); ParameterError if that SYNC is not handled yet or too old to be kept."""
        with self._lock:
            truth = self._truths[sync % TRUTH_RING] if 0 <= self.syncs - sync < TRUTH_RING else None
        if truth is None:
            raise ParameterError(f"sync = {sync!r}: the drives have handled {self.syncs} SYNCs and keep "
                                 f"the truth of the last {TRUTH_RING}")
        return truth

    # --- faults (tests) ---------------------------------------------------------------------
    def _drive(self, node_id: int) -> _Drive:
        for d in self.drives:
            if d.node.id == node_id:
                return d
        raise ParameterError(f"node_id = {node_id!r}: no simulated drive has it")

    def fail(self, node_id: int, code: int = 0x2310) -> None:
        """A drive fault (default EMCY code 0x2310, continuous over-current): fault reaction, then
        fault (statusword bit 3); the EMCY goes out."""
        d = self._drive(node_id)
        with self._lock:
            d.fault = True
        d.node.emcy.send(code, 0x01)

    def send_emcy(self, node_id: int, code: int = 0x4210) -> None:
        """An EMCY alone (default 0x4210, excess temperature of the device)."""
        self._drive(node_id).node.emcy.send(code, 0x08)

    def stop_heartbeat(self, node_id: int) -> None:
        """The drive's heartbeat producer stops (its NMT state machine hung, say); it still answers SYNCs."""
        self._set_heartbeat(self._drive(node_id), 0.0)

    def silence(self, node_id: int) -> None:
        """The drive stops sending its TPDOs (a broken transmitter, a pulled cable)."""
        self._drive(node_id).silent = True

    def drop_out(self, node_id: int) -> None:
        """The drive leaves operation enabled on its own (e.g. its enable input went low)."""
        d = self._drive(node_id)
        with self._lock:
            d.state = PowerState.SWITCH_ON_DISABLED

    def refuse_torque(self, node_id: int) -> None:
        """The drive applies zero torque whatever the target (reports it in 0x6077)."""
        self._drive(node_id).refusing = True

    def close(self) -> None:
        self._closed.set()
        self._beat_changed.set()
        self._beater.join()
        self.network.unsubscribe(SYNC_COB_ID, self._on_sync)
        self.network.unsubscribe(0, self._on_nmt)


__all__ = ["EDS_PATH", "SimulatedDrives"]
