"""Stability and passivity criteria (eqs. 20, 27, 34, 40) and the loop as it runs.

The thesis's criteria assume Q = 1 (design guidelines). The poles and margins
are those of the loop as it runs (:func:`ropod.analysis.loops.running_loop`):
the real plant (the real mass and damping; friction off, as the linear
analysis linearises it), the observer with its Q filters and the velocity
filter, the law (lead-lag and reference model for admittance), in continuous
time and as the 1 kHz kernel runs (zero-order hold, F_in one period late).
The exit code of ``ropod check`` uses the thesis's criteria and the discrete
loop (what runs on the robot); the continuous rows are shown beside it. The
free integrator (pole at s = 0, z = 1: no stiffness, by design) is reported
but not counted as unstable. Without a known real base the conservative case
real = nominal is checked (Section VI-A).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..control.config import ControllerConfig, inner_loop_poles
from ..params import AXES, ParameterError, RobotParams
from .frequency import frictionless
from .loops import Margins, frequency_response, margins, position_loop, running_loop, running_margins

ZERO_POLE_TOL = 1e-7  # |s| (rad/s) or |z - 1| below which a pole is the free integrator


@dataclass(frozen=True)
class Criterion:
    """One check: positive ``margin`` passes (``passed``); ``rule`` says what is checked.

    ``used_by_exit_code``: False for rows shown beside the gating ones (the continuous loop).
    """

    axis: str
    name: str
    rule: str
    margin: float
    passed: bool
    used_by_exit_code: bool = True

    def as_dict(self) -> dict:
        return {"axis": self.axis, "name": self.name, "rule": self.rule, "margin": self.margin,
                "passed": self.passed, "used_by_exit_code": self.used_by_exit_code}


@dataclass(frozen=True)
class AxisReport:
    """One axis: criteria; poles and margins of the loop as it runs (continuous: None when the
    configuration has no continuous form); the nominal-model margins (admittance, C_p G_n)."""

    axis: str
    criteria: list[Criterion]
    poles: np.ndarray | None     # continuous loop, rad/s
    poles_discrete: np.ndarray   # the kernel's loop, z-plane
    margins: Margins | None      # continuous loop broken at the motor force
    margins_discrete: Margins    # the kernel's loop broken at the motor force
    nominal_model_margins: Margins | None  # admittance: C_p G_n, Q = 1 (the thesis's Section VI-D view)

    @property
    def max_abs_pole_discrete(self) -> float:
        """|z| of the kernel's loop's outermost pole (< 1: stable)."""
        return float(np.abs(self.poles_discrete).max())

    def slowest_poles(self, count: int = 4) -> list[complex]:
        """The ``count`` continuous poles with the largest real part (rad/s), slowest first;
        empty without a continuous form."""
        return [] if self.poles is None else sorted(self.poles, key=lambda p: -p.real)[:count]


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
    try:
        continuous = running_loop(strategy, r_lin, lin, axis, discrete=False)
    except ParameterError:  # no continuous form (raw derivative without the velocity filter)
        continuous = None
    poles, m_cont = None, None
    if continuous is not None:
        poles = continuous.poles
        _, m_c = _growing(poles, False)
        rows.append(Criterion(axis, "closed-loop poles, loop as it runs (continuous)",
                              "Re(s) < 0 except the free integrator s = 0 (shown, not used by the exit code)",
                              float(m_c), bool(m_c > 0), used_by_exit_code=False))
        m_cont = running_margins(continuous)
    discrete = running_loop(strategy, r_lin, lin, axis, discrete=True)
    poles_d = discrete.poles
    _, m_d = _growing(poles_d, True)
    rows.append(Criterion(axis, f"closed-loop poles, kernel at {1 / config.dt:g} Hz (discrete)",
                          "|z| < 1 except the free integrator z = 1", float(m_d), bool(m_d > 0)))
    if strategy == "impedance":
        z = inner_loop_poles(n.mass, d.mass, config.observer, config.dt)
        m = 1.0 - float(np.abs(z).max())
        rows.append(Criterion(axis, "F_in loop (discrete)", "|z| < 1 of (z - a)^n + (k-1)(1-a)^n z^(n-1)",
                              m, m > 0))
    nominal_model = None
    if strategy == "admittance":
        ideal = position_loop(r_lin, lin, axis)
        nominal_model = margins(lambda w: frequency_response(ideal, w), 1e-4, 1e4)
    return AxisReport(axis, rows, poles, poles_d, m_cont, running_margins(discrete), nominal_model)


def check(config: ControllerConfig, real: RobotParams | None = None) -> list[AxisReport]:
    """Reports for every compliant axis."""
    return [check_axis(config, real, axis) for axis in AXES if axis in config.compliant_axes]


def exit_failures(reports: list[AxisReport]) -> list[Criterion]:
    """The failed criteria among those the verdict uses (``used_by_exit_code``); empty: it passes."""
    return [c for r in reports for c in r.criteria if not c.passed and c.used_by_exit_code]
