"""Benchmark: ``ropod reproduce`` from a cold and from a warm kernel cache.

``python benchmarks/cold_start.py`` (``--runs N`` warm repeats, ``--json PATH``,
``--breakdown`` to print the compile time of each kernel in the cold run, wall and CPU).
Each run is a fresh process, as a user's is: ``python -m ropod.cli reproduce
--out TMP``. The cold run gets an empty ``ROPOD_CACHE_DIR`` (a new temporary
directory: nothing compiled yet, so every numba kernel it uses compiles); the
warm runs reuse that directory (every kernel loads from the cache). Printed:
wall time of each run with its target (cold <= 45 s, warm <= 40 s on 2 cores),
its CPU time (user + sys of the run and of the process it starts beside itself:
on a machine shared with other work the wall time is inflated, the CPU time much
less), the load average before and after, and, as the baseline measured in
the same run, the start-up of a process that only imports ``ropod.cli`` (what
no work at all costs), so a reader can tell compilation from the work itself. The benchmark reports; it does not gate.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_COLD_S, TARGET_WARM_S = 45.0, 40.0


# the cold run with --breakdown: numba's compile events timed per kernel, written as JSON
BREAKDOWN = """
import json, sys, time
from numba.core import event

times = {}
class Timer(event.Listener):
    def __init__(self):
        self.stack = []
    def on_start(self, ev):
        self.stack.append((time.perf_counter(), time.process_time()))
    def on_end(self, ev):
        wall, cpu = self.stack.pop()
        if not self.stack:  # outermost compiles only: an inner one is part of its caller
            name = ev.data["dispatcher"].py_func.__qualname__
            total, total_cpu, count = times.get(name, (0.0, 0.0, 0))
            # count: its specialisations compiled; CPU: this process's (compiling is one thread)
            times[name] = (total + time.perf_counter() - wall, total_cpu + time.process_time() - cpu, count + 1)
event.register("numba:compile", Timer())
from ropod.cli import app
try:
    app(sys.argv[2:], standalone_mode=False)
finally:
    open(sys.argv[1], "w").write(json.dumps(times))
"""


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)  # every waited-for descendant
    return usage.ru_utime + usage.ru_stime


def timed(args: list[str], cache: Path) -> tuple[float, float, int]:
    """Wall and CPU seconds (user + sys) of one run, and its exit code."""
    env = dict(os.environ, ROPOD_CACHE_DIR=str(cache))
    start, cpu = time.perf_counter(), _children_cpu()
    done = subprocess.run([sys.executable, *args], env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - start
    if done.returncode not in (0, 1):
        sys.exit(f"{' '.join(args)} exited {done.returncode}: {done.stderr[-2000:]}")
    return wall, _children_cpu() - cpu, done.returncode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1, help="warm repeats (default 1)")
    parser.add_argument("--json", type=Path, help="write the figures here")
    parser.add_argument("--breakdown", action="store_true", help="time each kernel's compile in the cold run")
    opts = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="ropod-cold-") as tmp:
        cache, out = Path(tmp) / "cache", Path(tmp) / "out"
        reproduce = ["-m", "ropod.cli", "reproduce", "--out", str(out)]
        load_before = os.getloadavg()
        import_only = timed(["-c", "import ropod.cli"], cache)
        times = Path(tmp) / "compile.json"
        cold = timed(["-c", BREAKDOWN, str(times), *reproduce[2:]] if opts.breakdown else reproduce, cache)
        warm = [timed(reproduce, cache) for _ in range(opts.runs)]
        compiles = json.loads(times.read_text()) if opts.breakdown else {}
        load_after = os.getloadavg()
    rows = [("import ropod.cli (baseline)", import_only, None),
            ("reproduce, cold cache", cold, TARGET_COLD_S),
            *((f"reproduce, warm cache #{i + 1}", w, TARGET_WARM_S) for i, w in enumerate(warm))]
    print(f"load average before {' '.join(f'{x:.2f}' for x in load_before)}, "
          f"after {' '.join(f'{x:.2f}' for x in load_after)} ({os.cpu_count()} cores)")
    print(f"{'run':34s} {'wall s':>8s} {'CPU s':>8s} {'target s':>9s}  verdict (wall)")
    for name, (wall, cpu, _), target in rows:
        verdict = "" if target is None else ("MET" if wall <= target else "MISSED")
        print(f"{name:34s} {wall:8.1f} {cpu:8.1f} {'' if target is None else f'{target:9.0f}'}  {verdict}")
    print(f"reproduce exit code {cold[2]} (1: a reproduced check failed)")
    if compiles:
        total = sum(took for took, _, _ in compiles.values())
        total_cpu = sum(cpu for _, cpu, _ in compiles.values())
        print(f"\ncompiles in the cold run's main process: {len(compiles)} kernels, {total:.1f} s wall, "
              f"{total_cpu:.1f} s CPU")
        for name, (took, cpu, count) in sorted(compiles.items(), key=lambda kv: -kv[1][1])[:15]:
            print(f"  {took:6.1f} s wall {cpu:6.1f} s CPU  {name} ({count} specialisation{'s' if count > 1 else ''})")
    if opts.json:
        opts.json.write_text(json.dumps({"import": import_only[:2], "cold": cold[:2], "warm": [w[:2] for w in warm],
                                         "compile_wall_cpu_count": compiles, "load_before": load_before,
                                         "load_after": load_after,
                                         "target_cold_s": TARGET_COLD_S, "target_warm_s": TARGET_WARM_S}))


if __name__ == "__main__":
    main()
