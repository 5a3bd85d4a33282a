"""Benchmark: the push from rest, on a base with pre-sliding friction, without and with the standstill aid.

One command, ``python benchmarks/breakaway.py`` (``--json PATH`` to write the
numbers). The simulated base is the decoupled plant of eq. (1) with Table I's
parameters, rigid (exact stick-slip, the plant every other figure uses) or
with LuGre bristles per axis (``ropod.plant.presliding``): stiffness
``sigma0`` over its documented range, damping ratio of the bristle mode 0.1
(light) or 1 (critical); yaw stiffness chosen for the same breakaway in
encoder counts as x. The controller is today's, ``ControllerConfig()``
(Table III nominal, Table IV desired, safety features on), fed by the default
encoders (4.6e-5 m, 2.3e-4 rad per count, no noise); and the same with the
standstill aid (``ControllerConfig(standstill=StandstillAid(...))``,
``ropod.control.standstill``) whose bristle stiffness and breakaway are
identified on the base by the slow force ramp (``measure_presliding``,
x, y and yaw; once per stiffness on its lightly damped plant; the rigid base
has no pre-sliding to identify and runs the aid identified at the default
1e5 N/m). Every push starts after 1 s at rest. Figures, each printed beside
its target from the push-from-rest requirements, verdict computed:

(1) felt breakaway: the push, ramped from rest at 5 N/s (x, y and sixteen
    directions in the plane) or 0.5 N m/s (yaw), at which the base starts to
    move: the first period its true speed along the push exceeds
    ``START_SPEED`` (1 mm/s, or 1e-3 rad/s), and at which it has moved 5 mm;
    the 5 mm one along x also with half a count of encoder noise (worst of
    five seeds). Target <= 10 N, <= 1.5 N m.
(2) after a tap (40 N along x for 0.2 s from rest): RMS of the commanded
    body force from 1 s after the tap to 60 s. Target <= 1 N (no limit cycle).
(3) creep: a push held at half the felt Coulomb force (Table IV: 2.5 N along
    x) for 10 s from rest: the base's travel. Target < 2 mm.
(4) quiet at rest: no push for 60 s: travel and commanded force RMS, with
    ideal encoders and with half a count of Gaussian encoder noise (worst of
    five seeds). Targets < 2 mm and <= 1 N.
(5) released: a push ramped at 5 N/s to 4 N (below the felt breakaway) and
    let go: the largest speed from 1 s after (target < 1 mm/s, at rest); and
    the largest change of the commanded force in one period while a push grows
    towards breakaway (the x ramp of (1) until the base has slid 3 F_b / sigma0,
    beyond the pre-sliding range): target <= 5 N.
(6) once moving: the Section VIII felt mass, damping and Coulomb friction of x
    (``measure_felt``, safety features off) with the aid over without it,
    rigid and default-bristle base: target within 1 %.
(7) loads: 0-500 kg on the 1e5 N/m base (both damping ratios), the
    controller's nominal from the quick mass procedure on the loaded base and
    the aid identified on it: the start of (1) in sixteen directions and on
    yaw. Target <= 10 N, <= 1.5 N m.
(8) the map: the start along x of (1) over sigma0 1e4-1e6 N/m (five, log
    spaced) and the encoder count (4.6e-5 m, four times finer and coarser),
    today's controller and the aid identified on each base, per damping
    ratio; target: never worse than today where the push is visible (the
    first count of deflection below 95 % of the breakaway on the pre-sliding
    curve; where it is not, the figures are printed and marked hidden).
    ``--map PATH`` writes the figures.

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
from rich.progress import Progress
from rich.table import Table

from ropod.analysis import breakaway as breakaway_analysis
from ropod.analysis.breakaway import (
    MAP_RESOLUTIONS,
    MAP_STIFFNESSES,
    after_tap,
    breakaway,
    creep,
    push_along,
    quiet,
)
from ropod.analysis.felt import measure_felt
from ropod.control import ControllerConfig, StandstillAid
from ropod.identify.presliding import identify_standstill_aid
from ropod.identify.procedures import identify_nominal
from ropod.params import AXES, TABLE_I, TABLE_IV
from ropod.plant.decoupled import bristled
from ropod.plant.presliding import DAMPING_RATIO_RANGE, STIFFNESS_RANGE
from ropod.plant.sensors import DEFAULT_RESOLUTION, Encoders
from ropod.report.breakaway import breakaway_map, map_figure
from ropod.sim.base import LoadModel, SimulatedBase, loaded
from ropod.sim.closed_loop import simulate

REAL = TABLE_I.value
CONFIG = ControllerConfig()
RAMP_RATE = (breakaway_analysis.RAMP_RATE, breakaway_analysis.RAMP_RATE, breakaway_analysis.YAW_RAMP_RATE)  # N/s, N m/s
TARGET_BREAKAWAY = (10.0, 10.0, 1.5)  # N, N, N m
TARGET_RMS = 1.0                # N
TARGET_CREEP = 2e-3             # m
NOISE = tuple(0.5 * q for q in DEFAULT_RESOLUTION)  # (4): half a count of encoder noise, per axis
NOISE_SEEDS = 5
DIRECTIONS_DEG = tuple(22.5 * k for k in range(16))
REST = breakaway_analysis.REST  # s at rest before every push (the aid takes its rest position)
RELEASE = 4.0                   # N: the push released mid-way (5)
TARGET_STEP = 5.0               # N per period (5)
TARGET_RELEASED_SPEED = 1e-3    # m/s (5)
TARGET_FELT = 0.01              # (6) relative
STIFFNESSES = (STIFFNESS_RANGE[0], 1e5, STIFFNESS_RANGE[1])
LOADS = (0.0, 100.0, 250.0, 500.0)  # kg on the base (7)
MAP_RATIOS = DAMPING_RATIO_RANGE     # (8) a map per bristle damping ratio


def bristle_curves(stiffness: float, ratio: float) -> dict:
    return bristled(REAL, stiffness, ratio)


def plants() -> list[tuple[str, float, dict | None]]:
    """(label, sigma0 of x, friction curves) of the plants measured: rigid, then sigma0 x damping ratio."""
    out = [("rigid", 1e5, None)]
    for stiffness in STIFFNESSES:
        for ratio in DAMPING_RATIO_RANGE:
            out.append((f"{stiffness:.0e} N/m, zeta {ratio:g}", stiffness, bristle_curves(stiffness, ratio)))
    return out


def identified_aid(stiffness: float) -> StandstillAid:
    """The standstill aid with sigma0 and F_b identified by the slow ramp on the lightly damped base."""
    curves = bristle_curves(stiffness, DAMPING_RATIO_RANGE[0])
    return identify_standstill_aid(lambda: SimulatedBase(REAL, curves, encoders=Encoders()),
                                   tuple(REAL.axis(name).coulomb for name in AXES), DEFAULT_RESOLUTION)


def released(config, friction) -> float:
    """(5): the largest speed along x from 1 s after a push ramped to RELEASE N is let go."""
    let_go = REST + RELEASE / RAMP_RATE[0]
    ramp = lambda t: np.where((t > REST) & (t < let_go), RAMP_RATE[0] * (t - REST), 0.0)  # noqa: E731
    res = simulate(REAL, push_along(np.array([1.0, 0, 0]), ramp), let_go + 3.0, config, friction=friction)
    return float(np.abs(res.velocity[res.timepts >= let_go + 1.0, 0]).max())


def verdict(value: float, target: float, below: bool = True) -> str:
    ok = value < target if below else value <= target
    return "[green]meets[/green]" if ok and math.isfinite(value) else "[red]misses[/red]"


def measure_row(label: str, config: ControllerConfig, stiffness: float, friction) -> dict:
    row = {"plant": label}
    slide = 3.0 * REAL.x.coulomb / stiffness  # (5): beyond the pre-sliding range of x
    for i, name in enumerate(AXES):
        row[f"breakaway_{name}"], row[f"travel_5mm_{name}"], step = breakaway(
            config, friction, np.eye(3)[i], slide=slide if i == 0 else math.inf)
        if i == 0:
            row["max_step_N"] = step
    directions = {f"{deg:g}": breakaway(config, friction, np.array(
        [math.cos(math.radians(deg)), math.sin(math.radians(deg)), 0.0]))[:2]
        for deg in DIRECTIONS_DEG}
    row["breakaway_directions_N"] = {k: v[0] for k, v in directions.items()}
    row["travel_5mm_x_noisy_N"] = max(breakaway(config, friction, np.eye(3)[0],
                                                encoders=Encoders(noise_std=NOISE, seed=seed))[1]
                                      for seed in range(NOISE_SEEDS))
    row["travel_5mm_directions_N"] = {k: v[1] for k, v in directions.items()}
    row["tap_force_rms_N"] = after_tap(config, friction)
    row["creep_m"] = creep(config, friction, 0.5 * TABLE_IV.x.coulomb)
    row["released_speed_m_s"] = released(config, friction)
    row["rest_travel_m"], row["rest_force_rms_N"] = quiet(config, friction)
    noisy = np.array([quiet(config, friction, Encoders(noise_std=NOISE, seed=seed)) for seed in range(NOISE_SEEDS)])
    row["noisy_rest_travel_m"], row["noisy_rest_force_rms_N"] = (float(v) for v in noisy.max(axis=0))
    return row


def loaded_row(load: float, ratio: float, planar: bool = False) -> dict:
    """(7) a load on the default-stiffness base: the controller's nominal from the quick mass
    procedure on it (``identify_nominal``; the Coulomb levels the unloaded lower bounds, as the
    thesis's), the aid's sigma0 and F_b by the slow ramp on it (the ramps' ceiling, three times
    the nominal Coulomb level, scaled by the identified mass over the unloaded nominal's: the
    rolling resistance grows with the load); the felt breakaway as in (1), sixteen directions.
    planar: the felt friction along the motion (``planar_friction``) and with it (S5)."""
    load_model = LoadModel(load) if load else None
    real, curves = loaded(REAL, bristle_curves(1e5, ratio), load_model)
    new_base = lambda: SimulatedBase(REAL, bristle_curves(1e5, ratio), load=load_model)  # noqa: E731
    nominal = identify_nominal(new_base()).nominal
    grown = tuple(CONFIG.nominal_axes.axis(n).coulomb * nominal.axis(n).mass / CONFIG.nominal_axes.axis(n).mass
                  for n in AXES)
    aid = identify_standstill_aid(new_base, grown, DEFAULT_RESOLUTION)
    config = ControllerConfig(nominal=nominal, standstill=aid, planar_friction=planar)
    row = {"load_kg": load, "zeta": ratio, "planar": planar, "mass_true": tuple(real.axis(n).mass for n in AXES),
           "mass_identified": tuple(nominal.axis(n).mass for n in AXES), "breakaway_identified": tuple(aid.breakaway),
           "breakaway_true": tuple(curves[n].static for n in AXES)}
    row["breakaway_phi"] = breakaway(config, curves, np.eye(3)[2], real)[0]
    directions = {f"{deg:g}": breakaway(config, curves, np.array(
        [math.cos(math.radians(deg)), math.sin(math.radians(deg)), 0.0]), real)[:2] for deg in DIRECTIONS_DEG}
    row["breakaway_directions_N"] = {k: v[0] for k, v in directions.items()}
    row["travel_5mm_directions_N"] = {k: v[1] for k, v in directions.items()}
    return row


def loads_table(rows: list[dict], title: str = "") -> Table:
    table = Table(title="Push from rest with a load, the aid on the quick mass procedure's nominal (1e5 N/m)" + title)
    for col in ("load (kg)", "zeta", "mass x true / identified (kg)", "F_b x true / identified (N)",
                "start, worst of 16 dir. (N)", "5 mm, worst dir. (N)", "start yaw (N m)"):
        table.add_column(col)
    for r in rows:
        worst, worst5 = max(r["breakaway_directions_N"].values()), max(r["travel_5mm_directions_N"].values())
        table.add_row(f"{r['load_kg']:g}", f"{r['zeta']:g}",
                      f"{r['mass_true'][0]:.1f} / {r['mass_identified'][0]:.1f}",
                      f"{r['breakaway_true'][0]:.2f} / {r['breakaway_identified'][0]:.2f}",
                      f"{worst:.2f} {verdict(worst, TARGET_BREAKAWAY[0], False)}",
                      f"{worst5:.2f} {verdict(worst5, TARGET_BREAKAWAY[0], False)}",
                      f"{r['breakaway_phi']:.3f} {verdict(r['breakaway_phi'], TARGET_BREAKAWAY[2], False)}")
    return table


def map_table(m) -> tuple[Table, float, float]:
    """(8) the map's table; the worst start with the aid less today's over the cells where the
    push is visible (target <= 0: never worse) and over the hidden ones."""
    table = Table(title=f"Start along x (N), today / with the aid, bristle damping ratio {m.damping_ratio:g}")
    table.add_column("sigma0 (N/m)")
    for q in m.resolutions:
        table.add_column(f"{q * 1e6:.3g} um per count")
    for i, k in enumerate(m.stiffnesses):
        table.add_row(f"{k:.3g}", *(f"{m.today[i, j]:.2f} / {m.aid[i, j]:.2f}" + (" (hidden)" if m.hidden[i, j] else "")
                                    for j in range(len(m.resolutions))))
    gain = m.aid - m.today
    return table, float(gain[~m.hidden].max()), float(np.abs(gain[m.hidden]).max()) if m.hidden.any() else 0.0


def felt_ratios(aid: StandstillAid) -> dict:
    """(6) felt x (mass, damping, Coulomb) with the aid over without it, Section VIII protocol."""
    out = {}
    for label, friction in (("rigid", None), ("1e+05 N/m, zeta 0.1", bristle_curves(1e5, DAMPING_RATIO_RANGE[0]))):
        felt = [measure_felt(REAL, ControllerConfig(standstill=s).without_safety(), "x", friction=friction)
                for s in (None, aid)]
        out[label] = {name: getattr(felt[1], name).value / getattr(felt[0], name).value
                      for name in ("mass", "damping", "coulomb")}
    return out


def table_of(title: str, rows: list[dict]) -> Table:
    table = Table(title=title)
    for col in ("bristles", "start x (N)", "y (N)", "yaw (N m)", "worst dir. (N)", "5 mm x / y (N)",
                "5 mm worst dir. (N)", "5 mm x noisy (N)", "step (N)", "tap RMS (N)", "creep (mm)", "released (mm/s)",
                "noisy rest mm / N"):
        table.add_column(col)
    for r in rows:
        worst = max(r["breakaway_directions_N"].values())
        worst5 = max(r["travel_5mm_directions_N"].values())
        table.add_row(
            r["plant"],
            f"{r['breakaway_x']:.2f} {verdict(r['breakaway_x'], TARGET_BREAKAWAY[0], False)}",
            f"{r['breakaway_y']:.2f} {verdict(r['breakaway_y'], TARGET_BREAKAWAY[1], False)}",
            f"{r['breakaway_phi']:.3f} {verdict(r['breakaway_phi'], TARGET_BREAKAWAY[2], False)}",
            f"{worst:.2f} {verdict(worst, TARGET_BREAKAWAY[0], False)}",
            f"{r['travel_5mm_x']:.1f} / {r['travel_5mm_y']:.1f}",
            f"{worst5:.2f} {verdict(worst5, TARGET_BREAKAWAY[0], False)}",
            f"{r['travel_5mm_x_noisy_N']:.2f} {verdict(r['travel_5mm_x_noisy_N'], TARGET_BREAKAWAY[0], False)}",
            f"{r['max_step_N']:.2f} {verdict(r['max_step_N'], TARGET_STEP, False)}",
            f"{r['tap_force_rms_N']:.2f} {verdict(r['tap_force_rms_N'], TARGET_RMS, False)}",
            f"{1e3 * r['creep_m']:.2f} {verdict(r['creep_m'], TARGET_CREEP)}",
            f"{1e3 * r['released_speed_m_s']:.3f} {verdict(r['released_speed_m_s'], TARGET_RELEASED_SPEED)}",
            f"{1e3 * r['noisy_rest_travel_m']:.3f} / {r['noisy_rest_force_rms_N']:.3f} "
            f"{verdict(max(r['noisy_rest_travel_m'] / TARGET_CREEP, r['noisy_rest_force_rms_N'] / TARGET_RMS), 1.0)}",
        )
    return table


def main(json_path: Optional[Path] = typer.Option(None, "--json", help="write all numbers to this file"),
         map_path: Optional[Path] = typer.Option(None, "--map", help="write the map's figures here (PNG; the damping "
                                                                       "ratio is added to the name)")) -> None:
    for option, path in (("--json", json_path), ("--map", map_path)):
        if path is not None and not path.parent.is_dir():  # checked before a minute of simulation
            raise typer.BadParameter(f"{path}: the folder {path.parent} does not exist", param_hint=option)
    console = Console(width=190)
    t0 = time.perf_counter()
    aids = {k: identified_aid(k) for k in STIFFNESSES}
    console.print("identified (sigma0 x, y, yaw; F_b x, y, yaw): " + "; ".join(
        f"{k:.0e}: {tuple(round(v, 1) for v in a.stiffness)}, {tuple(round(v, 3) for v in a.breakaway)}"
        for k, a in aids.items()))
    results = {"today": [], "aid": []}
    for label, stiffness, friction in plants():
        results["today"].append(measure_row(label, CONFIG, stiffness, friction))
        results["aid"].append(measure_row(label, ControllerConfig(standstill=aids[stiffness]), stiffness, friction))
    console.print(table_of("Push from rest, today's controller (Table I base, default encoders)", results["today"]))
    console.print(table_of("Push from rest, with the standstill aid (sigma0, F_b identified on the base)",
                           results["aid"]))
    console.print("start: speed along the push first above 1 mm/s; 5 mm: push when the travel along it "
                  "first exceeds 5 mm (16 directions in the plane for 'dir.'; 'noisy': half a count of encoder "
                  f"noise, worst of {NOISE_SEEDS} seeds); step: largest change of the x "
                  "force in one period while the x ramp grows, until the base slid 3 F_b / sigma0; tap RMS: "
                  "commanded force 1-60 s after a 40 N, 0.2 s tap; creep: travel in 10 s under half the felt "
                  f"Coulomb force; released: largest speed from 1 s after a push ramped to {RELEASE:g} N is let go; "
                  f"noisy rest: 60 s with no push and half a count of encoder noise, worst of {NOISE_SEEDS} seeds.")
    console.print(f"targets: breakaway <= {TARGET_BREAKAWAY[0]:g} N (x, y, every direction), <= "
                  f"{TARGET_BREAKAWAY[2]:g} N m (yaw); step <= {TARGET_STEP:g} N; tap RMS <= {TARGET_RMS:g} N; "
                  f"creep and rest travel < {1e3 * TARGET_CREEP:g} mm; released < {1e3 * TARGET_RELEASED_SPEED:g} "
                  f"mm/s; rest RMS <= {TARGET_RMS:g} N. Ramps {RAMP_RATE[0]:g} N/s, yaw {RAMP_RATE[2]:g} N m/s.")
    results["aid_planar"] = [measure_row(label, ControllerConfig(standstill=aids[stiffness], planar_friction=True),
                                         stiffness, friction)
                             for label, stiffness, friction in plants() if stiffness == 1e5 and friction is not None]
    console.print(table_of("Push from rest, with the standstill aid and the felt friction along the motion "
                           "(planar_friction: the shares of x and y follow the push's direction, S5)",
                           results["aid_planar"]))
    results["loads"] = [loaded_row(load, ratio) for ratio in DAMPING_RATIO_RANGE for load in LOADS]
    console.print(loads_table(results["loads"]))
    results["loads_planar"] = [loaded_row(load, ratio, planar=True) for ratio in DAMPING_RATIO_RANGE for load in LOADS]
    console.print(loads_table(results["loads_planar"], ", the felt friction along the motion (S5)"))
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("the map: the aid identified on each base",
                            total=len(MAP_RATIOS) * len(MAP_STIFFNESSES) * len(MAP_RESOLUTIONS))
        maps = [breakaway_map(damping_ratio=ratio, progress=lambda: bar.advance(task)) for ratio in MAP_RATIOS]
    for m in maps:
        table, visible, covered = map_table(m)
        console.print(table)
        console.print(f"worst start with the aid less today's: {visible:+.3f} N where the push is visible "
                      f"{verdict(visible, 1e-9, False)} (never worse); {covered:.3f} N in size where it is hidden")
        moved = float(np.max(m.aid_moved - m.today_moved))
        console.print(f"worst push at 5 mm with the aid less today's: {moved:+.3f} N over the map "
                      f"{verdict(moved, 1e-9, False)} (never worse)")
        if map_path is not None:
            path = map_path.with_name(f"{map_path.stem}_zeta_{m.damping_ratio:g}{map_path.suffix}")
            map_figure(m, REAL.x.coulomb).savefig(path, dpi=120)
            console.print(f"wrote {path}")
    results["map"] = [{"damping_ratio": m.damping_ratio, "stiffness": list(m.stiffnesses),
                       "resolution": list(m.resolutions), "today": m.today.tolist(), "aid": m.aid.tolist(),
                       "today_moved": m.today_moved.tolist(), "aid_moved": m.aid_moved.tolist(),
                       "hidden": m.hidden.tolist()} for m in maps]
    felt = felt_ratios(aids[1e5])
    for label, ratios in felt.items():
        console.print(f"felt x with the aid / without ({label}): " + ", ".join(
            f"{k} {v:.5f} {verdict(abs(v - 1.0), TARGET_FELT, False)}" for k, v in ratios.items()))
    console.print(f"wall time {time.perf_counter() - t0:.1f} s")
    if json_path is not None:
        json_path.write_text(json.dumps({"identified": {f"{k:g}": {"stiffness": tuple(a.stiffness),
                                                                   "breakaway": tuple(a.breakaway)}
                                                        for k, a in aids.items()},
                                         **results, "felt_ratio_x": felt}, indent=2))
        console.print(f"wrote {json_path}")


if __name__ == "__main__":
    typer.run(main)
