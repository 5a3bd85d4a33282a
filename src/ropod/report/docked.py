"""Report section "Beyond the thesis: docked carts": the declared axle and the online mass check.

The thesis's conclusion names a docked cart's kinematic constraints as future work.
The section runs the Table I omni base with a cart (``ropod.sim.docked``) and reports,
each with its criterion: the drives' force into the fixed axle with the axle
undeclared and declared, tyre slip, the felt mass along the wheels, an undeclared cart
found by the axle probe, and an undocking mid-walk with the mass check.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from ..analysis.felt import felt_walk, felt_walk_least_duration, fit_felt_run
from ..control import ControllerConfig
from ..control.axle_probe import AxleProbe
from ..control.mass_check import MassCheck
from ..identify.docked import DockedFlow, dock_identify_push
from ..identify.procedures import proportional_desired
from ..params import TABLE_I, TABLE_IV
from ..plant.castor import Cart, OmniWheels
from ..plant.omni import fit_wheels
from ..sim.docked import DockedResponse, pair_model, simulate_docked, slab_cart
from ..sim.operator import held_wrench, walk, walk_towards
from .section import Bound, Row, Section

HELD = 1.0       # N RMS into the axle, declared
FELT = 0.05      # relative felt-mass error
LATENCY = 0.5    # s, undock to fallback
PEAK = 1.25      # m/s, the speed fade's end
UNDOCK = 2.5     # s
STEP = 5.0       # N: the largest commanded-force step at the re-tuning
RIPPLE = 0.02    # m/s: a person's walk at 0.8 m/s held within 2.5 % (no ring)
BASE_HALF = 0.25  # m: the base drawn as a 0.5 m square
FOUND = 2.0      # s from the push's start: an undeclared cart's axle found
LINE = 0.1       # m: the axle's line found, from the cart's
PUSH_START = 0.5  # s: the probed walks' start
PROBE_DIRECTIONS = (20.0, 100.0, 200.0, 290.0)  # deg: the base alone walked, no cart to find


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _outline(pose, points) -> np.ndarray:
    """``points`` (body frame, m) at the world ``pose`` (X, Y, yaw)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    p = np.asarray(points, float)
    return np.column_stack([pose[0] + c * p[:, 0] - s * p[:, 1], pose[1] + s * p[:, 0] + c * p[:, 1]])


def path_figure(runs: dict[str, DockedResponse], cart: Cart, title: str) -> Figure:
    """Top-down path of the pair in the last of ``runs`` (label: run), its outline every 0.5 s, and
    the drives' force into the axle over time in each run."""
    fig = Figure(figsize=(11, 4.6), layout="constrained")
    top, held = fig.subplots(1, 2, width_ratios=(1.1, 1.0))
    run = list(runs.values())[-1]
    pose, t = run.response.world_pose, run.response.timepts
    square = [(-BASE_HALF, -BASE_HALF), (BASE_HALF, -BASE_HALF), (BASE_HALF, BASE_HALF), (-BASE_HALF, BASE_HALF)]
    back = min(x for x, _ in cart.fixed) - 0.1
    slab = [(back, -0.3), (0.5, -0.3), (0.5, 0.3), (back, 0.3)]
    for k in range(0, len(t), 500):
        for shape, colour in ((slab, "tab:brown"), (square, "tab:blue")):
            top.add_patch(Polygon(_outline(pose[k], shape), closed=True, fill=False, ec=colour, lw=0.8,
                                  alpha=0.35 + 0.65 * k / len(t)))
    centre, _ = cart.axle
    axle_path = np.array([_outline(p, [centre])[0] for p in pose])
    top.plot(pose[:, 0], pose[:, 1], color="tab:blue", label="base's centre")
    top.plot(axle_path[:, 0], axle_path[:, 1], color="tab:red", lw=2.0, label="fixed axle's centre")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("world X [m]")
    top.set_ylabel("world Y [m]")
    top.set_title(f"{title}, {cart.mass:g} kg cart (outline every 0.5 s)", fontsize=9)
    top.legend(fontsize=8, loc="upper left")
    top.grid(True, alpha=0.3)
    for (name, each), style in zip(runs.items(), ("--", "-") if len(runs) == 2 else ("-",) * len(runs)):
        held.plot(each.response.timepts, each.held, style, label=name)
    held.axhline(HELD, color="k", ls="-.", lw=1.0, label=f"target {HELD:g} N RMS")
    held.axhline(-HELD, color="k", ls="-.", lw=1.0)
    held.set_xlabel("time [s]")
    held.set_ylabel("force into the axle [N]")
    held.set_title("sideways force the axle's tyres carry under the drives' wrench", fontsize=9)
    held.legend(fontsize=8)
    held.grid(True, alpha=0.3)
    return fig


