"""Tables I and II: the identification procedures on a simulated TURTLE, paper versus ours.

Table I (Appendix A-C): constant-speed and constant-acceleration experiments
through the base protocol on a plant with Table I's central values and
TURTLE-like encoders with noise; the recovered damping, Coulomb friction and
mass/inertia must fall inside the printed intervals (x, y masses were weighed:
no interval, checked within 1 %).

Table II (Section VII-B): four repeated quick mass runs (different noise
seeds) on the unloaded robot, mass (x) and inertia (phi) in separate
experiments; every estimate must be below the true 36.5 kg / 0.73 kg m^2 and
within 15 % of it.

No new physics here: the procedures live in :mod:`ropod.identify`, the
simulated base in :mod:`ropod.sim.base`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..identify.friction import (
    FrictionFit,
    InertiaFit,
    measure_friction,
    measure_inertia,
)
from ..identify.quick_mass import QuickMassResult, quick_mass
from ..params import AXES, TABLE_I
from ..plant.decoupled import FrictionCurve
from ..plant.sensors import Encoders, count_noise
from ..sim.base import SimulatedBase
from .plots import UNITS, force_speed_plot
from .section import Between, Difference, Row, Section, Within

# Half a count of seeded encoder noise, as the felt-dynamics reproduction uses.
NOISE_COUNTS = 0.5
SEED = 2017
# The thesis prints no static friction level; Fig. 17 sketches static above
# Coulomb with a Stribeck decay. Assumed here: static = 1.1 x Coulomb,
# decaying over 0.02 m/s (rad/s). Only the quick mass procedure sees it (the
# constant-speed runs stay above 0.1 m/s, where it has decayed to e^-25).
STATIC_RATIO = 1.1
STRIBECK_VELOCITY = 0.02
FRICTION = {a: FrictionCurve(static=STATIC_RATIO * TABLE_I.value.axis(a).coulomb,
                             stribeck_velocity=STRIBECK_VELOCITY) for a in AXES}

# Table II of the thesis: estimated mass (kg) and inertia (kg m^2), four experiments
TABLE_II = {"x": (31.41, 30.63, 30.68, 31.65), "phi": (0.579, 0.591, 0.564, 0.581)}
TABLE_II_SEEDS = (1, 2, 3, 4)
FIG = {"x": 19, "y": 20, "phi": 21}
MASS_TOLERANCE = 0.01  # weighed masses (no printed interval): within 1 %
# Section VII-B calls the actual mass 36.1 kg (its Table II deviations are against it); Table I
# weighed 36.5 kg (docs/theory.md, errata). The thesis's inertia truth is Table I's 0.73 kg m^2.
TABLE_II_STATED_TRUTH = {"x": 36.1, "phi": 0.73}
QUICK_DIFFERENCE = Difference(
    "the same estimator, tightened where its guarantee allows (slow final breakaway ramps, a sine three times "
    "the static friction at 4 Hz, feed-forward timed to the ideal motion), loses less of the mass or inertia to friction",
    "Quick mass identification: ours against Table II")


def encoders(seed: int = SEED) -> Encoders:
    return Encoders(noise_std=count_noise(NOISE_COUNTS), seed=seed)


def table_i_base(seed: int = SEED) -> SimulatedBase:
    """The simulated TURTLE: Table I's values, the assumed low-speed friction, noisy encoders."""
    return SimulatedBase(TABLE_I.value, FRICTION, encoders=encoders(seed))


def identification_runs() -> int:
    """Progress ticks :func:`identification_section` makes (one per experiment)."""
    return 2 * len(AXES) + 2 * len(TABLE_II_SEEDS)


def run_table_i(progress=None) -> dict[str, tuple[FrictionFit, InertiaFit]]:
    """Appendix A-C on each axis: constant-speed fit, then constant acceleration."""
    out = {}
    for axis in AXES:
        base = table_i_base()
        fit = measure_friction(base, axis, raise_on_failure=True)
        if progress:
            progress()
        inertia = measure_inertia(base, axis, fit.damping.value, fit.coulomb.value,
                                  raise_on_failure=True)
        if progress:
            progress()
        out[axis] = (fit, inertia)
    return out


