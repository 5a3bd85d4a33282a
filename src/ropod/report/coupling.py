"""Section VIII's three-axis problem on a base with real wheels (issue 6): trajectories and metrics."""

from __future__ import annotations

from matplotlib.figure import Figure

from ..analysis.coupling import (
    CONFIGURATIONS,
    YAW_RATE_UNSTABLE,
    coupled_base,
    run,
    translational_push,
)
from .section import Check, Section

UNEVEN = (1.3, 1.0, 1.0)  # the front wheel 30 % stickier
LABEL = {"xyphi": "x, y, phi compliant", "xy": "x, y compliant"}


def coupling_section() -> Section:
    base = coupled_base(UNEVEN)
    push = translational_push(0.0)
    runs = {(c, s): run(base, push, c, safety=s) for c in CONFIGURATIONS for s in (False, True)}
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax_xy, ax_rate = fig.subplots(1, 2)
    for (c, s), (r, _m) in runs.items():
        style = "-" if s else "--"
        label = f"{LABEL[c]}, safety {'on' if s else 'off'}"
        ax_xy.plot(r.world_pose[:, 0], r.world_pose[:, 1], style, label=label)
        ax_rate.plot(r.timepts, r.velocity[:, 2], style, label=label)
    ax_xy.set_xlabel("world X [m]")
    ax_xy.set_ylabel("world Y [m]")
    ax_xy.set_title("path under a pure x push, front wheel 30 % stickier")
    ax_xy.axis("equal")
    ax_rate.axhline(YAW_RATE_UNSTABLE, color="gray", lw=0.8, ls=":")
    ax_rate.axhline(-YAW_RATE_UNSTABLE, color="gray", lw=0.8, ls=":")
    ax_rate.set_xlabel("time [s]")
    ax_rate.set_ylabel("yaw rate [rad/s]")
    ax_rate.legend(fontsize=7)
    for ax in (ax_xy, ax_rate):
        ax.grid(True, alpha=0.3)
    all3, xy = runs[("xyphi", False)][1], runs[("xy", False)][1]
    all3_safe, xy_safe = runs[("xyphi", True)][1], runs[("xy", True)][1]
    checks = [
        Check("Sec. VIII", "all three axes compliant, uneven wheels", "can become unstable",
              f"diverges at {all3.time_to_instability:.2f} s, yaw-rate growth {all3.growth_rate:.2g} /s, "
              f"{all3.rotation_per_metre:.2g} rad/m", all3.unstable),
        Check("Sec. VIII", "x, y compliant only, same base", "not present (stable)",
              f"bounded: peak yaw rate {xy.max_yaw_rate:.2g} rad/s, {xy.rotation_per_metre:.2g} rad/m; "
              f"{'comes to rest' if xy.at_rest else 'does not come to rest (finding, docs/theory.md)'}",
              not xy.unstable),
        Check("beyond", "all three axes with the safety features of Sec. IX", "-",
              f"{'diverges' if all3_safe.unstable else 'bounded'}: peak yaw rate "
              f"{all3_safe.max_yaw_rate:.2g} rad/s, "
              f"{'at rest' if all3_safe.at_rest else 'not at rest'}", not all3_safe.unstable),
        Check("beyond", "x, y only with the safety features", "-",
              f"peak yaw rate {xy_safe.max_yaw_rate:.2g} rad/s, "
              f"{'at rest' if xy_safe.at_rest else 'not at rest'}", not xy_safe.unstable),
    ]
    notes = [
        "Omni-wheel plant (ropod.plant.omni) with per-wheel friction fitted to Table I and scaled so "
        "every axis has at least Table I's friction; the decoupled controller of Tables III/IV. "
        "A person pushes 40 N for 0.2 s (breakaway), then 12 N along the body x axis for 2 s.",
        "The fix (a controller compliant on all three axes and stable on such bases) is open: issue 6.",
        f"Yaw rate above {YAW_RATE_UNSTABLE:g} rad/s counts as unstable; "
        f"rotation per metre of the uneven base without control: {0.129:.3g} rad/m (tests/test_omni.py).",
    ]
    return Section("Three axes compliant on uneven omni wheels (Section VIII, issue 6)", checks,
                   {"coupling_three_axes.png": fig}, notes)

