"""Identification procedures on many simulated robots at once, over the same kernels.

:func:`ropod.identify.common.drive` runs a procedure kernel against one base
through the protocol (one Python ``read``/``write`` per period, about 8 us).
For sweeps (the property test over hundreds of randomised plants, repeated
fits) this module runs the *same* procedure kernel against the *same* plant
kernel, encoder rounding and actuator clipping as :class:`ropod.sim.base.SimulatedBase`,
compiled and in parallel. The encoder noise of each robot is drawn from its
own ``np.random.default_rng(seed)`` in the same blocks and order as
``SimulatedBase`` draws it, so a batch run equals the protocol run of the
same robot (tests hold the two together).
"""

from __future__ import annotations

import numpy as np

from .._jit import njit_kernel, njit_parallel, prange
from ..control.records import records
from ..params import ParameterError, RobotParams
from ..plant.decoupled import (
    PLANT_STATE,
    FrictionCurve,
    plant_axis_step,
    plant_params,
)
from ..plant.sensors import Encoders, quantise
from ..sim.base import _NOISE_BLOCK, MAX_BODY_FORCE
from .common import Status, axis_index
from .friction import (
    DEFAULT_TRACKING,
    TrackingConfig,
    tracking_period,
    tracking_state,
)
from .friction import kernel_params as tracking_params
from .quick_mass import (
    DEFAULT_CONFIG,
    QuickMassConfig,
    QuickMassResult,
    clip,
    quick_mass_period,
    quick_mass_state,
    result_from_state,
)


@njit_kernel
def _quick_mass_robot(QP, QS, P, PS, axis, noise, resolution, max_force, dt, k0, n_steps):
    """One robot over up to ``n_steps`` periods (k0 ..): its quick mass record ``QS[0]`` (the
    parameters ``QP[0]``), its plant ``P`` (PLANT, per axis) and ``PS[0]``; returns the periods run.

    One robot's block is a function of its own, taking one-robot slices, not written in the
    parallel loop: there numba's parfor pass privatised the plant's state record, the writes to
    its array fields were lost, and every robot of the batch stood still (the quick mass
    property tests found it)."""
    p, s, S = QP[0], QS[0], PS[0]
    n = 0
    for j in range(n_steps):
        if s.status != Status.RUNNING or k0 + j >= p.max_steps + 1:
            break
        x = quantise(S.position[axis] + noise[j], resolution)
        plant_axis_step(P, S, axis, clip(quick_mass_period(p, s, x), max_force), dt)
        n += 1
    return n


@njit_parallel
def _quick_mass_block(QP, QS, pp, ps, axis, noise, resolution, max_force, dt, periods, k0, n_steps):
    """Advance every robot b (its state record ``QS[b]``, the parameters ``QP[0]``) by up to
    ``n_steps`` periods (k0 .. k0 + n_steps - 1)."""
    for b in prange(pp.shape[0]):
        periods[b] += _quick_mass_robot(QP, QS[b:b + 1], pp[b], ps[b:b + 1], axis, noise[b], resolution[b],
                                        max_force, dt, k0, n_steps)


def _run_blocks(block, params, states, max_steps, reals, axis, frictions, encoders, dt, max_force):
    """Drive ``block`` (a batched step kernel) until every robot has finished; return periods run.

    Encoder noise is drawn per robot from its own seeded generator, block by
    block, so a batch run is identical to the protocol run on SimulatedBase.
    """
    i = axis_index(axis)
    n = len(reals)
    frictions = frictions or [None] * n
    encoders = encoders or [Encoders()] * n
    if not (len(frictions) == len(encoders) == n):
        raise ParameterError("reals, frictions, encoders: must have the same length")
    pp = np.stack([plant_params(r, f, dt) for r, f in zip(reals, frictions)]).view(np.recarray)
    ps = records(PLANT_STATE, n)  # each robot's plant state record
    resolution = np.array([e.resolution_array()[i] for e in encoders])
    stds = [np.array(tuple(e.noise_std), dtype=float) for e in encoders]
    rngs = [np.random.default_rng(e.seed) if s.any() else None for e, s in zip(encoders, stds)]
    noise = np.zeros((n, _NOISE_BLOCK))
    periods = np.zeros(n, dtype=np.int64)
    limit = float(tuple(max_force)[i]) if not np.isscalar(max_force) else float(max_force)
    k0 = 0
    while k0 <= max_steps and np.any(states["status"] == Status.RUNNING):
        for b in range(n):
            if rngs[b] is not None:
                noise[b] = (rngs[b].standard_normal((_NOISE_BLOCK, 3)) * stds[b])[:, i]
        block(params, states, pp, ps, i, noise, resolution, limit, dt, periods, k0, _NOISE_BLOCK)
        k0 += _NOISE_BLOCK
    return periods


