"""Figures 14 and 15: the safety features of Section IX, per compliant law, with their properties measured.

The thesis shows them for impedance control; the same experiments run here for
every law (the safety layer is meant to be the same whichever law computes the
wrench), a row per law and property.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..analysis.loops import STRATEGIES
from ..control import ControllerConfig
from ..params import TABLE_I
from ..sim import operator as op
from ..sim.closed_loop import simulate
from ..sim.response import Response
from .section import AllOf, Bound, Row, Section, Within

FADE = (0.75, 1.25)   # m/s, the experiment of Section IX-C
ACCEL_LIMIT = 0.5     # m/s^2, idem
COLOURS = {"impedance": "tab:blue", "admittance": "tab:orange", "force-feedback": "tab:green"}
# the 20 Hz velocity filter lags the true speed by a tau = 0.35 m/s^2 x 8 ms = 0.003 m/s while the
# hand accelerates: the fade's start is judged on the true speed within 0.02 m/s
FADE_START_TOL = 0.02
# 0.01 m/s past the fade's end, the half cosine has left (pi 0.01 / 0.5)^2 / 4 = 1e-4 of the aid
# (< 0.01 N of the 27 N aid): "zero aid" is judged above 1.26 m/s with 0.1 N
ZERO_AID_SPEED, ZERO_AID_TOL = FADE[1] + 0.01, 0.1
STEADY_TOL = 0.01     # steady motion at the same speed: the same aid with and without the limit, 1 %


def fig14_operator() -> op.Operator:
    """A person walks the robot up to about 1.3 m/s on x and back."""
    return op.Operator(target_velocity=op.piecewise("x", [0.5, 4.0, 8.0, 12.0], [0.0, 1.3, 1.3, 0.0]))


def fig15_operator() -> op.Operator:
    """An abrupt strong push towards 1 m/s, a quick slow-down to 0.7 m/s, then constant speed."""
    return op.Operator(target_velocity=op.piecewise("x", [0.5, 0.7, 1.5, 1.8, 8.0], [0.0, 1.0, 1.0, 0.7, 0.7]),
                       kp=(1500.0, 400.0, 8.0), max_force=(250.0, 150.0, 30.0))


def fig14_response(law: str = "impedance") -> Response:
    """Fig. 14's walk with ``law``, speed fade 0.75-1.25 m/s, no acceleration limit."""
    return simulate(TABLE_I.value, fig14_operator(), 14.0,
                    ControllerConfig(law=law, speed_fade=FADE, accel_limit=None))


def fig15_response(law: str = "impedance", limit: float | None = ACCEL_LIMIT) -> Response:
    """Fig. 15's push with ``law``, acceleration limit ``limit`` (None: none), no fade."""
    return simulate(TABLE_I.value, fig15_operator(), 8.0,
                    ControllerConfig(law=law, accel_limit=limit, speed_fade=None))


def _style_column(ax_v, ax_f, first: bool, velocity_legend: str, force_lines) -> None:
    """One law's column of Figs. 14/15: grid, time axis; labels and legends on the first column only."""
    ax_f.set_xlabel("time [s]")
    for ax in (ax_v, ax_f):
        ax.grid(True, alpha=0.3)
    if first:
        ax_v.set_ylabel("velocity x [m/s]")
        ax_f.set_ylabel("force x [N]")
        ax_v.legend(fontsize=7, loc=velocity_legend)
        ax_f.legend(force_lines, [ln.get_label() for ln in force_lines], fontsize=7, loc="upper right")


def fig14_figure(runs: dict[str, Response]) -> Figure:
    fig = Figure(figsize=(12.0, 5.6), layout="constrained")
    axes = fig.subplots(2, len(runs), sharex=True, sharey="row")
    for col, (law, r) in enumerate(runs.items()):
        ax_v, ax_f = axes[0, col], axes[1, col]
        ax_v.plot(r.timepts, r.velocity[:, 0], color=COLOURS[law], label="speed x")
        ax_v.axhline(FADE[0], color="gray", ls="--", lw=0.8, label=f"fade starts ({FADE[0]} m/s)")
        ax_v.axhline(FADE[1], color="black", ls=":", lw=0.8, label=f"aid zero above ({FADE[1]} m/s)")
        ax_v.set_title(law)
        ax_f.plot(r.timepts, r.push[:, 0], color="black", lw=1.0, label="push by the hand")
        ax_f.plot(r.timepts, r.force[:, 0], color=COLOURS[law], label="aid applied")
        ax_a = ax_f.twinx()
        ax_a.plot(r.timepts, r.aid_factor[:, 0], color="gray", ls=":", label="aid factor (right axis)")
        ax_a.set_ylim(-0.05, 1.3)
        ax_a.set_ylabel("aid factor [-]")
        _style_column(ax_v, ax_f, col == 0, "upper left", ax_f.get_lines() + ax_a.get_lines())
    fig.suptitle("Fig. 14: a hand walks the robot to 1.3 m/s and back; speed fade 0.75-1.25 m/s")
    return fig


