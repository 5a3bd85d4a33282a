"""Benchmark: the base on a slope, with gravity compensation, the brake and faults.

One command, ``python benchmarks/slopes.py`` (``--quick`` for 10 s holds instead of
60 s; ``--json PATH`` to write the numbers). The simulated base is the decoupled
plant of eq. (1) with Table I's parameters (with a load: the load model of
``ropod.sim.base``, friction and damping growing with the normal force) on a
floor (``ropod.plant.floor``), with the TDK ICM-42688-P IMU (seeded offsets,
noise, bias walk; calibrated for 1 s at rest on the level) and the default
encoders, in ``ropod.sim.incline.simulate_on_floor``. The controller is the
default one, ``ControllerConfig(slope=...)`` (Table III nominal, or the loaded
masses as quick ID gives them; safety features on). Figures, each beside its
target, verdict computed:

(1) hold: at rest on 6 deg, descent in 8 directions, loads 0-250 kg, 60 s:
    the drift. Target < 1 cm held by the motors; < 2 cm where the wheels
    cannot hold and the base brakes.
(2) faults on 6 deg (IMU NaN, frozen, saturated, lost; encoder NaN; stale
    samples), at rest: the distance rolled from the fault until the brake holds
    the base at rest, target < 5 cm, braked; and walked downhill at 0.5 m/s by a
    hand that keeps walking: reported (50 ms of brake engagement at 0.5 m/s are
    2.5 cm alone, the braked tyres then stop the base against the hand).
(3) felt mass and damping (Section VIII walk, 0.1-0.7 m/s at 0.3 m/s^2, x) down,
    up and across a 4.8 deg ramp against the level: target within 5 %.
(4) a walk at 0.5 m/s over a level -> 4.8 deg kink: the slope estimate's
    largest error from 0.5 s after the kink (target 0.5 deg), the time to
    within 0.5 deg (target 0.5 s), and the largest change of the commanded
    force in one period around the kink (target <= 20 N; the same walk on the
    level for reference).

The benchmark reports; it does not gate: the exit code is 0 unless it crashes.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from ropod.analysis.felt import fit_felt_run
from ropod.control import ControllerConfig
from ropod.params import STANDARD_GRAVITY, TABLE_I, TABLE_III
from ropod.plant.floor import Floor
from ropod.plant.imu import Imu
from ropod.sim.base import LoadModel, loaded
from ropod.report.slopes import crossing_floor
from ropod.sim.incline import FAULTS, largest_force_step, level_calibrated, ramp_crossing, simulate_on_floor
from ropod.sim.operator import Operator, piecewise

G = STANDARD_GRAVITY
STEEP = math.radians(6.0)
RAMP = math.radians(4.8)
IMU = Imu(seed=3)
LOADS = (0.0, 100.0, 150.0, 250.0)
WALK_TIMES = [0.0, 1.0, 3.0, 5.0, 7.0, 9.0]
WALK_SPEEDS = [0.0, 0.1, 0.1, 0.7, 0.7, 0.1]


def _config(nominal=TABLE_III, safety=True) -> ControllerConfig:
    config = ControllerConfig(nominal=nominal, slope=level_calibrated(IMU))
    return config if safety else config.without_safety()


def _drift(run) -> float:
    pose = run.response.world_pose
    return float(np.hypot(*(pose[-1, :2] - pose[0, :2])))


def hold(duration: float) -> list[dict]:
    rows = []
    for load in LOADS:
        real, friction = loaded(TABLE_I.value, load=LoadModel(load))
        config = _config(nominal=real)
        worst, braked = 0.0, 0
        for k in range(8):
            run = simulate_on_floor(real, Operator(), duration, Floor(STEEP, downhill=k * math.pi / 4), config,
                                    friction=friction, imu=IMU)
            worst = max(worst, _drift(run))
            braked += bool(run.braked[-1])
        target = 0.02 if braked else 0.01
        rows.append({"load_kg": load, "gravity_N": (TABLE_I.value.x.mass + load) * G * math.sin(STEEP),
                     "worst_drift_m": worst, "braked_directions": braked, "target_m": target,
                     "met": worst < target})
    return rows


def faults() -> list[dict]:
    rows = []
    config = _config()
    downhill_walk = Operator(target_velocity=piecewise("x", [0.0, 1.0], [0.0, 0.5]))
    for moving, hand in ((False, Operator()), (True, downhill_walk)):
        for kind in FAULTS:
            run = simulate_on_floor(TABLE_I.value, hand, 4.0, Floor(STEEP), config, imu=IMU, fault=(kind, 2.0))
            at_rest = float(np.abs(run.response.velocity[-1, :2]).max())
            met = bool(run.braked[-1]) and at_rest == 0.0 and (moving or run.rolled < 0.05)
            rows.append({"fault": kind, "walked_m_per_s": 0.5 if moving else 0.0, "reason": run.response.reason,
                         "rolled_m": run.rolled, "braked": bool(run.braked[-1]), "speed_at_end": at_rest,
                         "met": met})
    return rows


def _felt(run, extra: float) -> np.ndarray:
    r = run.response
    fit = fit_felt_run(r.timepts, r.velocity, r.push + [extra, 0.0, 0.0], "x", breaks=WALK_TIMES)
    return np.array([fit.mass, fit.damping, fit.coulomb])


def felt() -> list[dict]:
    hand = Operator(target_velocity=piecewise("x", WALK_TIMES, WALK_SPEEDS))
    config = _config(safety=False)
    level = _felt(simulate_on_floor(TABLE_I.value, hand, 9.0, Floor(), config, imu=IMU), 0.0)
    residual = (TABLE_I.value.x.mass - TABLE_III.x.mass) * G * math.sin(RAMP)
    rows = [{"walk": "level", "mass_kg": level[0], "damping_N_s_per_m": level[1], "met": True}]
    for name, downhill, heading in (("down 4.8 deg", 0.0, 0.0), ("up 4.8 deg", 0.0, math.pi),
                                    ("across 4.8 deg", math.pi / 2, 0.0)):
        run = simulate_on_floor(TABLE_I.value, hand, 9.0, Floor(RAMP, downhill=downhill), config, heading=heading,
                                imu=IMU)
        # the unheld share of gravity along the walk (x), felt as a push: counted with the hand's
        f = _felt(run, residual * math.cos(downhill - heading))
        dm, dd = f[0] / level[0] - 1.0, f[1] / level[1] - 1.0
        rows.append({"walk": name, "mass_kg": f[0], "damping_N_s_per_m": f[1], "mass_vs_level": dm,
                     "damping_vs_level": dd, "met": abs(dm) <= 0.05 and abs(dd) <= 0.05})
    return rows


def transition() -> dict:
    # level until 1.5 m along the descent, 4.8 deg from 1.51 m: a kink, the worst transition
    hand = Operator(target_velocity=piecewise("x", [0.0, 1.0], [0.0, 0.5]))
    config = _config()
    run = simulate_on_floor(TABLE_I.value, hand, 8.0, crossing_floor(), config, imu=IMU)
    level = simulate_on_floor(TABLE_I.value, hand, 8.0, Floor(), config, imu=IMU)
    crossing = ramp_crossing(run, RAMP)
    out = {"entered_s": crossing.entered, "estimate_within_half_deg_after_s": crossing.settled,
           "worst_error_after_0_5_s_deg": math.degrees(crossing.worst_error),
           "largest_force_step_N": crossing.largest_step,
           "largest_force_step_level_N": largest_force_step(level.response.timepts, level.response.force, crossing.entered)}
    reached = crossing.settled
    out["met"] = (reached <= 0.5 and out["worst_error_after_0_5_s_deg"] <= 0.5
                  and out["largest_force_step_N"] <= 20.0)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10 s holds instead of 60 s")
    parser.add_argument("--json", type=Path, help="write the numbers here")
    args = parser.parse_args(argv)
    results = {"hold": hold(10.0 if args.quick else 60.0), "faults": faults(), "felt": felt(),
               "transition": transition()}
    print(f"(1) hold at rest on 6 deg, 8 descent directions, {'10' if args.quick else '60'} s")
    for r in results["hold"]:
        print(f"  load {r['load_kg']:5.0f} kg  gravity {r['gravity_N']:6.1f} N  worst drift "
              f"{100 * r['worst_drift_m']:.4f} cm  braked in {r['braked_directions']}/8  "
              f"target < {100 * r['target_m']:.0f} cm  {'met' if r['met'] else 'NOT MET'}")
    print("(2) faults on 6 deg: rolled until braked at rest (target < 5 cm from rest; walked: reported)")
    for r in results["faults"]:
        verdict = ("met" if r["met"] else "NOT MET") if not r["walked_m_per_s"] else (
            "braked at rest" if r["met"] else "NOT braked at rest")
        print(f"  {r['fault']:13s} walked {r['walked_m_per_s']:.1f} m/s  rolled {100 * r['rolled_m']:.3f} cm  "
              f"braked {r['braked']}  ({r['reason']})  {verdict}")
    print("(3) felt along x on a 4.8 deg ramp against the level (target within 5 %)")
    for r in results["felt"]:
        rel = "" if r["walk"] == "level" else (f"  mass {100 * r['mass_vs_level']:+.2f} %  damping "
                                               f"{100 * r['damping_vs_level']:+.2f} %  "
                                               f"{'met' if r['met'] else 'NOT MET'}")
        print(f"  {r['walk']:15s} M_e {r['mass_kg']:.3f} kg  D_e {r['damping_N_s_per_m']:.3f} N s/m{rel}")
    tr = results["transition"]
    print("(4) walked at 0.5 m/s over a level -> 4.8 deg kink")
    print(f"  estimate within 0.5 deg {tr['estimate_within_half_deg_after_s']:.3f} s after the kink (target 0.5 s); "
          f"worst error from 0.5 s on {tr['worst_error_after_0_5_s_deg']:.3f} deg (target 0.5)")
    print(f"  largest commanded-force step within 1 s of the kink {tr['largest_force_step_N']:.2f} N "
          f"(level walk: {tr['largest_force_step_level_N']:.2f} N; target <= 20 N)  "
          f"{'met' if tr['met'] else 'NOT MET'}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
