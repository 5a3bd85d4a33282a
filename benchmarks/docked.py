"""Benchmark: the omni base with a docked cart: the declared fixed axle and the online mass check.

One command, ``python benchmarks/docked.py`` (``--json PATH`` to write the numbers).
The plant is the contact plant (``ropod.plant.castor.ContactPlant``) with the Table I
omni-wheel base (``OmniWheels``: per-wheel friction fitted to Table I) and a cart
(``Cart``): two fixed wheels 0.5 m apart at ``axle`` m behind the base's centre, two
swivel castors 0.4 m ahead, the inertia of a 0.9 m x 0.6 m slab. The controller is
``ControllerConfig()`` with the pair's nominal (``pair_model``: its mass matrix
diagonal, the base's equivalent friction plus the cart's rolling), the default
encoders of the base (8192 counts a wheel turn). Figures, each beside its target,
verdict computed:

(1) force into the blocked direction: RMS of the sideways force the axle's tyres
    would carry under the controller's wrench alone (on the pair's true mass
    matrix), pushed along (40 N along x) and turned (60 N along y at the base's
    centre: the pair turns about the axle), 4 s each, the axle undeclared and
    declared; carts 20, 100, 300 kg, axle 0.3, 0.55, 0.8 m, the 300 kg cart's
    centre of mass 0.3 m behind and 5 cm aside. Target <= 1 N RMS declared.
(2) tyre slip: a 60 N push in eight directions at the base's centre, 4 s, declared:
    any fixed wheel at its grip. Target: none.
(3) felt mass along the fixed wheels: the Section VIII felt walk along x fitted
    (``fit_felt_run``), declared, carts 20-300 kg, for Table IV's desired (18 kg) and
    for the thesis's assistance ratio (``proportional_desired``: M_d = M_n 18/33), each
    with the default safety layer and without the sustain rule. Target within 5 % of
    the desired.
(4) undocking: twelve carts (three set, nine random, 20-300 kg) walked at 0.8 and
    -0.6 m/s, the cart lost at 2.5 s: the time to the fallback to the base's own model
    and the peak speed after. Targets <= 0.5 s, <= 1.25 m/s. And the same carts
    docked, walked at 0.8, -0.6, 0.5, -1.0 m/s: false fallbacks. Target none.

(5) the undeclared cart: the axle probe (``AxleProbe``) on the base's own model, no axle
    declared; twenty random carts (20-300 kg, axle 0.3-0.8 m, centre of mass up to 0.3 m
    behind), each walked by a person at 0.5 m/s in a random direction from 0.5 s: the time
    from the push's start to the axle found (target <= 2 s in 20 of 20), the line found
    against the cart's, the commanded-force step at the switch (the period before it to the
    two after; <= 5 N or no larger than the largest in the 0.3 s before it, the undeclared
    pair's own chatter) and the force into the axle from 0.5 s after it; and twenty walks of
    the base alone in random directions: false findings (target none), the least judged ratio
    and the longest run below the threshold (a finding at ``persist``).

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

from ropod.analysis.felt import felt_walk, felt_walk_least_duration, fit_felt_run
from ropod.control import ControllerConfig
from ropod.control.axle_probe import AxleProbe
from ropod.control.mass_check import MassCheck
from ropod.identify.procedures import proportional_desired
from ropod.params import TABLE_I, TABLE_IV, ParameterError
from ropod.plant.castor import OmniWheels
from ropod.plant.omni import fit_wheels
from ropod.sim.docked import pair_model, simulate_docked, slab_cart
from ropod.sim.operator import held_wrench, walk, walk_towards

BASE = OmniWheels()
OWN = fit_wheels(TABLE_I.value).equivalent  # the base's own model: the mass check's fallback
MASSES = (20.0, 100.0, 300.0)  # kg
FELT_MASSES = (20.0, 100.0, 200.0, 300.0)  # kg
AXLES = (0.3, 0.55, 0.8)       # m behind the base's centre
TARGET_HELD = 1.0              # N RMS
TARGET_FELT = 0.05             # relative
TARGET_LATENCY = 0.5           # s
TARGET_PEAK = 1.25             # m/s
UNDOCK = 2.5                   # s
WALKS = (0.8, -0.6, 0.5, -1.0)  # m/s, docked walks for false fallbacks
UNDOCK_WALKS = (0.8, -0.6)      # m/s
TARGET_FOUND = 2.0              # s from the push's start
TARGET_STEP = 5.0               # N, the switch's largest commanded-force step
PROBE_RUNS = 20                 # random carts, and walks without one
PROBE_SPEED = 0.5               # m/s, the person's walk
PUSH_START = 0.5                # s


def verdict(value: float, target: float) -> str:
    return "PASS" if value <= target else "FAIL"


def rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def axle_row(mass: float, axle: float) -> dict:
    c = slab_cart(mass, axle, (-0.3, 0.05) if mass >= 300.0 else (0.0, 0.0))
    nominal, declared = pair_model(BASE, c)
    row = {"mass_kg": mass, "axle_m": axle}
    for name, axle_ in (("undeclared", None), ("declared", declared)):
        config = ControllerConfig(nominal=nominal, axle=axle_)
        row[f"along_{name}_N"] = rms(simulate_docked(c, held_wrench((40.0, 0.0, 0.0)), 4.0, config).held)
        row[f"turned_{name}_N"] = rms(simulate_docked(c, held_wrench((0.0, 60.0, 0.0)), 4.0, config).held)
    config = ControllerConfig(nominal=nominal, axle=declared)
    row["slid_directions"] = sum(
        bool(simulate_docked(c, held_wrench((60.0 * math.cos(a), 60.0 * math.sin(a), 0.0)), 4.0, config).sliding.any())
        for a in np.arange(8) * math.pi / 4)
    return row


FELT_COLUMNS = ("table_iv", "table_iv_no_sustain", "proportional", "proportional_no_sustain")


def felt_row(mass: float) -> dict:
    """The felt mass along the wheels for Table IV's desired and for the thesis's assistance ratio
    (``proportional_desired``: M_d = M_n 18/33), each with the default safety layer and without
    the sustain rule; and those desired masses."""
    c = slab_cart(mass, 0.5)
    nominal, declared = pair_model(BASE, c)
    duration = felt_walk_least_duration("x")
    row = {"mass_kg": mass, "desired_table_iv_kg": TABLE_IV.x.mass,
           "desired_proportional_kg": proportional_desired(nominal).x.mass}
    for name in FELT_COLUMNS:
        desired = proportional_desired(nominal) if name.startswith("proportional") else TABLE_IV
        config = ControllerConfig(nominal=nominal, desired=desired, axle=declared,
                                  **({"sustain": None} if name.endswith("no_sustain") else {}))
        run = simulate_docked(c, felt_walk("x", duration), duration, config).response
        try:
            row[f"felt_mass_{name}_kg"] = fit_felt_run(run.timepts, run.velocity, run.push, "x").mass
        except ParameterError:  # the fit's damping or friction came out negative: no felt mass to read
            row[f"felt_mass_{name}_kg"] = math.nan
    return row


def undock_carts() -> list[tuple[float, float, tuple]]:
    rng = np.random.default_rng(7)
    return [(60.0, 0.3, (0.0, 0.0)), (180.0, 0.6, (-0.2, 0.03)), (300.0, 0.8, (-0.3, -0.05))] + [
        (float(rng.uniform(20, 300)), float(rng.uniform(0.3, 0.8)),
         (float(rng.uniform(-0.3, 0.1)), float(rng.uniform(-0.05, 0.05)))) for _ in range(9)]


def undock_rows(advance) -> tuple[list[dict], list[dict]]:
    undocks, falses = [], []
    for seed, (mass, axle, com) in enumerate(undock_carts()):
        c = slab_cart(mass, axle, com)
        nominal, declared = pair_model(BASE, c)
        config = ControllerConfig(nominal=nominal, axle=declared, mass_check=MassCheck(fallback=OWN))
        # eq. (20) on the base alone under the pair's model: what undocking does without the check
        felt_alone = OWN.x.mass - nominal.x.mass + TABLE_IV.x.mass
        for speed in UNDOCK_WALKS:
            run = simulate_docked(c, walk("x", speed, hold=4.0), 5.0, config, noise_counts=0.5, seed=seed, undock=UNDOCK)
            v = run.response.velocity
            after = run.response.timepts >= UNDOCK
            undocks.append({"mass_kg": mass, "axle_m": axle, "walk_m_s": speed, "felt_mass_alone_kg": felt_alone,
                            "latency_s": run.fallback_time - UNDOCK,
                            "peak_speed_m_s": float(np.hypot(v[after, 0], v[after, 1]).max())})
            advance()
        for speed in WALKS:
            run = simulate_docked(c, walk("x", speed, hold=3.0), 6.0, config, noise_counts=0.5, seed=seed)
            falses.append({"mass_kg": mass, "walk_m_s": speed, "fallback_s": run.fallback_time})
            advance()
    return undocks, falses


def probe_rows(advance, draw: int = 20) -> tuple[list[dict], list[dict]]:
    """(5) the axle probe on random carts and on the base alone."""
    config = ControllerConfig(nominal=OWN, axle_probe=AxleProbe())
    rng = np.random.default_rng(draw)
    carts, alone = [], []
    for seed in range(PROBE_RUNS):
        mass, axle = float(rng.uniform(20, 300)), float(rng.uniform(0.3, 0.8))
        com = (float(rng.uniform(-0.3, 0.0)), float(rng.uniform(-0.05, 0.05)))
        direction = float(rng.uniform(0.0, 2.0 * math.pi))
        run = simulate_docked(slab_cart(mass, axle, com), walk_towards(direction, PROBE_SPEED, PUSH_START), 3.5, config, noise_counts=0.5,
                              seed=seed)
        row = {"mass_kg": mass, "axle_m": axle, "com_m": com, "direction_deg": math.degrees(direction),
               "found_s": run.axle_time - PUSH_START, "centre_error_m": math.nan, "heading_error_rad": math.nan,
               "switch_step_N": math.nan, "chatter_before_N": math.nan, "held_after_N": math.nan,
               "held_undeclared_N": rms(run.held), "slid": bool(run.sliding.any())}
        if run.found_axle is not None:
            k = int(round(run.axle_time / config.dt))
            found = run.found_axle
            # the line's point nearest the base's centre, against the cart's axle line x = -axle
            row["centre_error_m"] = float(math.hypot(found.centre[0] + axle, found.centre[1]))
            row["heading_error_rad"] = float(abs(math.asin(math.sin(found.heading))))
            # the switch's own step (the wrench of the period before it to the two after), and the
            # largest step in the 0.3 s before it: the undeclared pair's own chatter, which heavy
            # carts have with or without the probe (their tyres against the drives)
            steps = np.abs(np.diff(run.response.force[:, :2], axis=0)).max(axis=1)
            row["switch_step_N"] = float(steps[k - 1:k + 1].max())
            row["chatter_before_N"] = float(steps[max(0, k - 300):k - 1].max())
            row["held_after_N"] = rms(run.held[k + 500:]) if k + 500 < len(run.held) else math.nan
        carts.append(row)
        advance()
    for seed in range(PROBE_RUNS):
        direction = float(rng.uniform(0.0, 2.0 * math.pi))
        run = simulate_docked(None, walk_towards(direction, PROBE_SPEED, PUSH_START), 3.5, config, noise_counts=0.5, seed=100 + seed)
        judged = run.probe_ratio[np.isfinite(run.probe_ratio)]
        alone.append({"direction_deg": math.degrees(direction), "found_s": run.axle_time,
                      "least_ratio": float(judged.min()) if judged.size else math.nan,
                      "judged_s": judged.size * config.dt, "longest_low_s": float(run.probe_run.max())})
        advance()
    return carts, alone


def main(json_path: Optional[Path] = typer.Option(None, "--json", help="write all numbers to this file")) -> None:
    if json_path is not None and not json_path.parent.is_dir():  # checked before the simulations
        raise typer.BadParameter(f"{json_path}: the folder {json_path.parent} does not exist", param_hint="--json")
    console = Console(width=160)
    t0 = time.perf_counter()
    grid = [(m, a) for m in MASSES for a in AXLES]
    with Progress(console=console, transient=True) as bar:
        task = bar.add_task("carts: pushed along, turned, 60 N in 8 directions", total=len(grid))
        axles = []
        for m, a in grid:
            axles.append(axle_row(m, a))
            bar.advance(task)
        task = bar.add_task("felt walks", total=len(FELT_MASSES))
        felt = []
        for m in FELT_MASSES:
            felt.append(felt_row(m))
            bar.advance(task)
        task = bar.add_task("undocking and docked walks", total=len(undock_carts()) * (len(WALKS) + len(UNDOCK_WALKS)))
        undocks, falses = undock_rows(lambda: bar.advance(task))
        task = bar.add_task("the axle probe: random carts and the base alone", total=2 * PROBE_RUNS)
        probed, alone = probe_rows(lambda: bar.advance(task))
    table = Table(title="Force into the blocked direction (N RMS, the axle's tyres under the drives' wrench)")
    for col in ("cart kg", "axle m", "along undeclared", "along declared", "turned undeclared", "turned declared",
                "60 N: directions slid"):
        table.add_column(col, justify="right")
    for r in axles:
        table.add_row(f"{r['mass_kg']:g}", f"{r['axle_m']:g}", f"{r['along_undeclared_N']:.2f}",
                      f"{r['along_declared_N']:.3f} {verdict(r['along_declared_N'], TARGET_HELD)}",
                      f"{r['turned_undeclared_N']:.2f}",
                      f"{r['turned_declared_N']:.3f} {verdict(r['turned_declared_N'], TARGET_HELD)}",
                      f"{r['slid_directions']} of 8 {verdict(r['slid_directions'], 0)}")
    console.print(table)
    table = Table(title="Felt mass along the fixed wheels (Section VIII felt walk): Table IV's 18 kg, and the "
                        "thesis's assistance ratio M_d = M_n 18/33")
    for col in ("cart kg", "Table IV", "Table IV, no sustain rule", "ratio 18/33 (desired)", "ratio, no sustain rule"):
        table.add_column(col, justify="right")
    for r in felt:
        cells = []
        for name in FELT_COLUMNS:
            m = r[f"felt_mass_{name}_kg"]
            desired = r["desired_proportional_kg" if name.startswith("proportional") else "desired_table_iv_kg"]
            error = m / desired - 1.0 if math.isfinite(m) else math.inf
            cells.append((f"{m:.2f} kg ({100 * error:+.1f} %) {verdict(abs(error), TARGET_FELT)}"
                          + (f" ({desired:.1f})" if name == "proportional" else "")) if math.isfinite(m)
                         else "no fit (negative damping) FAIL")
        table.add_row(f"{r['mass_kg']:g}", *cells)
    console.print(table)
    table = Table(title=f"Undocked at {UNDOCK:g} s mid-walk: the mass check's fallback to the base's own model")
    for col in ("cart kg", "axle m", "walk m/s", "alone: eq. (20) felt mass kg", "fallback after s", "peak m/s"):
        table.add_column(col, justify="right")
    for r in undocks:
        latency = r["latency_s"]
        table.add_row(f"{r['mass_kg']:.0f}", f"{r['axle_m']:.2f}", f"{r['walk_m_s']:g}",
                      f"{r['felt_mass_alone_kg']:.1f}",
                      f"{latency:.3f} {verdict(latency, TARGET_LATENCY)}" if math.isfinite(latency) else "none FAIL",
                      f"{r['peak_speed_m_s']:.2f} {verdict(r['peak_speed_m_s'], TARGET_PEAK)}")
    console.print(table)
    within = sum(math.isfinite(r["latency_s"]) and r["latency_s"] <= TARGET_LATENCY for r in undocks)
    false = [r for r in falses if math.isfinite(r["fallback_s"])]
    console.print(f"undocks with a fallback within {TARGET_LATENCY:g} s: {within} of {len(undocks)}; peak speed "
                  f"{max(r['peak_speed_m_s'] for r in undocks):.2f} m/s at most "
                  f"{verdict(max(r['peak_speed_m_s'] for r in undocks), TARGET_PEAK)}")
    console.print(f"false fallbacks docked: {len(false)} of {len(falses)} walks {verdict(len(false), 0)}"
                  + "".join(f"; {r['mass_kg']:.0f} kg at {r['walk_m_s']:g} m/s, at {r['fallback_s']:.2f} s"
                            for r in false))
    table = Table(title="Undeclared carts: the axle probe on the base's own model, walked at "
                        f"{PROBE_SPEED:g} m/s from {PUSH_START:g} s")
    for col in ("cart kg", "axle m", "walk deg", "found after s", "line error m", "heading error rad",
                "switch step N (chatter before)", "into the axle after N RMS", "undeclared, whole run N RMS"):
        table.add_column(col, justify="right")
    for r in probed:
        found = r["found_s"]
        table.add_row(f"{r['mass_kg']:.0f}", f"{r['axle_m']:.2f}", f"{r['direction_deg']:.0f}",
                      f"{found:.2f} {verdict(found, TARGET_FOUND)}" if math.isfinite(found) else "not found FAIL",
                      f"{r['centre_error_m']:.3f}", f"{r['heading_error_rad']:.3f}",
                      f"{r['switch_step_N']:.2f} ({r['chatter_before_N']:.2f}) "
                      f"{verdict(r['switch_step_N'], max(TARGET_STEP, r['chatter_before_N']))}"
                      if math.isfinite(r["switch_step_N"]) else "-",
                      f"{r['held_after_N']:.2f}", f"{r['held_undeclared_N']:.2f}")
    console.print(table)
    found = sum(math.isfinite(r["found_s"]) and r["found_s"] <= TARGET_FOUND for r in probed)
    false = [r for r in alone if math.isfinite(r["found_s"])]
    least = min((r["least_ratio"] for r in alone if math.isfinite(r["least_ratio"])), default=math.nan)
    probe = AxleProbe()
    console.print(f"undeclared carts found within {TARGET_FOUND:g} s of the push: {found} of {len(probed)} "
                  f"{verdict(len(probed) - found, 0)}; the base alone: {len(false)} false findings of {len(alone)} "
                  f"walks {verdict(len(false), 0)}, least judged ratio {least:.3f} (threshold {probe.ratio:g}), "
                  f"longest run below it {max(r['longest_low_s'] for r in alone):.3f} s (a finding at "
                  f"{probe.persist:g} s), {sum(r['judged_s'] == 0 for r in alone)} walks never judged (a wheel of "
                  f"the base at rest)")
    console.print(f"wall time {time.perf_counter() - t0:.1f} s")
    if json_path is not None:
        json_path.write_text(json.dumps({"axle": axles, "felt": felt, "undock": undocks, "docked_walks": falses,
                                         "probe_carts": probed, "probe_alone": alone},
                                        indent=2))
        console.print(f"wrote {json_path}")


if __name__ == "__main__":
    typer.run(main)