def fig15_figure(runs: dict[str, tuple[Response, Response]]) -> Figure:
    fig = Figure(figsize=(12.0, 5.6), layout="constrained")
    axes = fig.subplots(2, len(runs), sharex=True, sharey=False)
    for col, (law, (r, free)) in enumerate(runs.items()):
        ax_v, ax_f = axes[0, col], axes[1, col]
        ax_v.plot(r.timepts, r.velocity[:, 0], color=COLOURS[law], label="with the limit")
        ax_v.plot(free.timepts, free.velocity[:, 0], color="gray", ls="--", label="without the limit (second run)")
        ax_v.set_title(law)
        ax_f.plot(r.timepts, r.push[:, 0], color="black", lw=1.0, label="push by the hand")
        ax_f.plot(r.timepts, r.force[:, 0], color=COLOURS[law], label="aid applied")
        if law != "admittance":  # its position loop has no aid "without the limit" within one step
            ax_f.plot(r.timepts, r.force_unlimited[:, 0], color="tab:purple", ls=":", lw=1.2,
                      label="aid without the limit, same step (thesis's blue line)")
        ax_f.plot(free.timepts, free.force[:, 0], color="gray", ls="--", lw=1.0,
                  label="aid without the limit (second run)")
        _style_column(ax_v, ax_f, col == 0, "upper right", ax_f.get_lines())
    fig.suptitle(f"Fig. 15: an abrupt push towards 1 m/s, slow-down to 0.7 m/s; acceleration limit {ACCEL_LIMIT} m/s^2")
    return fig


def _fade_rows(law: str, r: Response) -> list[Row]:
    v, f, alpha = r.velocity[:, 0], r.force[:, 0], r.aid_factor[:, 0]
    thesis = law == "impedance"  # the thesis's Fig. 14 is impedance control; other laws: claims of ours
    rising = (np.arange(len(v)) < np.argmax(v)) & (v > 0.1)
    faded = rising & (alpha < 1.0)
    start = float(v[faded][0]) if faded.any() else float("nan")
    rows = [Row("Fig. 14", f"{law}: speed where the aid starts to fall [m/s]", "0.75 m/s" if thesis else "-",
                f"{start:.3f} m/s" if faded.any() else "the aid never falls",
                Within(start, FADE[0], FADE_START_TOL, "m/s"))]
    above = v > ZERO_AID_SPEED
    peak = float(np.abs(f[above]).max()) if above.any() else float("nan")
    rows.append(Row("Fig. 14", f"{law}: aid above {ZERO_AID_SPEED:g} m/s [N]",
                    "zero above 1.25 m/s" if thesis else "-",
                    f"max |aid| {peak:.3g} N over {above.sum() * (r.timepts[1] - r.timepts[0]):.1f} s "
                    f"(peak speed {v.max():.2f} m/s)", Bound(peak, "<=", ZERO_AID_TOL, "N")))
    back = (~rising) & (v < FADE[1] - FADE_START_TOL) & (v > FADE[0] + FADE_START_TOL)
    lowest = float(alpha[back].min()) if back.any() else float("nan")
    rows.append(Row("Fig. 14", f"{law}: aid returns below 1.25 m/s (aid factor on the way down)",
                    "returns when the speed drops" if thesis else "-",
                    f"aid factor {lowest:.2f}-{alpha[back].max():.2f} between {FADE[0] + FADE_START_TOL:g} and "
                    f"{FADE[1] - FADE_START_TOL:g} m/s", Bound(lowest, ">", 0.0)))
    return rows


