"""A base behind a process boundary: the simulator in its own process, over UDP on 127.0.0.1.

:class:`LoopbackBase` implements :class:`ropod.interface.WheelBase` by talking
to a server process that owns a :class:`ropod.sim.wheel_base.SimulatedWheelBase`,
so that the runtime meets what a real base brings: another process's timing,
serialisation, packets that arrive late, never, or from someone else.

The server behaves like drives with their own clock. Its physics runs on the
monotonic clock: hardware tick K covers ``[t_0 + K dt, t_0 + (K + 1) dt)``,
and the server steps the plant at each tick boundary (and, before it handles
a message, through every tick that has ended), each with the command in force
then (the newest one that had arrived by that tick; zero if the drives are
disabled or the watchdog has expired: no command for ``watchdog`` s). A
command that arrives during tick K acts on tick K (the zero-order hold of the
in-process simulation when the runtime is on time); a late one acts from the
tick it arrives in. ``t_0`` is set half a period *before* the enable message,
so a client that reads on a schedule started at enable reads in mid-tick, far
from the tick boundaries.

**Session.** The client binds its socket first, draws a random 64-bit session
id and gives both to the server process when it starts it (out of band, as a
fieldbus master configures its drives). The server answers only that address
and that id; every datagram carries the id and a 32-bit sequence number.
Whatever else arrives is dropped and counted by reason, never applied, and
never raises (:data:`DROP_REASONS`): another address, another id, a size that
is not exactly the kind's (truncated, oversized), an unknown kind, a command
(``W`` or ``B``) not newer than the last applied one of its kind. "Newer" is serial-number arithmetic
(RFC 1982): ``0 < (seq - last) mod 2^32 < 2^31``, so the sequence wraps
after 2^32 datagrams (50 days at 1 kHz) without locking anyone out, and a
forged ``0xFFFFFFFF`` is only ever one command ahead. A command from the
peer with a non-finite force puts the drives in their safe state: zero
force, until the next finite command.

Datagrams (little-endian; header ``<cxxxQI``: kind, session id, sequence;
``n`` wheels):

======  ===========================  =========================================
kind    client -> server             server -> client
======  ===========================  =========================================
``R``   header                       ``S``: header (same seq) + ``<qd`` tick,
                                     t (s) + n d wheel angles (rad) + (with an
                                     IMU only) 4 d IMU reading of the tick:
                                     accelerometer x, y, z (m/s^2), gyro z
                                     (rad/s) + (castor drives only) N d
                                     pivot angles (rad) + 9 d true push,
                                     twist, world pose (simulation only)
``W``   header + n d forces (N)      none (fire and forget)
``B``   header + ``<B`` brake: 0     header (ack); only with a brake (to a
        releases, any other value    server without one ``B`` is an unknown
        engages (the safe side)      kind)
``E``   header: enable               header (ack)
``D``   header: disable              header (ack)
``C``   header: counters             header + ``<8q``: commands applied,
                                     replies withheld (``drop``), then the
                                     drops of :data:`DROP_REASONS`
``Q``   header: quit                 header (ack)
======  ===========================  =========================================

**Optional parts.** The server tells the client at start-up whether its base
has an IMU (``read_imu``), a brake (``set_brake``) and castor pivots
(``read_pivots``: a :class:`ropod.sim.contact_base.ContactWheelBase`, whose pivot
angles come in ``S`` with the wheel angles of the same tick); :class:`LoopbackBase`
has them exactly then, so the runner's ``callable(getattr(base, "read_imu",
None))`` finds what the server's base has. The IMU needs no datagram of its
own: the server computes the reading once per sample, at the tick the sample
is of (a second read in the same tick gets the same reading, as it gets the
same angles), and sends it in ``S``, which is then 32 bytes longer (the size
checks are the same: a datagram of the other length is dropped and counted).
A brake request is applied on the server's clock (``set_brake`` of
:class:`ropod.sim.wheel_base.SimulatedWheelBase`: holding ``engage_time``
after the tick it arrives in) and acknowledged, so that ``set_brake`` returns
once the drives have it.

A read waits ``timeout`` s (default half a period) for the reply with its own
sequence number; replies to older reads, and anything not a valid reply of
this session, are dropped (counted in :attr:`LoopbackBase.dropped`); no reply
raises ``TimeoutError``, which the runner counts (:mod:`ropod.runtime.runner`).
A server that is gone gives ``OSError`` at once (its port is closed). For
tests the server can drop a seeded fraction of its replies (``drop``).

Real time: the server pins itself to the first CPU it may use and raises
itself to ``SCHED_FIFO`` where permitted, its garbage collector frozen and
off (:mod:`ropod.runtime.realtime`); the runner takes the last CPU.

The world is made inside the server by ``factory()``, which must be picklable
(a module-level function or a ``functools.partial`` of one): the server is
started with the ``spawn`` method, so it works alike on every platform.
"""

