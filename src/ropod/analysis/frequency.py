"""Frequency response of the time-domain controller, measured by simulation.

Drives the real discrete kernel (the one that runs on a robot) in closed loop
with the linear plant (friction off, ideal encoders) by a push
``A cos(2 pi f t)`` and estimates x / F_dist at f by least squares over an
integer number of periods after the slow transients have decayed. This is
what a user would do on a test bench; tests hold it against the
python-control loops of :mod:`ropod.analysis.loops`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..control import ControllerConfig
from ..params import AXES, AxisParams, ParameterError, RobotParams
from ..plant.sensors import IDEAL
from ..sim.closed_loop import simulate
from ..sim.operator import Operator

PERIODS = 4  # periods in the fitted window


@dataclass(frozen=True)
class MeasuredFrequencyResponse:
    """x / F_dist at ``freqs_hz``: complex ``response`` (m/N or rad/(N m))."""

    freqs_hz: np.ndarray
    response: np.ndarray

    @property
    def magnitude_db(self) -> np.ndarray:
        return 20 * np.log10(np.abs(self.response))

    @property
    def phase_deg(self) -> np.ndarray:
        return np.degrees(np.angle(self.response))


def frictionless(params: RobotParams) -> RobotParams:
    """The same robot with Coulomb friction removed on every axis (linear analysis)."""
    return RobotParams(*(AxisParams(a.mass, a.damping, 0.0) for a in params))


def _cosine(axis: str, amplitude: float, freq: float):
    i = AXES.index(axis)

    def f(t):
        out = np.zeros((len(t), 3))
        out[:, i] = amplitude * np.cos(2 * np.pi * freq * t)
        return out
    return f


def measure_frequency_response(strategy: str, real: RobotParams, config: ControllerConfig,
                               axis: str, freqs_hz, amplitude: float = 10.0,
                               settle: float | None = None, progress=None) -> MeasuredFrequencyResponse:
    """Measure x / F_dist of ``axis`` under ``strategy`` at each frequency.

    Friction is removed from the plant and from the controller's nominal and
    desired parameters, and the encoder play from the controller, so the loop is
    linear. ``settle`` (s) defaults to five of the slowest time constant of the felt dynamics, M_e / D_e (eq. 19); the
    cosine push starts the velocity near its steady state, so what remains of
    the transient is small and decays within it.
    """
    if strategy not in ("impedance", "admittance", "force-feedback"):
        raise ParameterError(f"strategy = {strategy!r}: must be impedance, admittance or force-feedback")
    real = frictionless(real)
    # linear loop: no friction, no encoder play, no speed fade, acceleration or wheel limits
    config = replace(config.without_safety(), law=strategy, nominal=frictionless(config.nominal),
                     desired=frictionless(config.desired), real=None, encoder_play=0.0)
    i = AXES.index(axis)
    if settle is None:
        r, n, d = real.axis(axis), config.nominal.axis(axis), config.desired.axis(axis)
        felt_mass = r.mass - n.mass + d.mass
        felt_damping = r.damping - n.damping + d.damping
        settle = 5.0 * felt_mass / felt_damping
    response = []
    for f in np.asarray(freqs_hz, dtype=float):
        period = 1.0 / f
        n_settle = np.ceil(settle / period)
        duration = (n_settle + PERIODS) * period
        op = Operator(push=_cosine(axis, amplitude, f))
        res = simulate(real, op, duration + config.dt, config, encoders=IDEAL)
        t = res.timepts
        window = t >= n_settle * period
        t_w = t[window]
        n_w = int(round(PERIODS * period / config.dt))
        t_w = t_w[:n_w]
        x_w = res.position[window, i][:n_w]
        # x = Re{X e^{j w t}} + c0 + c1 t (the trend absorbs the free integrator's drift)
        w = 2 * np.pi * f
        basis = np.column_stack([np.cos(w * t_w), -np.sin(w * t_w), np.ones_like(t_w), t_w - t_w[0]])
        coef, *_ = np.linalg.lstsq(basis, x_w, rcond=None)
        response.append((coef[0] + 1j * coef[1]) / amplitude)
        if progress:
            progress()
    return MeasuredFrequencyResponse(np.asarray(freqs_hz, dtype=float), np.array(response))
