"""Figures 14 and 15: the safety features of Section IX, with their properties checked."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..control.controller import ControllerConfig
from ..params import TABLE_I
from ..sim import operator as op
from ..sim.closed_loop import Response, simulate
from .section import Check, Section

FADE = (0.75, 1.25)   # m/s, the experiment of Section IX-C
ACCEL_LIMIT = 0.5     # m/s^2, idem


def fig14_response() -> Response:
    """A person walks the robot up to about 1.3 m/s on x and back (aid fades 0.75 -> 1.25 m/s)."""
    hand = op.Operator(target_velocity=op.piecewise("x", [0.5, 4.0, 8.0, 12.0], [0.0, 1.3, 1.3, 0.0]))
    return simulate(TABLE_I.value, hand, 14.0, ControllerConfig(speed_fade=FADE, accel_limit=None))


def fig15_response() -> Response:
    """An abrupt strong push to 1 m/s, a quick slow-down to 0.7 m/s, then constant speed (0.5 m/s^2 limit)."""
    hand = op.Operator(target_velocity=op.piecewise("x", [0.5, 0.7, 1.5, 1.8, 8.0], [0.0, 1.0, 1.0, 0.7, 0.7]),
                       kp=(1500.0, 400.0, 8.0), max_force=(250.0, 150.0, 30.0))
    return simulate(TABLE_I.value, hand, 8.0, ControllerConfig(accel_limit=ACCEL_LIMIT, speed_fade=None))


def _figure(r: Response, title: str, second: str) -> Figure:
    fig = Figure(figsize=(7.0, 5.0), layout="constrained")
    ax_v, ax_f = fig.subplots(2, 1, sharex=True)
    ax_v.plot(r.timepts, r.velocity[:, 0], color="tab:blue")
    ax_v.set_ylabel("velocity x [m/s]")
    ax_v.set_title(title)
    ax_f.plot(r.timepts, r.force[:, 0], color="tab:red", label="aid applied")
    if second == "unlimited":
        ax_f.plot(r.timepts, r.force_unlimited[:, 0], color="tab:blue", alpha=0.7,
                  label="aid without the acceleration limit")
    else:
        for lim in FADE:
            ax_v.axhline(lim, color="gray", ls="--", lw=0.8)
        ax_f.plot(r.timepts, 20 * r.aid_factor[:, 0], color="gray", ls=":", label="aid factor x 20")
    ax_f.set_xlabel("time [s]")
    ax_f.set_ylabel("force x [N]")
    ax_f.legend(fontsize=8)
    for ax in (ax_v, ax_f):
        ax.grid(True, alpha=0.3)
    return fig


def safety_section() -> Section:
    checks = []
    r14 = fig14_response()
    v, f, alpha = r14.velocity[:, 0], r14.force[:, 0], r14.aid_factor[:, 0]
    rising = (np.arange(len(v)) < np.argmax(v)) & (v > 0.1)
    first_fade = v[rising][np.argmax(alpha[rising] < 1.0)]
    checks.append(Check("Fig. 14", "speed where the aid starts to fall [m/s]", "0.75 m/s",
                        f"{first_fade:.3f} m/s (controller's filtered speed lags the true one)",
                        abs(first_fade - FADE[0]) < 0.02))
    above = alpha == 0.0
    checks.append(Check("Fig. 14", "aid while faded out [N]", "zero above 1.25 m/s (peak speed "
                        f"{v.max():.2f} m/s)", f"max |aid| {np.abs(f[above]).max():.3g} N over "
                        f"{above.sum() / 1000:.1f} s", bool(above.any()) and np.all(f[above] == 0.0)))
    back = (~rising) & (v < FADE[1] - 0.02) & (v > FADE[0])
    checks.append(Check("Fig. 14", "aid returns below 1.25 m/s", "returns when the speed drops",
                        f"aid factor {alpha[back].min():.2f}-{alpha[back].max():.2f} between "
                        f"{FADE[0]} and {FADE[1] - 0.02} m/s on the way down", bool(np.all(alpha[back] > 0.0))))
    r15 = fig15_response()
    f, fu, t = r15.force[:, 0], r15.force_unlimited[:, 0], r15.timepts
    push = (t > 0.5) & (t < 1.0)
    after = (t > 1.5) & (t < 3.0)
    steady = t > 5.0
    gap = fu - f
    checks.append(Check("Fig. 15", "aid cut at the push [N]", "limited during the abrupt push",
                        f"up to {gap[push].max():.1f} N below the unlimited aid", gap[push].max() > 1.0))
    checks.append(Check("Fig. 15", "aid cut when decelerating [N]", "limited just after the peak",
                        f"up to {-gap[after].min():.1f} N above the unlimited aid", gap[after].min() < -0.1))
    rel = np.abs(gap[steady]).max() / np.abs(fu[steady]).min()
    checks.append(Check("Fig. 15", "steady motion: aid vs unlimited", "equal (< 1 %)",
                        f"{100 * rel:.3g} % max", rel < 0.01))
    figures = {"fig14_speed_fade.png": _figure(r14, "Fig. 14: aid fades between 0.75 and 1.25 m/s", "fade"),
               "fig15_acceleration_limit.png": _figure(r15, "Fig. 15: acceleration limit 0.5 m/s^2",
                                                       "unlimited")}
    notes = ["A simulated person (force-limited PI hand) replays the experiments of Section IX-C on "
             "the Table I robot with the Table III/IV controller; the 'unlimited' aid is computed in "
             "the same step from the unsaturated acceleration (same state), as the thesis's blue line.",
             "Fade: desired parameters moved linearly to the nominal ones by the half cosine of the "
             "planar speed, which makes the steady aid exactly alpha times the full aid (eq. 4)."]
    return Section("Safety features: Figures 14 and 15", checks, figures, notes)
