"""The queue between the 1 kHz loop and the executor: one row of named fields every few periods.

:class:`StateQueue` is a single-producer, single-consumer ring of rows
(:func:`state_dtype`) in shared memory: the loop (producer) never waits and
never calls the system; the executor (consumer) drains it and counts the rows
the loop overwrote before they were read (docs/ros2.md).
"""

from __future__ import annotations

from multiprocessing import shared_memory

import numpy as np


def state_dtype(n_wheels: int, n_drives: int = 0) -> np.dtype:
    """One row of the state queue (units in the comments); ``n_drives``: a castor base's drives
    (their pivots), 0 on an omni-wheel base."""
    return np.dtype([
        ("stamp", np.float64),            # wall-clock time of the sample's period, s (ROS time)
        ("t", np.float64),                # s since the run's start (scheduled)
        ("position", np.float64, 3),      # encoder-derived body-axis positions, m, m, rad
        ("pose", np.float64, 3),          # odom-frame pose X, Y (m), yaw (rad), from the encoders
        ("velocity", np.float64, 3),      # controller's filtered twist, m/s, m/s, rad/s (base_link)
        ("f_ext_hat", np.float64, 3),     # estimated push, N, N, N m (base_link)
        ("force", np.float64, 3),         # commanded body wrench, N, N, N m (base_link)
        ("aid_factor", np.float64, 3),    # the fades' factor, 1
        ("reference", np.float64, 3),     # the reference velocity in use, m/s, m/s, rad/s
        ("wheel_force", np.float64, n_wheels),  # drive commands, N along each drive
        ("wheel_angle", np.float64, n_wheels),  # each wheel's encoder reading, rad (NaN: the read failed)
        ("pivots", np.float64, (n_drives,)),    # castor drives: the pivot angles the controller read, rad
        ("true_pose", np.float64, 3),     # simulated bases only (else NaN): true world pose, m, m, rad
        ("true_velocity", np.float64, 3),  # ... true twist, m/s, m/s, rad/s (base_link)
        ("true_push", np.float64, 3),     # ... the push the base got, N, N, N m (base_link)
        ("fault", np.int64),              # the controller's fault code (FAULT_REASONS)
        ("mode", np.int64),               # index into ropod.ros2.bridge.MODES
        ("reference_stale", np.int64),    # 1: no cmd_vel for longer than the timeout (zero reference)
        ("periods", np.int64),            # periods run so far
        ("deadline_misses", np.int64),    # periods that finished late, so far
        ("lost_periods", np.int64),       # periods skipped (woken late), so far
        ("read_failures", np.int64),      # reads that failed, so far
        ("axle_found", np.float64, 4),    # the axle probe's finding: time (s), line's centre x, y (m),
                                          #   heading (rad, base_link); NaN: none
        ("fallback_s", np.float64),       # when the mass check fell back to the base's model, s; NaN: never
    ])


class StateQueue:
    """A single-producer, single-consumer ring of rows in shared memory (see the module docstring).

    The first 8 bytes count the rows ever written (``written``); row ``j`` lives at
    ``j % rows``. The producer fills the row, then advances the count; the consumer
    reads the rows it has not seen, then checks that none of them was overwritten
    meanwhile (those are dropped, counted in ``dropped``).
    """

    def __init__(self, dtype: np.dtype, rows: int, name: str | None = None):
        self.dtype, self.rows = dtype, rows
        size = 8 + rows * dtype.itemsize
        self.shm = shared_memory.SharedMemory(create=name is None, size=size, name=name)
        self._owner = name is None
        self.count = np.frombuffer(self.shm.buf, dtype=np.int64, count=1)
        self.data = np.frombuffer(self.shm.buf, dtype=dtype, count=rows, offset=8)
        if self._owner:
            self.count[0] = 0
        self.read_to = 0
        self.dropped = 0

    def next_row(self):
        """The row the producer fills next (call :meth:`commit` after filling it)."""
        return self.data[int(self.count[0]) % self.rows]

    def commit(self) -> None:
        self.count[0] += 1

    def drain(self) -> np.ndarray:
        """The rows written since the last drain (a copy), oldest first; overwritten ones are dropped."""
        written = int(self.count[0])
        start = max(self.read_to, written - self.rows)
        rows = self.data[np.arange(start, written) % self.rows].copy()
        after = int(self.count[0])  # rows the producer overwrote while they were copied
        spoiled = max(0, min(after - self.rows - start, written - start))
        self.dropped += (start - self.read_to) + spoiled
        self.read_to = written
        return rows[spoiled:]

    def close(self) -> None:
        self.count = self.data = None
        self.shm.close()
        if self._owner:
            self.shm.unlink()


__all__ = ["StateQueue", "state_dtype"]
