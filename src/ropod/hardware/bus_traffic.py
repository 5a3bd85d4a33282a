"""CAN bus traffic: how long a frame is on the wire, and a listener that counts what a bus carries.

A classic CAN data frame (ISO 11898-1) with ``n`` data bytes and an 11-bit
identifier is, without stuffing, SOF 1 + identifier 11 + RTR 1 + IDE 1 + r0 1
+ DLC 4 + data 8n + CRC 15 + CRC delimiter 1 + ACK 2 + EOF 7 + intermission 3
= 47 + 8n bits (29-bit identifier: 67 + 8n). The transmitter inserts a stuff
bit after 5 equal bits from SOF to the end of the CRC (34 + 8n bits, 54 + 8n
extended), at most one per 4 bits after the first: worst case
floor((34 + 8n - 1) / 4) more. Bus load = bits per period / (bit rate x period).

:class:`BusMonitor` is a ``can.Listener`` on its own connection to the bus (a
``candump`` in the process): it counts every frame it sees by CANopen function
(CiA 301 predefined connection set: COB-ID = function code + node id) and
whether it belongs to the drives' node ids, and adds up their bits;
:meth:`BusMonitor.traffic` gives a :class:`BusTraffic` snapshot.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import can

from ..params import ParameterError, check_positive


def frame_bits(data_bytes: int, extended: bool = False, stuffed: bool = False) -> int:
    """Bits of one CAN data frame with ``data_bytes`` (0..8) on the wire: without stuffing, or with
    the worst-case stuff bits (module docstring)."""
    if isinstance(data_bytes, bool) or not isinstance(data_bytes, int) or not 0 <= data_bytes <= 8:
        raise ParameterError(f"data_bytes = {data_bytes!r}: must be an integer 0..8 (classic CAN)")
    bits = (67 if extended else 47) + 8 * data_bytes
    if stuffed:
        bits += ((54 if extended else 34) + 8 * data_bytes - 1) // 4
    return bits


# CiA 301 function codes (COB-ID & 0x780) and what they carry
FUNCTIONS = {0x000: "nmt", 0x080: "emcy", 0x180: "tpdo", 0x200: "rpdo", 0x280: "tpdo", 0x300: "rpdo",
             0x380: "tpdo", 0x400: "rpdo", 0x480: "tpdo", 0x500: "rpdo", 0x580: "sdo", 0x600: "sdo",
             0x700: "heartbeat"}
SYNC_COB_ID = 0x080
KINDS = ("sync", "rpdo", "tpdo", "heartbeat", "emcy", "sdo", "nmt")


@dataclass(frozen=True)
class BusTraffic:
    """What a bus carried: frames of the drives (and their master) by kind, frames of any other
    node, and their bits on the wire (without and with worst-case stuffing).

    syncs: SYNC frames; frames: {kind: count} for the drives' traffic (kinds of :data:`KINDS`);
    other_frames: frames whose COB-ID belongs to no drive; bits, bits_stuffed: of every frame seen.
    """

    syncs: int
    frames: dict = field(default_factory=dict)
    other_frames: int = 0
    bits: int = 0
    bits_stuffed: int = 0

    @property
    def drive_frames(self) -> int:
        return sum(self.frames.values())

    def since(self, earlier: BusTraffic) -> BusTraffic:
        """The traffic between the snapshot ``earlier`` and this one."""
        return BusTraffic(self.syncs - earlier.syncs, {k: v - earlier.frames[k] for k, v in self.frames.items()},
                          self.other_frames - earlier.other_frames, self.bits - earlier.bits,
                          self.bits_stuffed - earlier.bits_stuffed)

    def per_sync(self, count: int) -> float | None:
        """``count`` per SYNC (None before the first SYNC)."""
        return count / self.syncs if self.syncs else None

    def load(self, bitrate: float, dt: float, stuffed: bool = False) -> float | None:
        """Bus load, a fraction: the bits per SYNC over the bits the bus carries in one period
        ``dt`` s at ``bitrate`` bit/s (None before the first SYNC)."""
        check_positive("bitrate", bitrate)
        check_positive("dt", dt)
        return self.per_sync((self.bits_stuffed if stuffed else self.bits) / (bitrate * dt))


class BusMonitor(can.Listener):
    """Counts every frame on a bus (see the module docstring). node_ids: the drives' node ids."""

    def __init__(self, node_ids):
        self.node_ids = frozenset(node_ids)
        self._lock = threading.Lock()
        self._frames = dict.fromkeys(KINDS, 0)
        self._other = self._bits = self._bits_stuffed = 0

    def on_message_received(self, msg: can.Message) -> None:
        n = len(msg.data)
        if n > 8:  # CAN FD: not this bus
            return
        cob = msg.arbitration_id
        if msg.is_extended_id:
            kind = None
        elif cob == SYNC_COB_ID:
            kind = "sync"
        elif cob == 0x000:
            kind = "nmt"
        else:
            kind = FUNCTIONS.get(cob & 0x780) if (cob & 0x7F) in self.node_ids else None
        with self._lock:
            if kind is None:
                self._other += 1
            else:
                self._frames[kind] += 1
            self._bits += frame_bits(n, msg.is_extended_id)
            self._bits_stuffed += frame_bits(n, msg.is_extended_id, stuffed=True)

    def traffic(self) -> BusTraffic:
        with self._lock:
            return BusTraffic(self._frames["sync"], dict(self._frames), self._other, self._bits, self._bits_stuffed)


__all__ = ["BusMonitor", "BusTraffic", "KINDS", "frame_bits"]