from __future__ import annotations

import math
import multiprocessing
import secrets
import select
import socket
import struct
import time

import numpy as np

from ..control.gravity import IMU_SAMPLE  # the reading S carries: accelerometer x, y, z (m/s^2), gyro z (rad/s)
from ..params import ParameterError, check_positive
from ..sim.contact_base import ContactWheelBase
from ..sim.wheel_base import SimulatedWheelBase, Truth
from . import realtime as realtime_mod
from .child import wait_started

HOST = "127.0.0.1"
_HEAD = struct.Struct("<cxxxQI")
_MAX_DATAGRAM = 2048  # larger than any valid datagram: what is received at this size is oversized
DROP_REASONS = ("address", "session", "size", "kind", "sequence", "non_finite")
"""Why the server dropped a datagram: another sender, another session id, a size not the
kind's, an unknown kind, a command (``W``, ``B``) not newer than the last of its kind (out of
order, replayed), or a command with a non-finite force (then the drives apply zero)."""
_COUNTERS = struct.Struct(f"<{2 + len(DROP_REASONS)}q")
_BRAKE = struct.Struct("<B")  # the body of B: 0 releases, any other value engages
_SEQ_HALF = 1 << 31


def newer(seq: int, last: int) -> bool:
    """Whether ``seq`` follows ``last`` in 32-bit serial-number arithmetic (RFC 1982)."""
    return 0 < ((seq - last) & 0xFFFFFFFF) < _SEQ_HALF


def _sample_struct(n: int, imu: bool, pivots: int = 0) -> struct.Struct:
    return struct.Struct(f"<cxxxQIqd{n}d{IMU_SAMPLE if imu else 0}d{pivots}d9d")


def _command_struct(n: int) -> struct.Struct:
    return struct.Struct(f"<cxxxQI{n}d")