def undock_figure(runs: dict[str, DockedResponse]) -> Figure:
    """Speed and the mass check's mu over an undocking mid-walk, with and without the check."""
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    speed, ratio = fig.subplots(1, 2)
    for name, style in (("without the mass check", "--"), ("with the mass check", "-")):
        v = runs[name].response.velocity
        speed.plot(runs[name].response.timepts, np.hypot(v[:, 0], v[:, 1]), style, label=name)
    checked = runs["with the mass check"]
    speed.axhline(PEAK, color="k", ls="-.", lw=1.0, label=f"speed fade's end {PEAK:g} m/s")
    for ax in (speed, ratio):
        ax.axvline(UNDOCK, color="tab:gray", ls=":", label="cart lost")
        ax.axvline(checked.fallback_time, color="tab:green", ls=":", label="fallback to the base's model")
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
    speed.set_ylabel("planar speed [m/s]")
    speed.set_title("a person walking the pair at 0.8 m/s; the 300 kg cart is lost at 2.5 s", fontsize=9)
    speed.legend(fontsize=8)
    t = checked.response.timepts
    judged = np.isfinite(checked.mass_ratio) & (t < checked.fallback_time)
    ratio.plot(t[judged], checked.mass_ratio[judged], ".", ms=1.5, label="mu, real over nominal mass (C2)")
    ratio.axhline(MassCheck().ratio, color="k", ls="-.", lw=1.0, label=f"threshold {MassCheck().ratio:g}")
    ratio.set_ylim(0.0, 1.6)
    ratio.set_ylabel("mass check mu [1]")
    ratio.set_title("the mass check until it falls back", fontsize=9)
    ratio.legend(fontsize=8)
    return fig


def probe_figure(found: DockedResponse, alone: dict[str, DockedResponse]) -> Figure:
    """The axle probe's judged ratio over time with a cart and on the base alone, and the force the
    drives push into the undeclared cart's axle before and after the finding."""
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    ratio, held = fig.subplots(1, 2)
    t = found.response.timepts

    def judged(run):  # the periods it judged (every rim rolling), as points: no line across the rest
        keep = np.isfinite(run.probe_ratio)
        return run.response.timepts[keep], run.probe_ratio[keep]

    ratio.semilogy(*judged(found), ".", ms=1.5, label=f"{found.cart.mass:g} kg cart, undeclared")
    for name, run in alone.items():
        ratio.semilogy(*judged(run), ".", ms=0.8, alpha=0.7, label=name)
    ratio.axhline(AxleProbe().ratio, color="k", ls="-.", lw=1.0, label=f"threshold {AxleProbe().ratio:g}")
    held.plot(t, found.held, label="force into the cart's axle")
    held.axhline(HELD, color="k", ls="-.", lw=1.0, label=f"{HELD:g} N")
    held.axhline(-HELD, color="k", ls="-.", lw=1.0)
    for ax in (ratio, held):
        ax.axvline(PUSH_START, color="tab:gray", ls=":", label="the push starts")
        ax.axvline(found.axle_time, color="tab:green", ls=":", label="axle found: declared from here")
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
    ratio.set_ylim(1e-4, 1.0)
    ratio.set_ylabel("least over largest response [1]")
    ratio.set_title("the axle probe's judgement (C3), where it judges", fontsize=9)
    ratio.legend(fontsize=7, loc="lower right", markerscale=8)
    held.set_ylabel("force into the axle [N]")
    held.set_title("the sideways force the cart's tyres carry under the drives' wrench", fontsize=9)
    held.legend(fontsize=8)
    return fig


