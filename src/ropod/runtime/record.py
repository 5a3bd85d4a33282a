"""The runtime's per-period record, and the process that logs it to MCAP while the run goes on.

:class:`RunRecord` is a set of preallocated arrays, one row per period, all
views into one buffer; with ``shared=True`` that buffer is shared memory, so
another process can read the finished rows while the runner writes the next
ones (the count of finished rows is the buffer's first element, written after
the row it counts).

:class:`LogProcess` is that other process: it attaches to the record, and every
``poll`` s writes the new rows to an MCAP file through
:class:`ropod.log.McapLogger` (ROS 2 schemas, chunk by chunk, flushed when a
chunk is complete). Logging inside the 1 kHz loop would cost about 8 % of each
period plus a 0.9 ms spike per chunk (see :mod:`ropod.log`), and a logging
*thread* still stalls the loop for milliseconds through the interpreter lock
(measured: 382 of 10 000 periods lost, a 4.2 ms stall). A process costs the
loop nothing, and if the runtime dies the logger notices (its parent is gone),
writes every row the runtime finished and closes the file properly; if the
logger itself dies, the file keeps every complete chunk (:mod:`ropod.log`).
"""

from __future__ import annotations

import enum
import math
import multiprocessing
from dataclasses import dataclass
from multiprocessing import shared_memory
from os import PathLike

import numpy as np

from ..sim.response import Response
from .child import wait_started



class PeriodFlag(enum.IntFlag):
    """What happened in one period of a run: the bits of :attr:`RunRecord.flags`."""

    MISSED = 1        # the period's work ended after its deadline (RunnerConfig.deadline periods)
    REPEATED = 2      # the base gave the same sample as the period before (no new encoder reading)
    READ_FAILED = 4   # the read failed or timed out
    SKIPPED = 8       # the period was lost whole (the loop woke too late to run it)
    WRITE_FAILED = 16  # the write of the wheel forces to the base failed (the link is down)


# the same bits as plain ints, for the 1 kHz loop (an IntFlag's | is Python code)
F_MISSED, F_REPEATED, F_READ_FAILED, F_SKIPPED, F_WRITE_FAILED = (int(f) for f in PeriodFlag)

# (name, dtype, columns: 0 = a scalar per period, "wheels" = one per wheel)
_LAYOUT = (("timepts", np.float64, 0), ("wake", np.float64, 0), ("read_done", np.float64, 0),
           ("update_done", np.float64, 0), ("done", np.float64, 0),
           ("t_hw", np.float64, 0), ("position", np.float64, 3), ("velocity", np.float64, 3),
           ("f_ext_hat", np.float64, 3), ("force", np.float64, 3), ("aid_factor", np.float64, 3),
           ("wheel_force", np.float64, "wheels"), ("wheel_angle", np.float64, "wheels"),
           ("fault", np.int64, 0), ("flags", np.int64, 0),
           ("truth_velocity", np.float64, 3), ("truth_push", np.float64, 3),
           ("truth_world_pose", np.float64, 3))


def _shapes(n_periods: int, n_wheels: int):
    for name, dtype, cols in _LAYOUT:
        width = n_wheels if cols == "wheels" else cols
        yield name, dtype, (n_periods,) if width == 0 else (n_periods, width)


def _nbytes(n_periods: int, n_wheels: int) -> int:
    return 8 + sum(int(np.prod(shape)) * 8 for _, _, shape in _shapes(n_periods, n_wheels))


