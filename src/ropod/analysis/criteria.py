"""Stability and passivity criteria (eqs. 20, 27, 34, 40) and the numeric closed-loop poles.

The thesis's criteria assume Q = 1 (design guidelines); the numeric poles use
the real filters, in continuous time and exactly as the 1 kHz kernel runs
(discrete). The free integrator (pole at s = 0, z = 1: no stiffness, by
design) is reported but not counted as unstable. Without a known real base
the conservative case real = nominal is checked (Section VI-A).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import control as ct
import numpy as np

from ..control.controller import ControllerConfig, inner_loop_poles
from ..params import AXES, RobotParams
from .frequency import frictionless
from .loops import closed_loop, position_loop

ZERO_POLE_TOL = 1e-7  # |s| (rad/s) or |z - 1| below which a pole is the free integrator


@dataclass(frozen=True)
class Criterion:
    """One check: positive ``margin`` passes (``passed``); ``rule`` says what is checked."""

    axis: str
    name: str
    rule: str
    margin: float
    passed: bool

    def as_dict(self) -> dict:
        return {"axis": self.axis, "name": self.name, "rule": self.rule,
                "margin": self.margin, "passed": self.passed}


@dataclass(frozen=True)
class AxisReport:
    axis: str
    criteria: list[Criterion]
    poles: np.ndarray            # continuous closed loop x/F_dist, rad/s
    poles_discrete: np.ndarray   # the kernel's loop, z-plane
    position_loop_margins: dict | None  # admittance only: gain margin, phase margin, crossover


def _ideal_criteria(axis, strategy, real, nominal, desired, gain) -> list[tuple[str, str, float, bool]]:
    if strategy in ("impedance", "admittance"):
        fc = real.coulomb - nominal.coulomb + desired.coulomb
        return [
            ("eq. (20) felt mass", "M_r - M_n + M_d > 0", real.mass - nominal.mass + desired.mass, False),
            ("eq. (20) felt damping", "D_r - D_n + D_d > 0", real.damping - nominal.damping + desired.damping, False),
            ("eq. (34) friction passive", "F_c,r - F_c,n + F_c,d > 0 (= 0 only without friction)", fc,
             desired.coulomb == 0.0),
        ]
    return [
        ("eq. (27) damping", "(D_r - D_n) K + D_r > 0", (real.damping - nominal.damping) * gain + real.damping, False),
        ("eq. (27) mass (corrected sign)", "(M_r - M_n) K + M_r > 0", (real.mass - nominal.mass) * gain + real.mass, False),
        ("eq. (40) friction passive", "F_c,r + K (F_c,r - F_c,n) > 0 (= 0 only without friction)",
         real.coulomb + gain * (real.coulomb - nominal.coulomb), real.coulomb == 0.0),
    ]


def _growing(poles: np.ndarray, discrete: bool) -> tuple[np.ndarray, float]:
    """Poles other than the free integrator, and the stability margin."""
    if discrete:
        rest = poles[np.abs(poles - 1.0) > ZERO_POLE_TOL]
        return rest, (1.0 - np.abs(rest).max()) if rest.size else 1.0
    rest = poles[np.abs(poles) > ZERO_POLE_TOL]
    return rest, (-rest.real.max()) if rest.size else np.inf


def check_axis(config: ControllerConfig, real: RobotParams | None, axis: str) -> AxisReport:
    """Every criterion for one axis of ``config`` on ``real`` (real = nominal if None)."""
    strategy = config.law
    real = real if real is not None else config.nominal
    r, n, d = real.axis(axis), config.nominal.axis(axis), config.desired.axis(axis)
    rows = [Criterion(axis, name, rule, float(m), bool(m >= 0 if allow_zero else m > 0))
            for name, rule, m, allow_zero in _ideal_criteria(axis, strategy, r, n, d, config.force_gain)]
    lin = replace(config, nominal=frictionless(config.nominal), desired=frictionless(config.desired), real=None)
    r_lin = frictionless(real).axis(axis)
    poles = np.asarray(closed_loop(strategy, r_lin, lin, axis).poles())
    _, m_c = _growing(poles, False)
    rows.append(Criterion(axis, "closed-loop poles, real Q (continuous)",
                          "Re(s) < 0 except the free integrator s = 0", float(m_c), bool(m_c > 0)))
    poles_d = np.asarray(closed_loop(strategy, r_lin, lin, axis, discrete=True).poles())
    _, m_d = _growing(poles_d, True)
    rows.append(Criterion(axis, f"closed-loop poles, kernel at {1 / config.dt:g} Hz (discrete)",
                          "|z| < 1 except the free integrator z = 1", float(m_d), bool(m_d > 0)))
    margins = None
    if strategy == "impedance":
        z = inner_loop_poles(n.mass, d.mass, config.observer, config.dt)
        m = 1.0 - float(np.abs(z).max())
        rows.append(Criterion(axis, "F_in loop (discrete)", "|z| < 1 of (z - a)^n + (k-1)(1-a)^n z^(n-1)",
                              m, m > 0))
    if strategy == "admittance":
        gm, pm, wg, wc = ct.margin(position_loop(r_lin, lin, axis))
        margins = {"gain_margin": float(gm), "phase_margin_deg": float(pm),
                   "crossover_hz": float(wc / (2 * np.pi))}
        rows.append(Criterion(axis, "position loop phase margin", "PM > 0 deg", float(pm), bool(pm > 0)))
    return AxisReport(axis, rows, poles, poles_d, margins)


def check(config: ControllerConfig, real: RobotParams | None = None) -> list[AxisReport]:
    """Reports for every compliant axis."""
    return [check_axis(config, real, axis) for axis in AXES if axis in config.compliant_axes]