def _limit_rows(law: str, r: Response, free: Response) -> list[Row]:
    t = r.timepts
    thesis = law == "impedance"
    push = (t > 0.5) & (t < 1.0)
    # the mean aid over the push, not its peak: a position loop (admittance) opposes an abrupt push
    # before the 1 Hz observer sees it and then drives the base after it, both up to the wheels'
    # limit (sqrt(3) 103 N along x) with the limit and without, so both peaks are the wheels'
    mean_with, mean_without = float(r.force[push, 0].mean()), float(free.force[push, 0].mean())
    rows = [Row("Fig. 15", f"{law}: mean aid during the abrupt push (0.5-1.0 s), cut by the limit [N]",
                "limited during the abrupt push" if thesis else "-",
                f"{mean_with:.1f} N with the limit, {mean_without:.1f} N without (second run); peak |aid| "
                f"{np.abs(r.force[push, 0]).max():.1f} N and {np.abs(free.force[push, 0]).max():.1f} N",
                # IX-B freezes the aid at its value at the limit: less aid, never a brake against the push
                AllOf((Bound(mean_without - mean_with, ">", 1.0, "N"), Bound(mean_with, ">=", 0.0, "N"))))]
    steady = t > 5.0
    # mean over the 3 s at 0.7 m/s: the aid's encoder chatter (a few N at 1 kHz) is not the limit's doing
    with_limit, without = float(r.force[steady, 0].mean()), float(free.force[steady, 0].mean())
    rel = abs(with_limit - without) / abs(without)
    rows.append(Row("Fig. 15", f"{law}: steady motion, mean aid with vs without the limit",
                    "equal (< 1 %)" if thesis else "-",
                    f"{with_limit:.2f} N vs {without:.2f} N ({100 * rel:.3g} %)", Bound(rel, "<", STEADY_TOL)))
    if thesis:
        after = (t > 1.5) & (t < 3.0)
        gap = float((r.force[after, 0] - r.force_unlimited[after, 0]).max())
        rows.append(Row("Fig. 15", f"{law}: aid when decelerating, above the aid without the limit [N]",
                        "limited just after the slow-down", f"up to {gap:.1f} N above (same step)",
                        Bound(gap, ">", 0.1, "N")))
    return rows


def safety_section() -> Section:
    rows = []
    fade_runs = {law: fig14_response(law) for law in STRATEGIES}
    limit_runs = {law: (fig15_response(law), fig15_response(law, None)) for law in STRATEGIES}
    for law in STRATEGIES:
        rows += _fade_rows(law, fade_runs[law])
    for law in STRATEGIES:
        rows += _limit_rows(law, *limit_runs[law])
    figures = {"fig14_speed_fade.png": fig14_figure(fade_runs),
               "fig15_acceleration_limit.png": fig15_figure(limit_runs)}
    data = {"fig14_speed_fade.npz": {}, "fig15_acceleration_limit.npz": {}}
    for law, r in fade_runs.items():
        data["fig14_speed_fade.npz"].update({"time_s": r.timepts, f"{law} speed_m_per_s": r.velocity[:, 0],
                                             f"{law} push_N": r.push[:, 0], f"{law} aid_N": r.force[:, 0],
                                             f"{law} aid_factor": r.aid_factor[:, 0]})
    for law, (r, free) in limit_runs.items():
        data["fig15_acceleration_limit.npz"].update({
            "time_s": r.timepts, f"{law} speed_m_per_s": r.velocity[:, 0],
            f"{law} speed_without_limit_m_per_s": free.velocity[:, 0], f"{law} push_N": r.push[:, 0],
            f"{law} aid_N": r.force[:, 0], f"{law} aid_without_limit_second_run_N": free.force[:, 0]})
        if law != "admittance":
            data["fig15_acceleration_limit.npz"][f"{law} aid_without_limit_same_step_N"] = r.force_unlimited[:, 0]
    captions = {
        "fig14_speed_fade.png": "Per law: the speed x with the fade's two speeds (top); the hand's push, the aid "
                                "applied and the controller's aid factor (bottom).",
        "fig15_acceleration_limit.png": "Per law: the speed x with and without the acceleration limit (top); the "
                                        "hand's push, the aid applied, the aid the same step would give without "
                                        "the limit (impedance, force feedback: the admittance law's position loop "
                                        "has none), and the aid of a second run without it (bottom).",
    }
    notes = ["A simulated person (force-limited PI hand) replays the experiments of Section IX-C on "
             "the Table I robot with the Table III/IV controller of each law; the 'same step' aid without the "
             "limit is computed from the unsaturated acceleration in the same state, as the thesis's blue line; "
             "the 'second run' repeats the experiment without the limit.",
             "Fade: desired parameters moved linearly to the nominal ones by the half cosine of the "
             "planar speed, which makes the steady aid exactly alpha times the full aid (eq. 4).",
             "The thesis shows impedance control; the rows of the other laws are claims of ours (every law "
             "passes through the same safety layer)."]
    return Section("Safety features: Figures 14 and 15", rows, figures, notes, data, captions)
