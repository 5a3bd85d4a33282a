"""What a run's record tells beyond the runner's timing: where a simulated base went, and the
felt dynamics of a felt walk (Section VIII, eq. (28)); and the period counts of a run going on.

The first two read the simulator's truth columns of :class:`ropod.runtime.record.RunRecord`
(NaN on a real base, which cannot know them): the true world pose and twist, and the
true push. One row per hardware sample: periods that repeated a sample (the base had
no new one) would count it twice in a fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..analysis.felt import expected_felt, fit_felt_run
from ..params import AxisParams
from .record import F_MISSED, F_READ_FAILED, F_REPEATED, RunRecord


def period_counts(record: RunRecord, periods: int) -> tuple[int, int, int]:
    """Among the first ``periods`` rows: periods that finished late (missed), that repeated
    the previous sample (repeated), and whose read failed (lost)."""
    flags = record.flags[:periods]
    return tuple(int(np.count_nonzero(flags & bit)) for bit in (F_MISSED, F_REPEATED, F_READ_FAILED))


def truth_summary(record: RunRecord) -> dict:
    """Where a simulated base went: the final true pose (m, m, rad) and the largest true yaw
    rate (rad/s), keys with units; empty for a base without truth (a real one)."""
    pose = record.truth_world_pose[:record.n]
    pose = pose[np.isfinite(pose[:, 0])]
    if not len(pose):
        return {}
    return {"true_final_x_m": float(pose[-1, 0]), "true_final_y_m": float(pose[-1, 1]),
            "true_final_yaw_rad": float(pose[-1, 2]),
            "true_max_yaw_rate_rad_per_s": float(np.nanmax(np.abs(record.truth_velocity[:record.n, 2])))}


@dataclass(frozen=True)
class FeltRun:
    """Felt dynamics of one axis fitted from a felt-walk run, and eq. (28)'s expectation.

    felt: mass (kg or kg m^2), damping (N s/m or N m s/rad), Coulomb friction (N or N m);
    expected: eq. (28) for the real, nominal and desired parameters of the axis.
    """

    axis: str
    felt: AxisParams
    expected: AxisParams


def felt_of_run(record: RunRecord, real: AxisParams, nominal: AxisParams, desired: AxisParams,
                axis: str = "x") -> FeltRun:
    """:func:`ropod.analysis.felt.fit_felt_run` on the record's hardware samples (true twist and
    push of a simulated base), with eq. (28) for ``real``, ``nominal`` and ``desired``."""
    n = record.n
    fresh = np.isfinite(record.t_hw[:n]) & ((record.flags[:n] & F_REPEATED) == 0)
    felt = fit_felt_run(record.t_hw[:n][fresh], record.truth_velocity[:n][fresh],
                        record.truth_push[:n][fresh], axis)
    return FeltRun(axis, felt, expected_felt(real, nominal, desired))


__all__ = ["FeltRun", "felt_of_run", "period_counts", "truth_summary"]