def flow_figure(flow: DockedFlow, cart: Cart) -> Figure:
    """The dock-identify-push flow along x: speed, the person's push and the drives' force, its phases shaded."""
    fig = Figure(figsize=(11, 5.2), layout="constrained")
    speed, forces = fig.subplots(2, 1, sharex=True)
    t = flow.timepts
    speed.plot(t, flow.velocity[:, 0], label="speed along the fixed wheels")
    forces.plot(t, flow.push[:, 0], label="the person's push")
    forces.plot(t, flow.force[:, 0], label="the drives' force (controller, or the procedure's)")
    names = ("walked on the base's own model", "quick mass procedure", "re-tuned at rest", "walked on the identified pair")
    colours = ("tab:red", "tab:gray", "tab:green", "tab:blue")
    for phase, (name, colour) in enumerate(zip(names, colours)):
        inside = t[flow.phase == phase]
        if inside.size:
            for ax in (speed, forces):
                ax.axvspan(inside[0], inside[-1], color=colour, alpha=0.08, label=name if ax is speed else None)
    for ax in (speed, forces):
        ax.axvline(flow.switch_time, color="tab:green", ls=":", label="set_config: identified model" if ax is speed
                   else None)
        ax.grid(True, alpha=0.3)
    speed.set_ylabel("speed [m/s]")
    forces.set_ylabel("force along x [N]")
    forces.set_xlabel("time [s]")
    speed.set_title(f"{cart.mass:g} kg cart docked: walked, identified (quick mass {flow.quick.mass:.1f} kg), "
                    "re-tuned, walked", fontsize=9)
    speed.legend(fontsize=7, ncol=3, loc="upper right")
    forces.legend(fontsize=7, loc="lower left")
    return fig


