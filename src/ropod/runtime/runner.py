"""The fixed-rate runtime: one controller update per hardware period, on a monotonic clock.

:class:`Runner` drives a :class:`ropod.interface.WheelBase` (a robot, the
in-process :class:`ropod.sim.wheel_base.SimulatedWheelBase`, or the loopback
:class:`ropod.runtime.loopback.LoopbackBase`) with a
:class:`ropod.control.controller.CompliantController`. Period k, scheduled at
``t_k = t_0 + k dt`` on the clock:

1. sleep until ``t_k`` (coarse ``time.sleep``, then a short spin);
2. ``base.read()``; wheel angles -> body positions ``x = (J^T J)^-1 J^T r theta``
   (the body-axis integrals the controller expects, see
   :func:`ropod.kinematics.body_increment`);
3. ``controller.update(t_hw, x)`` with the *hardware's* timestamp;
4. ``base.write(wheel forces)``: the allocated forces (wheel limits) or, if
   the controller has no geometry, ``J (J^T J)^-1 F``;
5. deadline check: the write must be done by ``t_k + deadline dt``.

Degrading safely (every reaction is in docs/safety.md's fault matrix):

* a **missed deadline** is counted; ``max_missed`` periods in a row that run
  but finish late trip the safe state (``FAULT_DEADLINE``): the loop cannot
  keep its rate. A wake-up later than a whole period skips the lost periods
  (counted as missed, never run in a burst); whether such a gap is too long
  is the controller's ``max_dt`` rule on the next sample (``FAULT_STALE``);
* a **repeated sample** (same hardware timestamp as the last one: the hardware
  has not produced a new one, or a duplicated packet) is not fed to the
  controller; the last command is written again (the drives hold it anyway).
  When repeated or failed reads span more than the controller's ``max_dt``,
  the sample is **stale**: safe state (``FAULT_STALE``);
* a **read that fails** (``TimeoutError``/``OSError``) counts like a repeated
  sample, and ``FAULT_BASE`` trips when failures alone span ``max_dt``; a
  **write that fails** trips ``FAULT_BASE`` at once (the link is down);
* everything about the sample itself (NaN, jumps, time going backwards) is
  judged by the controller, which latches its own faults.

Safe state = zero wheel forces, written every period from then on (the drives
stay enabled so that a deliberate ``controller.activate()`` can resume). The
run ends with a zero write and ``base.disable()``, whatever happened.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..control.controller import (
    A_FORCE,
    FAULT_BASE,
    FAULT_DEADLINE,
    FAULT_NONE,
    FAULT_REASONS,
    FAULT_STALE,
    X_ALPHA,
    X_F_HAT,
    X_VEL_LAW,
    CompliantController,
)
from ..params import ParameterError, check_positive
from .record import (
    F_MISSED,
    F_READ_FAILED,
    F_REPEATED,
    F_SKIPPED,
    F_WRITE_FAILED,
    LogProcess,
    RunRecord,
)


class MonotonicClock:
    """The operating system's monotonic clock (``time.perf_counter``), s.

    ``sleep_until`` sleeps coarsely until ``spin`` s before the target, then
    busy-waits: ``time.sleep`` alone overshoots by 50-100 us on Linux.
    """

    def __init__(self, spin: float = 3e-4):
        self.spin = check_positive("spin", spin)

    @staticmethod
    def now() -> float:
        return time.perf_counter()

    def sleep_until(self, t: float) -> None:
        remaining = t - time.perf_counter() - self.spin
        if remaining > 0.0:
            time.sleep(remaining)
        while time.perf_counter() < t:
            pass


class VirtualClock:
    """A clock that jumps to wherever the runner sleeps: runs as fast as the computer can.

    For tests and batch runs: time is exact multiples of the period unless
    something calls :meth:`advance` (e.g. a test that makes one period slow).
    """

    def __init__(self, start: float = 0.0):
        self.t = float(start)

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        if t > self.t:
            self.t = t

    def advance(self, seconds: float) -> None:
        self.t += seconds


@dataclass(frozen=True)
class RunnerConfig:
    """How the runner degrades.

    deadline: fraction of the period (0, 1] by which the write must be done.
    max_missed: consecutive missed deadlines that trip the safe state (>= 1).
    callback_every: periods between two calls of ``on_period`` (>= 1).
    """

    deadline: float = 1.0
    max_missed: int = 3
    callback_every: int = 50

    def __post_init__(self) -> None:
        if not (math.isfinite(self.deadline) and 0.0 < self.deadline <= 1.0):
            raise ParameterError(f"deadline = {self.deadline!r}: must be in (0, 1] (a fraction of dt)")
        for name in ("max_missed", "callback_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ParameterError(f"{name} = {v!r}: must be an integer >= 1")


@dataclass(frozen=True)
class RunResult:
    """What a run measured.

    periods: periods scheduled; deadline_misses (including skipped periods);
    skipped_periods; repeated_samples; read_failures; write_failures; first_fault (code) and
    its reason and time (s since start, NaN if none); period_jitter_us: p50,
    p99 and max of |actual period - dt| (between wake-ups, us); lateness_us:
    p50, p99, max of wake-up minus schedule (us); compute_us: p50, p99, max of
    the time from wake-up to the write done (us); record: the per-period data.
    """

    dt: float
    periods: int
    deadline_misses: int
    skipped_periods: int
    repeated_samples: int
    read_failures: int
    write_failures: int
    first_fault: int
    fault_time: float
    period_jitter_us: tuple[float, float, float]
    lateness_us: tuple[float, float, float]
    compute_us: tuple[float, float, float]
    record: RunRecord = field(repr=False)

    @property
    def reason(self) -> str:
        return FAULT_REASONS[self.first_fault]

    def summary(self) -> dict:
        """JSON-ready figures, units in the keys."""
        def q(name, v):
            return {f"{name}_p50_us": v[0], f"{name}_p99_us": v[1], f"{name}_max_us": v[2]}
        return {"rate_hz": 1.0 / self.dt, "periods": self.periods,
                "deadline_misses": self.deadline_misses, "skipped_periods": self.skipped_periods,
                "repeated_samples": self.repeated_samples, "read_failures": self.read_failures,
                "write_failures": self.write_failures,
                "first_fault": self.first_fault, "first_fault_reason": self.reason,
                "fault_time_s": None if math.isnan(self.fault_time) else self.fault_time,
                **q("period_jitter", self.period_jitter_us), **q("lateness", self.lateness_us),
                **q("compute", self.compute_us)}


def _quantiles_us(x: np.ndarray) -> tuple[float, float, float]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    p50, p99 = np.percentile(x, [50, 99])
    return (float(p50 * 1e6), float(p99 * 1e6), float(np.max(x) * 1e6))


class Runner:
    """Runs ``controller`` on ``base`` at the base's rate (see the module docstring).

    Inputs: the base's samples; outputs: wheel forces to the base, a
    :class:`RunResult`. State: the schedule, the counters, the last command.
    The controller must be configured with the base's ``dt``; the runner
    activates it at the start of :meth:`run`.
    """

    def __init__(self, base, controller: CompliantController, config: RunnerConfig | None = None,
                 clock=None):
        if not isinstance(controller, CompliantController) or controller.config is None:
            raise ParameterError(f"controller = {controller!r}: must be a configured CompliantController")
        if not math.isclose(controller.config.dt, base.dt, rel_tol=1e-12):
            raise ParameterError(f"controller dt = {controller.config.dt!r} s: must equal the base's "
                                 f"dt = {base.dt!r} s")
        self.base, self.controller = base, controller
        self.config = config or RunnerConfig()
        self.clock = clock or MonotonicClock()
        self.dt = float(base.dt)
        g = base.geometry
        self._angle_to_body = np.ascontiguousarray(g.rim_to_twist * g.wheel_radius)
        self._wrench_to_force = np.ascontiguousarray(g.wrench_to_force)
        self._n_wheels = g.n_wheels
        if controller.alloc.shape[0] not in (0, g.n_wheels):
            raise ParameterError(f"controller geometry has {controller.alloc.shape[0]} wheels, "
                                 f"the base {g.n_wheels}")
        # longest gap without a fresh sample before the sample counts as stale
        self.max_gap = controller.config.max_dt
        # compile (or load) the controller's kernel now, not in the first period
        warm = CompliantController(controller.config)
        warm.activate()
        warm.update(0.0, np.zeros(3))
        warm.update(self.dt, np.zeros(3))

    def run(self, duration: float, on_period: Callable | None = None, log_path=None,
            log_metadata: dict | None = None) -> RunResult:
        """Run for ``duration`` s of the clock; returns what was measured.

        on_period(k, record): called every ``callback_every`` periods with the
        period index and the record so far (for a live view); it runs inside the
        period's time, so keep it short. log_path: record the run to this MCAP
        file (:mod:`ropod.log`) from a separate process that reads the record
        from shared memory every 50 ms (:class:`ropod.runtime.record.LogProcess`):
        the loop pays nothing for it, and a crash of this process loses only
        the data not yet written (at most 50 ms plus the open chunk).
        """
        dt = self.dt
        n_periods = int(round(check_positive("duration", duration) / dt))
        base, ctl, clock, cfg = self.base, self.controller, self.clock, self.config
        rec = RunRecord.empty(n_periods, self._n_wheels, shared=log_path is not None)
        truth_of = hasattr(base, "truth")
        command = np.zeros(self._n_wheels)
        position = np.zeros(3)
        consecutive_missed = 0
        final_failures = 0  # the closing zero write / disable (no period's flags hold them)
        last_t_hw = math.nan
        log = None if log_path is None else LogProcess(log_path, rec, metadata=log_metadata)
        ctl.activate()
        base.enable()
        # the loop allocates only small acyclic objects, freed by reference counting:
        # the cyclic collector is switched off for the run (its full passes take ms)
        gc_enabled = gc.isenabled()
        gc.collect()
        gc.disable()
        t_start = clock.now()  # period k is scheduled at t_start + (k + 1) dt
        last_fresh = last_ok_read = t_start  # clock times of the last fresh sample / good read
        k = 0
        try:
            while k < n_periods:
                t_sched = t_start + (k + 1) * dt
                clock.sleep_until(t_sched)
                wake = clock.now()
                late = int((wake - t_sched) // dt)
                if late >= 1:  # lost whole periods: skip them, never run a burst
                    late = min(late, n_periods - k)
                    rec.flags[k:k + late] |= F_SKIPPED | F_MISSED
                    rec.timepts[k:k + late] = (np.arange(k, k + late) + 1) * dt
                    rec.wheel_force[k:k + late] = command  # what the drives hold meanwhile
                    rec.fault[k:k + late] = ctl.fault
                    k += late  # counted as missed; their gap is judged by max_dt
                    if k >= n_periods:
                        break
                    t_sched = t_start + (k + 1) * dt
                flags = 0
                try:
                    t_hw, angle = base.read()
                    read_ok = True
                    last_ok_read = wake
                    if truth_of:  # a simulated base: the true state of this sample
                        truth = base.truth
                        rec.truth_velocity[k] = truth.velocity
                        rec.truth_push[k] = truth.push
                        rec.truth_world_pose[k] = truth.world_pose
                except (TimeoutError, OSError):
                    t_hw, angle, read_ok = math.nan, None, False
                    flags |= F_READ_FAILED
                if read_ok and t_hw == last_t_hw:
                    flags |= F_REPEATED
                if read_ok and not (flags & F_REPEATED):
                    np.dot(self._angle_to_body, angle, out=position)
                    out = ctl.update(t_hw, position)
                    last_t_hw = t_hw
                    last_fresh = wake
                    if ctl.alloc.shape[0]:
                        command[:] = ctl.alloc[:, A_FORCE]
                    else:
                        np.dot(self._wrench_to_force, out, out=command)
                elif ctl.fault == FAULT_NONE and wake - last_fresh > self.max_gap:
                    ctl.trip(FAULT_BASE if wake - last_ok_read > self.max_gap else FAULT_STALE)
                if ctl.fault != FAULT_NONE:
                    command[:] = 0.0
                try:
                    base.write(command)
                except (TimeoutError, OSError):  # the link to the drives is down
                    flags |= F_WRITE_FAILED
                    if ctl.fault == FAULT_NONE:
                        ctl.trip(FAULT_BASE)
                    command[:] = 0.0
                done = clock.now()
                if done > t_sched + cfg.deadline * dt:
                    consecutive_missed += 1
                    flags |= F_MISSED
                else:
                    consecutive_missed = 0
                if consecutive_missed >= cfg.max_missed and ctl.fault == FAULT_NONE and ctl.active:
                    ctl.trip(FAULT_DEADLINE)
                    command[:] = 0.0
                rec.timepts[k] = (k + 1) * dt
                rec.wake[k] = wake - t_start
                rec.done[k] = done - t_start
                rec.t_hw[k] = t_hw
                rec.position[k] = position
                rec.velocity[k] = ctl.state[:, X_VEL_LAW]
                rec.f_ext_hat[k] = ctl.state[:, X_F_HAT]
                rec.force[k] = ctl.output
                rec.aid_factor[k] = ctl.state[:, X_ALPHA]
                rec.wheel_force[k] = command
                rec.fault[k] = ctl.fault
                rec.flags[k] |= flags
                k += 1
                rec.n = k
                if on_period is not None and k % cfg.callback_every == 0:
                    on_period(k, rec)
        finally:
            if gc_enabled:
                gc.enable()
            command[:] = 0.0
            for final in (lambda: base.write(command), base.disable):
                try:
                    final()
                except (TimeoutError, OSError):
                    final_failures += 1  # nobody to tell: the drives' own watchdog has to act
            if log is not None:
                log.finish()  # the finished periods; the record moves to private memory
        rec.n = n_periods
        flags = rec.flags[:n_periods]

        def count(flag):
            return int(np.count_nonzero(flags & flag))
        faulted = np.flatnonzero(rec.fault[:n_periods] != FAULT_NONE)
        first_fault = int(rec.fault[faulted[0]]) if faulted.size else FAULT_NONE
        fault_time = float(rec.timepts[faulted[0]]) if faulted.size else math.nan
        wake = rec.wake[:n_periods]
        run = (flags & F_SKIPPED) == 0
        periods = np.diff(np.where(run, wake, np.nan))
        return RunResult(dt, n_periods, count(F_MISSED), count(F_SKIPPED), count(F_REPEATED),
                         count(F_READ_FAILED), count(F_WRITE_FAILED) + final_failures, first_fault,
                         fault_time,
                         _quantiles_us(np.abs(periods - dt)),
                         _quantiles_us(wake[run] - rec.timepts[:n_periods][run]),
                         _quantiles_us(rec.done[:n_periods][run] - wake[run]), rec)


__all__ = ["F_MISSED", "F_READ_FAILED", "F_REPEATED", "F_SKIPPED", "F_WRITE_FAILED", "MonotonicClock",
           "RunRecord", "RunResult", "Runner", "RunnerConfig", "VirtualClock"]