class _Server:
    """The server's state: the simulated base, its clock, the held command, the session.

    The base's optional parts (``read_imu``, ``set_brake``) decide the size of ``S`` and
    whether ``B`` is a known kind.
    """

    def __init__(self, base: SimulatedWheelBase, watchdog: float, drop: float, seed: int,
                 session: int, peer):
        self.base = base
        self.n = base.geometry.n_wheels
        self.dt = base.dt
        self.watchdog_ticks = int(math.ceil(watchdog / self.dt))
        self.has_imu = callable(getattr(base, "read_imu", None))
        self.has_brake = callable(getattr(base, "set_brake", None))
        self.n_pivots = base.geometry.n_drives if callable(getattr(base, "read_pivots", None)) else 0
        self.sample = _sample_struct(self.n, self.has_imu, self.n_pivots)
        self.command = _command_struct(self.n)
        self.sizes = {ord(k): _HEAD.size for k in "REDCQ"} | {ord("W"): self.command.size}
        if self.has_brake:
            self.sizes[ord("B")] = _HEAD.size + _BRAKE.size
        self.imu_tick, self.imu = None, ()  # the IMU reading of tick imu_tick (no IMU: none)
        self.brake_seq = None  # no brake request yet
        self.held = np.zeros(self.n)
        self.zero = np.zeros(self.n)
        self.held_tick = -(10 ** 12)
        self.held_seq = None  # no command yet: any sequence number is newer
        self.session, self.peer = session, peer
        self.applied = 0
        self.withheld = 0
        self.dropped = dict.fromkeys(DROP_REASONS, 0)
        self.t0 = None  # the clock starts at the first enable
        self.k = 0      # ticks the plant has been stepped through
        self.rng = np.random.default_rng(seed)
        self.drop = drop

    def tick_now(self) -> int:
        if self.t0 is None:
            return 0
        return int((time.perf_counter() - self.t0) // self.dt)

    def catch_up(self) -> int:
        """Step the plant through every tick that has ended; returns the current tick."""
        now = self.tick_now()
        while self.k < now:
            fresh = self.k - self.held_tick < self.watchdog_ticks
            self.base.write(self.held if fresh else self.zero)
            self.k += 1
        return now

    def handle(self, data: bytes, n_bytes: int, sock: socket.socket, addr) -> bool:
        """One datagram; returns False when told to quit. Never raises on what it receives."""
        if addr != self.peer:
            self.dropped["address"] += 1
            return True
        size = self.sizes.get(data[0]) if n_bytes else _HEAD.size
        if size is None:
            self.dropped["kind"] += 1
            return True
        if n_bytes != size:
            self.dropped["size"] += 1
            return True
        kind, session, seq = _HEAD.unpack_from(data)
        if session != self.session:
            self.dropped["session"] += 1
            return True
        tick = self.catch_up()
        if kind == b"R":
            if self.drop > 0.0 and self.rng.random() < self.drop:
                self.withheld += 1
                return True
            t, angle = self.base.read()
            if self.has_imu and self.imu_tick != tick:  # once per sample: each reading draws noise
                self.imu_tick, self.imu = tick, self.base.read_imu().tolist()
            pivots = self.base.read_pivots().tolist() if self.n_pivots else ()
            sock.sendto(self.sample.pack(b"S", session, seq, tick, t, *angle, *self.imu, *pivots,
                                         *self.base.truth_vector()), addr)
        elif kind == b"W":
            if self.held_seq is not None and not newer(seq, self.held_seq):
                self.dropped["sequence"] += 1
                return True
            values = self.command.unpack_from(data)[3:]
            self.held_seq, self.held_tick = seq, tick
            if all(math.isfinite(v) for v in values):
                self.held[:] = values
                self.applied += 1
            else:  # a corrupt command is not applied: the drives go to zero
                self.held[:] = 0.0
                self.dropped["non_finite"] += 1
        elif kind == b"B":
            if self.brake_seq is not None and not newer(seq, self.brake_seq):
                self.dropped["sequence"] += 1
                return True
            self.brake_seq = seq
            self.base.set_brake(data[_HEAD.size] != 0)  # asked at this tick, on the base's clock
            sock.sendto(_HEAD.pack(kind, session, seq), addr)
        else:
            if kind == b"E":
                if self.t0 is None:
                    self.t0 = time.perf_counter() - 0.5 * self.dt
                self.base.enable()
            elif kind == b"D":
                self.base.disable()
            reply = _HEAD.pack(kind, session, seq)
            if kind == b"C":
                reply += _COUNTERS.pack(self.applied, self.withheld, *self.dropped.values())
            sock.sendto(reply, addr)
            return kind != b"Q"
        return True


def serve(factory, conn, watchdog: float, drop: float, seed: int, session: int, peer_port: int,
          realtime_cpu: int | None = None, priority: int = 10) -> None:
    """Server process main: build the world, report the port, answer the peer until told to quit."""
    base = factory()
    if not isinstance(base, (SimulatedWheelBase, ContactWheelBase)):
        conn.send(("error", f"factory() returned {base!r}, not a SimulatedWheelBase or ContactWheelBase"))
        return
    server = _Server(base, watchdog, drop, seed, session, (HOST, peer_port))
    # warm up the compiled kernels before the clock starts (a first call may compile)
    warm = factory()
    warm.read()
    warm.write(np.zeros(server.n))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    sock.setblocking(False)
    buf = bytearray(_MAX_DATAGRAM)
    rt = realtime_mod.enter(realtime_cpu, priority)
    conn.send(("ready", sock.getsockname()[1], base.dt, base.geometry, server.has_imu, server.has_brake,
               server.n_pivots, rt.describe()))
    parent = multiprocessing.parent_process()
    running = True
    while running:
        # wait for a datagram until the next tick boundary, then step the plant there:
        # a read in mid-tick finds the tick already stepped (off its critical path).
        # select() waits with microsecond resolution; socket timeouts round up to 1 ms.
        wait = watchdog if server.t0 is None else max(
            0.0, server.t0 + (server.k + 1) * server.dt - time.perf_counter())
        if not select.select([sock], [], [], min(wait, watchdog))[0]:
            server.catch_up()  # the drives keep time while nobody talks (watchdog)
            if not parent.is_alive():
                break  # the runtime process is gone: nobody will ever talk again
            continue
        try:
            n_bytes, addr = sock.recvfrom_into(buf)
        except (BlockingIOError, ConnectionError):
            continue
        running = server.handle(buf, n_bytes, sock, addr)
    sock.close()


class LoopbackBase:
    """:class:`ropod.interface.WheelBase` over UDP to a simulated base in a server process.

    factory: picklable callable returning the :class:`SimulatedWheelBase` (or castor
    :class:`~ropod.sim.contact_base.ContactWheelBase`) the server runs. timeout: s a read waits for its reply (default dt / 2).
    watchdog: s without a command after which the server's drives apply zero
    (default 20 ms). drop: fraction of read replies the server drops
    (seeded by ``seed``), for loss tests. realtime: the server pins itself to a
    CPU (``cpu``, default the first allowed) at SCHED_FIFO ``priority`` where
    permitted. ``truth`` is the simulation-only state that came with the last
    sample; ``dropped`` counts what this side discarded (not a valid reply of
    this session, or a reply to an older read). Use as a context manager (or
    call close()).

    ``read_imu``, ``set_brake`` and ``read_pivots`` (the optional parts of the protocol) are
    attributes exactly when the server's base has an IMU, a brake and castor pivots.
    """

    def __init__(self, factory, *, timeout: float | None = None, watchdog: float | None = None,
                 drop: float = 0.0, seed: int = 0, start_timeout: float = 300.0,
                 realtime: bool = True, cpu: int | None = None, priority: int = 10):
        if not (math.isfinite(drop) and 0.0 <= drop < 1.0):
            raise ParameterError(f"drop = {drop!r}: must be in [0, 1)")
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((HOST, 0))
        self.session = secrets.randbits(64)
        server_cpu = realtime_mod.pick_cpu(cpu, last=False) if realtime else None
        ctx = multiprocessing.get_context("spawn")
        parent, child = ctx.Pipe()
        self._proc = ctx.Process(target=serve, args=(
            factory, child, 0.02 if watchdog is None else check_positive("watchdog", watchdog), drop,
            seed, self.session, self._sock.getsockname()[1], server_cpu, priority if realtime else 0),
            daemon=True, name="ropod-loopback-server")
        self._proc.start()
        try:
            wait_started(self._proc, parent.poll, check_positive("start_timeout", start_timeout),
                         "loopback server")
            msg = parent.recv()
        except BaseException:
            self._sock.close()
            raise
        if msg[0] != "ready":
            self._proc.join(1.0)
            self._sock.close()
            raise ParameterError(f"loopback server: {msg[1]}")
        _, port, self.dt, self.geometry, has_imu, has_brake, n_pivots, self.server_realtime = msg
        self.timeout = 0.5 * self.dt if timeout is None else check_positive("timeout", timeout)
        n = self.geometry.n_wheels
        self._sample = _sample_struct(n, has_imu, n_pivots)
        self._n_imu = IMU_SAMPLE if has_imu else 0
        self._n_pivots = n_pivots
        self._imu: tuple[float, ...] | None = None  # the IMU reading of the last sample
        self._pivots: tuple[float, ...] | None = None  # the pivot angles of the last sample
        if has_imu:
            self.read_imu = self._read_imu
        if n_pivots:
            self.read_pivots = self._read_pivots
        if has_brake:
            self.set_brake = self._set_brake
        self._command = _command_struct(n)
        self._addr = (HOST, port)
        self._sock.connect(self._addr)  # from now on the kernel delivers only the server's datagrams
        self._sock.setblocking(False)
        self._wait_on = (self._sock,)
        self._seq = secrets.randbits(32)
        self._buf = bytearray(_MAX_DATAGRAM)
        self._angle = np.zeros(n)
        self.dropped = 0
        self.truth: Truth | None = None
        self.closed = False
        self._drain()  # whatever anybody sent before the connect

    def _drain(self) -> None:
        while True:
            try:
                self._sock.recv_into(self._buf)
            except (BlockingIOError, ConnectionError):
                return
            self.dropped += 1

    def _next(self) -> int:
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        return self._seq

    def _exchange(self, kind: bytes, timeout: float, size: int, reply_kind: bytes,
                  body: bytes = b"") -> bool:
        """Send ``kind`` (header, then ``body``) with a new sequence number; wait up to ``timeout`` s
        for the reply of this session and sequence: ``size`` bytes (in ``self._buf``) opening with
        ``reply_kind``. Other datagrams are dropped and counted. Returns whether it came."""
        seq = self._next()
        self._sock.send(_HEAD.pack(kind, self.session, seq) + body)
        deadline = time.perf_counter() + timeout
        # select() waits with microsecond resolution (socket timeouts round up to 1 ms)
        while (left := deadline - time.perf_counter()) > 0:
            if not select.select(self._wait_on, (), (), left)[0]:
                return False
            try:
                n = self._sock.recv_into(self._buf)
            except BlockingIOError:
                continue
            if n == size and _HEAD.unpack_from(self._buf) == (reply_kind, self.session, seq):
                return True
            self.dropped += 1
        return False

    def _request(self, kind: bytes, retries: int = 5, size: int = _HEAD.size, body: bytes = b"") -> None:
        for _ in range(retries):
            if not self._proc.is_alive():
                raise ConnectionError(f"loopback server is gone (exit code {self._proc.exitcode})")
            if self._exchange(kind, 0.2, size, kind, body):
                return
        raise TimeoutError(f"loopback server did not acknowledge {kind!r}")

    # --- the protocol ------------------------------------------------------
    def read(self) -> tuple[float, np.ndarray]:
        if not self._exchange(b"R", self.timeout, self._sample.size, b"S"):
            raise TimeoutError(f"loopback read {self._seq}: no reply within {self.timeout * 1e3:.3g} ms")
        fields = self._sample.unpack_from(self._buf)
        n_w = self._angle.shape[0]
        angle = np.array(fields[5:5 + n_w])
        at = 5 + n_w
        if self._n_imu:
            self._imu = fields[at:at + self._n_imu]
        at += self._n_imu
        if self._n_pivots:
            self._pivots = fields[at:at + self._n_pivots]
        rest = fields[at + self._n_pivots:]
        self.truth = Truth(fields[4], np.full(3, np.nan), np.array(rest[3:6]), np.array(rest[6:9]),
                           np.array(rest[0:3]), np.full(n_w, np.nan))
        return fields[4], angle

    def write(self, wheel_force) -> None:
        self._sock.send(self._command.pack(b"W", self.session, self._next(), *wheel_force))

    def enable(self) -> None:
        self._request(b"E")

    def disable(self) -> None:
        self._request(b"D")

    def _read_imu(self) -> np.ndarray:
        """The IMU of the protocol (only where the server's base has one): the reading (4,) that
        came with the last sample, accelerometer x, y, z (m/s^2) and gyro z (rad/s), a new array.
        After a failed read it is still the last good sample's; ``TimeoutError`` before any."""
        if self._imu is None:
            raise TimeoutError("loopback IMU: no sample has been read yet")
        return np.array(self._imu)

    def _read_pivots(self) -> np.ndarray:
        """The pivot encoders of the protocol (only where the server's base has castor drives): the
        angles (rad, one per drive) that came with the last sample, a new array; ``TimeoutError``
        before any sample."""
        if self._pivots is None:
            raise TimeoutError("loopback pivots: no sample has been read yet")
        return np.array(self._pivots)

    def _set_brake(self, on: bool) -> None:
        """The brake of the protocol (only where the server's base has one): engage (True) or
        release (False). Returns once the server has it (acknowledged, retried like
        :meth:`enable`: 5 tries of 0.2 s, then ``TimeoutError``); it holds ``engage_time`` after
        the server's tick of the request, on the server's clock."""
        if not isinstance(on, (bool, np.bool_)):
            raise ParameterError(f"on = {on!r}: must be a bool (True engages the brake)")
        self._request(b"B", body=_BRAKE.pack(1 if on else 0))

    def server_counters(self) -> dict[str, int]:
        """What the server applied and dropped: ``applied`` (force commands, ``W``), ``withheld``
        (replies not sent, ``drop``) and one count per :data:`DROP_REASONS` entry."""
        self._request(b"C", size=_HEAD.size + _COUNTERS.size)
        values = _COUNTERS.unpack_from(self._buf, _HEAD.size)
        return dict(zip(("applied", "withheld", *DROP_REASONS), values))

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            self._request(b"Q", retries=2)
        except (TimeoutError, OSError):
            pass
        self._sock.close()
        self._proc.join(5.0)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(1.0)

    def __enter__(self) -> "LoopbackBase":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["DROP_REASONS", "HOST", "LoopbackBase", "newer", "serve"]
