"""Figures 9 and 10 (Bode magnitude of the three strategies, y axis) and the stability map figure."""

from __future__ import annotations

import control as ct
import numpy as np
from matplotlib.figure import Figure

from ..analysis.frequency import frictionless
from ..analysis.loops import (
    STRATEGIES,
    closed_loop,
    frequency_response,
    ideal_closed_loop,
    position_loop,
)
from ..analysis.maps import stability_map
from ..control.controller import ControllerConfig
from ..params import TABLE_I, TABLE_IV, AxisParams, RobotParams
from .section import Check, Section

FREQS_HZ = np.logspace(-3, 2, 400)
LOW_HZ = 0.002        # "low frequency": 500 x below the 1 Hz observer
OBSERVER_HZ = 1.0
COLOURS = {"impedance": "tab:blue", "admittance": "tab:orange", "force-feedback": "tab:green"}


def fig9_config(nominal_scale: float, law: str) -> ControllerConfig:
    """Section VI-D: Table I real, nominal = scale x real, K = 1, M_d and D_d half the nominal."""
    nominal = RobotParams(*(a.scaled(nominal_scale) for a in TABLE_I.value))
    desired = RobotParams(*(AxisParams(a.mass / 2, a.damping / 2, 0.0) for a in nominal))
    return ControllerConfig(nominal=frictionless(nominal), desired=desired, law=law)


def bode_data(nominal_scale: float) -> dict[str, np.ndarray]:
    """|x/F_dist| (m/N) on FREQS_HZ for each strategy, the desired and the uncontrolled robot."""
    w = 2 * np.pi * FREQS_HZ
    real = frictionless(TABLE_I.value).y
    out = {}
    for law in STRATEGIES:
        out[law] = np.abs(frequency_response(closed_loop(law, real, fig9_config(nominal_scale, law), "y"), w))
    d = fig9_config(nominal_scale, "impedance").desired.y
    s = 1j * w
    out["desired"] = np.abs(1 / (d.mass * s**2 + d.damping * s))
    out["uncontrolled"] = np.abs(1 / (real.mass * s**2 + real.damping * s))
    for law in STRATEGIES:
        ideal = ideal_closed_loop(law, real, fig9_config(nominal_scale, law), "y")
        out[f"{law} ideal"] = np.abs(frequency_response(ideal, w))
    return out


def bode_figure(data: dict[str, np.ndarray], title: str) -> Figure:
    fig = Figure(figsize=(7.0, 4.4), layout="constrained")
    ax = fig.add_subplot()
    for law in STRATEGIES:
        ax.loglog(FREQS_HZ, data[law], color=COLOURS[law], label=law)
    ax.loglog(FREQS_HZ, data["desired"], "k--", label="desired (M_d, D_d)")
    ax.loglog(FREQS_HZ, data["uncontrolled"], ":", color="gray", label="uncontrolled robot")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("|x / F_dist| [m/N]")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def _db(ratio) -> float:
    return float(20 * np.log10(ratio))


