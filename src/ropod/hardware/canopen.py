"""A wheel base of CiA 402 servo drives on CANopen: :class:`Cia402WheelBase` (a :class:`ropod.interface.WheelBase`).

The master's side, on the ``canopen`` stack over ``python-can`` (socketcan on
a robot, the ``virtual`` interface in tests; docs/hardware.md). One drive per
wheel, in cyclic synchronous torque mode.

Boot (at construction): each drive is put in NMT pre-operational, its identity
0x1018 is read, every object the base needs is read once over SDO (a drive
that lacks one is a clear error naming it), its rated torque 0x6076 is
checked against the configured :class:`ropod.hardware.cia402.DriveUnits`,
mode 0x6060 = 10 is written and checked back in 0x6061, the PDOs are mapped
(RPDO1: controlword 0x6040, target torque 0x6071; TPDO1: statusword 0x6041,
position actual 0x6064, torque actual 0x6077 if the drive has it; TPDO2:
velocity actual 0x606C; all synchronous, transmission type 1), the heartbeat
producer time 0x1017 is set, and NMT start.

Per period (the runtime's rate is the SYNC rate):

* ``write(f)``: judge the newest sample (faults below), then each drive's
  RPDO (enable operation, target torque in per mille), then one SYNC: the
  drives apply the torque from this SYNC on and answer with their TPDOs;
* ``read()``: the newest sample every drive has answered, ``t = n dt`` with
  ``n`` the SYNCs it answers (the hardware's clock is the SYNC count); wheel
  angles from the counts. It does not wait unless ``read_wait`` > 0;
  ``TimeoutError`` before the first answer. A lost TPDO frame (rare on CAN,
  which retransmits) shifts that drive's count by one SYNC.

Faults (:class:`DriveFault`, each named with its drive): heartbeat lost
(no heartbeat for ``heartbeat_timeout`` of bus time: the receive timestamps of
the frames the master has taken in, so a master that falls behind its own
receive queue, e.g. a loaded computer, does not take the heartbeats still
queued for lost), EMCY received, statusword fault bit,
a drive that left operation enabled, no TPDO for more than ``tpdo_timeout``
(the runtime's drive timeout), a torque the drive did not apply (0x6077
differs from the target by more than ``torque_tolerance`` for
``torque_refused_periods`` SYNCs). On the first, the faulted drive gets
disable voltage, the others quick stop, and ``write`` raises
:class:`DriveFaultError` (an ``OSError``: the runtime's ``FAULT_BASE`` at
once, the controller goes safe and the run ends); :attr:`fault` keeps what
happened, and zero writes keep the safe state without raising again.

Frames on a drive's TPDO COB-IDs that the drive cannot have sent (another
node's garbage) are dropped and counted in :attr:`rejected_frames`: the wrong
length for the mapping, a statusword that shows no CiA 402 power state, or a
second TPDO1 for one SYNC (a synchronous TPDO answers each SYNC once; the
first one counts). If the drive's own frames stop, that is the missing-TPDO
fault. (CAN has no sender authentication: a frame that passes these checks
cannot be told from the drive's; the controller's encoder-jump check judges
its position.)

Counters of the cyclic exchange: :attr:`late_answers` (a drive's answer to
the last SYNC not yet in when ``read`` came, so the sample was an older one)
and :attr:`unanswered` (SYNCs a drive has not answered: lost, or still on
their way).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path

import canopen
import can
import numpy as np

from ..kinematics import OmniGeometry
from ..params import ParameterError, check_nonnegative, check_positive
from .cia402 import (
    CONTROLWORD,
    IDENTITY_PRODUCT,
    IDENTITY_REVISION,
    IDENTITY_VENDOR,
    MODE_CYCLIC_SYNC_TORQUE,
    MODES_DISPLAY,
    MODES_OF_OPERATION,
    POSITION_ACTUAL,
    RATED_TORQUE,
    REQUIRED_OBJECTS,
    STATUS_FAULT_BIT,
    STATUSWORD,
    TARGET_TORQUE,
    TORQUE_ACTUAL,
    VELOCITY_ACTUAL,
    Command,
    DriveUnits,
    PowerState,
    command_towards_operation,
    decode_statusword,
)
from .sim_drive import EDS_PATH

_RING = 256  # SYNCs of samples and targets kept per drive (>> the drive timeout in periods)


class DriveFault(IntEnum):
    """Why the drives went to the safe state."""

    NONE = 0
    HEARTBEAT_LOST = 1
    EMCY = 2
    STATUSWORD_FAULT = 3
    LEFT_OPERATION_ENABLED = 4
    TPDO_MISSING = 5
    TORQUE_REFUSED = 6


DRIVE_FAULT_REASONS = {
    DriveFault.NONE: "ok",
    DriveFault.HEARTBEAT_LOST: "no heartbeat for longer than the heartbeat timeout",
    DriveFault.EMCY: "emergency message (EMCY) received",
    DriveFault.STATUSWORD_FAULT: "statusword shows a fault (bit 3)",
    DriveFault.LEFT_OPERATION_ENABLED: "the drive left operation enabled",
    DriveFault.TPDO_MISSING: "no TPDO for longer than the drive timeout",
    DriveFault.TORQUE_REFUSED: "the drive did not apply the target torque (0x6077 differs from 0x6071)",
}


class DriveFaultError(OSError):
    """A drive fault: the base is in its safe state. code: :class:`DriveFault`; node_id; detail."""

    def __init__(self, code: DriveFault, node_id: int, detail: str = ""):
        self.code, self.node_id, self.detail = DriveFault(code), node_id, detail
        super().__init__(f"drive at node {node_id}: {DRIVE_FAULT_REASONS[self.code]}"
                         + (f" ({detail})" if detail else ""))


class DriveRefusedError(RuntimeError):
    """A drive did not take the power state or mode the base asked for (at boot or enable)."""


@dataclass(frozen=True)
class Cia402Config:
    """How the base talks to its drives.

    dt: SYNC period, s (the runtime's period); heartbeat_period: the drives'
    producer heartbeat time written to 0x1017, s (whole ms); heartbeat_timeout:
    s without a heartbeat after which a drive is lost (> heartbeat_period);
    tpdo_timeout: s without a TPDO (the runtime's drive timeout, 20 ms);
    torque_tolerance: per mille between target and actual torque still taken
    as applied; torque_refused_periods: SYNCs in a row beyond it that make a
    refusal (a drive's current loop needs a SYNC or two to follow);
    bitrate: the bus's bit rate, bit/s (set on the interface, e.g. ``ip link``;
    here for the bus-load figures); sdo_timeout: s per SDO answer; enable_timeout: s for the state machine to
    reach operation enabled; read_wait: s that ``read`` waits for the answer to
    the last SYNC from every drive that answered the one before (0: never
    waits, as the protocol says; tests in lockstep use more).
    """

    dt: float = 1e-3
    heartbeat_period: float = 0.05
    heartbeat_timeout: float = 0.2
    tpdo_timeout: float = 0.02
    torque_tolerance: int = 1
    torque_refused_periods: int = 3
    bitrate: float = 1e6
    sdo_timeout: float = 0.5
    enable_timeout: float = 1.0
    read_wait: float = 0.0

    def __post_init__(self) -> None:
        for name in ("dt", "heartbeat_period", "heartbeat_timeout", "tpdo_timeout", "bitrate", "sdo_timeout",
                     "enable_timeout"):
            check_positive(name, getattr(self, name))
        check_nonnegative("read_wait", self.read_wait)
        if self.heartbeat_timeout <= self.heartbeat_period:
            raise ParameterError(f"heartbeat_timeout = {self.heartbeat_timeout!r} s: must be longer than "
                                 f"heartbeat_period = {self.heartbeat_period!r} s")
        if not 0.001 <= self.heartbeat_period <= 65.535:
            raise ParameterError(f"heartbeat_period = {self.heartbeat_period!r} s: 0x1017 holds 1..65535 ms")
        if self.tpdo_timeout < self.dt:
            raise ParameterError(f"tpdo_timeout = {self.tpdo_timeout!r} s: must be >= dt = {self.dt!r} s")
        for name, lo in (("torque_tolerance", 0), ("torque_refused_periods", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ParameterError(f"{name} = {v!r}: must be an integer >= {lo}")


class Cia402WheelBase:
    """CiA 402 drives on a CANopen network as a :class:`ropod.interface.WheelBase`.

    Inputs: ``write(wheel_force)`` N per wheel along its drive direction (held
    until the next write: the drives hold their target between SYNCs).
    Outputs: ``read() -> (t, wheel_angle)``, s (SYNC count times dt) and rad.
    State: per drive the samples of the last SYNCs (counts, statusword, torque
    actual), the targets sent, heartbeat times, EMCYs; the SYNC count; the
    latched :attr:`fault` ``(DriveFault, node_id, detail)``.

    network: a connected :class:`canopen.Network`; node_ids: one per wheel, in
    the geometry's wheel order; geometry: the wheel layout; units: one
    :class:`DriveUnits` for all drives or one per drive (their wheel_radius
    must be the geometry's); config: :class:`Cia402Config`; eds: the drives'
    EDS or DCF (default: the shipped generic servo); identity: optional
    ``{"vendor": id, "product": code}`` that 0x1018 must show.
    """

    def __init__(self, network, node_ids, geometry: OmniGeometry, units, config: Cia402Config | None = None,
                 eds: str | Path = EDS_PATH, identity: dict | None = None):
        if not isinstance(geometry, OmniGeometry):
            raise ParameterError(f"geometry = {geometry!r}: must be an OmniGeometry")
        self.geometry, self.config = geometry, config or Cia402Config()
        self.dt = self.config.dt
        n = geometry.n_wheels
        ids = tuple(node_ids)
        if len(ids) != n or len(set(ids)) != n or not all(isinstance(i, int) and 1 <= i <= 127 for i in ids):
            raise ParameterError(f"node_ids = {node_ids!r}: must be {n} distinct CANopen node ids 1..127, "
                                 f"one per wheel")
        per_drive = (units,) * n if isinstance(units, DriveUnits) else tuple(units)
        if len(per_drive) != n or not all(isinstance(u, DriveUnits) for u in per_drive):
            raise ParameterError(f"units = {units!r}: must be one DriveUnits or one per drive ({n})")
        for i, u in enumerate(per_drive):
            if not math.isclose(u.wheel_radius, geometry.wheel_radius, rel_tol=1e-12):
                raise ParameterError(f"units[{i}].wheel_radius = {u.wheel_radius!r} m: must be the geometry's "
                                     f"wheel_radius = {geometry.wheel_radius!r} m")
        self.network, self.node_ids, self.units = network, ids, per_drive
        self._cond = threading.Condition()
        self._answered = np.zeros(n, dtype=np.int64)          # SYNCs answered (TPDO1s) per drive
        self._counts = np.zeros((n, _RING), dtype=np.int64)
        self._status = np.zeros((n, _RING), dtype=np.int64)
        self._torque_actual = np.zeros((n, _RING), dtype=np.int64)
        self._target = np.zeros((n, _RING), dtype=np.int64)  # per mille sent before each SYNC
        self._velocity = np.zeros(n, dtype=np.int64)           # counts/s, newest TPDO2
        self._heartbeat = np.full(n, math.nan)               # bus time of each drive's last heartbeat, s
        self._bus_time = math.nan                            # receive timestamp of the newest drive sample, s
        self._emcy: list[tuple[int, int]] = []                # (node id, error code) not yet judged
        self._refusing = np.zeros(n, dtype=np.int64)         # SYNCs in a row the torque was not applied
        self._judged = np.zeros(n, dtype=np.int64)           # the sample the refusal count last saw
        self._fault_raised = False                           # the latched fault was raised by a write
        self._angle = np.zeros(n)
        self._per_mille = np.zeros(n, dtype=np.int64)
        self.syncs = 0
        self.rejected_frames = 0  # frames on the drives' TPDO COB-IDs no drive sent (module docstring)
        self.late_answers = 0     # (drive, SYNC) answers not in when read came
        self._read_sync = 0       # the SYNC the last read looked at
        self._tpdo_bytes = [(0, 0)] * n
        self.fault: tuple[DriveFault, int, str] = (DriveFault.NONE, 0, "")
        self.identity: list[dict] = []
        self._has_torque_actual = [False] * n
        self.nodes = [self._boot(j, node_id, eds, identity) for j, node_id in enumerate(ids)]
        for node in self.nodes:
            node.nmt.state = "OPERATIONAL"

    # --- boot ------------------------------------------------------------------------------
    def _boot(self, j: int, node_id: int, eds, identity):
        node = canopen.RemoteNode(node_id, canopen.import_od(str(eds), node_id))
        node.sdo.RESPONSE_TIMEOUT = self.config.sdo_timeout
        self.network.add_node(node)
        node.nmt.state = "PRE-OPERATIONAL"

        def sdo(index, sub, value=None):
            var = node.sdo[index] if sub == 0 else node.sdo[index][sub]
            try:
                if value is None:
                    return var.raw
                var.raw = value
            except (canopen.SdoAbortedError, canopen.SdoCommunicationError, KeyError) as e:
                what = "read" if value is None else f"write {value!r} to"
                raise DriveRefusedError(f"drive at node {node_id}: could not {what} 0x{index:04X}:{sub} "
                                        f"over SDO: {e}") from e
        for index, sub in REQUIRED_OBJECTS:
            sdo(index, sub)
        ident = {"vendor": sdo(*IDENTITY_VENDOR), "product": sdo(*IDENTITY_PRODUCT),
                 "revision": sdo(*IDENTITY_REVISION)}
        for key, want in (identity or {}).items():
            if ident.get(key) != want:
                raise DriveRefusedError(f"drive at node {node_id}: identity 0x1018 {key} = {ident.get(key)!r}, "
                                        f"expected {want!r}")
        self.identity.append(ident)
        rated = sdo(*RATED_TORQUE)  # mN m
        if abs(rated - self.units[j].rated_torque * 1e3) > 0.5:  # 0x6076 is whole mN m
            raise ParameterError(f"units[{j}].rated_torque = {self.units[j].rated_torque!r} N m: the drive at "
                                 f"node {node_id} reports 0x6076 = {rated} mN m")
        sdo(*MODES_OF_OPERATION, MODE_CYCLIC_SYNC_TORQUE)
        shown = sdo(*MODES_DISPLAY)
        if shown != MODE_CYCLIC_SYNC_TORQUE:
            raise DriveRefusedError(f"drive at node {node_id}: 0x6061 shows mode {shown} after 0x6060 = "
                                    f"{MODE_CYCLIC_SYNC_TORQUE} (cyclic synchronous torque)")
        self._map_pdos(j, node)
        sdo(0x1017, 0, round(self.config.heartbeat_period * 1e3))
        node.nmt.add_heartbeat_callback(lambda state, j=j, nmt=node.nmt: self._on_heartbeat(j, nmt.timestamp))
        node.emcy.add_callback(lambda err, nid=node_id: self._on_emcy(nid, err))
        return node

    def _map_pdos(self, j: int, node) -> None:
        node.rpdo.read()
        node.tpdo.read()
        for maps in (node.rpdo.map, node.tpdo.map):
            for m in maps.values():
                m.clear()
                m.enabled = False
        # a CAN frame holds 8 bytes: the sample (statusword, position, torque actual) in TPDO1,
        # velocity in TPDO2; the sample's objects must share one frame to belong to one SYNC
        rx = node.rpdo.map[1]
        rx.add_variable(*CONTROLWORD)
        rx.add_variable(*TARGET_TORQUE)
        tx1, tx2 = node.tpdo.map[1], node.tpdo.map[2]
        tx1.add_variable(*STATUSWORD)
        tx1.add_variable(*POSITION_ACTUAL)
        self._has_torque_actual[j] = TORQUE_ACTUAL[0] in node.object_dictionary
        if self._has_torque_actual[j]:
            tx1.add_variable(*TORQUE_ACTUAL)
        tx2.add_variable(*VELOCITY_ACTUAL)
        for m in (rx, tx1, tx2):
            m.trans_type = 1  # synchronous, every SYNC
            m.enabled = True
        node.rpdo.save()
        node.tpdo.save()
        self._tpdo_bytes[j] = (sum(v.length for v in tx1) // 8, sum(v.length for v in tx2) // 8)
        tx1.add_callback(lambda m, j=j: self._on_tpdo1(j, m))
        tx2.add_callback(lambda m, j=j: self._on_tpdo2(j, m))

    # --- the bus's callbacks (the network's receive thread) ------------------------------------
    def _on_tpdo1(self, j: int, m) -> None:
        with self._cond:
            # not the drive's frame (garbage on its COB-ID): the wrong length, a second answer to
            # one SYNC, or a statusword of no power state
            if len(m.data) != self._tpdo_bytes[j][0] or self._answered[j] >= self.syncs:
                self.rejected_frames += 1
                return
            status = m[STATUSWORD[0]].raw
            try:
                decode_statusword(status)
            except ParameterError:
                self.rejected_frames += 1
                return
            n = self._answered[j] + 1
            r = n % _RING
            self._status[j, r] = status
            self._counts[j, r] = m[POSITION_ACTUAL[0]].raw
            if self._has_torque_actual[j]:
                self._torque_actual[j, r] = m[TORQUE_ACTUAL[0]].raw
            self._answered[j] = n
            self._bus_time = m.timestamp if math.isnan(self._bus_time) else max(self._bus_time, m.timestamp)
            self._cond.notify_all()

    def _on_tpdo2(self, j: int, m) -> None:
        if len(m.data) != self._tpdo_bytes[j][1]:
            with self._cond:
                self.rejected_frames += 1
            return
        self._velocity[j] = m[VELOCITY_ACTUAL[0]].raw

    def _on_heartbeat(self, j: int, timestamp: float) -> None:
        with self._cond:
            self._heartbeat[j] = timestamp

    def _on_emcy(self, node_id: int, err) -> None:
        if err.code & 0xFF00:  # 0x00xx is "error reset / no error"
            with self._cond:
                self._emcy.append((node_id, err.code))

    # --- the protocol ----------------------------------------------------------------------
    def read(self) -> tuple[float, np.ndarray]:
        with self._cond:
            if self.config.read_wait > 0.0:  # for the drives that answered the SYNC before this one
                waited = self._answered >= self.syncs - 1
                self._cond.wait_for(lambda: np.all(self._answered[waited] >= self.syncs), self.config.read_wait)
            if self._read_sync != self.syncs:  # each (drive, SYNC) counted once
                self._read_sync = self.syncs
                self.late_answers += int(np.count_nonzero(self._answered < self.syncs))
            n = int(self._answered.min())
            if n == 0:
                raise TimeoutError("no sample yet: a drive has not answered any SYNC (enable first)")
            counts = self._counts[:, n % _RING]
            for j, u in enumerate(self.units):
                self._angle[j] = u.wheel_angle(counts[j])
        return n * self.dt, self._angle.copy()

    def write(self, wheel_force) -> None:
        f = np.asarray(wheel_force, dtype=float)
        if f.shape != (len(self.nodes),) or not np.all(np.isfinite(f)):
            raise ParameterError(f"wheel_force = {wheel_force!r}: must be {len(self.nodes)} finite values (N)")
        if self.fault[0] == DriveFault.NONE:
            self._judge()
        if self.fault[0] != DriveFault.NONE:
            self._safe_state()
            # the first write after the latch raises whatever it asks (a base commanded zero at
            # rest must learn of its fault as soon as one that pushes); later zero writes keep the
            # safe state without raising again
            if not self._fault_raised or np.any(f != 0.0):
                self._fault_raised = True
                raise DriveFaultError(*self.fault)
            return
        for j, u in enumerate(self.units):
            self._per_mille[j] = u.per_mille(f[j])
        self._send([int(Command.ENABLE_OPERATION)] * len(self.nodes), self._per_mille)

    def enable(self) -> None:
        """Clear a latched fault and walk every drive to operation enabled (fault reset, shutdown,
        switch on, enable operation) through the statusword; DriveRefusedError naming the drive
        and its state if one does not get there within ``enable_timeout``."""
        with self._cond:
            self._emcy.clear()
        self.fault = (DriveFault.NONE, 0, "")
        self._fault_raised = False
        self._refusing[:] = 0
        zero = np.zeros(len(self.nodes), dtype=np.int64)
        deadline = time.monotonic() + self.config.enable_timeout
        commands = [0] * len(self.nodes)
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._answered.min() >= self.syncs, 0.05)
                status = [self._status[j, self._answered[j] % _RING] if self._answered[j] else None
                          for j in range(len(self.nodes))]
            states = [None if s is None else decode_statusword(int(s)) for s in status]
            if all(s == PowerState.OPERATION_ENABLED for s in states):
                break
            if time.monotonic() > deadline:
                stuck = [(self.node_ids[j], s) for j, s in enumerate(states) if s != PowerState.OPERATION_ENABLED]
                raise DriveRefusedError(
                    "drives did not reach operation enabled within enable_timeout = "
                    f"{self.config.enable_timeout} s: " + ", ".join(
                        f"node {i} in {'no answer' if s is None else s.name.lower().replace('_', ' ')} after "
                        f"{Command(c).name.lower().replace('_', ' ') if c in Command._value2member_map_ else hex(c)}"
                        for i, s, c in ((i, s, commands[self.node_ids.index(i)]) for i, s in stuck)))
            for j, s in enumerate(states):
                step = Command.ENABLE_OPERATION if s == PowerState.OPERATION_ENABLED else \
                    (command_towards_operation(s) if s is not None else None)
                # hold the last command while the drive acts on its own (or has not answered yet)
                commands[j] = int(step) if step is not None else (commands[j] if s is not None else 0)
            self._send(commands, zero)
        with self._cond:  # a drive not heard yet: its timeout runs from the newest answer on
            self._heartbeat[np.isnan(self._heartbeat)] = self._bus_time

    def disable(self) -> None:
        """Disable voltage on every drive (the wheels turn freely)."""
        self._send([int(Command.DISABLE_VOLTAGE)] * len(self.nodes), np.zeros(len(self.nodes), dtype=np.int64))

    def close(self) -> None:
        """Disable the drives and leave the bus (NMT pre-operational)."""
        try:
            self.disable()
        finally:
            for node in self.nodes:
                node.nmt.state = "PRE-OPERATIONAL"
                self.network.unsubscribe(node.tpdo.map[1].cob_id)
                self.network.unsubscribe(node.tpdo.map[2].cob_id)

    @property
    def answered(self) -> np.ndarray:
        """SYNCs each drive has answered (its TPDO1s taken in), in wheel order."""
        with self._cond:
            return self._answered.copy()

    @property
    def unanswered(self) -> int:
        """SYNCs sent that a drive has not answered, summed over the drives (lost or on their way)."""
        with self._cond:
            return int(np.sum(self.syncs - self._answered))

    @property
    def velocity(self) -> np.ndarray:
        """The drives' newest velocity actual (0x606C) as wheel speeds, rad/s."""
        return np.array([u.wheel_speed(v) for u, v in zip(self.units, self._velocity)])

    # --- internals -------------------------------------------------------------------------
    def _send(self, controlwords, per_mille) -> None:
        """Each drive's RPDO, then one SYNC; the bus's errors as OSError (the runtime's link down).
        The SYNC is counted before it goes out: its answers may arrive before transmit returns."""
        s = self.syncs + 1
        try:
            for j, node in enumerate(self.nodes):
                rx = node.rpdo.map[1]
                rx[CONTROLWORD[0]].raw = controlwords[j]
                rx[TARGET_TORQUE[0]].raw = int(per_mille[j])
                self._target[j, s % _RING] = per_mille[j] if controlwords[j] == Command.ENABLE_OPERATION else 0
                rx.transmit()
            with self._cond:
                self.syncs = s
            self.network.sync.transmit()
        except can.CanError as e:
            raise OSError(f"CAN bus: {e}") from e

    def _judge(self) -> None:
        """The newest sample's faults, in the order of :class:`DriveFault`; latches the first."""
        with self._cond:
            heartbeat_age = self._bus_time - self._heartbeat  # NaN before the first: not judged
            emcy = list(self._emcy)
            answered = self._answered.copy()
            status = self._status[np.arange(len(self.nodes)), answered % _RING]
            actual = self._torque_actual[np.arange(len(self.nodes)), answered % _RING]
            target = self._target[np.arange(len(self.nodes)), answered % _RING]
        timeout_syncs = self.config.tpdo_timeout / self.dt
        for j, node_id in enumerate(self.node_ids):
            if heartbeat_age[j] > self.config.heartbeat_timeout:
                return self._latch(DriveFault.HEARTBEAT_LOST, node_id,
                                   f"last {heartbeat_age[j]:.3f} s before the drives' newest answer, "
                                   f"timeout {self.config.heartbeat_timeout} s")
            for nid, code in emcy:
                if nid == node_id:
                    return self._latch(DriveFault.EMCY, node_id, f"error code 0x{code:04X}")
            if status[j] & STATUS_FAULT_BIT:
                return self._latch(DriveFault.STATUSWORD_FAULT, node_id, f"statusword 0x{int(status[j]):04X}")
            state = decode_statusword(int(status[j]))
            if state != PowerState.OPERATION_ENABLED:
                return self._latch(DriveFault.LEFT_OPERATION_ENABLED, node_id,
                                   f"statusword 0x{int(status[j]):04X}: {state.name.lower().replace('_', ' ')}")
            if self.syncs - answered[j] > timeout_syncs:
                return self._latch(DriveFault.TPDO_MISSING, node_id,
                                   f"{self.syncs - answered[j]} SYNCs unanswered, timeout "
                                   f"{self.config.tpdo_timeout * 1e3:g} ms")
            if self._has_torque_actual[j] and answered[j] != self._judged[j]:  # once per new sample
                self._judged[j] = answered[j]
                off = abs(int(actual[j]) - int(target[j])) > self.config.torque_tolerance
                self._refusing[j] = self._refusing[j] + 1 if off else 0
                if self._refusing[j] >= self.config.torque_refused_periods:
                    return self._latch(DriveFault.TORQUE_REFUSED, node_id,
                                       f"target {int(target[j])}, actual {int(actual[j])} per mille "
                                       f"for {self._refusing[j]} SYNCs")

    def _latch(self, code: DriveFault, node_id: int, detail: str) -> None:
        self.fault = (code, node_id, detail)

    def _safe_state(self) -> None:
        """Zero torque; the faulted drive: disable voltage, the others: quick stop."""
        faulted = self.fault[1]
        self._send([int(Command.DISABLE_VOLTAGE if i == faulted else Command.QUICK_STOP) for i in self.node_ids],
                   np.zeros(len(self.nodes), dtype=np.int64))


__all__ = ["Cia402Config", "Cia402WheelBase", "DRIVE_FAULT_REASONS", "DriveFault", "DriveFaultError",
           "DriveRefusedError"]
