"""Figures 9 and 10 (Bode plots of the three strategies, y axis) and the stability map figure."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from matplotlib.figure import Figure

from ..analysis.frequency import frictionless
from ..analysis.loops import (
    STRATEGIES,
    closed_loop,
    frequency_response,
    ideal_closed_loop,
    margins,
    position_loop,
    running_loop,
    running_margins,
)
from ..analysis.maps import stability_map
from ..control import ControllerConfig
from ..params import TABLE_I, TABLE_IV, AxisParams, RobotParams
from .section import Bound, Difference, Row, Section, Within

FREQS_HZ = np.logspace(-3, 2, 400)
LOW_HZ = 0.002        # "low frequency": 500 x below the 1 Hz observer
OBSERVER_HZ = 1.0
BANDWIDTH_HZ = 16.2   # Section VI-D, printed with one decimal
COLOURS = {"impedance": "tab:blue", "admittance": "tab:orange", "force-feedback": "tab:green"}
# impedance and force feedback coincide exactly in Fig. 9 (k - 1 = K = 1, D_n - k D_d = 0):
# each law its own line style and marker so that both stay visible
STYLES = {"impedance": ("-", "o"), "admittance": ("-", "s"), "force-feedback": (":", "^")}
LOW_TOL_DB = 0.05     # at 0.002 Hz the observer (1 Hz) is ideal to first order in f/f_Q: 0.2 % = 0.02 dB
DIP_TOL_DB = -0.5     # no admittance-like dip: the 20 Hz velocity filter alone costs 0.26 dB near 12 Hz


def fig9_config(nominal_scale: float, law: str, velocity_filter: bool = False) -> ControllerConfig:
    """Section VI-D: Table I real, nominal = scale x real, K = 1, M_d and D_d half the nominal.

    ``velocity_filter`` False: the loop the thesis draws (one Q, no velocity filter);
    True: ropod's controller, with its 20 Hz velocity filter L.
    """
    nominal = RobotParams(*(a.scaled(nominal_scale) for a in TABLE_I.value))
    desired = RobotParams(*(AxisParams(a.mass / 2, a.damping / 2, 0.0) for a in nominal))
    config = ControllerConfig(nominal=frictionless(nominal), desired=desired, law=law)
    return config if velocity_filter else replace(config, velocity_cutoff_hz=np.inf)


def bode_data(nominal_scale: float) -> dict[str, np.ndarray]:
    """x / F_dist (m/N) on FREQS_HZ: magnitude and phase (deg) of each curve of the figure.

    Curves: each strategy as the thesis draws it, each with ropod's 20 Hz velocity filter,
    eq. (19) = eq. (26) (Q = 1; equal for K = 1 and half-nominal desired), the desired and
    the uncontrolled robot.
    """
    w = 2 * np.pi * FREQS_HZ
    real = frictionless(TABLE_I.value).y
    responses = {}
    for law in STRATEGIES:
        responses[law] = frequency_response(closed_loop(law, real, fig9_config(nominal_scale, law), "y"), w)
        responses[f"{law} with 20 Hz velocity filter"] = frequency_response(
            closed_loop(law, real, fig9_config(nominal_scale, law, velocity_filter=True), "y"), w)
        responses[f"{law} eq. {'(26)' if law == 'force-feedback' else '(19)'}"] = frequency_response(
            ideal_closed_loop(law, real, fig9_config(nominal_scale, law), "y"), w)
    d = fig9_config(nominal_scale, "impedance").desired.y
    s = 1j * w
    responses["desired"] = 1 / (d.mass * s**2 + d.damping * s)
    responses["uncontrolled"] = 1 / (real.mass * s**2 + real.damping * s)
    out = {"frequency_hz": FREQS_HZ}
    for name, h in responses.items():
        out[f"{name} magnitude m_per_N"] = np.abs(h)
        out[f"{name} phase deg"] = np.degrees(np.unwrap(np.angle(h)))
    return out


def bode_figure(data: dict[str, np.ndarray], title: str) -> Figure:
    fig = Figure(figsize=(7.5, 7.0), layout="constrained")
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    f = data["frequency_hz"]

    def draw(name, label, **kw):
        ax_m.loglog(f, data[f"{name} magnitude m_per_N"], label=label, **kw)
        ax_p.semilogx(f, data[f"{name} phase deg"], **kw)

    for n, law in enumerate(STRATEGIES):
        style, marker = STYLES[law]
        draw(law, f"{law} (as the thesis draws it: Q, no velocity filter)", color=COLOURS[law], ls=style,
             marker=marker, markevery=(8 * n, 25), ms=4, lw=1.5)
        draw(f"{law} with 20 Hz velocity filter", f"{law}, ropod's controller (20 Hz velocity filter)",
             color=COLOURS[law], ls="--", lw=0.9, alpha=0.8)
    draw("impedance eq. (19)", "eq. (19) = eq. (26): Q = 1", color="black", ls="none", marker="x", markevery=20, ms=5)
    draw("desired", "desired (M_d, D_d)", color="black", ls="--", lw=1.0)
    draw("uncontrolled", "uncontrolled robot (Table I)", color="gray", ls="-.", lw=1.0)
    ax_m.set_ylabel("|x / F_dist| [m/N]")
    ax_p.set_ylabel("phase of x / F_dist [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    ax_m.set_title(title)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    ax_m.legend(fontsize=6.5, loc="lower left")
    return fig


def _db(ratio) -> float:
    return float(20 * np.log10(ratio))


def _mag(data, name):
    return data[f"{name} magnitude m_per_N"]


def bode_section() -> Section:
    """Figs. 9 and 10 with the thesis's claims checked."""
    rows = []
    low = int(np.argmin(np.abs(FREQS_HZ - LOW_HZ)))
    fig9, fig10 = bode_data(1.0), bode_data(0.75)
    for law in STRATEGIES:
        err = _db(_mag(fig9, law)[low] / _mag(fig9, "desired")[low])
        rows.append(Row("Fig. 9", f"{law} / desired at {LOW_HZ} Hz [dB]", "equal at low frequency",
                        f"{err:+.4f} dB", Within(err, 0.0, LOW_TOL_DB, "dB")))
    band = (FREQS_HZ > OBSERVER_HZ) & (FREQS_HZ < BANDWIDTH_HZ)
    below = {}
    for form in ("", " with 20 Hz velocity filter"):
        ratio = _mag(fig9, f"admittance{form}")[band] / _mag(fig9, "uncontrolled")[band]
        below[form] = (_db(ratio.min()), FREQS_HZ[band][np.argmin(ratio)])
    (dip, f_dip), (dip_l, f_dip_l) = below[""], below[" with 20 Hz velocity filter"]
    rows.append(Row("Fig. 9", "admittance below the uncontrolled robot between 1 and 16.2 Hz [dB]",
                    "dips below nominal (feels heavier)",
                    f"{dip:+.2f} dB at {f_dip:.3g} Hz (with ropod's velocity filter {dip_l:+.2f} dB at {f_dip_l:.3g} Hz)",
                    Bound(dip, "<", 0.0, "dB")))
    for law in ("impedance", "force-feedback"):
        lowest = _db(np.min(_mag(fig9, law)[band] / _mag(fig9, "uncontrolled")[band]))
        rows.append(Row("Fig. 9", f"{law} vs the uncontrolled robot, 1-16.2 Hz, lowest [dB]",
                        "transition from desired to nominal (no admittance-like dip)",
                        f"{lowest:+.2f} dB", Bound(lowest, ">", DIP_TOL_DB, "dB")))
    for law in STRATEGIES:
        eq = "(26)" if law == "force-feedback" else "(19)"
        err = _db(_mag(fig10, law)[low] / _mag(fig10, f"{law} eq. {eq}")[low])
        rows.append(Row("Fig. 10", f"{law} / eq. {eq} at {LOW_HZ} Hz [dB]",
                        f"low-frequency gain follows eq. {eq}", f"{err:+.4f} dB", Within(err, 0.0, LOW_TOL_DB, "dB")))
    config = fig9_config(1.0, "admittance", velocity_filter=True)
    nominal = position_loop(TABLE_I.value.y, config, "y")
    m_nominal = margins(lambda w: frequency_response(nominal, w), 1e-4, 1e4)
    rows.append(Row("Sec. VI-D", "position-loop bandwidth, y axis, nominal model C_p G_n [Hz]",
                    f"{BANDWIDTH_HZ} Hz", f"{m_nominal.crossover_hz:.3f} Hz (phase margin {m_nominal.phase_margin_deg:.1f} deg)",
                    # printed with one decimal: +-0.05 Hz
                    Within(m_nominal.crossover_hz, BANDWIDTH_HZ, 0.05, "Hz")))
    running = running_margins(running_loop("admittance", frictionless(TABLE_I.value).y, config, "y", discrete=True))
    rows.append(Row("Sec. VI-D", "position-loop bandwidth, y axis, loop as it runs (1 kHz kernel) [Hz]",
                    f"{BANDWIDTH_HZ} Hz", f"{running.crossover_hz:.3f} Hz (phase margin {running.phase_margin_deg:.1f} deg)",
                    Within(running.crossover_hz, BANDWIDTH_HZ, 0.05, "Hz"),
                    Difference("the thesis's 16.2 Hz is the lead-lag on the nominal model (a perfect observer); "
                               "the loop as it runs adds the observer's -F_hat path and the kernel's hold",
                               "Position-loop bandwidth: the nominal model and the loop as it runs")))
    figures = {"fig9_bode_nominal_equals_real.png": bode_figure(fig9, "Fig. 9: y axis, nominal = real"),
               "fig10_bode_nominal_075_real.png": bode_figure(fig10, "Fig. 10: y axis, nominal = 0.75 real")}
    captions = {
        "fig9_bode_nominal_equals_real.png":
            "x / F_dist on the y axis, nominal = real, K = 1, desired half the nominal: the three laws as the "
            "thesis draws them (one Q at 1 Hz, no velocity filter; impedance and force feedback coincide), the "
            "same with ropod's 20 Hz velocity filter (dashed), eq. (19) = eq. (26), the desired and the "
            "uncontrolled robot. Magnitude and phase.",
        "fig10_bode_nominal_075_real.png":
            "As Fig. 9 with nominal = 0.75 real: at low frequency the laws follow eq. (19) = eq. (26), "
            "not the desired system.",
    }
    notes = [
        "Closed loops built by python-control from the controller's blocks, friction off; K = 1, M_d and "
        "D_d half the nominal, as in Section VI-D. The thesis's curves have one Q (1 Hz, first order) and "
        "no velocity filter (its admittance dip, -20 dB near 6.2 Hz, is what it draws); ropod's controller "
        "also filters the encoder velocity at 20 Hz (dashed).",
        "Lead-lag reading that gives the printed 16.2 Hz: DC gain 300 N/m, zero at 0.01 Hz, pole at 20 Hz.",
        "The printed closed loops (17), (22), (25) carry Q^2 where the block diagrams with one Q "
        "give Q; see docs/theory.md.",
    ]
    return Section("Transfer functions: Figures 9 and 10", rows, figures, notes,
                   {"fig9_bode_nominal_equals_real.npz": fig9, "fig10_bode_nominal_075_real.npz": fig10}, captions)


