"""Benchmark: the push from rest, today's controller on a base with pre-sliding friction.

One command, ``python benchmarks/breakaway.py`` (``--json PATH`` to write the
numbers). The simulated base is the decoupled plant of eq. (1) with Table I's
parameters, rigid (exact stick-slip, the plant every other figure uses) or
with LuGre bristles per axis (``ropod.plant.presliding``): stiffness
``sigma0`` over its documented range, damping ratio of the bristle mode 0.1
(light) or 1 (critical); yaw stiffness chosen for the same breakaway in
encoder counts as x. The controller is today's, ``ControllerConfig()``
(Table III nominal, Table IV desired, safety features on), fed by the default
encoders (4.6e-5 m, 2.3e-4 rad per count, no noise). Figures, each printed
beside its target from the push-from-rest requirements, verdict computed:

(1) felt breakaway: the push, ramped from rest at 5 N/s (x, y and four
    directions in the plane) or 0.5 N m/s (yaw), at which the base starts to
    move: the first period its true speed along the push exceeds
    ``START_SPEED`` (1 mm/s, or 1e-3 rad/s). Target <= 10 N, <= 1.5 N m.
(2) after a tap (40 N along x for 0.2 s from rest): RMS of the commanded
    body force from 1 s after the tap to 60 s. Target <= 1 N (no limit cycle).
(3) creep: a push held at half the felt Coulomb force (Table IV: 2.5 N along
    x) for 10 s from rest: the base's travel. Target < 2 mm.
(4) quiet at rest: no push for 60 s: travel and commanded force RMS, with
    ideal encoders and with half a count of Gaussian encoder noise (worst of
    five seeds). Targets < 2 mm and <= 1 N.

The benchmark reports; it does not gate: the exit code is 0 unless it crashes.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Optional

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from ropod.control import ControllerConfig
from ropod.params import AXES, TABLE_I, TABLE_IV
from ropod.plant.decoupled import FrictionCurve
from ropod.plant.presliding import DAMPING_RATIO_RANGE, STIFFNESS_RANGE, Bristles
from ropod.plant.sensors import DEFAULT_RESOLUTION, Encoders
from ropod.sim.closed_loop import simulate
from ropod.sim.operator import Operator

REAL = TABLE_I.value
CONFIG = ControllerConfig()
RAMP_RATE = (5.0, 5.0, 0.5)     # N/s, N/s, N m/s
START_SPEED = (1e-3, 1e-3, 1e-3)  # m/s, m/s, rad/s: "starts to move"
START_TRAVEL = 5e-3             # m (rad on yaw): "has clearly moved" (the false-start bound)
TARGET_BREAKAWAY = (10.0, 10.0, 1.5)  # N, N, N m
TAP = (40.0, 0.2)               # N along x, s
TARGET_RMS = 1.0                # N
TARGET_CREEP = 2e-3             # m
NOISE = tuple(0.5 * q for q in DEFAULT_RESOLUTION)  # (4): half a count of encoder noise, per axis
NOISE_SEEDS = 5
DIRECTIONS_DEG = (0.0, 30.0, 60.0, 90.0, 135.0, 225.0)
# yaw bristles: the same breakaway in counts as x (Coulomb over count, yaw against x)
YAW_SCALE = (REAL.phi.coulomb / DEFAULT_RESOLUTION[2]) / (REAL.x.coulomb / DEFAULT_RESOLUTION[0])


def plants() -> list[tuple[str, dict | None]]:
    """(label, friction curves) of the plants measured: rigid, then sigma0 x damping ratio."""
    out = [("rigid", None)]
    for stiffness in (STIFFNESS_RANGE[0], 1e5, STIFFNESS_RANGE[1]):
        for ratio in DAMPING_RATIO_RANGE:
            curves = {}
            for name in AXES:
                ax = REAL.axis(name)
                k = stiffness * (YAW_SCALE if name == "phi" else 1.0)
                curves[name] = FrictionCurve(bristles=Bristles.with_damping_ratio(k, ratio, ax.mass))
            out.append((f"{stiffness:.0e} N/m, zeta {ratio:g}", curves))
    return out


def push_along(direction: np.ndarray, profile) -> Operator:
    def f(t):
        return profile(t)[:, None] * direction[None, :]
    return Operator(push=f)


def breakaway(friction, direction: np.ndarray, axis_rate: float, start_speed: float) -> tuple[float, float]:
    """The push magnitude at which the speed along ``direction`` first exceeds ``start_speed``,
    and at which the travel along it first exceeds START_TRAVEL (NaN: not within the ramp)."""
    duration = 40.0 / axis_rate * (0.5 if direction[2] else 1.0) + 1.0
    res = simulate(REAL, push_along(direction, lambda t: axis_rate * t), duration, CONFIG, friction=friction)
    out = []
    for signal, threshold in ((res.velocity @ direction, start_speed), (res.position @ direction, START_TRAVEL)):
        moving = np.nonzero(signal > threshold)[0]
        out.append(float(np.linalg.norm(res.push[moving[0]])) if len(moving) else math.nan)
    return out[0], out[1]


def after_tap(friction) -> float:
    res = simulate(REAL, push_along(np.array([1.0, 0, 0]), lambda t: np.where(t < TAP[1], TAP[0], 0.0)), 60.0,
                   CONFIG, friction=friction)
    late = res.timepts >= TAP[1] + 1.0
    return float(np.sqrt(np.mean(np.sum(res.force[late, :2] ** 2, axis=1))))


def creep(friction) -> float:
    half = 0.5 * TABLE_IV.x.coulomb
    res = simulate(REAL, push_along(np.array([1.0, 0, 0]), lambda t: np.full_like(t, half)), 10.0, CONFIG,
                   friction=friction)
    return float(np.abs(res.position[:, 0]).max())


def quiet(friction, encoders: Encoders | None = None) -> tuple[float, float]:
    res = simulate(REAL, Operator(), 60.0, CONFIG, friction=friction, encoders=encoders)
    travel = float(np.linalg.norm(res.position[:, :2], axis=1).max())
    return travel, float(np.sqrt(np.mean(np.sum(res.force[:, :2] ** 2, axis=1))))


def verdict(value: float, target: float, below: bool = True) -> str:
    ok = value < target if below else value <= target
    return "[green]meets[/green]" if ok and math.isfinite(value) else "[red]misses[/red]"


def main(json_path: Optional[Path] = typer.Option(None, "--json", help="write all numbers to this file")) -> None:
    console = Console(width=150)
    t0 = time.perf_counter()
    rows = []
    for label, friction in plants():
        row = {"plant": label}
        for i, name in enumerate(AXES):
            row[f"breakaway_{name}"], row[f"travel_5mm_{name}"] = breakaway(friction, np.eye(3)[i], RAMP_RATE[i],
                                                                            START_SPEED[i])
        row["breakaway_directions_N"] = {
            f"{deg:g}": breakaway(friction, np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg)), 0.0]),
                                  RAMP_RATE[0], START_SPEED[0])[0] for deg in DIRECTIONS_DEG}
        row["tap_force_rms_N"] = after_tap(friction)
        row["creep_m"] = creep(friction)
        row["rest_travel_m"], row["rest_force_rms_N"] = quiet(friction)
        noisy = np.array([quiet(friction, Encoders(noise_std=NOISE, seed=seed)) for seed in range(NOISE_SEEDS)])
        row["noisy_rest_travel_m"], row["noisy_rest_force_rms_N"] = (float(v) for v in noisy.max(axis=0))
        rows.append(row)
    table = Table(title="Push from rest, today's controller (Table I base, default encoders)")
    for col in ("bristles", "start x (N)", "y (N)", "yaw (N m)", "worst dir. (N)", "5 mm x / y (N)",
                "tap RMS (N)", "creep (mm)", "rest mm / N", "noisy rest mm / N"):
        table.add_column(col)
    for r in rows:
        worst = max(r["breakaway_directions_N"].values())
        table.add_row(
            r["plant"],
            f"{r['breakaway_x']:.2f} {verdict(r['breakaway_x'], TARGET_BREAKAWAY[0], False)}",
            f"{r['breakaway_y']:.2f} {verdict(r['breakaway_y'], TARGET_BREAKAWAY[1], False)}",
            f"{r['breakaway_phi']:.3f} {verdict(r['breakaway_phi'], TARGET_BREAKAWAY[2], False)}",
            f"{worst:.2f} {verdict(worst, TARGET_BREAKAWAY[0], False)}",
            f"{r['travel_5mm_x']:.1f} / {r['travel_5mm_y']:.1f}",
            f"{r['tap_force_rms_N']:.2f} {verdict(r['tap_force_rms_N'], TARGET_RMS, False)}",
            f"{1e3 * r['creep_m']:.2f} {verdict(r['creep_m'], TARGET_CREEP)}",
            f"{1e3 * r['rest_travel_m']:.3f} / {r['rest_force_rms_N']:.3f} "
            f"{verdict(max(r['rest_travel_m'] / TARGET_CREEP, r['rest_force_rms_N'] / TARGET_RMS), 1.0)}",
            f"{1e3 * r['noisy_rest_travel_m']:.3f} / {r['noisy_rest_force_rms_N']:.3f} "
            f"{verdict(max(r['noisy_rest_travel_m'] / TARGET_CREEP, r['noisy_rest_force_rms_N'] / TARGET_RMS), 1.0)}",
        )
    console.print(table)
    console.print("start: speed along the push first above 1 mm/s; 5 mm: push when the travel along it "
                  "first exceeds 5 mm; tap RMS: commanded force 1-60 s after a 40 N, 0.2 s tap; creep: "
                  "travel in 10 s under half the felt Coulomb force; rest: 60 s with no push; noisy rest: the "
                  f"same with half a count of encoder noise, worst of {NOISE_SEEDS} seeds.")
    console.print(f"targets: breakaway <= {TARGET_BREAKAWAY[0]:g} N (x, y, every direction), <= "
                  f"{TARGET_BREAKAWAY[2]:g} N m (yaw); tap RMS <= {TARGET_RMS:g} N; creep and rest travel "
                  f"< {1e3 * TARGET_CREEP:g} mm; rest RMS <= {TARGET_RMS:g} N. 'starts to move': speed along "
                  f"the push > {START_SPEED[0]:g} m/s (rad/s). Ramps {RAMP_RATE[0]:g} N/s, yaw "
                  f"{RAMP_RATE[2]:g} N m/s.")
    console.print("directions (deg): " + "; ".join(
        f"{r['plant']}: " + ", ".join(f"{k} {v:.1f}" for k, v in r["breakaway_directions_N"].items())
        for r in rows))
    console.print(f"wall time {time.perf_counter() - t0:.1f} s")
    if json_path is not None:
        json_path.write_text(json.dumps(rows, indent=2))
        console.print(f"wrote {json_path}")


if __name__ == "__main__":
    typer.run(main)
