"""Beyond the thesis: slopes. Gravity compensated from an IMU, held at rest, braked on a fault.

The thesis's conclusion (Section X): gravity is not in the observer's model, so on a
ramp it is "treated as an external user input". The section shows that behaviour
of the thesis's controller, then the default controller with slope compensation
(docs/theory.md, "Gravity on a slope") on the same base: a walk over a level to
4.8 deg kink, a hold on 6 deg and an IMU fault on 6 deg. The Table I base, the
seeded ICM-42688-P calibrated for 1 s on the level, the default encoders.
"""

from __future__ import annotations

import math

import numpy as np

from ..control import ControllerConfig
from ..params import TABLE_I
from ..plant.floor import Floor
from ..plant.imu import Imu
from ..sim.incline import level_calibrated, ramp_crossing, simulate_on_floor
from ..sim.operator import Operator, piecewise
from .section import Bound, Row, Section
from .timeseries import incline_figure

RAMP = math.radians(4.8)  # 1:12, the steepest ramp most building codes allow
STEEP = math.radians(6.0)
KINK = 1.5  # m along the descent where the level floor turns into the ramp
IMU = Imu(seed=3)


def crossing_floor() -> Floor:
    """Level until 1.5 m, 4.8 deg from 1.51 m on: a kink, the harshest transition."""
    return Floor(profile=((0.0, 0.0), (KINK, 0.0), (KINK + 0.01, RAMP), (100.0, RAMP)))


def _crossing_rows(run) -> list[Row]:
    crossing = ramp_crossing(run, RAMP)
    reached, worst, step = crossing.settled, math.degrees(crossing.worst_error), crossing.largest_step
    return [
        Row("beyond", "walk over a level -> 4.8 deg kink: the slope estimate within 0.5 deg after [s]", "-",
            f"{reached:.3f} s", Bound(reached, "<=", 0.5, "s")),
        Row("beyond", "slope estimate's largest error from 0.5 s after the kink [deg]", "-", f"{worst:.3f} deg",
            Bound(worst, "<=", 0.5, "deg")),
        Row("beyond", "largest step of the commanded force in one period within 1 s of the kink [N]", "-",
            f"{step:.2f} N", Bound(step, "<=", 20.0, "N")),
    ]


def slopes_section() -> Section:
    real = TABLE_I.value
    walk = Operator(target_velocity=piecewise("x", [0.0, 1.0], [0.0, 0.5]))
    compensated = ControllerConfig(slope=level_calibrated(IMU))
    crossing = simulate_on_floor(real, walk, 8.0, crossing_floor(), compensated, imu=IMU)
    thesis = simulate_on_floor(real, Operator(), 4.0, Floor(RAMP), ControllerConfig(), imu=IMU)
    hold = simulate_on_floor(real, Operator(), 10.0, Floor(STEEP, downhill=math.radians(135)), compensated, imu=IMU)
    fault = simulate_on_floor(real, Operator(), 2.0, Floor(STEEP), compensated, imu=IMU, fault=("imu_nan", 1.0))
    travel = float(np.hypot(*(thesis.response.world_pose[-1, :2])))
    drift = float(np.hypot(*(hold.response.world_pose[-1, :2] - hold.response.world_pose[0, :2])))
    rows = [
        Row("Section X", "thesis's controller, at rest on 4.8 deg, no push: travel in 4 s [m]",
            "gravity treated as a push", f"{travel:.2f} m (runs downhill, aided)", Bound(travel, ">", 1.0, "m")),
        Row("beyond", "compensated, at rest on 6 deg (descent at 135 deg), 10 s: drift [m]", "-",
            f"{drift:.2e} m", Bound(drift, "<", 0.01, "m")),
        Row("beyond", "IMU reading NaN at rest on 6 deg: rolled until braked [m]", "-",
            f"{fault.rolled * 100:.3f} cm, {'braked' if fault.braked[-1] else 'not braked'} "
            f"({fault.response.reason})", Bound(fault.rolled if fault.braked[-1] else math.inf, "<", 0.05, "m")),
        *_crossing_rows(crossing),
    ]
    figures = {"slope_ramp_crossing.png": incline_figure(
        crossing, "walked at 0.5 m/s over a level -> 4.8 deg kink, gravity compensated")}
    captions = {"slope_ramp_crossing.png": "The floor's slope under the base and the controller's estimate "
                                           "(top); the planar speed (middle); along the descent, the true "
                                           "gravity, what the motors held against it (the nominal 33 kg's "
                                           "share), the person's push and the estimated push (bottom). "
                                           "At the kink the hand holds the base back (the dip of its push) "
                                           "while the estimate takes up the ramp, within 0.5 deg in 0.25 s."}
    r = crossing.response
    data = {"slope_ramp_crossing.npz": {
        "time_s": r.timepts, "slope_rad": crossing.slope, "slope_estimate_rad": crossing.slope_estimate,
        "speed_x_m_per_s": r.velocity[:, 0], "push_x_N": r.push[:, 0], "gravity_x_N": crossing.gravity[:, 0],
        "gravity_held_x_N": crossing.gravity_hat[:, 0], "push_estimate_x_N": r.f_ext_hat[:, 0]}}
    notes = ["The controller with slope compensation reads the IMU every period; gravity's estimated wrench, the "
             "nominal mass times the estimated in-plane gravity, is a known input of the observer and is held "
             "against by the motors, so the person feels the level's dynamics (docs/theory.md, 'Gravity on a "
             "slope'). A person walks the base at 0.5 m/s; the ramp starts 1.5 m along the descent.",
             "The motors hold the nominal mass's share of gravity: with Table III's 33 kg of the real 36.5 the "
             "rest, 2.9 N on 4.8 deg, is felt as a push downhill, far below the base's friction.",
             "On a slope steeper than 1 deg the safe state is braked: the brake model (spring-applied, 50 ms to "
             "engage, tyre grip 0.6) holds the base."]
    return Section("Beyond the thesis: slopes", rows, figures, notes, data, captions)


__all__ = ["crossing_floor", "slopes_section"]
