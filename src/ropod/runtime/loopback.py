"""A base behind a process boundary: the simulator in its own process, over UDP on 127.0.0.1.

:class:`LoopbackBase` implements :class:`ropod.interface.WheelBase` by talking
to a server process that owns a :class:`ropod.sim.wheel_base.SimulatedWheelBase`,
so that the runtime meets what a real base brings: another process's timing,
serialisation, packets that arrive late or never.

The server behaves like drives with their own clock. Its physics runs on the
monotonic clock: hardware tick K covers ``[t_0 + K dt, t_0 + (K + 1) dt)``,
and before it handles any message the server steps the plant through every
tick that has ended, each with the command in force then (the newest one
that had arrived by that tick; zero if the drives are disabled or the
watchdog has expired: no command for ``watchdog`` s). A command that arrives
during tick K acts on tick K (the zero-order hold of the in-process
simulation when the runtime is on time); a late one acts from the tick it
arrives in. ``t_0`` is set half a period *before* the enable message, so a
client that reads on a schedule started at enable reads in mid-tick, far from
the tick boundaries (no repeated or skipped samples from phase alone).

Datagrams (little-endian; ``n`` wheels):

======  ===========================  =========================================
kind    client -> server             server -> client
======  ===========================  =========================================
``R``   ``<cI``: seq                 ``<cIqd`` + n d + 9 d: seq, tick, t (s),
                                     wheel angles (rad), true push (N, N, N m),
                                     true twist, world pose (simulation only)
``W``   ``<cI`` + n d: seq, forces   none (fire and forget; older seq ignored)
``E``   ``<cI``: enable              ``<cI`` ack
``D``   ``<cI``: disable             ``<cI`` ack
``Q``   ``<cI``: quit                ``<cI`` ack
======  ===========================  =========================================

A read waits ``timeout`` s (default half a period) for the reply with its own
sequence number; replies to older reads are dropped; no reply raises
``TimeoutError``, which the runner counts (:mod:`ropod.runtime.runner`).
For tests the server can drop a seeded fraction of its replies (``drop``).

The world is made inside the server by ``factory()``, which must be picklable
(a module-level function or a ``functools.partial`` of one): the server is
started with the ``spawn`` method, so it works alike on every platform.
"""

from __future__ import annotations

import gc
import math
import multiprocessing
import select
import socket
import struct
import time

import numpy as np

from ..params import ParameterError, check_positive
from ..sim.wheel_base import SimulatedWheelBase, Truth
from .child import wait_started

HOST = "127.0.0.1"
_HEAD = struct.Struct("<cI")
_SAMPLE_HEAD = struct.Struct("<cIqd")


def _sample_struct(n: int) -> struct.Struct:
    return struct.Struct(f"<cIqd{n}d9d")


def _command_struct(n: int) -> struct.Struct:
    return struct.Struct(f"<cI{n}d")


class _Server:
    """The server's state: the simulated base, its clock, the held command."""

    def __init__(self, base: SimulatedWheelBase, watchdog: float, drop: float, seed: int):
        self.base = base
        self.n = base.geometry.n_wheels
        self.dt = base.dt
        self.watchdog_ticks = int(math.ceil(watchdog / self.dt))
        self.sample = _sample_struct(self.n)
        self.command = _command_struct(self.n)
        self.held = np.zeros(self.n)
        self.zero = np.zeros(self.n)
        self.held_tick = -(10 ** 12)
        self.held_seq = -1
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

    def handle(self, data: bytes, sock: socket.socket, addr) -> bool:
        kind, seq = _HEAD.unpack_from(data)
        tick = self.catch_up()
        if kind == b"R":
            if self.drop > 0.0 and self.rng.random() < self.drop:
                return True
            t, angle = self.base.read()
            sock.sendto(self.sample.pack(b"S", seq, tick, t, *angle, *self.base.truth_vector()), addr)
        elif kind == b"W":
            if len(data) == self.command.size and seq > self.held_seq:
                values = self.command.unpack(data)[2:]
                # a corrupt (non-finite) command is not applied: the drives go to zero
                self.held[:] = values if all(math.isfinite(v) for v in values) else 0.0
                self.held_seq = seq
                self.held_tick = tick
        elif kind in (b"E", b"D", b"Q"):
            if kind == b"E":
                if self.t0 is None:
                    self.t0 = time.perf_counter() - 0.5 * self.dt
                self.base.enable()
            elif kind == b"D":
                self.base.disable()
            sock.sendto(_HEAD.pack(kind, seq), addr)
            return kind != b"Q"
        return True


