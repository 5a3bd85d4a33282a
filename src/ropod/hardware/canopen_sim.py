"""The CANopen wheel base on simulated CiA 402 drives over a CAN bus in this process: ``ropod run --base canopen-sim``.

:class:`SimulatedCanopenBase` is the stack of a robot with CANopen drives, in
one process: one CAN bus (python-can's ``virtual`` interface, or ``socketcan``
on a ``vcan0`` where the system has one) and on it, each on its own
connection as separate devices would be, the simulated drives
(:class:`ropod.hardware.sim_drive.SimulatedDrives`, moving a simulated base),
the master (:class:`ropod.hardware.canopen.Cia402WheelBase`) and a counter of
the traffic (:class:`ropod.hardware.bus_traffic.BusMonitor`, like ``candump``).

It is a :class:`ropod.interface.WheelBase` (the master's ``read``/``write``),
and, like the simulator's base, has :attr:`truth`: the plant's truth at the
SYNC of the sample last read, for the runtime's record (a felt-dynamics fit).

The runtime runs it in lockstep (:data:`LOCKSTEP`, :func:`lockstep_config`):
on the runtime's virtual clock, each read waiting for the drives' answer to
the last SYNC. The simulated drives share this interpreter with the loop, and
the Python bus costs about 0.8 ms of CPU per 1 kHz period (10 frames, each
copied to every connection, and the thread hand-overs), so in real time a
loaded computer would measure its own scheduling, not the protocol (on the
project's 2-core machine under load: 38 % of the periods lost and the
deadline fault within 0.05 s). Drives on their own hardware answer within
the period; a robot's base runs in real time.
"""

from __future__ import annotations

import itertools
import math
import time

import can
import canopen

from ..params import ParameterError
from .bus_traffic import BusMonitor
from .canopen import Cia402Config, Cia402WheelBase
from .cia402 import DriveUnits
from .sim_drive import SimulatedDrives

# the simulated drives: 4096 counts per motor turn (a 1024-line quadrature encoder) behind a
# 1:20 gear, 81920 counts per wheel turn: ten per count of the simulator's 8192-count wheel
# encoder, so the drives pass its readings on exactly; a 0.5 N m motor: 1 per mille = 1/6 N
# at a 0.06 m wheel's rim, the 103 N wheel limit = 618 per mille
COUNTS_PER_REVOLUTION, GEAR_RATIO, RATED_TORQUE = 4096, 20.0, 0.5
INTERFACES = ("virtual", "socketcan")
_channels = itertools.count()
LOCKSTEP = "virtual, lockstep with the simulated drives (each read waits for their answer to the last SYNC)"
# s of real time a read waits for the drives' answer in lockstep: a loaded machine stalls the
# process for tens of ms (measured up to 0.3 s), never for seconds
LOCKSTEP_READ_WAIT = 2.0


def lockstep_config(dt: float, drive_timeout: float) -> Cia402Config:
    """The master's configuration for a lockstep run: SYNC period ``dt`` s, the runtime's drive
    timeout (s) as the TPDO timeout, reads that wait for the answers."""
    return Cia402Config(dt=dt, tpdo_timeout=drive_timeout, read_wait=LOCKSTEP_READ_WAIT)


def simulated_units(wheel_radius: float) -> DriveUnits:
    """The simulated drives' units (see :data:`COUNTS_PER_REVOLUTION`) at a wheel of ``wheel_radius`` m."""
    return DriveUnits(COUNTS_PER_REVOLUTION, GEAR_RATIO, wheel_radius, RATED_TORQUE)


