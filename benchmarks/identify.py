"""Benchmark: the quick mass kernel (Section VII-A), one robot through the protocol and a batch.

``python benchmarks/identify.py [--repeats N] [--robots N]``. Three figures, each the
least of ``repeats`` runs after one untimed run (JIT compile or cache load): on a shared
machine the least disturbed run is the one that measures the code:

(1) kernel: :func:`ropod.identify.quick_mass.quick_mass` on x against a replay base
    that returns the encoder readings of a recorded simulated run (no plant, its
    ``write`` does nothing): the kernel's call from Python plus the protocol loop
    of :func:`ropod.identify.common.drive`, us per period;
(2) protocol: the same procedure on :class:`ropod.sim.base.SimulatedBase` (plant and
    encoders in the loop), us per period;
(3) batch: :func:`ropod.identify.batch.quick_mass_batch` on ``robots`` robots (x
    masses log-uniform 36.5-500 kg, ``default_rng(0)``), ns per robot-period.

Only public names are used, so the same script times two trees back to back
(``PYTHONPATH=<tree>/src``): compare the ratios, the machine is shared.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from ropod.identify.batch import quick_mass_batch
from ropod.identify.quick_mass import quick_mass
from ropod.params import TABLE_I, AxisParams
from ropod.plant.sensors import DEFAULT_RESOLUTION, Encoders
from ropod.sim.base import SimulatedBase

NOISE = Encoders(noise_std=tuple(0.5 * np.array(DEFAULT_RESOLUTION)), seed=5)


class Recording:
    """A base that records what it reads (time, three positions) from the base it wraps."""

    def __init__(self, base):
        self.base, self.dt, self.reads = base, base.dt, []

    def read(self):
        t, position = self.base.read()
        self.reads.append((t, np.array(position)))
        return t, position

    def write(self, force):
        self.base.write(force)

    def enable(self):
        self.base.enable()

    def disable(self):
        self.base.disable()


class Replay:
    """A base that returns recorded readings in order; writes go nowhere."""

    def __init__(self, reads, dt):
        self.reads, self.dt, self.n = reads, dt, 0

    def read(self):
        self.n += 1
        return self.reads[self.n - 1]

    def write(self, force):
        pass

    def enable(self):
        pass

    def disable(self):
        pass


def least_time(run, repeats):
    run()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--robots", type=int, default=200)
    args = parser.parse_args()

    recording = Recording(SimulatedBase(encoders=NOISE))
    reference = quick_mass(recording, "x")
    periods = len(recording.reads)
    kernel = least_time(lambda: quick_mass(Replay(recording.reads, recording.dt), "x"), args.repeats)
    assert quick_mass(Replay(recording.reads, recording.dt), "x").mass == reference.mass
    protocol = least_time(lambda: quick_mass(SimulatedBase(encoders=NOISE), "x"), args.repeats)

    rng = np.random.default_rng(0)
    x = TABLE_I.value.x
    robots = [TABLE_I.value.replace_axis("x", AxisParams(m, x.damping, x.coulomb))
              for m in np.exp(rng.uniform(np.log(36.5), np.log(500.0), args.robots))]
    results = []
    batch = least_time(lambda: results.append(quick_mass_batch(robots, "x")), args.repeats)
    batch_periods = sum(round(r.duration / recording.dt) for r in results[-1])
    figures = {"kernel_us_per_period": kernel / periods * 1e6,
               "protocol_us_per_period": protocol / periods * 1e6,
               "batch_ns_per_robot_period": batch / batch_periods * 1e9,
               "periods": periods, "batch_robots": args.robots, "mass_x_kg": reference.mass}
    print(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
