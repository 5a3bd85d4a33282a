"""The fixed-rate runtime: one controller update per hardware period, on a monotonic clock.

:class:`Runner` drives a :class:`ropod.interface.WheelBase` (a robot, the
in-process :class:`ropod.sim.wheel_base.SimulatedWheelBase`, or the loopback
:class:`ropod.runtime.loopback.LoopbackBase`) with a
:class:`ropod.control.controller.CompliantController`. Period k, scheduled at
``t_k = t_0 + k dt`` on the clock:

1. sleep until ``t_k`` (coarse ``time.sleep``, then a short spin);
2. ``base.read()``; wheel angles -> body positions ``x = (J^T J)^-1 J^T r theta``
   (the body-axis integrals the controller expects, see
   :func:`ropod.kinematics.body_increment`); on a castor base
   (:class:`~ropod.kinematics.CastorGeometry`) with its ``read_pivots()`` of the period, the
   increments on ``J(beta)`` (:class:`~ropod.kinematics.CastorOdometry`), and the pivots go
   to the controller too;
3. ``controller.update(t_hw, x)`` with the *hardware's* timestamp (and, with slope
   compensation, the base's ``read_imu()`` of the period);
4. ``base.write(wheel forces)``: the allocated forces (wheel limits) or, if
   the controller has no geometry, ``J (J^T J)^-1 F``; a base with a brake
   (``set_brake``) is told the controller's ``brake`` output whenever it changes,
   and braked before its drives go off at the end on a slope;
5. deadline check: the write must be done by ``t_k + deadline dt``.

A lost period is not a fault; a lost base is. One rule, the **drive timeout**
(``RunnerConfig.drive_timeout``, 20 ms by default, like a drive's own
watchdog), decides between them (every reaction is a row of docs/safety.md's
fault matrix):

* a **lost period** (woken more than a period late) is skipped and counted,
  never run in a burst; the next sample carries the real elapsed time and the
  controller steps across the gap with it (its ``max_dt`` is set to the drive
  timeout; see :class:`ropod.control.controller.CompliantController`);
* a **missed deadline** (a period that ran but finished late) is counted;
  no period finished on time for more than the drive timeout: the loop
  cannot keep the drives fed, safe state (``FAULT_DEADLINE``);
* a **repeated sample** (same hardware timestamp as the last one) is not fed
  to the controller, the last command is written again; no fresh sample for
  more than the drive timeout: ``FAULT_STALE``;
* a **read that fails** (``TimeoutError``/``OSError``) counts like a repeated
  sample; no read succeeded for more than the drive timeout: ``FAULT_BASE``;
  a **write that fails** is ``FAULT_BASE`` at once (the link is down);
* everything about the sample itself (NaN, jumps, time going backwards) is
  judged by the controller, which latches its own faults.

Safe state = zero wheel forces, written every period from then on (the drives
stay enabled so that a deliberate ``controller.activate()`` can resume). After
``FAULT_BASE``, or once no read has succeeded for more than the drive timeout
after another fault, there is nobody to write to: the run ends at once (the
rest of ``duration`` is not waited out). The run always ends with a zero write and
``base.disable()``, whatever happened.

Real time (:mod:`ropod.runtime.realtime`, ``RunnerConfig.realtime``, on the
monotonic clock only): the loop runs pinned to one CPU at ``SCHED_FIFO`` where
the system permits it, with the garbage collector frozen and off; the record
is preallocated and the loop's own temporaries are freed by reference
counting (``tracemalloc`` shows no growth over 10 000 periods,
tests/test_runtime.py).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..control.controller import CompliantController
from ..kinematics import CastorGeometry, CastorOdometry, same_base
from ..control.faults import FAULT_BASE, FAULT_DEADLINE, FAULT_NONE, FAULT_REASONS, FAULT_STALE
from ..params import STANDARD_GRAVITY, ParameterError, check_positive
from . import realtime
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
    """How the runner keeps time and degrades.

    deadline: fraction of the period (0, 1] by which the write must be done.
    drive_timeout: s (>= dt) without a fresh sample, a good read or an on-time
        period after which the run is in the safe state (20 ms: a drive's own
        watchdog); shorter gaps are lost periods, counted, not faults.
    callback_every: periods between two calls of ``on_period`` (>= 1).
    realtime: pin the loop to a CPU and raise it to SCHED_FIFO where permitted
        (monotonic clock only; :mod:`ropod.runtime.realtime`).
    cpu: the CPU to pin to (None: the last one this process may use).
    priority: SCHED_FIFO priority 1..99 (0: not raised).
    """

    deadline: float = 1.0
    drive_timeout: float = 0.02
    callback_every: int = 50
    realtime: bool = True
    cpu: int | None = None
    priority: int = 10

    def __post_init__(self) -> None:
        if not (math.isfinite(self.deadline) and 0.0 < self.deadline <= 1.0):
            raise ParameterError(f"deadline = {self.deadline!r}: must be in (0, 1] (a fraction of dt)")
        check_positive("drive_timeout", self.drive_timeout)
        for name, lo in (("callback_every", 1), ("priority", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ParameterError(f"{name} = {v!r}: must be an integer >= {lo}")
        if self.priority > 99:
            raise ParameterError(f"priority = {self.priority!r}: SCHED_FIFO priorities are 1..99 (0: off)")


@dataclass(frozen=True)
class RunResult:
    """What a run measured.

    periods: periods run (fewer than scheduled when the base was lost; every period
    of the run, also when the record kept only the last ones, ``history``);
    deadline_misses: periods that ran but finished late; lost_periods: periods
    skipped because the loop woke more than a period late; unseen_samples:
    hardware periods whose sample the controller never got (it stepped across
    them with the real elapsed time: lost periods, late reads, lost
    replies); repeated_samples;
    read_failures; write_failures; first_fault (code) and its reason and time
    (s since start, NaN if none); period_jitter_us: p50, p99 and max of
    |actual period - dt| (between wake-ups, us); lateness_us: p50, p99, max of
    wake-up minus schedule (us); compute_us: p50, p99, max of the time from
    wake-up to the write done (us); realtime: what :mod:`ropod.runtime.realtime`
    achieved; record: the per-period data; base_error: the message of the
    base's first failed read or write ("" if none; a base names its own
    faults there, e.g. which drive stopped and why); slope: what the run does about a slope
    (:attr:`Runner.slope`, said at configure).
    """

    dt: float
    periods: int
    deadline_misses: int
    lost_periods: int
    unseen_samples: int
    repeated_samples: int
    read_failures: int
    write_failures: int
    first_fault: int
    fault_time: float
    period_jitter_us: tuple[float, float, float]
    lateness_us: tuple[float, float, float]
    compute_us: tuple[float, float, float]
    realtime: str
    record: RunRecord = field(repr=False)
    base_error: str = ""
    slope: str = ""

    @property
    def reason(self) -> str:
        return FAULT_REASONS[self.first_fault]

    def summary(self) -> dict:
        """JSON-ready figures, units in the keys."""
        def q(name, v):
            return {f"{name}_p50_us": v[0], f"{name}_p99_us": v[1], f"{name}_max_us": v[2]}
        return {"rate_hz": 1.0 / self.dt, "periods": self.periods,
                "deadline_misses": self.deadline_misses, "lost_periods": self.lost_periods,
                "unseen_samples": self.unseen_samples,
                "repeated_samples": self.repeated_samples, "read_failures": self.read_failures,
                "write_failures": self.write_failures,
                "first_fault": self.first_fault, "first_fault_reason": self.reason,
                "base_error": self.base_error or None,
                "fault_time_s": None if math.isnan(self.fault_time) else self.fault_time,
                **q("period_jitter", self.period_jitter_us), **q("lateness", self.lateness_us),
                **q("compute", self.compute_us), "realtime": self.realtime, "slope_compensation": self.slope}


def _quantiles_us(x: np.ndarray) -> tuple[float, float, float]:
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    p50, p99 = np.percentile(x, [50, 99])
    return (float(p50 * 1e6), float(p99 * 1e6), float(np.max(x) * 1e6))


class Runner:
    """Runs ``controller`` on ``base`` at the base's rate (see the module docstring).

    Inputs: the base's samples; outputs: wheel forces to the base, a
    :class:`RunResult`. State: the schedule, the last command.
    The controller must be configured with the base's ``dt``; the runner sets
    its ``max_dt`` to the drive timeout (+ dt / 2; the runtime owns the timing policy)
    and activates it at the start of :meth:`run`.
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
        if self.config.drive_timeout < self.dt:
            raise ParameterError(f"drive_timeout = {self.config.drive_timeout!r} s: must be >= dt = "
                                 f"{self.dt!r} s")
        g = base.geometry
        # a castor base: odometry on J(beta) from its pivot encoders (read_pivots), which the
        # controller takes too; its wheel forces are always the controller's allocation
        self._odometry = CastorOdometry(g) if isinstance(g, CastorGeometry) else None
        if self._odometry is not None and not callable(getattr(base, "read_pivots", None)):
            raise ParameterError(field="base", value=base, rule="a castor base must give read_pivots()")
        if self._odometry is not None and not same_base(controller.config.geometry, g):
            raise ParameterError(field="controller geometry", value=controller.config.geometry,
                                 rule="must be the castor base's (its wheels' rows follow the pivots)")
        self._angle_to_body = np.ascontiguousarray(g.rim_to_twist * g.wheel_radius)
        self._wrench_to_force = np.ascontiguousarray(g.wrench_to_force)
        self._n_wheels = g.n_wheels
        if controller.wheels.shape[0] not in (0, g.n_wheels):
            raise ParameterError(f"controller geometry has {controller.wheels.shape[0]} wheels, "
                                 f"the base {g.n_wheels}")
        # the sample's own gap (hardware time, whole periods) is judged by the same rule as the
        # loop's; half a period above it so that a gap of exactly the timeout is not lost to rounding
        max_dt = self.config.drive_timeout + 0.5 * self.dt
        if controller.config.max_dt != max_dt:
            controller.configure(dataclasses.replace(controller.config, max_dt=max_dt))
        # optional parts of the base (ropod.interface.WheelBase): an IMU, a brake
        self._has_imu = callable(getattr(base, "read_imu", None))
        self._has_brake = callable(getattr(base, "set_brake", None))
        if controller.config.slope is not None and not self._has_imu:
            raise ParameterError(field="slope", value="(configured)",
                                 rule="slope compensation needs an IMU reading every period: this base has no "
                                      "read_imu(); without an IMU, configure no slope section")
        self.slope = self._slope_note()
        # compile (or load) the controller's kernel now, not in the first period
        warm = CompliantController(controller.config)
        warm.activate()
        level = np.array([0.0, 0.0, STANDARD_GRAVITY, 0.0])  # an IMU at rest on the level
        pivots = None if self._odometry is None else np.zeros(g.n_drives)
        warm.update(0.0, np.zeros(3), imu=level, pivots=pivots)
        warm.update(self.dt, np.zeros(3), imu=level, pivots=pivots)

    def _slope_note(self) -> str:
        """What this base and config do about a slope, in a sentence (said at configure)."""
        if self.controller.config.slope is None:
            part = "" if self._has_imu else " (this base has no IMU, read_imu())"
            return (f"off{part}: on a slope gravity is taken for a push, and the safe state is free wheels")
        if not self._has_brake:
            return ("on: gravity from the IMU is fed forward; this base has no brake (set_brake()), so on a slope "
                    "its safe state is free wheels")
        return "on: gravity from the IMU is fed forward; on a slope the safe state is braked"

    def run(self, duration: float, on_period: Callable | None = None, log_path=None,
            log_metadata: dict | None = None, *, reference: np.ndarray | None = None,
            history: int | None = None) -> RunResult:
        """Run for ``duration`` s of the clock (less if the base is lost); returns what was measured.

        on_period(k, record): called every ``callback_every`` periods with the
        period index and the record so far (for a live view); it runs inside the
        period's time, so keep it short. log_path: record the run to this MCAP
        file (:mod:`ropod.log`) from a separate process that reads the record
        from shared memory every 50 ms (:class:`ropod.runtime.record.LogProcess`):
        the loop pays nothing for it, and a crash of this process loses only
        the data not yet written (at most 50 ms plus the open chunk). A true
        return value of ``on_period`` ends the run there (zero write, disable).

        reference: (3,) reference velocity of the controller (m/s, m/s, rad/s,
        body axes), read every period; the caller changes it in place (e.g. from
        ``on_period``). None: x_ref = 0.
        history: keep only the last ``history`` periods in the record (a ring;
        the result's counts and quantiles are then over those periods); with it
        ``duration`` may be ``math.inf`` (a run until ``on_period`` ends it). Not
        with ``log_path``.
        """
        dt = self.dt
        if history is not None:
            if isinstance(history, bool) or not isinstance(history, (int, np.integer)) or history < 1:
                raise ParameterError(f"history = {history!r}: must be an integer >= 1 (periods)")
            if log_path is not None:
                raise ParameterError("history: a ring record cannot be logged (log_path); log a bounded run")
        if not (history is not None and duration == math.inf):
            check_positive("duration", duration)
        n_periods = int(round(duration / dt)) if math.isfinite(duration) else None
        cap = n_periods if history is None else (history if n_periods is None else min(history, n_periods))
        end = math.inf if n_periods is None else n_periods
        base, ctl, clock, cfg = self.base, self.controller, self.clock, self.config
        timeout = cfg.drive_timeout
        rec = RunRecord.empty(cap, self._n_wheels, shared=log_path is not None)
        truth_of = hasattr(base, "truth")
        command = np.zeros(self._n_wheels)
        position = np.zeros(3)
        final_failures = 0  # the closing zero write / disable (no period's flags hold them)
        braked = True  # what the base's brake was last told (unknown at the start: released in period 0)
        last_t_hw = math.nan
        base_error = ""
        log = None if log_path is None else LogProcess(log_path, rec, metadata=log_metadata)
        # after every helper process has started (none of them inherits the real-time policy)
        # and before the drives are enabled: the collection it does takes up to a second, and
        # a base's clock may start at enable (the loopback server's does)
        rt = realtime.enter(realtime.pick_cpu(cfg.cpu, last=True) if cfg.realtime else None,
                            cfg.priority if cfg.realtime else 0) \
            if isinstance(clock, MonotonicClock) else realtime.enter(None, 0)
        try:
            ctl.activate()
            base.enable()
        except BaseException:
            realtime.leave(rt)
            if log is not None:
                log.finish()
            raise
        t_start = clock.now()  # period k is scheduled at t_start + (k + 1) dt
        # clock times of the last fresh sample, good read and period finished on time
        last_fresh = last_ok_read = last_on_time = t_start
        # a ring record (history) keeps rows k % cap; rows of skipped periods that it reuses are
        # cleared (NaN) so that they cannot show an older period's data
        ring = () if history is None else (rec.wake, rec.read_done, rec.update_done, rec.done, rec.t_hw,
                                           rec.position, rec.velocity, rec.f_ext_hat, rec.force,
                                           rec.aid_factor, rec.wheel_angle, rec.truth_velocity,
                                           rec.truth_push, rec.truth_world_pose)
        k = 0
        try:
            while k < end:
                t_sched = t_start + (k + 1) * dt
                clock.sleep_until(t_sched)
                wake = clock.now()
                lost = int((wake - t_sched) // dt)
                if lost >= 1:  # lost whole periods: skip them, never run a burst
                    lost = min(lost, end - k)
                    skipped = np.arange(max(k, k + lost - cap), k + lost)  # the record keeps these
                    rows = skipped % cap
                    for column in ring:
                        column[rows] = np.nan
                    rec.flags[rows] = F_SKIPPED
                    rec.timepts[rows] = (skipped + 1) * dt
                    rec.wheel_force[rows] = command  # what the drives hold meanwhile
                    rec.fault[rows] = ctl.fault
                    k += lost
                    if k >= end:
                        break
                    t_sched = t_start + (k + 1) * dt
                flags = 0
                i = k % cap  # the record's row (k unless the record is a ring)
                try:
                    t_hw, angle = base.read()
                    read_ok = True
                    last_ok_read = wake
                    if truth_of:  # a simulated base: the true state of this sample
                        truth = base.truth
                        rec.truth_velocity[i] = truth.velocity
                        rec.truth_push[i] = truth.push
                        rec.truth_world_pose[i] = truth.world_pose
                except (TimeoutError, OSError) as e:
                    base_error = base_error or str(e)
                    t_hw, angle, read_ok = math.nan, None, False
                    flags |= F_READ_FAILED
                t_read = clock.now()
                if read_ok and t_hw == last_t_hw:
                    flags |= F_REPEATED
                pivots = None
                if read_ok and not (flags & F_REPEATED) and self._odometry is not None:
                    try:
                        pivots = base.read_pivots()
                        position[:] = self._odometry.update(angle, pivots)
                    except (TimeoutError, OSError):
                        pivots = None  # the controller names it: no pivot reading
                    except (TypeError, ValueError):
                        pivots = None  # not as many finite angles as drives: the controller's fault
                if read_ok and not (flags & F_REPEATED):
                    if self._odometry is None:
                        np.dot(self._angle_to_body, angle, out=position)
                    imu = None
                    if self._has_imu:
                        try:
                            imu = base.read_imu()
                        except (TimeoutError, OSError):
                            imu = None  # the controller names it: no IMU reading
                    out = ctl.update(t_hw, position, reference, imu=imu, pivots=pivots)
                    last_t_hw = t_hw
                    last_fresh = wake
                    if ctl.allocates:
                        command[:] = ctl.wheels["force"]
                    else:
                        np.dot(self._wrench_to_force, out, out=command)
                elif ctl.fault == FAULT_NONE and wake - last_fresh > timeout:
                    ctl.trip(FAULT_BASE if wake - last_ok_read > timeout else FAULT_STALE)
                # no read for more than the drive timeout: the base is lost, whatever fault came
                # first (a loop already late when the drives died latched FAULT_DEADLINE)
                base_lost = not read_ok and wake - last_ok_read > timeout
                if ctl.fault == FAULT_NONE and wake - last_on_time > timeout:
                    ctl.trip(FAULT_DEADLINE)  # the loop itself was away longer than the drives wait
                t_update = clock.now()
                if ctl.fault != FAULT_NONE:
                    command[:] = 0.0
                if self._has_brake and ctl.brake != braked:  # on a slope the safe state is braked
                    braked = ctl.brake
                    try:
                        base.set_brake(braked)
                    except (TimeoutError, OSError) as e:  # the brake's line is down: the base is lost
                        base_error = base_error or str(e)
                        if ctl.fault == FAULT_NONE:
                            ctl.trip(FAULT_BASE)
                        command[:] = 0.0
                try:
                    base.write(command)
                except (TimeoutError, OSError) as e:  # the link to the drives is down
                    base_error = base_error or str(e)
                    flags |= F_WRITE_FAILED
                    if ctl.fault == FAULT_NONE:
                        ctl.trip(FAULT_BASE)
                    command[:] = 0.0
                done = clock.now()
                if done > t_sched + cfg.deadline * dt:
                    flags |= F_MISSED
                else:
                    last_on_time = done
                rec.timepts[i] = (k + 1) * dt
                rec.wake[i] = wake - t_start
                rec.read_done[i] = t_read - t_start
                rec.update_done[i] = t_update - t_start
                rec.done[i] = done - t_start
                rec.t_hw[i] = t_hw
                rec.position[i] = position
                rec.velocity[i] = ctl.state["vel_law"]
                rec.f_ext_hat[i] = ctl.state["f_hat"]
                rec.force[i] = ctl.output
                rec.aid_factor[i] = ctl.state["alpha"]
                rec.wheel_force[i] = command
                if read_ok:
                    rec.wheel_angle[i] = angle
                else:
                    rec.wheel_angle[i] = np.nan
                rec.fault[i] = ctl.fault
                rec.flags[i] = flags
                k += 1
                rec.n = min(k, cap)
                if ctl.fault == FAULT_BASE or base_lost:
                    break  # nobody to command: end the run now, not after the rest of duration
                if on_period is not None and k % cfg.callback_every == 0 and on_period(k, rec):
                    break  # the caller ended the run
        finally:
            realtime.leave(rt)
            command[:] = 0.0
            # the drives go off: on a slope the brake holds the base first
            slope = ctl.config.slope
            finals = [lambda: base.write(command), base.disable]
            if self._has_brake and slope is not None and not ctl.slope_estimate <= slope.brake_slope:
                finals.insert(0, lambda: base.set_brake(True))
            for final in finals:
                try:
                    final()
                except (TimeoutError, OSError):
                    final_failures += 1  # nobody to tell: the drives' own watchdog has to act
            if log is not None:
                log.finish()  # the finished periods; the record moves to private memory
        n = rec.n = min(k, cap)
        if k > cap:  # a ring that went round: its rows in the order they ran
            rec = RunRecord(**{f.name: np.roll(getattr(rec, f.name), -(k % cap), axis=0)
                               for f in dataclasses.fields(RunRecord) if f.name not in ("count", "shm")},
                            count=np.array([n], dtype=np.int64))
        elif n < cap:  # ended early (the base was lost, or the caller ended it): what ran
            rec = rec.trimmed()
        flags = rec.flags[:n]

        def count(flag):
            return int(np.count_nonzero(flags & flag))
        faulted = np.flatnonzero(rec.fault[:n] != FAULT_NONE)
        first_fault = int(rec.fault[faulted[0]]) if faulted.size else FAULT_NONE
        fault_time = float(rec.timepts[faulted[0]]) if faulted.size else math.nan
        wake = rec.wake[:n]
        ran = (flags & F_SKIPPED) == 0
        periods = np.diff(np.where(ran, wake, np.nan))
        fed = rec.t_hw[:n][ran & ((flags & (F_REPEATED | F_READ_FAILED)) == 0)]
        unseen = int(np.sum(np.maximum(np.round(np.diff(fed) / dt) - 1.0, 0.0)))
        return RunResult(dt, k, count(F_MISSED), count(F_SKIPPED), unseen, count(F_REPEATED),
                         count(F_READ_FAILED), count(F_WRITE_FAILED) + final_failures, first_fault,
                         fault_time,
                         _quantiles_us(np.abs(periods - dt)),
                         _quantiles_us(wake[ran] - rec.timepts[:n][ran]),
                         _quantiles_us(rec.done[:n][ran] - wake[ran]), rt.describe(), rec, base_error, self.slope)


__all__ = ["F_MISSED", "F_READ_FAILED", "F_REPEATED", "F_SKIPPED", "F_WRITE_FAILED", "MonotonicClock",
           "RunRecord", "RunResult", "Runner", "RunnerConfig", "VirtualClock"]
