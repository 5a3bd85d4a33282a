"""Benchmark: the omni-wheel plant in its two hot paths, for before/after ratios.

``python benchmarks/plant_speed.py [--repeats N] [--json PATH]`` times, on the
base of the felt scenario (:func:`ropod.runtime.scenarios.world`, Table I fitted
to three uneven wheels):

(1) the omni closed loop: :func:`ropod.sim.closed_loop.simulate` of 60 s
    (6e4 periods, today's controller, an off-axis push), the best of N;
(2) the simulated wheel base step: ``SimulatedWheelBase.write`` (drives, person,
    wall check, plant) per period, the median over 1e4 periods, best of N.

Absolute numbers depend on the machine and its load; compare two trees by
running this for each, alternately, in one session (the ratio is the figure).
The first call of each compiles (excluded from the timing).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Optional

import numpy as np
import typer

from ropod.runtime.scenarios import world
from ropod.sim import operator as op
from ropod.sim.closed_loop import simulate
from ropod.sim.wheel_base import SimulatedWheelBase

PUSH = op.free_push(lambda t: np.array([20.0, -15.0, 3.0]) * np.sin(0.7 * t)[:, None] ** 2, "off-axis push")


def closed_loop_seconds(base, repeats: int) -> float:
    simulate(None, PUSH, 1.0, plant=base)  # compile
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(None, PUSH, 60.0, plant=base)
        best = min(best, time.perf_counter() - t0)
    return best


def wheel_base_step_ns(base, repeats: int, periods: int = 10_000) -> float:
    wheel_base = SimulatedWheelBase(base, PUSH)
    force = np.array([10.0, -5.0, 2.0])
    wheel_base.write(force)  # compile
    best = np.inf
    for _ in range(repeats):
        times = np.empty(periods)
        for k in range(periods):
            t0 = time.perf_counter_ns()
            wheel_base.write(force)
            times[k] = time.perf_counter_ns() - t0
        best = min(best, float(np.median(times)))
    return best


def main(repeats: int = typer.Option(5, help="repeats; the best is reported"),
         json_path: Optional[Path] = typer.Option(None, "--json", help="write the figures here")) -> None:
    base = world("felt", 4.0).params
    figures = {"omni_closed_loop_60s_s": closed_loop_seconds(base, repeats),
               "wheel_base_write_median_ns": wheel_base_step_ns(base, repeats)}
    print(json.dumps(figures))
    if json_path is not None:
        json_path.write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    typer.run(main)
