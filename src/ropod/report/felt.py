"""Figures 11-13 and Table V: felt damping, friction and mass versus the thesis.

Each function returns data (rows of plain values) and, where there is one, a
matplotlib figure; no new physics here (that lives in ``analysis.felt``).
"""

from __future__ import annotations

from matplotlib.figure import Figure

from ..analysis.felt import FeltDynamics, expected_bounds, expected_felt
from ..control import ControllerConfig
from ..params import TABLE_I, IdentifiedRobot
from .plots import UNITS, force_speed_plot
from .section import AllOf, Between, Row, Section, Within

FIGURE_NUMBER = {"x": 11, "y": 12, "phi": 13}
# Table V of the thesis: (lower bound estimate, expected, upper bound estimate)
TABLE_V = {"x": (18.71, 21.5, 22.78), "y": (18.71, 21.5, 22.78), "phi": (0.325, 0.360, 0.464)}


def felt_velocity_figure(felt: FeltDynamics, config: ControllerConfig,
                         identified: IdentifiedRobot = TABLE_I) -> Figure:
    """Fig. 11/12/13: push needed at constant speed, fit (red), eq. (28) bounds (green)."""
    axis = felt.axis
    lo, hi = expected_bounds(identified, axis, config.nominal.axis(axis), config.desired.axis(axis))
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    force_speed_plot(fig.add_subplot(), axis, felt.speeds, felt.forces, felt.damping.value, felt.coulomb.value,
                     points="simulated push at constant speed",
                     fit=f"fit: D_e = {felt.damping.value:.4g}, F_c,e = {felt.coulomb.value:.4g}",
                     ylabel="push", title=f"Fig. {FIGURE_NUMBER[axis]}: felt damping and friction, {axis} axis",
                     lines=(("eq. (28) bounds from Table I", lo, "--", "tab:green"), (None, hi, "--", "tab:green")))
    return fig


def felt_section(felts: dict[str, FeltDynamics], config: ControllerConfig,
                 identified: IdentifiedRobot = TABLE_I) -> Section:
    """Table V and Figs. 11-13 as one report section with checked rows."""
    rows: list[Row] = []
    figures = {}
    for axis, felt in felts.items():
        nominal, desired = config.nominal.axis(axis), config.desired.axis(axis)
        expected = expected_felt(identified.value.axis(axis), nominal, desired)
        lo, hi = expected_bounds(identified, axis, nominal, desired)
        force_unit, mass_unit, damping_unit = UNITS[axis].force, UNITS[axis].mass, UNITS[axis].damping
        for name, est, exp, low, high, unit in (
            ("damping", felt.damping, expected.damping, lo.damping, hi.damping, damping_unit),
            ("coulomb", felt.coulomb, expected.coulomb, lo.coulomb, hi.coulomb, force_unit),
        ):
            rows.append(Row(
                f"Fig. {FIGURE_NUMBER[axis]}", f"felt {name} {axis} [{unit}]",
                paper=f"inside eq. (28) bounds [{low:.4g}, {high:.4g}]",
                ours=f"{est.value:.4g} (95 %: {est.lower:.4g} .. {est.upper:.4g})",
                criterion=Between(est.value, low, high, unit)))
        paper_lo, paper_exp, paper_hi = TABLE_V[axis]
        # eq. (28) within 5 %: the observer's lag adds tau (1 - M_d/M_n) D_d (+0.5 % on x, y, +1.3 % on
        # phi, docs/theory.md) and the line fit's 95 % interval is about 2 % wide
        rows.append(Row(
            "Table V", f"felt {'inertia' if axis == 'phi' else 'mass'} {axis} [{mass_unit}]",
            paper=f"expected {paper_exp:g}, measured bounds [{paper_lo:g}, {paper_hi:g}]",
            ours=(f"{felt.mass.value:.4g} (95 %: {felt.mass.lower:.4g} .. {felt.mass.upper:.4g}); "
                  f"eq. (28) {expected.mass:.4g}"),
            criterion=AllOf((Within(felt.mass.value, expected.mass, 0.05 * expected.mass, mass_unit),
                             Between(felt.mass.value, paper_lo, paper_hi, mass_unit)))))
        figures[f"fig{FIGURE_NUMBER[axis]}_felt_{axis}.png"] = felt_velocity_figure(felt, config, identified)
    notes = [
        "Real robot: Table I (central values); nominal: Table III; desired: Table IV; Q: 1 Hz, "
        "first order; 1 kHz; encoders 4.6e-5 m / 2.3e-4 rad per count with half a count of noise.",
        "Protocol of Section VIII: a simulated person holds each speed (force-limited PI hand), "
        "the mean push over 2 s after 2 s of settling is one point; line fit with t-distribution "
        "95 % bounds. Mass: constant-acceleration runs, push minus fitted damping and friction, "
        "line fit against acceleration.",
        "Felt mass above eq. (28) by tau (1 - M_d/M_n) D_d: the observer's lag tau = 1/g + 1/omega_v "
        "adds this to the felt mass (derived in docs/theory.md); about +0.5 % on x, y and +1.3 % on phi.",
        "Table V's bounds in the thesis are its measured bounds; the mass row checks ours "
        "against eq. (28) within 5 % and inside those bounds.",
    ]
    captions = {f"fig{FIGURE_NUMBER[a]}_felt_{a}.png":
                f"The simulated person's mean push at each constant speed on {a} (points), its line fit, and "
                "the lines of eq. (28) at the ends of Table I's intervals." for a in felts}
    data = {f"fig{FIGURE_NUMBER[a]}_felt_{a}.npz": {"speed": f.speeds, "push": f.forces, "accel": f.accels,
                                                     "inertial_push": f.accel_forces} for a, f in felts.items()}
    return Section("Felt dynamics: Figures 11-13 and Table V", rows, figures, notes, data, captions)
