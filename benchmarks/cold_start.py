"""Benchmark: ``ropod reproduce`` from a cold and from a warm kernel cache.

``python benchmarks/cold_start.py`` (``--runs N`` warm repeats, ``--json PATH``).
Each run is a fresh process, as a user's is: ``python -m ropod.cli reproduce
--out TMP``. The cold run gets an empty ``ROPOD_CACHE_DIR`` (a new temporary
directory: nothing compiled yet, so every numba kernel it uses compiles); the
warm runs reuse that directory (every kernel loads from the cache). Printed:
wall time of each run with its target (cold <= 45 s, warm <= 40 s on 2 cores)
and, as the baseline measured in the same run, the start-up of a process that
only imports ``ropod.cli`` (what no work at all costs), so a reader can tell
compilation from the work itself. The benchmark reports; it does not gate.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGET_COLD_S, TARGET_WARM_S = 45.0, 40.0


def timed(args: list[str], cache: Path) -> tuple[float, int]:
    env = dict(os.environ, ROPOD_CACHE_DIR=str(cache))
    start = time.perf_counter()
    done = subprocess.run([sys.executable, *args], env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - start
    if done.returncode not in (0, 1):
        sys.exit(f"{' '.join(args)} exited {done.returncode}: {done.stderr[-2000:]}")
    return wall, done.returncode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1, help="warm repeats (default 1)")
    parser.add_argument("--json", type=Path, help="write the figures here")
    opts = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="ropod-cold-") as tmp:
        cache, out = Path(tmp) / "cache", Path(tmp) / "out"
        reproduce = ["-m", "ropod.cli", "reproduce", "--out", str(out)]
        import_only, _ = timed(["-c", "import ropod.cli"], cache)
        cold, code = timed(reproduce, cache)
        warm = [timed(reproduce, cache)[0] for _ in range(opts.runs)]
    rows = [("import ropod.cli (baseline)", import_only, None),
            ("reproduce, cold cache", cold, TARGET_COLD_S),
            *((f"reproduce, warm cache #{i + 1}", w, TARGET_WARM_S) for i, w in enumerate(warm))]
    print(f"{'run':34s} {'wall s':>8s} {'target s':>9s}  verdict")
    for name, wall, target in rows:
        verdict = "" if target is None else ("MET" if wall <= target else "MISSED")
        print(f"{name:34s} {wall:8.1f} {'' if target is None else f'{target:9.0f}'}  {verdict}")
    print(f"reproduce exit code {code} (1: a reproduced check failed)")
    if opts.json:
        opts.json.write_text(json.dumps({"import_s": import_only, "cold_s": cold, "warm_s": warm,
                                         "target_cold_s": TARGET_COLD_S, "target_warm_s": TARGET_WARM_S}))


if __name__ == "__main__":
    main()