def run_table_ii(progress=None) -> dict[str, list[QuickMassResult]]:
    """Section VII-B: four quick mass runs per axis (x: mass, phi: inertia) on the unloaded robot."""
    out = {}
    for axis in TABLE_II:
        runs = []
        for seed in TABLE_II_SEEDS:
            runs.append(quick_mass(table_i_base(seed), axis, raise_on_failure=True))
            if progress:
                progress()
        out[axis] = runs
    return out


def friction_figure(fits: dict[str, FrictionFit]) -> Figure:
    """Figs. 19-21: force at constant speed, the fit, and Table I's printed lines."""
    fig = Figure(figsize=(11.0, 3.8), layout="constrained")
    for n, axis in enumerate(AXES):
        f = fits[axis]
        lo, mid, hi = TABLE_I.lower.axis(axis), TABLE_I.value.axis(axis), TABLE_I.upper.axis(axis)
        # the fit lies on Table I's line where they agree: say how close
        # (0 to the fastest measured speed; a line's largest gap is at an end)
        ends = np.array([0.0, float(np.max(f.speeds))])
        gap = np.max(np.abs((f.coulomb.value - mid.coulomb) + (f.damping.value - mid.damping) * ends))
        unit = "N m" if axis == "phi" else "N"
        force_speed_plot(fig.add_subplot(1, 3, n + 1), axis, f.speeds, f.forces, f.damping.value,
                         f.coulomb.value, points="mean force at constant speed",
                         fit=f"fit: D = {f.damping.value:.4g}, F_c = {f.coulomb.value:.4g}",
                         ylabel="force", title=f"Fig. {FIG[axis]}: {axis}", fontsize=7,
                         lines=((f"Table I (the fit within {gap:.2g} {unit} of it)", mid, ":", "k"),
                                ("Table I bounds", lo, "--", "tab:green"),
                                (None, hi, "--", "tab:green")))
    return fig


def _estimate_text(est) -> str:
    return f"{est.value:.4g} (95 %: {est.lower:.4g} .. {est.upper:.4g})"