MAP_MASSES = np.linspace(36.0, 500.0, 233)
MAP_RATIOS = np.linspace(0.5, 1.5, 201)


def map_section() -> Section:
    """Stability map (impedance, admittance, force feedback) over real mass x nominal/real at 1 Hz."""
    masses, ratios = MAP_MASSES, MAP_RATIOS
    damping_per_kg = TABLE_I.value.y.damping / TABLE_I.value.y.mass
    fig = Figure(figsize=(10.0, 3.8), layout="constrained")
    axes = fig.subplots(1, 3, sharey=True)
    rows = []
    data = {"mass_real_kg": masses, "nominal_over_real": ratios,
            "eq20_boundary_nominal_over_real": 1 + TABLE_IV.y.mass / masses}
    for ax, law in zip(axes, STRATEGIES):
        m = stability_map(law, masses, ratios, [1.0], damping_per_kg=damping_per_kg,
                          mass_desired=TABLE_IV.y.mass, damping_desired=TABLE_IV.y.damping)
        data[f"stable_{law.replace('-', '_')}"] = m.stable[:, :, 0]
        ax.contourf(masses, ratios, m.stable[:, :, 0].T.astype(float), levels=[-0.5, 0.5, 1.5],
                    colors=["tab:red", "tab:green"], alpha=0.6)
        if law != "force-feedback":  # its eq. (27) boundary, nominal/real = (K + 1)/K = 2, is off the map
            ax.plot(masses, data["eq20_boundary_nominal_over_real"], "k--", lw=1,
                    label="eq. (20) boundary: M_n = M_r + M_d")
        ax.axhline(1.0, color="black", lw=0.8, ls=":", label="nominal = real")
        ax.set_title(law)
        ax.set_xlabel("real mass [kg]")
        below = m.stable[:, ratios <= 1.0, 0]
        bad = [(masses[i], ratios[j]) for i, j in zip(*np.nonzero(~below))]
        if bad:
            data[f"unstable_{law.replace('-', '_')}_mass_real_kg"] = np.array([b[0] for b in bad])
            data[f"unstable_{law.replace('-', '_')}_nominal_over_real"] = np.array([b[1] for b in bad])
            ax.plot([b[0] for b in bad], [b[1] for b in bad], "x", color="darkred", ms=10, mew=2.5, clip_on=False,
                    zorder=5,
                    label="unstable with nominal <= real")
            ax.legend(fontsize=7, loc="lower left")
        where = (f"{len(bad)} unstable, {min(b[0] for b in bad):.0f}-{max(b[0] for b in bad):.0f} kg at nominal/real "
                 f"{min(b[1] for b in bad):.2f}-{max(b[1] for b in bad):.2f}") if bad else "none unstable"
        claim = Bound(len(bad), "<=", 0, "unstable designs")
        if law == "admittance":
            rows.append(Row("Sec. VI-B", f"{law}: stable for every nominal <= real (36-500 kg, 1 Hz)",
                            "same criteria as impedance (nominal <= real is stable)", where, claim,
                            Difference("Section VI-B assumes a perfect position loop; the fixed lead-lag (tuned "
                                       "for 36.5 kg) loses its last gain margin on a base far heavier than "
                                       "its nominal",
                                       "Admittance on a heavy base: the fixed lead-lag")))
        else:
            rows.append(Row("Sec. VI", f"{law}: stable for every nominal <= real (36-500 kg, 1 Hz)",
                            "conservative rule: nominal <= real is stable", where, claim))
    axes[0].set_ylabel("nominal / real, mass and damping [-]")
    axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle("Closed-loop stability with the real Q (1 Hz): green stable, red unstable; desired Table IV")
    notes = ["Routh-Hurwitz on the batched characteristic polynomials of ropod.analysis.maps (continuous "
             "time, 20 Hz velocity filter); the benchmark times 10^6 points (mass x ratio x observer bandwidth)."]
    captions = {"stability_map.png": "Stable (green) and unstable (red) designs over real mass and nominal/real "
                                     "ratio, eq. (20)'s boundary (dashed; force feedback's eq. (27) boundary, "
                                     "nominal/real = 2, is off the map), nominal = real (dotted) and the unstable "
                                     "designs with nominal <= real (crosses)."}
    return Section("Stability maps (beyond the thesis)", rows, {"stability_map.png": fig}, notes,
                   {"stability_map.npz": data}, captions)


__all__ = ["bode_data", "bode_figure", "bode_section", "fig9_config", "map_section"]