def bode_section() -> Section:
    """Figs. 9 and 10 with the thesis's claims checked."""
    checks = []
    low = np.argmin(np.abs(FREQS_HZ - LOW_HZ))
    fig9, fig10 = bode_data(1.0), bode_data(0.75)
    for law in STRATEGIES:
        err = _db(fig9[law][low] / fig9["desired"][low])
        checks.append(Check("Fig. 9", f"{law} / desired at {LOW_HZ} Hz [dB]", "equal at low frequency",
                            f"{err:+.4f} dB", abs(err) < 0.05))
    band = (FREQS_HZ > OBSERVER_HZ) & (FREQS_HZ < 16.2)
    dip = _db(np.min(fig9["admittance"][band] / fig9["uncontrolled"][band]))
    f_dip = FREQS_HZ[band][np.argmin(fig9["admittance"][band] / fig9["uncontrolled"][band])]
    checks.append(Check("Fig. 9", "admittance below the uncontrolled robot between 1 and 16.2 Hz [dB]",
                        "dips below nominal (feels heavier)", f"{dip:+.2f} dB at {f_dip:.3g} Hz", dip < 0))
    for law in ("impedance", "force-feedback"):
        lowest = _db(np.min(fig9[law][band] / fig9["uncontrolled"][band]))
        # ropod's 20 Hz velocity filter L costs 0.26 dB near 12 Hz (none without it)
        checks.append(Check("Fig. 9", f"{law} vs the uncontrolled robot, 1-16.2 Hz, lowest [dB]",
                            "transition from desired to nominal (no admittance-like dip)",
                            f"{lowest:+.2f} dB", lowest > -0.5))
    for law in STRATEGIES:
        err = _db(fig10[law][low] / fig10[f"{law} ideal"][low])
        eq = "(26)" if law == "force-feedback" else "(19)"
        checks.append(Check("Fig. 10", f"{law} / eq. {eq} at {LOW_HZ} Hz [dB]",
                            f"low-frequency gain follows eq. {eq}", f"{err:+.4f} dB", abs(err) < 0.05))
    gm, pm, wg, wc = ct.margin(position_loop(TABLE_I.value.y, fig9_config(1.0, "admittance"), "y"))
    checks.append(Check("Sec. VI-D", "position-loop bandwidth, y axis [Hz]", "16.2 Hz",
                        f"{wc / (2 * np.pi):.2f} Hz (phase margin {pm:.1f} deg)",
                        abs(wc / (2 * np.pi) - 16.2) <= 0.2))
    figures = {"fig9_bode_nominal_equals_real.png": bode_figure(fig9, "Fig. 9: y axis, nominal = real"),
               "fig10_bode_nominal_075_real.png": bode_figure(fig10, "Fig. 10: y axis, nominal = 0.75 real")}
    notes = [
        "Closed loops built by python-control from the controller's own blocks (real Q at 1 Hz, "
        "first order, with ropod's 20 Hz velocity filter L), friction off; K = 1, M_d and D_d half "
        "the nominal, as in Section VI-D.",
        "Lead-lag reading that gives the printed 16.2 Hz: DC gain 300 N/m, zero at 0.01 Hz, pole at 20 Hz.",
        "The printed closed loops (17), (22), (25) carry Q^2 where the block diagrams with one Q "
        "give Q; see docs/theory.md. With nominal = real and K = 1 / half-nominal desired, "
        "impedance and force feedback coincide exactly (k - 1 = K = 1, D_n - k D_d = 0).",
    ]
    return Section("Transfer functions: Figures 9 and 10", checks, figures, notes)


def map_section() -> Section:
    """Stability map (impedance, admittance, force feedback) over real mass x nominal/real at 1 Hz."""
    masses = np.linspace(36.0, 500.0, 233)
    ratios = np.linspace(0.5, 1.5, 201)
    damping_per_kg = TABLE_I.value.y.damping / TABLE_I.value.y.mass
    fig = Figure(figsize=(10.0, 3.6), layout="constrained")
    axes = fig.subplots(1, 3, sharey=True)
    checks = []
    data = {"mass_real_kg": masses, "nominal_over_real": ratios}
    for ax, law in zip(axes, STRATEGIES):
        m = stability_map(law, masses, ratios, [1.0], damping_per_kg=damping_per_kg,
                          mass_desired=TABLE_IV.y.mass, damping_desired=TABLE_IV.y.damping)
        data[f"stable_{law.replace('-', '_')}"] = m.stable[:, :, 0]
        ax.contourf(masses, ratios, m.stable[:, :, 0].T.astype(float), levels=[-0.5, 0.5, 1.5],
                    colors=["tab:red", "tab:green"], alpha=0.6)
        ax.plot(masses, 1 + TABLE_IV.y.mass / masses, "k--", lw=1, label="eq. (20): M_n = M_r + M_d")
        ax.set_title(law)
        ax.set_xlabel("real mass [kg]")
        frac = float(m.stable.mean())
        below = m.stable[:, ratios <= 1.0, 0]
        bad = [f"{masses[i]:.0f} kg at {ratios[j]:.2f}" for i, j in zip(*np.nonzero(~below))]
        if law == "admittance":
            # Section VI-B assumes a perfect position loop; a fixed lead-lag is not one
            checks.append(Check("Sec. VI-B", f"{law}: unstable designs with nominal <= real (36-500 kg, 1 Hz)",
                                "same criteria as impedance if the position loop were perfect",
                                f"{len(bad)} with the fixed lead-lag: {', '.join(bad) or 'none'}; "
                                f"stable fraction {frac:.3f}", bool(bad) and len(bad) < 0.01 * below.size))
        else:
            checks.append(Check("Sec. VI", f"{law}: stable for every nominal <= real (36-500 kg, 1 Hz)",
                                "conservative rule: nominal <= real is stable",
                                f"{'yes' if not bad else 'no: ' + ', '.join(bad)}; stable fraction {frac:.3f}",
                                not bad))
    axes[0].set_ylabel("nominal / real (mass and damping)")
    axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle("Closed-loop stability with the real Q (1 Hz), green = stable; desired Table IV")
    notes = ["Routh-Hurwitz on the batched characteristic polynomials of ropod.analysis.maps; the "
             "benchmark times 10^6 points (mass x ratio x observer bandwidth)."]
    return Section("Stability maps (beyond the thesis)", checks, {"stability_map.png": fig}, notes,
                   {"stability_map.npz": data})