def docked_section() -> Section:
    base = OmniWheels()
    own = fit_wheels(TABLE_I.value).equivalent
    light = slab_cart(100.0, 0.5)
    nominal, axle = pair_model(base, light)
    turned = {name: simulate_docked(light, held_wrench((0.0, 60.0, 0.0)), 4.0,
                                    ControllerConfig(nominal=nominal, axle=declared))
              for name, declared in (("undeclared", None), ("declared", axle))}
    heavy = slab_cart(300.0, 0.8, (-0.3, 0.05))
    heavy_nominal, heavy_axle = pair_model(base, heavy)
    along = {name: _rms(simulate_docked(heavy, held_wrench((40.0, 0.0, 0.0)), 4.0,
                                        ControllerConfig(nominal=heavy_nominal, axle=declared)).held)
             for name, declared in (("undeclared", None), ("declared", heavy_axle))}
    small = slab_cart(20.0, 0.3)
    small_nominal, small_axle = pair_model(base, small)
    small_config = ControllerConfig(nominal=small_nominal, axle=small_axle)
    slid = sum(bool(simulate_docked(small, held_wrench((60.0 * math.cos(a), 60.0 * math.sin(a), 0.0)), 4.0,
                                    small_config).sliding.any()) for a in np.arange(8) * math.pi / 4)
    duration = felt_walk_least_duration("x")
    felt = {}
    ratio_desired = proportional_desired(nominal)  # the thesis's assistance ratio, M_d = M_n 18/33
    for name, cart, config in (("20 kg", small, small_config),
                               ("100 kg, ratio", light, ControllerConfig(nominal=nominal, desired=ratio_desired,
                                                                         axle=axle)),
                               ("100 kg", light, ControllerConfig(nominal=nominal, axle=axle)),
                               ("100 kg, no sustain rule", light,
                                ControllerConfig(nominal=nominal, axle=axle, sustain=None))):
        run = simulate_docked(cart, felt_walk("x", duration), duration, config).response
        felt[name] = fit_felt_run(run.timepts, run.velocity, run.push, "x").mass
    error = felt["20 kg"] / TABLE_IV.x.mass - 1.0
    ratio_error = felt["100 kg, ratio"] / ratio_desired.x.mass - 1.0
    lost = slab_cart(300.0, 0.5)  # the undocking of tests/test_mass_check.py
    lost_nominal, lost_axle = pair_model(base, lost)
    undock = {name: simulate_docked(lost, walk("x", 0.8, hold=6.0), 7.0,
                                    ControllerConfig(nominal=lost_nominal, axle=lost_axle, mass_check=check),
                                    noise_counts=0.5, undock=UNDOCK)
              for name, check in (("without the mass check", None), ("with the mass check", MassCheck(fallback=own)))}
    checked = undock["with the mass check"]
    latency = checked.fallback_time - UNDOCK
    after = checked.response.timepts >= UNDOCK
    peak = float(np.hypot(*checked.response.velocity[after, :2].T).max())
    unchecked = undock["without the mass check"].response.velocity[after, :2]
    settled = checked.response.timepts >= checked.fallback_time + 1.0  # once on its own model

    def ripple(run: DockedResponse) -> float:
        """Standard deviation (m/s) of the planar speed over ``settled``: a ring, or a steady walk."""
        return float(np.std(np.hypot(*run.response.velocity[settled, :2].T)))
    probe = ControllerConfig(nominal=own, axle_probe=AxleProbe())
    unknown = slab_cart(150.0, 0.6, (-0.15, 0.02))
    found = simulate_docked(unknown, walk_towards(math.radians(100.0), start=PUSH_START), 3.5, probe,
                            noise_counts=0.5, seed=4)
    found_after = found.axle_time - PUSH_START
    line = (math.hypot(found.found_axle.centre[0] - unknown.axle[0][0], found.found_axle.centre[1])
            if found.found_axle is not None else math.inf)
    k_found = int(round(found.axle_time / probe.dt)) if math.isfinite(found.axle_time) else len(found.held)
    alone = {f"the base alone, walked at {d:g} deg": simulate_docked(
        None, walk_towards(math.radians(d), start=PUSH_START), 3.5, probe, noise_counts=0.5, seed=5)
        for d in PROBE_DIRECTIONS}
    false_findings = sum(math.isfinite(run.axle_time) for run in alone.values())
    hospital = slab_cart(150.0, 0.45)
    hospital_nominal, hospital_axle = pair_model(base, hospital)
    flow = dock_identify_push(hospital, ControllerConfig(nominal=own, axle=hospital_axle))
    identified = flow.nominal.x.mass / hospital_nominal.x.mass - 1.0
    rows = [
        Row("Section X", "thesis's controller, axle undeclared: force into a 100 kg cart's fixed axle while "
            "60 N turns the pair [N RMS]", "future work: the kinematic constraints",
            f"{_rms(turned['undeclared'].held):.2f} N", Bound(_rms(turned["undeclared"].held), ">", HELD, "N")),
        Row("beyond", "axle declared: the same [N RMS]", "-", f"{_rms(turned['declared'].held):.3f} N",
            Bound(_rms(turned["declared"].held), "<=", HELD, "N")),
        Row("beyond", "axle declared, 300 kg cart, centre of mass 0.3 m behind: pushed 40 N along [N RMS]", "-",
            f"{along['declared']:.3f} N (undeclared {along['undeclared']:.2f} N)",
            Bound(along["declared"], "<=", HELD, "N")),
        Row("beyond", "axle declared, 20 kg cart: 60 N in 8 directions, directions a fixed wheel slid in", "-",
            f"{slid} of 8", Bound(slid, "<=", 0, "")),
        Row("beyond", "axle declared, 20 kg cart: felt mass along the wheels, relative to Table IV's 18 kg", "-",
            f"{felt['20 kg']:.2f} kg ({100 * error:+.1f} %)", Bound(abs(error), "<=", FELT, "")),
        Row("beyond", "axle declared, 100 kg cart, the thesis's assistance ratio (desired M_n 18/33): felt mass "
            "along the wheels, relative to the desired", "-",
            f"{felt['100 kg, ratio']:.2f} kg for {ratio_desired.x.mass:.2f} kg ({100 * ratio_error:+.1f} %)",
            Bound(abs(ratio_error), "<=", FELT, "")),
        Row("beyond", "axle undeclared, 150 kg cart walked at 0.5 m/s, 100 deg: the axle probe finds the axle "
            "after [s from the push's start]", "-", f"{found_after:.2f} s",
            Bound(found_after, "<=", FOUND, "s")),
        Row("beyond", "the same: the axle's line found, from the cart's [m]", "-", f"{line:.3f} m",
            Bound(line, "<=", LINE, "m")),
        Row("beyond", "the same: force into the axle from 0.5 s after the finding [N RMS]", "-",
            f"{_rms(found.held[k_found + 500:]):.2f} N (before it {_rms(found.held[:k_found]):.2f} N)",
            Bound(_rms(found.held[k_found + 500:]), "<", _rms(found.held[:k_found]), "N")),
        Row("beyond", f"the base alone walked in {len(PROBE_DIRECTIONS)} directions with the probe: axles found",
            "-", f"{false_findings} of {len(PROBE_DIRECTIONS)}", Bound(false_findings, "<=", 0, "")),
        Row("beyond", "300 kg cart lost mid-walk: mass check's fallback to the base's own model after [s]", "-",
            f"{latency:.3f} s", Bound(latency, "<=", LATENCY, "s")),
        Row("beyond", "the same: peak planar speed after the cart is lost [m/s]", "-", f"{peak:.2f} m/s "
            f"(without the check {float(np.hypot(*unchecked.T).max()):.2f} m/s)", Bound(peak, "<=", PEAK, "m/s")),
        Row("beyond", "the same, from 1 s after the fallback: the speed's standard deviation (a ring) [m/s]", "-",
            f"{ripple(checked):.4f} m/s (without the check {ripple(undock['without the mass check']):.3f} m/s)",
            Bound(ripple(checked), "<=", RIPPLE, "m/s")),
        Row("VII-A", "docked 150 kg cart: the quick mass procedure along the fixed wheels, relative to the "
            "pair's mass", "never above the true mass", f"{flow.nominal.x.mass:.1f} kg for "
            f"{hospital_nominal.x.mass:.1f} kg ({100 * identified:+.1f} %)", Bound(identified, "<=", 0.0, "")),
        Row("beyond", "the same: re-tuned to it, the largest commanded-force step within 0.1 s of the switch [N]",
            "-", f"{flow.switch_step:.3f} N", Bound(flow.switch_step, "<=", STEP, "N")),
        Row("beyond", "the same: the person's push holding 0.6 m/s, on the identified model [N RMS]", "-",
            f"{flow.walk_push_after:.1f} N (on the base's own model {flow.walk_push_before:.1f} N)",
            Bound(flow.walk_push_after, "<", flow.walk_push_before, "N")),
    ]
    labelled = {f"axle {name}": run for name, run in turned.items()}
    figures = {"docked_path.png": path_figure(labelled, light, "declared axle: 60 N sideways at the base's centre"),
               "docked_undock.png": undock_figure(undock), "docked_flow.png": flow_figure(flow, hospital),
               "docked_probe.png": probe_figure(found, alone)}
    captions = {
        "docked_path.png": "Left: the Table I omni base (blue square) with a 100 kg cart (brown), pushed 60 N "
                           "sideways at the base's centre with the axle declared: the pair turns about its fixed "
                           "axle (red: the axle's centre moves only along its wheels, which turn with the "
                           "pair). Right: the sideways force the axle's tyres would carry under the drives' "
                           "wrench alone, with the axle undeclared (dashed) and declared (solid), and the 1 N "
                           "target.",
        "docked_undock.png": "A person walks the pair with a 300 kg cart at 0.8 m/s; the cart is lost at 2.5 s. "
                             "Left: the planar speed without the mass check (dashed: the base rings on the "
                             "cart's model) and with it (solid: it falls back to the base's own model). Right: "
                             "the check's mu, real over nominal mass, until the fallback, and its threshold.",
        "docked_probe.png": "No axle declared, the controller on the base's own model with the axle probe "
                            "(C3): small sinusoids in its wrench while the base moves. Left: the least over "
                            "the largest response to them, where it judges (every wheel's rim rolling one way), "
                            "for a 150 kg cart walked at 0.5 m/s and for the base alone walked in four "
                            "directions; a finding needs 0.3 s below the threshold with the least responsive "
                            "direction held. Right: the sideways force the cart's tyres carry under the drives' "
                            "wrench, before and after the axle found is taken as declared.",
        "docked_flow.png": "The flow after docking a 150 kg cart, along its fixed wheels: a person walks the pair "
                           "at 0.6 m/s on the base's own model (red), lets go; the quick mass procedure drives "
                           "the pair (gray); the controller, active at rest, is re-tuned to the identified pair "
                           "with the thesis's assistance ratio (green, dotted: the switch); the person walks it "
                           "again (blue). Top: speed; bottom: the person's push and the drives' force."}
    data = {"docked_path.npz": {"time_s": turned["declared"].response.timepts,
                                "world_pose_declared": turned["declared"].response.world_pose,
                                "held_undeclared_N": turned["undeclared"].held,
                                "held_declared_N": turned["declared"].held},
            "docked_flow.npz": {"time_s": flow.timepts, "velocity": flow.velocity, "push_N": flow.push,
                                "force_N": flow.force, "phase": flow.phase},
            "docked_probe.npz": {"time_s": found.response.timepts, "probe_ratio_cart": found.probe_ratio,
                                 "held_N": found.held,
                                 **{f"probe_ratio_alone_{d:g}deg": run.probe_ratio
                                    for d, run in zip(PROBE_DIRECTIONS, alone.values())}},
            "docked_undock.npz": {"time_s": checked.response.timepts,
                                  "velocity_with_check": checked.response.velocity,
                                  "velocity_without_check": undock["without the mass check"].response.velocity,
                                  "mass_ratio": checked.mass_ratio}}
    notes = ["The plant is the contact plant (ropod.plant.castor) with the Table I omni base as contacts and a cart "
             "of two fixed wheels and two castors; the controller's nominal is the docked pair's (its mass matrix "
             "and friction, ropod.sim.docked.pair_model) and it knows the axle only when it is declared.",
             f"Not yet: Table IV's 18 kg on a heavy pair. On the 100 kg cart the felt walk reads "
             f"{felt['100 kg']:.2f} kg, {felt['100 kg, no sustain rule']:.2f} kg without the sustain rule: the rule "
             "fades the aid when a person pulls to slow a heavy pair (docs/theory.md, 'Docked carts'). With the "
             "thesis's assistance ratio it holds up to 100 kg; on 200-300 kg carts the sustain rule spoils it "
             "too (benchmarks/docked.py).",
             "benchmarks/docked.py measures carts of 20-300 kg with axles at 0.3-0.8 m, twelve carts undocked at "
             "two walking speeds (the fallback within 0.5 s in 16 of 24, within 0.68 s in 19; none for carts "
             "below about 60 kg, whose base the fades bound) and 48 docked walks (1 false fallback, to the "
             "stable side).",
             "The axle probe on twenty random undeclared carts walked in random directions: found within 2 s in "
             "17, at 2.37 s in one, not in two walked along the cart's wheels (a wheel of the base at rest: it "
             "does not judge); no finding on twenty walks of the base alone (benchmarks/docked.py)."]
    return Section("Beyond the thesis: docked carts", rows, figures, notes, data, captions)


__all__ = ["docked_section", "path_figure", "undock_figure"]