class SimulatedCanopenBase:
    """Simulated CiA 402 drives moving ``plant``, behind the CANopen master, on one bus.

    Inputs: ``write(wheel_force)`` N per wheel (to the master: RPDOs and a SYNC).
    Outputs: ``read() -> (t, wheel_angle)`` s, rad (the drives' answers);
    :attr:`truth` of the sample read; :meth:`traffic_summary`.
    State: the bus, the drives, the master, the traffic counts since :meth:`enable`.

    plant: a :class:`ropod.sim.wheel_base.SimulatedWheelBase` (its dt is the SYNC period);
    units: the drives' :class:`DriveUnits` (default :func:`simulated_units`);
    config: the master's :class:`Cia402Config` (its dt must be the plant's);
    interface: "virtual" (in this process) or "socketcan"; channel: the bus
    (default a new virtual channel, or "vcan0").
    """

    def __init__(self, plant, *, units: DriveUnits | None = None, node_ids=(1, 2, 3),
                 config: Cia402Config | None = None, interface: str = "virtual", channel: str | None = None):
        if interface not in INTERFACES:
            raise ParameterError(f"interface = {interface!r}: must be one of {INTERFACES}")
        self.config = config or Cia402Config(dt=plant.dt)
        if not math.isclose(self.config.dt, plant.dt, rel_tol=1e-12):
            raise ParameterError(f"config.dt = {self.config.dt!r} s: must be the plant's dt = {plant.dt!r} s")
        self.plant, self.dt, self.geometry = plant, plant.dt, plant.geometry
        self.units = units or simulated_units(plant.geometry.wheel_radius)
        if channel is None:
            channel = f"ropod-canopen-sim-{next(_channels)}" if interface == "virtual" else "vcan0"
        self.interface, self.channel = interface, channel
        self.monitor = BusMonitor(node_ids)
        self._base_traffic = self.monitor.traffic()
        self._sample = 0
        self.drive_network, self.network = canopen.Network(), canopen.Network()
        self._monitor_bus = self._notifier = self.drives = self.master = None
        try:
            for net in (self.drive_network, self.network):
                net.NOTIFIER_CYCLE = 0.02  # the receive thread's poll (each disconnect waits for it)
                net.connect(interface=interface, channel=channel)
            self._monitor_bus = can.Bus(interface=interface, channel=channel)
            self._notifier = can.Notifier(self._monitor_bus, [self.monitor], 0.02)
            plant.read()
            self.drives = SimulatedDrives(self.drive_network, plant, node_ids, self.units)
            self.master = Cia402WheelBase(self.network, node_ids, plant.geometry, self.units, self.config)
        except BaseException:
            self.close()
            raise

    # --- the protocol ----------------------------------------------------------------------
    def read(self):
        t, angle = self.master.read()
        self._sample = round(t / self.dt)
        return t, angle

    def write(self, wheel_force) -> None:
        self.master.write(wheel_force)

    def enable(self) -> None:
        """The drives to operation enabled (the master's enable); the traffic is counted from here."""
        self.master.enable()
        self._monitor_caught_up(1.0)
        self._base_traffic = self.monitor.traffic()

    def disable(self) -> None:
        self.master.disable()

    @property
    def truth(self):
        """The plant's truth (:class:`ropod.sim.wheel_base.Truth`) at the SYNC of the sample last read."""
        return self.drives.truth_at(self._sample)

    # --- the bus -------------------------------------------------------------------------------
    def settle(self, timeout: float = 1.0) -> bool:
        """Wait (up to ``timeout`` s) until the drives have handled every SYNC and their answers are in;
        whether they are (a silent drive's never are)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self.drives.syncs >= self.master.syncs and self.master.unanswered == 0:
                return self._monitor_caught_up(end - time.monotonic())
            time.sleep(0.002)
        return False

    def _monitor_caught_up(self, timeout: float) -> bool:
        """Wait until the monitor has seen every SYNC sent and the two TPDOs of every answer in."""
        end = time.monotonic() + timeout
        while True:
            seen = self.monitor.traffic()
            if seen.syncs >= self.master.syncs and seen.frames["tpdo"] >= 2 * int(self.master.answered.sum()):
                return True
            if time.monotonic() >= end:
                return False
            time.sleep(0.002)

    def traffic_summary(self) -> dict:
        """The bus's traffic since :meth:`enable`, per SYNC (JSON-ready, units in the keys):
        frames (all, the drives' and master's, their heartbeats, any other node's), the load at ``config.bitrate``
        over one period without and with worst-case bit stuffing, EMCY frames, TPDO answers
        late (not in at the next read) and lost (never in; call :meth:`settle` first), and the
        frames the master rejected on the drives' COB-IDs."""
        t = self.monitor.traffic().since(self._base_traffic)

        def percent(fraction):
            return None if fraction is None else 100.0 * fraction
        return {"bus": f"{self.interface} {self.channel}", "bus_bitrate_bit_per_s": self.config.bitrate,
                "bus_syncs": t.syncs, "bus_frames_per_sync": t.per_sync(t.drive_frames + t.other_frames),
                "bus_drive_frames_per_sync": t.per_sync(t.drive_frames),
                "bus_tpdo_frames_per_sync": t.per_sync(t.frames["tpdo"]),
                "bus_heartbeat_frames_per_sync": t.per_sync(t.frames["heartbeat"]),
                "bus_other_frames_per_sync": t.per_sync(t.other_frames),
                "bus_load_percent": percent(t.load(self.config.bitrate, self.dt)),
                "bus_load_worst_stuffing_percent": percent(t.load(self.config.bitrate, self.dt, stuffed=True)),
                "bus_emcy_frames": t.frames["emcy"], "tpdo_late": self.master.late_answers,
                "tpdo_lost": self.master.unanswered, "rejected_frames": self.master.rejected_frames}

    def close(self) -> None:
        """Disable the drives and leave the bus."""
        try:
            if self.master is not None:
                self.master.close()
        finally:
            if self.drives is not None:
                self.drives.close()
            if self._notifier is not None:
                self._notifier.stop()
            if self._monitor_bus is not None:
                self._monitor_bus.shutdown()
            for net in (self.network, self.drive_network):
                if net.bus is not None:
                    net.disconnect()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["COUNTS_PER_REVOLUTION", "GEAR_RATIO", "INTERFACES", "LOCKSTEP", "RATED_TORQUE",
           "SimulatedCanopenBase", "lockstep_config", "simulated_units"]