@dataclass
class RunRecord:
    """Per-period record of a run (first ``n`` rows valid), python-control style names.

    timepts (s since the run's start, scheduled); wake, read_done, update_done,
    done (s since start: when the period began running, its read returned,
    the controller's update returned and its write was done); t_hw (the
    sample's hardware time, s; NaN if the read failed); position (encoder-derived
    body positions m, m, rad); velocity (controller's filtered twist m/s, m/s,
    rad/s); f_ext_hat, force (N, N, N m); aid_factor (1); wheel_force (N, the
    drives' command; held value in skipped periods); wheel_angle (rad, each wheel's encoder
    reading of the period; NaN where the read failed or the period was lost); fault (code); flags (F_*
    bits); truth_* (simulated bases only, else NaN), at the sample's time
    ``t_hw``: true velocity and world pose (m, m, rad), and the push of the
    period that ended there (N, N, N m).
    """

    timepts: np.ndarray
    wake: np.ndarray
    read_done: np.ndarray
    update_done: np.ndarray
    done: np.ndarray
    t_hw: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    f_ext_hat: np.ndarray
    force: np.ndarray
    aid_factor: np.ndarray
    wheel_force: np.ndarray
    wheel_angle: np.ndarray
    fault: np.ndarray
    flags: np.ndarray
    truth_velocity: np.ndarray
    truth_push: np.ndarray
    truth_world_pose: np.ndarray
    count: np.ndarray  # (1,) int64: rows finished
    shm: shared_memory.SharedMemory | None = None

    @classmethod
    def empty(cls, n_periods: int, n_wheels: int, shared: bool = False) -> RunRecord:
        """A new record; ``shared``: in shared memory (for :class:`LogProcess`)."""
        size = _nbytes(n_periods, n_wheels)
        shm = shared_memory.SharedMemory(create=True, size=size) if shared else None
        rec = cls._on(memoryview(bytearray(size)) if shm is None else shm.buf, n_periods, n_wheels, shm)
        for name, dtype, _ in _LAYOUT:  # not yet recorded: NaN, or 0 for the integer columns
            getattr(rec, name)[...] = np.nan if dtype is np.float64 else 0
        rec.count[0] = 0
        return rec

    @classmethod
    def attach(cls, name: str, n_periods: int, n_wheels: int) -> RunRecord:
        """The shared record ``name`` created by another process (read its rows below ``n``)."""
        shm = shared_memory.SharedMemory(name=name)
        return cls._on(shm.buf, n_periods, n_wheels, shm)

    @classmethod
    def _on(cls, buf, n_periods: int, n_wheels: int, shm) -> RunRecord:
        arrays, offset = {}, 8
        for name, dtype, shape in _shapes(n_periods, n_wheels):
            count = int(np.prod(shape))
            arrays[name] = np.frombuffer(buf, dtype=dtype, count=count, offset=offset).reshape(shape)
            offset += count * 8
        return cls(**arrays, count=np.frombuffer(buf, dtype=np.int64, count=1, offset=0), shm=shm)

    @property
    def n(self) -> int:
        return int(self.count[0])

    @n.setter
    def n(self, value: int) -> None:
        self.count[0] = value

    def trimmed(self) -> RunRecord:
        """A private copy of the finished rows (in ordinary memory)."""
        n = self.n
        return RunRecord(**{name: getattr(self, name)[:n].copy() for name, _, _ in _LAYOUT},
                         count=np.array([n], dtype=np.int64))

    def release(self) -> None:
        """Move the arrays to private memory and free the shared memory (creator only).

        Views of the old arrays taken before must be gone (the buffer cannot be
        closed while they exist).
        """
        if self.shm is None:
            return
        for name, _, _ in _LAYOUT:
            setattr(self, name, getattr(self, name).copy())
        self.count = self.count.copy()
        shm, self.shm = self.shm, None
        shm.close()
        shm.unlink()

    def to_response(self) -> Response:
        """The run as a :class:`ropod.sim.response.Response` (for plots and CSV).

        position and velocity are what the controller saw; push is the true
        push when the base knows it (simulation), else NaN.
        """
        r = self.trimmed()
        return Response(timepts=r.timepts, position=r.position, velocity=r.velocity,
                        push=r.truth_push, f_ext_hat=r.f_ext_hat, force=r.force,
                        force_unlimited=r.force, aid_factor=r.aid_factor, wheel_force=r.wheel_force,
                        fault=r.fault, first_fault=int(next((c for c in r.fault if c), 0)),
                        world_pose=None if np.all(np.isnan(r.truth_world_pose)) else r.truth_world_pose)


def log_rows(logger, rec: RunRecord, start: int, stop: int) -> None:
    """Write rows ``start <= k < stop`` of ``rec`` (skipped periods left out) to an McapLogger."""
    for k in range(start, stop):
        if rec.flags[k] & F_SKIPPED:
            continue
        push = rec.truth_push[k]
        logger.log(float(rec.timepts[k]), position=rec.position[k].tolist(),
                   velocity=rec.velocity[k].tolist(), f_ext_hat=rec.f_ext_hat[k].tolist(),
                   force=rec.force[k].tolist(), aid_factor=rec.aid_factor[k].tolist(),
                   wheel_force=rec.wheel_force[k].tolist(), fault=int(rec.fault[k]),
                   push=None if math.isnan(push[0]) else push.tolist())


def _log_main(name, n_periods, n_wheels, path, metadata, poll, stop, ready) -> None:
    """The logger process: attach, write new rows every ``poll`` s, drain and close on ``stop``."""
    from ..log import McapLogger

    rec = RunRecord.attach(name, n_periods, n_wheels)
    written = 0
    with McapLogger(path, metadata={"source": "ropod.runtime.runner.Runner", **(metadata or {})}) as logger:
        ready.set()
        parent = multiprocessing.parent_process()
        while True:
            # finished, or the runtime died (killed, crashed): write what it recorded, close
            done = stop.wait(poll) or not parent.is_alive()
            n = rec.n
            log_rows(logger, rec, written, n)
            written = n
            if done:
                break
    rec.count = None
    for field_name, _, _ in _LAYOUT:
        setattr(rec, field_name, None)  # drop the views before closing the buffer
    rec.shm.close()


class LogProcess:
    """A process that logs a shared :class:`RunRecord` to ``path`` (MCAP) while it fills.

    Starts at construction (waits until the file is open); :meth:`finish`
    writes the rest, closes the file (summary and footer) and frees the
    shared memory. metadata: extra str -> str entries for the file.
    """

    def __init__(self, path: str | PathLike, rec: RunRecord, *, metadata: dict | None = None,
                 poll: float = 0.05, start_timeout: float = 60.0):
        if rec.shm is None:
            raise ValueError("LogProcess needs a shared record (RunRecord.empty(..., shared=True))")
        from ..log import _require_mcap
        _require_mcap()  # fail here, with the install hint, not in the child
        ctx = multiprocessing.get_context("spawn")
        self._stop, ready = ctx.Event(), ctx.Event()
        self.rec = rec
        self._proc = ctx.Process(target=_log_main, name="ropod-log", daemon=True, args=(
            rec.shm.name, rec.timepts.shape[0], rec.wheel_force.shape[1], str(path),
            {str(k): str(v) for k, v in (metadata or {}).items()}, poll, self._stop, ready))
        self._proc.start()
        wait_started(self._proc, ready.wait, start_timeout, "the MCAP logger")

    def finish(self, timeout: float = 120.0) -> None:
        self._stop.set()
        self._proc.join(timeout)
        if self._proc.is_alive():
            self._proc.terminate()
        self.rec.release()


__all__ = ["PeriodFlag", "F_MISSED", "F_READ_FAILED", "F_REPEATED", "F_SKIPPED", "F_WRITE_FAILED", "LogProcess",
           "RunRecord", "log_rows"]
