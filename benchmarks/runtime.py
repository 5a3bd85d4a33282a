"""Benchmark: the 1 kHz runtime's timing, in-process (``--sim``) and over the process boundary (``--loopback``).

``python benchmarks/runtime.py`` (``--duration S`` per run, default 20;
``--busy`` keeps one core busy with ``python -c 'while 1: pass'`` beside the
runs; ``--json PATH`` writes the numbers). Each base runs the ``felt``
scenario twice in the same invocation: with the real-time measures of
:mod:`ropod.runtime.realtime` (CPU pinning, SCHED_FIFO where permitted, GC
frozen) and without them (the baseline), so the two columns saw the same
machine load. Printed per run:

* period jitter |T - dt| and wake-up lateness (p50 / p99 / max, us);
* each stage of the period, p50 / p99 / max in us: wake -> read returned,
  read -> update returned, update -> write returned;
* lost periods (the loop woke more than a period late), deadline misses,
  repeated samples, read failures, the first fault;
* where the repeated and skipped *samples* come from: a sample whose
  hardware tick repeats or jumps while the runner woke on time (less than
  0.4 ms late) is the drive side's doing (the server late); one after a late
  wake-up is the runner's.

It reports; it does not gate (exit code 0 unless it crashes). Timing figures
live here, never in a test's assertion.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np

from ropod.control.controller import CompliantController, ControllerConfig
from ropod.runtime.loopback import LoopbackBase
from ropod.runtime.record import F_READ_FAILED, F_REPEATED, F_SKIPPED
from ropod.runtime.runner import Runner, RunnerConfig
from ropod.runtime.scenarios import factory

LATE_WAKE = 4e-4  # s: a wake-up this late puts the read in the next tick (reads are mid-tick)


def q(x) -> tuple[float, float, float]:
    x = np.asarray(x)[np.isfinite(x)] * 1e6
    if x.size == 0:
        return (float("nan"),) * 3
    return (float(np.percentile(x, 50)), float(np.percentile(x, 99)), float(np.max(x)))


def measure(base_kind: str, rt: bool, duration: float) -> dict:
    make = factory("felt", duration)
    probe = make()  # compile/load the plant's kernels outside the timed run
    probe.read()
    probe.write(np.zeros(probe.geometry.n_wheels))
    cfg = RunnerConfig(realtime=rt)
    if base_kind == "loopback":
        with LoopbackBase(make, realtime=rt) as base:
            res = Runner(base, CompliantController(ControllerConfig()), cfg).run(duration)
            counters = base.server_counters()
            server_rt = base.server_realtime
    else:
        res = Runner(make(), CompliantController(ControllerConfig()), cfg).run(duration)
        counters, server_rt = {}, ""
    r = res.record
    n = res.periods
    ran = (r.flags[:n] & F_SKIPPED) == 0
    ok = ran & ((r.flags[:n] & F_READ_FAILED) == 0)
    wake, read, upd, done = r.wake[:n], r.read_done[:n], r.update_done[:n], r.done[:n]
    late = wake - r.timepts[:n]
    # hardware tick of each good read and the runner's lateness at it
    idx = np.flatnonzero(ok)
    tick = np.round(r.t_hw[idx] / res.dt)
    step = np.diff(tick)
    late_at = late[idx][1:]
    wake_gap = np.round(np.diff(r.timepts[idx]) / res.dt)  # periods between the two reads
    extra = step - wake_gap  # > 0: the hardware advanced more than the schedule (a tick skipped)
    src = {"repeated_runner_late": int(np.sum((step == 0) & (late_at >= LATE_WAKE))),
           "repeated_server_late": int(np.sum((step == 0) & (late_at < LATE_WAKE))),
           "tick_skipped_runner_late": int(np.sum((extra > 0) & (late_at >= LATE_WAKE))),
           "tick_skipped_server_late": int(np.sum((extra > 0) & (late_at < LATE_WAKE)))}
    return {"base": base_kind, "realtime": res.realtime if rt else "off", "server_realtime": server_rt,
            "periods": n, "lost_periods": res.lost_periods, "deadline_misses": res.deadline_misses,
            "repeated_samples": res.repeated_samples, "read_failures": res.read_failures,
            "first_fault": res.reason, "fault_time_s": res.fault_time,
            "period_jitter_us": res.period_jitter_us, "lateness_us": res.lateness_us,
            "stage_read_us": q((read - wake)[ran]), "stage_update_us": q((upd - read)[ran]),
            "stage_write_us": q((done - upd)[ran]), "period_work_us": res.compute_us,
            **src, **({"server_" + k: v for k, v in counters.items()})}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--busy", action="store_true", help="keep one core busy beside the runs")
    ap.add_argument("--json", type=str, default=None)
    args = ap.parse_args()
    busy = subprocess.Popen([sys.executable, "-c", "while 1: pass"]) if args.busy else None
    rows = []
    try:
        for base_kind in ("sim", "loopback"):
            for rt in (False, True):
                rows.append(measure(base_kind, rt, args.duration))
    finally:
        if busy is not None:
            busy.kill()
            busy.wait()
    with open("/proc/loadavg") as f:
        load = f.read().split()[:3]
    print(f"felt scenario, {args.duration:g} s per run, 1 kHz; one core busy: {args.busy}; "
          f"load average after: {' '.join(load)}")
    keys = [k for k in rows[0] if k not in ("base",)] + [k for k in rows[-1] if k not in rows[0]]
    print(f"{'':32s}" + "".join(f"{r['base'] + (' rt' if r['realtime'] != 'off' else ' plain'):>26s}"
                                for r in rows))
    for key in keys:
        cells = []
        for r in rows:
            v = r.get(key, "")
            if isinstance(v, tuple):
                v = " / ".join(f"{x:.0f}" if x >= 10 else f"{x:.1f}" for x in v)
            elif isinstance(v, float):
                v = f"{v:.3f}"
            cells.append(f"{str(v)[:25]:>26s}")
        print(f"{key:32s}" + "".join(cells))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"busy": args.busy, "duration_s": args.duration, "load": load, "runs": rows}, f,
                      indent=1)


if __name__ == "__main__":
    main()
