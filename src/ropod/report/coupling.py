"""Section VIII's three-axis problem on a base with real wheels, and its fix (issue 6).

Side by side: the decoupled controller (Tables III/IV, per axis) and the fixed
controller (the same law with the per-wheel nominal W1/W2 identified on the
base, :func:`ropod.identify.wheels.fixed_config`): trajectories on the
reproduction case, the seeded 100-base sweep (pushes in all directions and
twists), and the felt parameters on even wheels. No new physics here.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from ..analysis.coupling import (
    CONFIGURATIONS,
    CONTROLLERS,
    LOADS,
    ROTATION_PER_METRE_BOUND,
    YAW_RATE_UNSTABLE,
    coupled_base,
    coupling_config,
    felt_on_base,
    run,
    sweep,
    translational_push,
)
from ..analysis.felt import expected_felt
from ..identify.wheels import fixed_config, identified_nominal
from ..params import AXES, TABLE_I, TABLE_III, TABLE_IV
from .section import Check, Section

UNEVEN = (1.3, 1.0, 1.0)  # the front wheel 30 % stickier
SWEEP_BASES = 100  # the acceptance: >= 100 seeded bases
SWEEP_SEED = 0
LABEL = {"xyphi": "x, y, phi compliant", "xy": "x, y compliant"}
CONTROLLER_LABEL = {"decoupled": "decoupled", "wheel": "fixed (per-wheel)"}


def _counts(result, controller, safety, load) -> str:
    f = result.failures("xyphi", safety, controller, load)
    return f"{f['ok']} ok, {f['unstable']} unstable, {f['not at rest']} not at rest, {f['rotation']} rotation"


def coupling_section() -> Section:
    base = coupled_base(UNEVEN)
    push = translational_push(0.0)
    nominal = identified_nominal(base)
    runs = {("decoupled", c, s): run(base, push, c, safety=s) for c in CONFIGURATIONS for s in (False, True)}
    for s in (False, True):
        runs[("wheel", "xyphi", s)] = run(base, push, "xyphi", safety=s, wheel_nominal=nominal)
    swept = sweep(SWEEP_BASES, seed=SWEEP_SEED, configurations=("xyphi",), controllers=CONTROLLERS,
                  loads=LOADS, nominal_for=identified_nominal)

    # --- figure 1: the reproduction case, both controllers --------------------------
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax_xy, ax_rate = fig.subplots(1, 2)
    for (k, c, s), (r, _m) in runs.items():
        style = "-" if s else "--"
        colour = "black" if k == "wheel" else None
        label = f"{CONTROLLER_LABEL[k]}, {LABEL[c]}, safety {'on' if s else 'off'}"
        ax_xy.plot(r.world_pose[:, 0], r.world_pose[:, 1], style, color=colour, label=label)
        ax_rate.plot(r.timepts, r.velocity[:, 2], style, color=colour, label=label)
    ax_xy.set_xlabel("world X [m]")
    ax_xy.set_ylabel("world Y [m]")
    ax_xy.set_title("path under a pure x push, front wheel 30 % stickier")
    ax_xy.axis("equal")
    ax_rate.axhline(YAW_RATE_UNSTABLE, color="gray", lw=0.8, ls=":")
    ax_rate.axhline(-YAW_RATE_UNSTABLE, color="gray", lw=0.8, ls=":")
    ax_rate.set_xlabel("time [s]")
    ax_rate.set_ylabel("yaw rate [rad/s]")
    ax_rate.legend(fontsize=6)
    for ax in (ax_xy, ax_rate):
        ax.grid(True, alpha=0.3)

    # --- figure 2: the sweep, per base ---------------------------------------------
    fig_sweep = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax_rot, ax_peak = fig_sweep.subplots(1, 2)
    for k, marker in (("decoupled", "x"), ("wheel", "o")):
        for s, fill in ((False, "none"), (True, None)):
            pushes = swept.metrics[(k, "xyphi", s, "push")]
            twists = swept.metrics[(k, "xyphi", s, "twist")]
            label = f"{CONTROLLER_LABEL[k]}, safety {'on' if s else 'off'}"
            kw = dict(marker=marker, ls="none", ms=4, label=label)
            if fill is not None and marker == "o":
                kw["mfc"] = fill
            ax_rot.plot(np.degrees(swept.direction), [max(m.rotation_per_metre, 1e-4) for m in pushes], **kw)
            ax_peak.plot(np.arange(len(twists)), [m.max_yaw_rate for m in twists], **kw)
    ax_rot.axhline(ROTATION_PER_METRE_BOUND, color="gray", lw=0.8, ls=":")
    ax_rot.set_yscale("log")
    ax_rot.set_xlabel("push direction in the body frame [deg]")
    ax_rot.set_ylabel("|rotation| per metre pushed [rad/m] (1e-4 floor)")
    ax_rot.set_title(f"{SWEEP_BASES} bases, wheels +-30 %: translational pushes")
    ax_peak.axhline(YAW_RATE_UNSTABLE, color="gray", lw=0.8, ls=":")
    ax_peak.set_xlabel("base")
    ax_peak.set_ylabel("peak |yaw rate| [rad/s]")
    ax_peak.set_title("twists (1 N m after 12 N m for 0.05 s)")
    ax_peak.legend(fontsize=7)
    for ax in (ax_rot, ax_peak):
        ax.grid(True, alpha=0.3)

    # --- felt parameters on even wheels ----------------------------------------------
    even = coupled_base()
    even_fixed = fixed_config(even, safety=False)
    even_decoupled = coupling_config("xyphi", safety=False)
    felt = {"wheel": felt_on_base(even, even_fixed), "decoupled": felt_on_base(even, even_decoupled)}

    all3, xy = runs[("decoupled", "xyphi", False)][1], runs[("decoupled", "xy", False)][1]
    all3_safe, xy_safe = runs[("decoupled", "xyphi", True)][1], runs[("decoupled", "xy", True)][1]
    fixed_raw, fixed_safe = runs[("wheel", "xyphi", False)][1], runs[("wheel", "xyphi", True)][1]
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
    for s, m in ((False, fixed_raw), (True, fixed_safe)):
        checks.append(Check(
            "fix", f"per-wheel nominal, all three axes, same base, safety {'on' if s else 'off'}",
            "stable, at rest, straight",
            f"peak yaw rate {m.max_yaw_rate:.2g} rad/s, {m.rotation_per_metre:.2g} rad/m over "
            f"{m.path_length:.2f} m, {'at rest' if m.at_rest else 'not at rest'}",
            not m.unstable and m.at_rest and m.rotation_per_metre < ROTATION_PER_METRE_BOUND))
    for s in (False, True):
        for load in LOADS:
            fixed_ok = swept.failures("xyphi", s, "wheel", load)["ok"] == SWEEP_BASES
            extra = ""
            if load == "push":
                extra = f"; max {swept.max_rotation_per_metre('xyphi', s, 'wheel'):.3g} rad/m"
                fixed_ok = fixed_ok and swept.max_rotation_per_metre("xyphi", s, "wheel") < ROTATION_PER_METRE_BOUND
            checks.append(Check(
                "fix", f"{SWEEP_BASES} bases +-30 %, {load}{'es' if load == 'push' else 's'}, safety {'on' if s else 'off'}: fixed",
                f"all stable, at rest{', < %g rad/m' % ROTATION_PER_METRE_BOUND if load == 'push' else ''}",
                _counts(swept, "wheel", s, load) + extra, fixed_ok))
            checks.append(Check(
                "fix", "same sweep, decoupled (for comparison)", "-",
                _counts(swept, "decoupled", s, load)
                + (f"; max {swept.max_rotation_per_metre('xyphi', s, 'decoupled'):.3g} rad/m"
                   if load == "push" else ""), True))
    real_even = even.params_obj.equivalent_decoupled()
    for axis in AXES:
        f = felt["wheel"][axis]
        d = felt["decoupled"][axis]
        core = expected_felt(TABLE_I.value.axis(axis), TABLE_III.axis(axis), TABLE_IV.axis(axis))
        expected = expected_felt(real_even.axis(axis), even_fixed.nominal_axes.axis(axis), TABLE_IV.axis(axis))
        unit = ("kg", "N s/m", "N") if axis != "phi" else ("kg m^2", "N m s/rad", "N m")
        ok = (abs(f.mass.value - core.mass) <= 0.05 * core.mass
              and all(e.lower - 1e-3 * abs(v) <= v <= e.upper + 1e-3 * abs(v)
                      for e, v in ((f.damping, expected.damping), (f.coulomb, expected.coulomb))))
        checks.append(Check(
            "fix", f"felt {axis} on even wheels, fixed (decoupled)",
            f"mass {core.mass:.3g} {unit[0]} +-5 %, D, F_c as eq. (28)",
            f"{f.mass.value:.4g} ({d.mass.value:.4g}) {unit[0]}, {f.damping.value:.4g} ({d.damping.value:.3g}) "
            f"{unit[1]}, {f.coulomb.value:.4g} ({d.coulomb.value:.3g}) {unit[2]}; eq. (28): "
            f"{expected.damping:.4g}, {expected.coulomb:.4g}", ok))

    def per_base(controller, safety, load, name):
        return np.array([getattr(m, name) for m in swept.metrics[(controller, "xyphi", safety, load)]])

    data = {"unevenness": swept.unevenness, "push_direction_rad": swept.direction,
            "twist_sign": swept.twist_sign, "identified_coulomb_N": swept.identified}
    for k in CONTROLLERS:
        for s in (False, True):
            for load in LOADS:
                tag = f"{k}_{'safe' if s else 'raw'}_{load}"
                for name in ("rotation_per_metre", "max_yaw_rate", "path_length", "time_to_instability"):
                    data[f"{tag}_{name}"] = per_base(k, s, load, name)
                data[f"{tag}_at_rest"] = per_base(k, s, load, "at_rest")
    notes = [
        "Omni-wheel plant (ropod.plant.omni) with per-wheel friction fitted to Table I and scaled so "
        "every axis has at least Table I's friction; the decoupled controller of Tables III/IV. "
        "A person pushes 40 N for 0.2 s (breakaway), then 12 N along a fixed body direction for 2 s; "
        "a twist is 12 N m for 0.05 s, then 1 N m for 1 s.",
        "The fix: the same impedance law with the nominal friction and damping per wheel (W1), a "
        "wheel held at rest while the base translates compensated along its translational rim speed "
        "(W2), each wheel's levels identified on the base from encoders and commanded forces "
        "(ropod.identify.wheels, lower 95 % bounds). Why this design: docs/theory.md.",
        f"Yaw rate above {YAW_RATE_UNSTABLE:g} rad/s counts as unstable; rotation bound "
        f"{ROTATION_PER_METRE_BOUND:g} rad/m (below the 0.129 rad/m the uneven base turns without "
        "control, tests/test_omni.py).",
        f"Sweep: seed {SWEEP_SEED}, wheel factors uniform in [0.7, 1.3], push directions uniform; the "
        "same bases as tests/test_coupling.py.",
        "Felt parameters: the Section VIII protocol on the even omni base (3 speeds, 3 accelerations "
        "per axis), the fixed controller first, the decoupled one in brackets; eq. (28) with this "
        "base's per-axis equivalents and the fixed controller's per-axis nominal.",
    ]
    return Section("Three axes compliant on uneven omni wheels (Section VIII, issue 6)", checks,
                   {"coupling_three_axes.png": fig, "coupling_sweep.png": fig_sweep},
                   notes, {"coupling_sweep.npz": data})


__all__ = ["coupling_section"]