def serve(factory, conn, watchdog: float, drop: float, seed: int) -> None:
    """Server process main: build the world, report the port, answer until told to quit."""
    base = factory()
    if not isinstance(base, SimulatedWheelBase):
        conn.send(("error", f"factory() returned {base!r}, not a SimulatedWheelBase"))
        return
    server = _Server(base, watchdog, drop, seed)
    # warm up the compiled kernels before the clock starts (a first call may compile)
    warm = factory()
    warm.read()
    warm.write(np.zeros(server.n))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    sock.setblocking(False)
    conn.send(("ready", sock.getsockname()[1], base.dt, base.geometry))
    gc.collect()
    gc.disable()  # as in the runner: no cyclic garbage here, and full passes take ms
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
            data, addr = sock.recvfrom(2048)
        except BlockingIOError:
            continue
        running = server.handle(data, sock, addr)
    sock.close()


class LoopbackBase:
    """:class:`ropod.interface.WheelBase` over UDP to a simulated base in a server process.

    factory: picklable callable returning the :class:`SimulatedWheelBase` the
    server runs. timeout: s a read waits for its reply (default dt / 2).
    watchdog: s without a command after which the server's drives apply zero
    (default 20 periods). drop: fraction of read replies the server drops
    (seeded by ``seed``), for loss tests. ``truth`` is the simulation-only state
    that came with the last sample. Use as a context manager (or call close()).
    """

    def __init__(self, factory, *, timeout: float | None = None, watchdog: float | None = None,
                 drop: float = 0.0, seed: int = 0, start_timeout: float = 300.0):
        if not (math.isfinite(drop) and 0.0 <= drop < 1.0):
            raise ParameterError(f"drop = {drop!r}: must be in [0, 1)")
        ctx = multiprocessing.get_context("spawn")
        parent, child = ctx.Pipe()
        self._proc = ctx.Process(target=serve, args=(factory, child, 0.02 if watchdog is None else
                                                     check_positive("watchdog", watchdog), drop, seed),
                                 daemon=True, name="ropod-loopback-server")
        self._proc.start()
        wait_started(self._proc, parent.poll, check_positive("start_timeout", start_timeout),
                     "loopback server")
        msg = parent.recv()
        if msg[0] != "ready":
            self._proc.join(1.0)
            raise ParameterError(f"loopback server: {msg[1]}")
        _, port, self.dt, self.geometry = msg
        self.timeout = 0.5 * self.dt if timeout is None else check_positive("timeout", timeout)
        n = self.geometry.n_wheels
        self._sample = _sample_struct(n)
        self._command = _command_struct(n)
        self._addr = (HOST, port)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.connect(self._addr)
        self._sock.setblocking(False)
        self._wait_on = (self._sock,)
        self._seq = 0
        self._buf = bytearray(self._sample.size + 64)
        self._angle = np.zeros(n)
        self.truth: Truth | None = None
        self.closed = False

    def _next(self) -> int:
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        return self._seq

    def _exchange(self, kind: bytes, timeout: float, is_reply) -> bool:
        """Send ``kind`` with a new sequence number; wait up to ``timeout`` s for a datagram
        (in ``self._buf``) for which ``is_reply(n_bytes, seq)`` holds. Other datagrams
        (late replies to earlier requests) are dropped. Returns whether one came."""
        seq = self._next()
        self._sock.send(_HEAD.pack(kind, seq))
        deadline = time.perf_counter() + timeout
        # select() waits with microsecond resolution (socket timeouts round up to 1 ms)
        while (left := deadline - time.perf_counter()) > 0:
            if not select.select(self._wait_on, (), (), left)[0]:
                return False
            try:
                n = self._sock.recv_into(self._buf)
            except BlockingIOError:
                continue
            if is_reply(n, seq):
                return True
        return False

    def _request(self, kind: bytes, retries: int = 5) -> None:
        for _ in range(retries):
            if self._exchange(kind, 0.2, lambda n, seq: n == _HEAD.size
                              and _HEAD.unpack_from(self._buf) == (kind, seq)):
                return
        raise TimeoutError(f"loopback server did not acknowledge {kind!r}")

    # --- the protocol ------------------------------------------------------
    def read(self) -> tuple[float, np.ndarray]:
        size = self._sample.size
        if not self._exchange(b"R", self.timeout, lambda n, seq: n == size and self._buf[0:1] == b"S"
                              and self._sample.unpack_from(self._buf)[1] == seq):
            raise TimeoutError(f"loopback read {self._seq}: no reply within {self.timeout * 1e3:.3g} ms")
        fields = self._sample.unpack_from(self._buf)
        n_w = self._angle.shape[0]
        angle = np.array(fields[4:4 + n_w])
        rest = fields[4 + n_w:]
        self.truth = Truth(fields[3], np.full(3, np.nan), np.array(rest[3:6]), np.array(rest[6:9]),
                           np.array(rest[0:3]), np.full(n_w, np.nan))
        return fields[3], angle

    def write(self, wheel_force) -> None:
        self._sock.send(self._command.pack(b"W", self._next(), *wheel_force))

    def enable(self) -> None:
        self._request(b"E")

    def disable(self) -> None:
        self._request(b"D")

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


__all__ = ["HOST", "LoopbackBase", "serve"]
