"""Section VIII's three-axis problem on a base with real wheels, and its fix.

Side by side: the decoupled controller (Tables III/IV, per axis) and the fixed
controller (the same law with the per-wheel nominal W1/W2 identified on the
base, :func:`ropod.identify.wheels.fixed_config`): trajectories on the
reproduction case, the seeded 100-base sweep (pushes in all directions and
twists), and the felt parameters on even wheels. No new physics here.
"""

from __future__ import annotations


import numpy as np
from matplotlib.figure import Figure

from ..analysis.coupling import (
    CONFIGURATIONS,
    CONTROLLERS,
    LOADS,
    REST_SPEED,
    REST_YAW_RATE,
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
from .section import AllOf, Between, Bound, Difference, Row, Section, Within

UNEVEN = (1.3, 1.0, 1.0)  # the front wheel 30 % stickier
SWEEP_BASES = 100  # the acceptance: >= 100 seeded bases
SWEEP_SEED = 0
RELEASE = 2.2          # s: translational_push's 12 N end (0.2 s start + 2 s)
SETTLE_AFTER = 3.0     # s after release by which the base should be at rest
REST_YAW = 0.02        # rad/s: at rest (with REST_SPEED for the planar speed)
PEAK_YAW = 1.0         # rad/s: a push the hand gives never turns the base faster than this
# Yaw hold the x, y-only configuration needs (docs/theory.md, "x, y compliant only"): the heading
# error at which a push along x at 0.8 m/s leaves the y friction deadband (0.01 m/s)
WALK_SPEED = 0.8                          # m/s, the 12 N push on the felt base
HEADING_ERROR = 0.01 / WALK_SPEED         # rad


def yaw_imbalance_torque(base) -> float:
    """Yaw torque (N m) of the wheels' friction while the base translates along x at WALK_SPEED
    without turning: -(J^T (c sgn(J nu) + D_b nu))_phi, nu = (WALK_SPEED, 0, 0)."""
    p = base.params_obj
    J = np.asarray(p.geometry.twist_to_rim)
    nu = np.array([WALK_SPEED, 0.0, 0.0])
    coulomb = np.array([w.coulomb for w in p.wheels])
    return float(-(J.T @ (coulomb * np.sign(J @ nu)) + p.body_damping @ nu)[2])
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
    # some runs nearly coincide (safety on: both decoupled configurations; the fixed controller
    # with and without safety): a marker per controller and configuration, filled with safety on,
    # each run's markers at its own offset
    markers = {("decoupled", "xyphi"): "o", ("decoupled", "xy"): "s", ("wheel", "xyphi"): "D"}
    for n, ((k, c, s), (r, _m)) in enumerate(runs.items()):
        colour = "black" if k == "wheel" else None
        kw = dict(ls="-" if s else "--", marker=markers[(k, c)], ms=4, mfc=None if s else "none",
                  markevery=(9 * n, 60), color=colour,
                  label=f"{CONTROLLER_LABEL[k]}, {LABEL[c]}, safety {'on' if s else 'off'}")
        ax_xy.plot(r.world_pose[:, 0], r.world_pose[:, 1], **kw)
        ax_rate.plot(r.timepts, r.velocity[:, 2], **kw)
    ax_xy.set_xlabel("world X [m]")
    ax_xy.set_ylabel("world Y [m]")
    ax_xy.set_title("path under a pure x push, front wheel 30 % stickier")
    ax_xy.axis("equal")
    ax_xy.legend(fontsize=6)
    ax_rate.axhline(YAW_RATE_UNSTABLE, color="gray", lw=0.8, ls=":",
                    label=f"+-{YAW_RATE_UNSTABLE:g} rad/s: counted unstable")
    ax_rate.axhline(-YAW_RATE_UNSTABLE, color="gray", lw=0.8, ls=":")
    ax_rate.axvline(RELEASE, color="black", lw=0.8, ls="-.", label=f"push released ({RELEASE:g} s)")
    ax_rate.axhline(PEAK_YAW, color="tab:purple", lw=0.8, ls=":", label=f"{PEAK_YAW:g} rad/s: let-go peak bound")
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
    ax_rot.axhline(ROTATION_PER_METRE_BOUND, color="gray", lw=0.8, ls=":",
                   label=f"bound {ROTATION_PER_METRE_BOUND:g} rad/m")
    ax_rot.set_yscale("log")
    ax_rot.set_xlabel("push direction in the body frame [deg]")
    ax_rot.set_ylabel("|rotation| per metre pushed [rad/m] (1e-4 floor)")
    ax_rot.set_title(f"{SWEEP_BASES} bases, wheels +-30 %: translational pushes")
    ax_peak.axhline(YAW_RATE_UNSTABLE, color="gray", lw=0.8, ls=":",
                    label=f"{YAW_RATE_UNSTABLE:g} rad/s: counted unstable")
    ax_rot.legend(fontsize=7)
    ax_peak.set_xlabel("base number [-]")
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

    def after_release(key, delay=SETTLE_AFTER):
        """Planar speed (m/s) and |yaw rate| (rad/s) ``delay`` s after the push is released
        (inf: at the end of the run)."""
        r = runs[key][0]
        k = min(int(np.searchsorted(r.timepts, RELEASE + delay)), len(r.timepts) - 1)
        return float(np.hypot(*r.velocity[k, :2])), float(abs(r.velocity[k, 2]))

    def let_go(key):
        speed, yaw = after_release(key)
        peak = runs[key][1].max_yaw_rate
        text = (f"{SETTLE_AFTER:g} s after release: {speed:.3g} m/s, {yaw:.3g} rad/s; peak yaw rate {peak:.3g} rad/s, "
                f"{runs[key][1].rotation_per_metre:.2g} rad/m")
        return text, AllOf((Bound(speed, "<", REST_SPEED, "m/s"), Bound(yaw, "<", REST_YAW, "rad/s"),
                            Bound(peak, "<=", PEAK_YAW, "rad/s")))

    torque = yaw_imbalance_torque(base)
    stiffness = abs(torque) / HEADING_ERROR
    rows = [
        Row("Sec. VIII", "all three axes compliant, uneven wheels: peak yaw rate [rad/s]", "can become unstable",
            f"diverges at {all3.time_to_instability:.2f} s, yaw-rate growth {all3.growth_rate:.2g} /s, "
            f"{all3.rotation_per_metre:.2g} rad/m", Bound(all3.max_yaw_rate, ">", YAW_RATE_UNSTABLE, "rad/s")),
        Row("Sec. VIII", "x, y compliant only, same base: rotation per metre pushed [rad/m]",
            "not present (stable; yaw position-controlled)",
            f"{xy.rotation_per_metre:.2g} rad/m, peak yaw rate {xy.max_yaw_rate:.2g} rad/s",
            Bound(xy.rotation_per_metre, "<", ROTATION_PER_METRE_BOUND, "rad/m"),
            Difference(f"ropod applies no torque on an axis that is not compliant, where the thesis holds the "
                       f"heading: the wheels' {abs(torque):.2f} N m imbalance turns the base, and a heading hold of "
                       f"at least {stiffness:.0f} N m/rad keeps it below 0.001 rad/m",
                       "x, y compliant only: the yaw axis needs a heading hold")),
    ]
    text, crit = let_go(("decoupled", "xy", False))
    rows.append(Row("Sec. VIII", "x, y compliant only, same base: let go, at rest", "not present (stable)", text, crit,
                    Difference("with its heading held the base is stable, but without the let-go rules of the "
                               "safety layer (the next rows) the thesis's per-axis Coulomb compensation exceeds "
                               "the uneven base's friction along the diagonal its motion drifts into, so the "
                               "thesis's controller keeps it moving after the hand lets go",
                               "x, y compliant only: the yaw axis needs a heading hold")))
    text, crit = let_go(("decoupled", "xyphi", True))
    rows.append(Row("beyond", "all three axes with the safety features of Sec. IX: the base comes to rest "
                    "and never turns fast", "-", text, crit))
    text, crit = let_go(("decoupled", "xy", True))
    rows.append(Row("beyond", "x, y only with the safety features: the base comes to rest and never turns fast",
                    "-", text, crit))
    for s_ in (False, True):
        key = ("wheel", "xyphi", s_)
        m = runs[key][1]
        speed, yaw = after_release(key, np.inf)
        rows.append(Row(
            "fix", f"per-wheel nominal, all three axes, same base, safety {'on' if s_ else 'off'}: stable, at rest "
            "at the end of the run, straight", "-",
            f"peak yaw rate {m.max_yaw_rate:.2g} rad/s, {m.rotation_per_metre:.2g} rad/m over "
            f"{m.path_length:.2f} m; at the end {speed:.2g} m/s, {yaw:.2g} rad/s",
            AllOf((Bound(m.max_yaw_rate, "<", YAW_RATE_UNSTABLE, "rad/s"), Bound(speed, "<", REST_SPEED, "m/s"),
                   Bound(yaw, "<", REST_YAW_RATE, "rad/s"),
                   Bound(m.rotation_per_metre, "<", ROTATION_PER_METRE_BOUND, "rad/m")))))
    comparison = []
    for s_ in (False, True):
        for load in LOADS:
            ok = swept.failures("xyphi", s_, "wheel", load)["ok"]
            parts = [Bound(ok, ">=", SWEEP_BASES, "bases ok")]
            extra = ""
            if load == "push":
                worst = swept.max_rotation_per_metre("xyphi", s_, "wheel")
                extra = f"; max {worst:.3g} rad/m"
                parts.append(Bound(worst, "<", ROTATION_PER_METRE_BOUND, "rad/m"))
            plural = "pushes" if load == "push" else "twists"
            rows.append(Row(
                "fix", f"{SWEEP_BASES} bases +-30 %, {plural}, safety "
                f"{'on' if s_ else 'off'}: fixed controller, every base stable and at rest", "-",
                _counts(swept, "wheel", s_, load) + extra, AllOf(tuple(parts))))
            comparison.append(f"{plural}, safety {'on' if s_ else 'off'}: " + _counts(swept, "decoupled", s_, load)
                              + (f"; max {swept.max_rotation_per_metre('xyphi', s_, 'decoupled'):.3g} rad/m"
                                 if load == "push" else ""))
    real_even = even.params_obj.equivalent_decoupled()
    for axis in AXES:
        f = felt["wheel"][axis]
        d = felt["decoupled"][axis]
        core = expected_felt(TABLE_I.value.axis(axis), TABLE_III.axis(axis), TABLE_IV.axis(axis))
        expected = expected_felt(real_even.axis(axis), even_fixed.nominal_axes.axis(axis), TABLE_IV.axis(axis))
        unit = ("kg", "N s/m", "N") if axis != "phi" else ("kg m^2", "N m s/rad", "N m")
        # mass: eq. (28) on Table I within 5 % (the observer lag and the fit, as Table V); damping and
        # Coulomb: eq. (28) on this base inside our 95 % intervals widened by 0.1 % (rounding of the fit)
        rows.append(Row(
            "fix", f"felt {axis} on even wheels, fixed (decoupled)",
            f"mass {core.mass:.3g} {unit[0]} +-5 %, D, F_c as eq. (28)",
            f"{f.mass.value:.4g} ({d.mass.value:.4g}) {unit[0]}, {f.damping.value:.4g} ({d.damping.value:.3g}) "
            f"{unit[1]}, {f.coulomb.value:.4g} ({d.coulomb.value:.3g}) {unit[2]}; eq. (28): "
            f"{expected.damping:.4g}, {expected.coulomb:.4g}",
            AllOf((Within(f.mass.value, core.mass, 0.05 * core.mass, unit[0]),
                   Between(expected.damping, f.damping.lower - 1e-3 * abs(expected.damping),
                           f.damping.upper + 1e-3 * abs(expected.damping), unit[1]),
                   Between(expected.coulomb, f.coulomb.lower - 1e-3 * abs(expected.coulomb),
                           f.coulomb.upper + 1e-3 * abs(expected.coulomb), unit[2])))))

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
        "The same sweep with the decoupled controller, for comparison: " + "; ".join(comparison) + ".",
        f"Let go: at rest means below {REST_SPEED:g} m/s and {REST_YAW:g} rad/s {SETTLE_AFTER:g} s after the "
        f"push is released, and the peak yaw rate at most {PEAK_YAW:g} rad/s; the per-wheel rows and the sweep "
        f"judge rest at the end of the 10 s run (below {REST_SPEED:g} m/s and {REST_YAW_RATE:g} rad/s).",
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
    captions = {
        "coupling_three_axes.png": "The reproduction base (front wheel 30 % stickier) under a pure x push: world "
                                   "path (left) and yaw rate (right) of the decoupled controller (x, y, phi "
                                   "or x, y compliant) and the per-wheel nominal, safety features on (solid) "
                                   "and off (dashed).",
        "coupling_sweep.png": f"{SWEEP_BASES} seeded bases: rotation per metre of each translational push against "
                              "its direction (left), peak yaw rate of each twist (right).",
    }
    return Section("Three axes compliant on uneven omni wheels (Section VIII)", rows,
                   {"coupling_three_axes.png": fig, "coupling_sweep.png": fig_sweep},
                   notes, {"coupling_sweep.npz": data}, captions)


__all__ = ["coupling_section"]