def identification_section(progress=None) -> Section:
    """Tables I and II as one report section (checks, Figs. 19-21, notes)."""
    table_i = run_table_i(progress)
    table_ii = run_table_ii(progress)
    rows: list[Row] = []
    for axis, (fit, inertia) in table_i.items():
        force_unit, mass_unit, damping_unit = UNITS[axis].force, UNITS[axis].mass, UNITS[axis].damping
        lo, mid, hi = TABLE_I.lower.axis(axis), TABLE_I.value.axis(axis), TABLE_I.upper.axis(axis)
        for name, est, unit in (("damping", fit.damping, damping_unit),
                                ("coulomb", fit.coulomb, force_unit)):
            low, value, high = getattr(lo, name), getattr(mid, name), getattr(hi, name)
            rows.append(Row(
                "Table I", f"{name} {axis} [{unit}]",
                paper=f"{value:.4g} ± {high - value:.3g}",
                ours=f"{_estimate_text(est)}; simulated {value:.4g} "
                     f"{'inside' if est.contains(value) else 'outside'} our interval",
                criterion=Between(est.value, low, high, unit)))
        m_lo, m, m_hi = lo.mass, mid.mass, hi.mass
        weighed = m_lo == m_hi
        quantity = "inertia" if axis == "phi" else "mass"
        rows.append(Row(
            "Table I", f"{quantity} {axis} [{mass_unit}] (constant acceleration)",
            paper=f"{m:.4g} (weighed)" if weighed else f"{m:.4g} ± {m_hi - m:.3g}",
            ours=f"{_estimate_text(inertia.mass)}; mean force / mean accel {inertia.ratio:.4g}",
            criterion=(Within(inertia.mass.value, m, MASS_TOLERANCE * m, mass_unit) if weighed
                       else Between(inertia.mass.value, m_lo, m_hi, mass_unit))))
    for axis, runs in table_ii.items():
        true = TABLE_I.value.axis(axis).mass
        unit = UNITS[axis].mass
        quantity = "inertia" if axis == "phi" else "mass"
        for n, (paper, run) in enumerate(zip(TABLE_II[axis], runs)):
            # Section VII-A's guarantee: never above the truth; the use: within 15 % below it
            rows.append(Row(
                "Table II", f"experiment {n + 1}: {quantity} [{unit}], below the truth and within 15 %",
                paper=f"{paper:.4g} ({paper / true - 1:+.1%} vs {true:g})",
                ours=(f"{run.mass:.4g} ({run.mass / true - 1:+.1%}); travel "
                      f"{run.travel * (1e3 if axis != 'phi' else 1):.3g} "
                      f"{'mm' if axis != 'phi' else 'rad'}, {run.duration:.1f} s"),
                criterion=Between(run.mass, 0.85 * true, true, unit)))
        paper_dev = [p / true - 1 for p in TABLE_II[axis]]
        ours_dev = float(np.mean([r.mass for r in runs]) / true - 1)
        stated = TABLE_II_STATED_TRUTH[axis]
        # agreement within the spread of the thesis's own four runs (half their range)
        spread = (max(paper_dev) - min(paper_dev)) / 2
        rows.append(Row(
            "Table II", f"mean deviation of the four {quantity} estimates from the truth [%]",
            paper=f"{100 * np.mean(paper_dev):+.1f} % vs {true:g}" + (
                f" ({100 * (np.mean(TABLE_II[axis]) / stated - 1):+.1f} % vs the {stated:g} it states)"
                if stated != true else ""),
            ours=f"{100 * ours_dev:+.1f} %",
            criterion=Within(100 * ours_dev, 100 * float(np.mean(paper_dev)), 100 * spread, "%"),
            difference=QUICK_DIFFERENCE))
    x_runs = table_ii["x"]
    notes = [
        f"Plant: Table I central values (x, y masses 36.5 kg as weighed), static friction "
        f"{STATIC_RATIO:g} x Coulomb with a Stribeck decay over {STRIBECK_VELOCITY:g} m/s or rad/s "
        "(assumed: the thesis prints no static level), 1 kHz; encoders 4.6e-5 m / 2.3e-4 rad per "
        f"count with {NOISE_COUNTS:g} count of seeded noise (seed {SEED}; Table II seeds "
        f"{', '.join(map(str, TABLE_II_SEEDS))}). The procedures see only the base protocol "
        "(encoder positions, commanded force).",
        "Table I protocol (Appendix A-C): a PD position controller on the encoder tracks "
        "trapezoids (1 m/s^2 or 3 rad/s^2 ramps, 1 s settling, 2 s window) at 12 speeds on x, y "
        "(0.1-1.2 m/s) and 10 on phi (0.3-3 rad/s), alternating direction; line fit of the mean "
        "force against the encoder speed with t-distribution 95 % bounds. Mass/inertia: four "
        "constant-acceleration references, force minus the fitted damping and friction, line fit "
        "against the measured acceleration.",
        "Table II: the thesis's estimates are 13-16 % (mass) and 19-23 % (inertia) below the "
        "truth; ours are a few per cent below it. Same estimator (input amplitude over "
        "acceleration amplitude at the excitation), tightened where the guarantee allows: slow "
        "final breakaway ramps keep the feed-forward close to the static friction, the sine "
        "amplitude is 3 x that friction, 4 Hz keeps the speeds low (real friction near the "
        "static level), and the feed-forward is timed to the ideal motion "
        "(ropod.identify.quick_mass explains why the estimate cannot exceed the mass).",
        "Erratum: Section VII-B calls the robot's actual mass 36.1 kg; Table I (weighed) and "
        "Table V's arithmetic need 36.5 kg (docs/theory.md), which is the truth used here.",
        f"Quick mass on x: travel {min(r.travel for r in x_runs) * 1e3:.3g}-"
        f"{max(r.travel for r in x_runs) * 1e3:.3g} mm peak to peak, "
        f"{min(r.duration for r in x_runs):.1f}-{max(r.duration for r in x_runs):.1f} s each.",
    ]
    figures = {"fig19_21_friction_fits.png": friction_figure({a: v[0] for a, v in table_i.items()})}
    captions = {"fig19_21_friction_fits.png": "Per axis: the mean force at each constant speed (points), its line fit, "
                                              "Table I's line and the lines at its interval's ends."}
    return Section("Identification: Tables I and II (Appendix A-C, Section VII)", rows, figures, notes,
                   captions=captions)


__all__ = ["FRICTION", "TABLE_II", "encoders", "friction_figure", "identification_runs",
           "identification_section", "run_table_i", "run_table_ii", "table_i_base"]