def quick_mass_batch(reals: list[RobotParams], axis: str, config: QuickMassConfig | None = None, *,
                     frictions: list[dict[str, FrictionCurve]] | None = None,
                     encoders: list[Encoders] | None = None, dt: float = 1e-3,
                     max_force=MAX_BODY_FORCE) -> list[QuickMassResult]:
    """The quick mass procedure on ``axis`` of each robot in ``reals`` (as SimulatedBase would run it).

    frictions: per robot, the plant's friction curves (static, Stribeck);
    encoders: per robot, resolution, noise and seed (default resolution, no noise).
    """
    config = config or DEFAULT_CONFIG[axis]
    QP = config.kernel_params(dt)
    QS = np.repeat(quick_mass_state(), len(reals))
    periods = _run_blocks(_quick_mass_block, QP, QS, QP["max_steps"][0], reals, axis, frictions, encoders,
                          dt, max_force)
    return [result_from_state(axis, config, QS[b:b + 1], int(periods[b]), dt) for b in range(len(reals))]




@njit_kernel
def _tracking_robot(TP, TS, P, PS, axis, noise, resolution, max_force, dt, k0, n_steps):
    """:func:`_quick_mass_robot` for the tracked experiments. (One per procedure: one kernel taking
    the period as a function argument is not cached by numba, 2.3 s of compile in every process.)"""
    p, s, S = TP[0], TS[0], PS[0]
    n = 0
    for j in range(n_steps):
        if s.status != Status.RUNNING or k0 + j >= p.max_steps + 1:
            break
        x = quantise(S.position[axis] + noise[j], resolution)
        plant_axis_step(P, S, axis, clip(tracking_period(p, s, x), max_force), dt)
        n += 1
    return n


@njit_parallel
def _tracking_block(TP, TS, pp, ps, axis, noise, resolution, max_force, dt, periods, k0, n_steps):
    """Advance every robot b (its state record ``TS[b]``, the parameters ``TP[0]``) by up to
    ``n_steps`` periods of the tracked experiments."""
    for b in prange(pp.shape[0]):
        periods[b] += _tracking_robot(TP, TS[b:b + 1], pp[b], ps[b:b + 1], axis, noise[b], resolution[b],
                                      max_force, dt, k0, n_steps)


def tracking_batch(reals: list[RobotParams], axis: str, runs, config: TrackingConfig | None = None,
                   *, frictions: list[dict[str, FrictionCurve]] | None = None,
                   encoders: list[Encoders] | None = None, dt: float = 1e-3,
                   max_force=MAX_BODY_FORCE) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """The tracked experiments ``runs`` (see :mod:`ropod.identify.friction`) on each robot.

    Returns per robot ``(P, S, periods)``: the kernel parameters, its final
    state (one-element record arrays) and the periods run, for
    :func:`ropod.identify.friction.window_stats`.
    """
    config = config or DEFAULT_TRACKING[axis]
    TP = tracking_params(runs, config, dt)
    TS = np.repeat(tracking_state(), len(reals))
    periods = _run_blocks(_tracking_block, TP, TS, TP["max_steps"][0], reals, axis, frictions, encoders,
                          dt, max_force)
    return [(TP, TS[b:b + 1], int(periods[b])) for b in range(len(reals))]


__all__ = ["quick_mass_batch", "tracking_batch"]
