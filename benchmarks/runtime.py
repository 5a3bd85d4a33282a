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
  wake-up is the runner's;
* the platform's floor: two bare processes (no ropod) pinned to the two CPUs
  at SCHED_FIFO where permitted, exchanging a 16-byte UDP datagram once per
  period for as long as one run, round trip p50 / p99 / p99.9 / max; what
  the machine (or its hypervisor) does to any 1 kHz loop.

It reports; it does not gate (exit code 0 unless it crashes). Timing figures
live here, never in a test's assertion.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import socket
import subprocess
import sys
import time

import numpy as np

from ropod.control import CompliantController, ControllerConfig
from ropod.runtime import realtime
from ropod.runtime.loopback import LoopbackBase
from ropod.runtime.record import F_READ_FAILED, F_SKIPPED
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
            "periods": n, "lost_periods": res.lost_periods, "unseen_samples": res.unseen_samples,
            "deadline_misses": res.deadline_misses,
            "repeated_samples": res.repeated_samples, "read_failures": res.read_failures,
            "first_fault": res.reason, "fault_time_s": res.fault_time,
            "period_jitter_us": res.period_jitter_us, "lateness_us": res.lateness_us,
            "stage_read_us": q((read - wake)[ran]), "stage_update_us": q((upd - read)[ran]),
            "stage_write_us": q((done - upd)[ran]), "period_work_us": res.compute_us,
            **src, **({"server_" + k: v for k, v in counters.items()})}


def _echo(port_conn, n: int) -> None:
    realtime.enter(realtime.pick_cpu(None, last=False), 10)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port_conn.send(sock.getsockname()[1])
    for _ in range(n):
        data, addr = sock.recvfrom(64)
        sock.sendto(data, addr)


def ping_pong(duration: float) -> dict:
    """Round trips of a 16-byte datagram, once per 1 ms, between two bare real-time processes."""
    n = int(duration * 1000)
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_echo, args=(child, n), daemon=True)
    proc.start()
    port = parent.recv()
    rt = realtime.enter(realtime.pick_cpu(None, last=True), 10)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(1.0)
    trips = np.full(n, np.nan)
    try:
        t_next = time.perf_counter()
        for i in range(n):
            t_next += 1e-3
            left = t_next - time.perf_counter() - 3e-4
            if left > 0:
                time.sleep(left)
            while time.perf_counter() < t_next:
                pass
            t0 = time.perf_counter()
            sock.sendto(b"x" * 16, ("127.0.0.1", port))
            sock.recvfrom(64)
            trips[i] = time.perf_counter() - t0
    finally:
        realtime.leave(rt)
        proc.join(2.0)
        proc.kill()
    p = np.percentile(trips * 1e6, [50, 99, 99.9])
    return {"realtime": rt.describe(), "round_trip_p50_p99_p999_max_us": (*p.tolist(), float(np.nanmax(trips) * 1e6)),
            "round_trips_over_1ms": int(np.sum(trips > 1e-3)), "round_trips": n}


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
        floor = ping_pong(args.duration)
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
    trip = " / ".join(f"{x:.0f}" for x in floor["round_trip_p50_p99_p999_max_us"])
    print(f"platform floor ({floor['realtime']}): bare UDP round trip once per ms, p50 / p99 / p99.9 / max "
          f"{trip} us; {floor['round_trips_over_1ms']} of {floor['round_trips']} over 1 ms")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"busy": args.busy, "duration_s": args.duration, "load": load, "runs": rows,
                       "floor": floor}, f, indent=1)


if __name__ == "__main__":
    main()
