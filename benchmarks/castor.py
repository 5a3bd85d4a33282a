"""Benchmark: the compliant controller on the smart-wheel castor base.

One command, ``python benchmarks/castor.py`` (``--starts N`` castor starts per axis and
``--bases N`` uneven bases, 100 each by default; ``--json PATH`` to write the numbers). The base is
``ropod.plant.castor.CastorBase()``: four drives (two 0.104 m wheels 0.0775 m apart, the
axle 0.01 m behind a free pivot) at the corners of a 0.5 m square, Table I's mass and
rolling friction shared by the eight wheels, wheel and pivot encoders of 8192 counts a
turn. The controller is ``ropod.analysis.castor.castor_config``: the impedance law on
Table IV's desired, the per-wheel nominal (W1) on the castor Jacobian at the pivot angles
read each period, the default safety layer. Figures, each beside its target, verdict
computed:

(1) felt dynamics: Section VIII's felt walk on x, y (default safety layer) and yaw (without
    the fades, as the thesis's Section VIII ran: the walk's 1.4 rad/s is beyond the yaw-rate
    fade), from ``--starts`` random sets of pivot angles each, fitted once the base moves
    (``felt_once_moving``). Target: mass and damping within 5 % of Table IV.
(2) direction change: a hand walking at 0.5 m/s turns its direction by 90 deg over 0.5, 1
    and 2 s; the felt-force deviation (the push less what the desired felt base needs for
    the motion it makes): peak, and the time after the turn until it stays below 2 N.
    Targets <= 15 N, <= 0.5 s.
(3) let go: ``--bases`` bases (100 by default) with each wheel's rolling friction 0.7-1.3 times the even one, a push
    in a random direction (80 N for 0.3 s to break the castors away, 12 N to 2.2 s, then
    none), from random castor angles and from castors along the push: at rest at the end,
    rotation per metre. Target at rest, <= 0.06 rad/m.
(4) internal force (the wheel forces that cancel in the body wrench, on the drives as they
    really are) and the largest wheel force, over the runs of (3). Targets <= 10 %, <= 103 N.
(5) the castors' breakaway: a push ramped at 20 N/s in a random direction from random castor
    angles, the push at which the base reaches 1 cm/s (the controller cannot help before the
    wheels turn; aligned castors break away at the wheels' summed rolling friction, 26.9 N).
(6) the cost of one controller update on the castor base (the pivots read, the wheel rows
    refreshed) against the omni base's default controller in the same run: p50, p99, ratio.
(7) per-drive identification (``ropod.identify.drives``, the power balance (I3) through the
    drive protocol, half a count of encoder noise) on ``--identify`` more uneven bases: each
    wheel's Coulomb level and each bearing's against the plant's, how many lower bounds are
    below the plant's value, the shared damping against the wheels' mean; then the let-go of
    (3) on each base with the identified nominal (lower bounds) against the plant's own
    friction, from random castor angles and from castors along the push.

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

from ropod.analysis.castor import (breakaway, castor_config, direction_change, felt_once_moving, internal_force,
                                   let_go, uneven_base)
from ropod.control.allocation import MAX_WHEEL_FORCE
from ropod.identify.drives import identify_drives_on
from ropod.params import TABLE_IV, ParameterError
from ropod.plant.castor import CastorBase
from ropod.sim.contact_base import ContactWheelBase

BASE = CastorBase()
SEED = 21
TARGET_FELT, TARGET_PEAK, TARGET_SETTLE = 0.05, 15.0, 0.5
TARGET_ROTATION, TARGET_INTERNAL = 0.06, 0.10
TURNS = (0.5, 1.0, 2.0)  # s
SPREAD = 0.3
RAMP = 20.0  # N/s


def verdict(value: float, target: float) -> str:
    return "PASS" if value <= target else "FAIL"


def felt_rows(starts: int, advance) -> list[dict]:
    rng = np.random.default_rng(SEED)
    rows = []
    for axis in ("x", "y", "phi"):
        config = castor_config(BASE, safety=axis != "phi")
        for _ in range(starts):
            angles = rng.uniform(-math.pi, math.pi, len(BASE.positions))
            try:
                felt, _ = felt_once_moving(BASE, axis, angles, config)
                row = {"axis": axis, "mass": felt.mass, "damping": felt.damping, "coulomb": felt.coulomb}
            except ParameterError:  # a negative term: no felt dynamics to read
                row = {"axis": axis, "mass": math.nan, "damping": math.nan, "coulomb": math.nan}
            rows.append({**row, "angles_rad": angles.tolist()})
            advance()
    return rows


def turn_rows(advance) -> list[dict]:
    rows = []
    for turn in TURNS:
        d = direction_change(BASE, castor_config(BASE), turn=turn)
        rows.append({"turn_s": turn, "peak_N": d.peak, "settle_s": d.settle, "steady_N": d.steady})
        advance()
    return rows


def let_go_rows(n_bases: int, advance) -> list[dict]:
    rng = np.random.default_rng(SEED + 1)
    rows = []
    for _ in range(n_bases):
        base = uneven_base(rng, SPREAD)
        config = castor_config(base)
        direction = float(rng.uniform(-math.pi, math.pi))
        angles = rng.uniform(-math.pi, math.pi, len(base.positions))
        for start, a in (("random", angles), ("along the push", np.full(len(base.positions), direction))):
            m, run = let_go(base, config, direction, a)
            internal = internal_force(run, base)
            internal = internal[np.isfinite(internal)]  # the samples with forces (none: the base never started)
            rows.append({"start": start, "at_rest": m.at_rest, "rotation_per_metre": m.rotation_per_metre,
                         "path_m": m.path_length, "internal_max": float(internal.max()) if internal.size else 0.0,
                         "wheel_force_max_N": float(np.abs(run.response.wheel_force).max())})
        advance()
    return rows


def identify_rows(n_bases: int, advance) -> list[dict]:
    rng = np.random.default_rng(SEED + 3)
    rows = []
    for k in range(n_bases):
        base = uneven_base(rng, SPREAD)
        t0 = time.perf_counter()
        found = identify_drives_on(ContactWheelBase(base, noise_counts=0.5, seed=k))
        wall = time.perf_counter() - t0
        coulomb = np.array([c for d in base.drives for c in d.coulomb])
        bearing = np.array([d.bearing_coulomb for d in base.drives])
        value = np.array([e.value for e in found.coulomb])
        lower = np.array([e.lower for e in found.coulomb])
        row = {"coulomb_error_max": float(np.max(np.abs(value / coulomb - 1.0))),
               "lower_below_true": int(np.sum(lower <= coulomb)), "wheels": len(coulomb),
               "bearing_error_max": float(np.max(np.abs(
                   np.array([e.value for e in found.bearing_coulomb]) / bearing - 1.0))),
               "damping_over_mean": found.damping[0].value / float(np.mean([c for d in base.drives
                                                                            for c in d.damping])),
               "residual_W": found.residual_std, "wall_s": wall}
        direction = float(rng.uniform(-math.pi, math.pi))
        angles = rng.uniform(-math.pi, math.pi, len(base.positions))
        for label, config in (("identified", castor_config(base, wheels=found.nominal())),
                              ("plant", castor_config(base))):
            for start, a in (("random", angles), ("along", np.full(len(base.positions), direction))):
                m, _ = let_go(base, config, direction, a)
                row[f"{label}_{start}_rotation_per_metre"] = m.rotation_per_metre
                row[f"{label}_{start}_at_rest"] = m.at_rest
        rows.append(row)
        advance()
    return rows


def breakaway_rows(starts: int, advance) -> list[float]:
    rng = np.random.default_rng(SEED + 2)
    out = []
    for _ in range(starts):
        direction = float(rng.uniform(-math.pi, math.pi))
        out.append(breakaway(BASE, direction, rng.uniform(-math.pi, math.pi, len(BASE.positions)), rate=RAMP))
        advance()
    return out


def update_cost(n: int = 20_000, warmup: int = 2_000) -> dict:
    """(6) one ``CompliantController.update`` on the castor base (its pivots read, the wheel rows
    refreshed) against the omni base's default controller, both on a recorded walk, timed call by
    call in this run (ns; p50, p99 and their ratio)."""
    from ropod.control import CompliantController, ControllerConfig
    from ropod.sim.docked import DockedBase
    from ropod.sim.operator import person_wrench, walk

    person = walk("x", 0.5, hold=30.0)
    base = DockedBase(None, BASE, angles=np.zeros(len(BASE.positions)))
    base.enable()
    recorder = CompliantController(castor_config(BASE))
    recorder.activate()
    t = np.arange(n + warmup) * 1e-3
    scripted, target = person.sample(t)
    hand, hand_state = person.kernel_params(), np.zeros(3)
    samples = []
    for k in range(len(t)):
        tk, position = base.read()
        samples.append((tk, position, base.pivots.copy()))
        person_wrench(hand, hand_state, scripted[k], target[k], base.plant.state[0].twist, 1e-3, True, base.push)
        base.write(recorder.update(tk, position, pivots=base.pivots))
    out = {}
    for name, controller, with_pivots in (("castor", CompliantController(castor_config(BASE)), True),
                                          ("omni", CompliantController(ControllerConfig()), False)):
        controller.activate()
        ns = np.empty(len(samples))
        clock = time.perf_counter_ns
        for k, (tk, position, pivots) in enumerate(samples):
            start = clock()
            controller.update(tk, position, pivots=pivots if with_pivots else None)
            ns[k] = clock() - start
        out[name] = np.percentile(ns[warmup:], [50, 99])
    return {"castor_p50_us": out["castor"][0] / 1e3, "castor_p99_us": out["castor"][1] / 1e3,
            "omni_p50_us": out["omni"][0] / 1e3, "omni_p99_us": out["omni"][1] / 1e3,
            "ratio_p50": out["castor"][0] / out["omni"][0], "ratio_p99": out["castor"][1] / out["omni"][1]}


def print_identified(console: Console, rows: list[dict]) -> None:
    table = Table(title=f"Per-drive identification (power balance, half a count of encoder noise) on {len(rows)} "
                        f"uneven bases; let go with its nominal (lower bounds) against the plant's own friction")
    for col in ("base", "Coulomb error max", "lower bound <= plant", "bearing error max", "damping / wheels' mean",
                "residual W", "rotation rad/m random: identified / plant", "along: identified / plant", "at rest"):
        table.add_column(col, justify="right")
    for k, r in enumerate(rows):
        rest = all(r[f"{a}_{b}_at_rest"] for a in ("identified", "plant") for b in ("random", "along"))
        along = r["identified_along_rotation_per_metre"]
        table.add_row(f"{k}", f"{100 * r['coulomb_error_max']:.2f} %", f"{r['lower_below_true']} of {r['wheels']}",
                      f"{100 * r['bearing_error_max']:.1f} %", f"{r['damping_over_mean']:.3f}", f"{r['residual_W']:.4f}",
                      f"{r['identified_random_rotation_per_metre']:.3f} / {r['plant_random_rotation_per_metre']:.3f}",
                      f"{along:.4f} {verdict(along, TARGET_ROTATION)} / {r['plant_along_rotation_per_metre']:.4f}",
                      "yes" if rest else "no")
    console.print(table)


def main(starts: int = typer.Option(100, "--starts", min=1, help="random castor starts per axis (felt walks)"),
         bases: int = typer.Option(100, "--bases", min=1, help="random uneven bases (let go)"),
         identify: int = typer.Option(5, "--identify", min=0,
                                      help="uneven bases identified per drive (about 45 s each)"),
         json_path: Optional[Path] = typer.Option(None, "--json", help="write all numbers to this file")) -> None:
    if json_path is not None and not json_path.parent.is_dir():  # checked before the simulations
        raise typer.BadParameter(f"{json_path}: the folder {json_path.parent} does not exist", param_hint="--json")
    console = Console(width=160)
    t0 = time.perf_counter()
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("felt walks", total=3 * starts)
        felt = felt_rows(starts, lambda: bar.advance(task))
        task = bar.add_task("direction changes", total=len(TURNS))
        turns = turn_rows(lambda: bar.advance(task))
        task = bar.add_task("let go on uneven bases", total=bases)
        letgo = let_go_rows(bases, lambda: bar.advance(task))
        task = bar.add_task("breakaway from random castors", total=min(starts, 20))
        breakaway = breakaway_rows(min(starts, 20), lambda: bar.advance(task))
        task = bar.add_task("per-drive identification", total=identify)
        identified = identify_rows(identify, lambda: bar.advance(task))
    table = Table(title=f"Felt dynamics from {starts} random castor starts per axis (Section VIII felt walk, fitted "
                        "once moving): range, and runs within 5 % of Table IV")
    for col in ("axis", "desired M, D, F_c", "mass", "within 5 %", "damping", "within 5 %", "Coulomb", "no fit"):
        table.add_column(col, justify="right")
    for axis in ("x", "y", "phi"):
        rows = [r for r in felt if r["axis"] == axis]
        d = TABLE_IV.axis(axis)
        fitted = [r for r in rows if math.isfinite(r["mass"])]
        cells = []
        for name, value in (("mass", d.mass), ("damping", d.damping)):
            x = np.array([r[name] for r in fitted])
            within = int(np.sum(np.abs(x / value - 1.0) <= TARGET_FELT))
            cells += [f"{x.min():.3g}..{x.max():.3g}" if len(x) else "-",
                      f"{within} of {len(rows)} {'PASS' if within == len(rows) else 'FAIL'}"]
        c = np.array([r["coulomb"] for r in fitted])
        table.add_row(axis, f"{d.mass:g}, {d.damping:g}, {d.coulomb:g}", *cells,
                      f"{c.min():.3g}..{c.max():.3g}" if len(c) else "-", f"{len(rows) - len(fitted)}")
    console.print(table)
    table = Table(title="Direction changed by 90 deg at 0.5 m/s: felt-force deviation |F - (M_d a + D_d v + F_c,d v/|v|)|")
    for col in ("turn s", "before the turn N", "peak N", "settled below 2 N after s"):
        table.add_column(col, justify="right")
    for r in turns:
        table.add_row(f"{r['turn_s']:g}", f"{r['steady_N']:.2f}", f"{r['peak_N']:.1f} {verdict(r['peak_N'], TARGET_PEAK)}",
                      f"{r['settle_s']:.2f} {verdict(r['settle_s'], TARGET_SETTLE)}")
    console.print(table)
    table = Table(title=f"Let go: {bases} bases, wheels 1 -+ {SPREAD:g} uneven, a random push direction")
    for col in ("castors from", "at rest", "rotation per metre rad/m (max, median)", "path m (min)",
                "internal force max", "wheel force max N"):
        table.add_column(col, justify="right")
    for start in ("random", "along the push"):
        rows = [r for r in letgo if r["start"] == start]
        rot = np.array([r["rotation_per_metre"] for r in rows])
        rest = sum(r["at_rest"] for r in rows)
        internal = max(r["internal_max"] for r in rows)
        force = max(r["wheel_force_max_N"] for r in rows)
        table.add_row(start, f"{rest} of {len(rows)} {'PASS' if rest == len(rows) else 'FAIL'}",
                      f"{np.nanmax(rot):.3f} {verdict(np.nanmax(rot), TARGET_ROTATION)}, {np.nanmedian(rot):.3f}",
                      f"{min(r['path_m'] for r in rows):.2f}",
                      f"{100 * internal:.2f} % {verdict(internal, TARGET_INTERNAL)}",
                      f"{force:.1f} {verdict(force, MAX_WHEEL_FORCE)}")
    console.print(table)
    cost = update_cost()
    console.print(f"one controller update on the castor base (pivots read, wheel rows refreshed): p50 "
                  f"{cost['castor_p50_us']:.2f} us, p99 {cost['castor_p99_us']:.2f} us; the omni base's default "
                  f"controller in the same run {cost['omni_p50_us']:.2f} / {cost['omni_p99_us']:.2f} us (ratio "
                  f"{cost['ratio_p50']:.2f} / {cost['ratio_p99']:.2f}); the 1 kHz period is 1000 us")
    b = np.array(breakaway)
    console.print(f"breakaway from random castor angles ({len(b)} pushes ramped at {RAMP:g} N/s): "
                  f"{b.min():.1f}..{b.max():.1f} N, median {np.median(b):.1f} N (castors along the push: 26.9 N)")
    if identified:
        print_identified(console, identified)
    console.print(f"wall time {time.perf_counter() - t0:.1f} s")
    if json_path is not None:
        json_path.write_text(json.dumps({"felt": felt, "direction_change": turns, "let_go": letgo,
                                         "breakaway_N": breakaway, "update_cost": cost, "identified": identified},
                                        indent=2))
        console.print(f"wrote {json_path}")


if __name__ == "__main__":
    typer.run(main)
