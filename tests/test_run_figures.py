"""The figures of a run's record (ropod.runtime.figures) on records made by hand."""

import numpy as np
import pytest

from ropod.analysis.felt import MIN_SEGMENT, felt_walk_profile, fit_felt_run
from ropod.params import TABLE_I, TABLE_III, TABLE_IV, AxisParams
from ropod.runtime.figures import felt_of_run, period_counts, truth_summary
from ropod.runtime.record import F_MISSED, F_READ_FAILED, F_REPEATED, RunRecord

DT = 1e-3


def _record(n):
    rec = RunRecord.empty(n, 3)
    rec.n = n
    rec.timepts[:] = np.arange(n) * DT
    return rec


def test_the_felt_fit_skips_failed_reads_and_a_short_last_segment():
    # The same known felt dynamics sampled at 1 kHz, handed to the fit unfiltered: every 13th
    # time NaN (a failed read), the last one too, so the profile's breakpoints must come from
    # the last finite time; the run cut 0.2 s into the settled part of a ramp, a segment too
    # short (< MIN_SEGMENT) for its slope to mean anything, which is left out. Exact: 1e-9.
    times, speeds = felt_walk_profile("x", 20.0)
    cut = times[np.searchsorted(times, 15.0)] + 1.0 + 0.2  # 0.2 s past a segment's skip
    assert 0.2 < MIN_SEGMENT
    t = np.arange(0.0, cut, 1e-3)
    segment = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    v = np.interp(t, times, speeds)
    a = np.diff(speeds)[segment] / np.diff(times)[segment]
    push = 21.5 * a + 1.97 * v + 5.56 * np.sign(v)
    t[13::13] = np.nan
    t[-1] = np.nan
    zeros = np.zeros_like(v)
    felt = fit_felt_run(t, np.column_stack([v, zeros, zeros]), np.column_stack([push, zeros, zeros]), "x")
    assert (felt.mass, felt.damping, felt.coulomb) == pytest.approx((21.5, 1.97, 5.56), rel=1e-9)


def test_felt_of_run_fits_the_hardware_samples_only():
    # A felt walk along x of a body with known felt dynamics: push = M a + D v + F_c sign(v),
    # a the profile's acceleration (each hold's or ramp's: what the fit takes, the slope of v
    # over the settled samples), M 21.5 kg, D 1.97 N s/m, F_c 5.56 N. Every
    # 7th period repeats the previous sample (its push made 1 kN wrong) and every 13th read
    # failed (NaN time): only the others are samples. The least squares is then exact: 1e-9
    # relative.
    times, speeds = felt_walk_profile("x", 36.0)
    n = 36_000
    rec = _record(n)
    fresh = np.ones(n, bool)
    fresh[7::7] = False
    failed = np.zeros(n, bool)
    failed[13::13] = True
    fresh &= ~failed
    t = rec.timepts.copy()
    # a repeated period keeps the previous sample's time and truth
    hw = np.maximum.accumulate(np.where(fresh | failed, np.arange(n), 0))
    rec.t_hw[:] = t[hw]
    rec.t_hw[failed] = np.nan
    v = np.interp(t[hw], times, speeds)
    segment = np.clip(np.searchsorted(times, t[hw], side="right") - 1, 0, len(times) - 2)
    a = np.diff(speeds)[segment] / np.diff(times)[segment]
    push = 21.5 * a + 1.97 * v + 5.56 * np.sign(v)
    push[~fresh & ~failed] += 1000.0
    rec.truth_velocity[:, 0] = v
    rec.truth_push[:, 0] = push
    rec.truth_velocity[:, 1:] = rec.truth_push[:, 1:] = 0.0
    rec.flags[~fresh & ~failed] = F_REPEATED
    run = felt_of_run(rec, TABLE_I.value.x, TABLE_III.x, TABLE_IV.x)
    assert (run.felt.mass, run.felt.damping, run.felt.coulomb) == pytest.approx((21.5, 1.97, 5.56), rel=1e-9)
    # eq. (28): 18 + 36.5 - 33 = 21.5 kg (Table V)
    assert run.expected.mass == pytest.approx(21.5, abs=1e-12)
    assert run.expected == AxisParams(18.0 + 36.5 - 33.0, 1.5 + 1.852 - 1.3795, 5.0 + 26.87 - 26.3055)


def test_truth_summary_is_the_last_known_pose_and_the_largest_yaw_rate():
    rec = _record(5)
    rec.truth_world_pose[:3] = [[0.0, 0.0, 0.0], [0.1, -0.2, 0.3], [0.4, -0.5, 0.6]]
    rec.truth_velocity[:3] = [[0.0, 0.0, 0.5], [0.0, 0.0, -2.0], [0.0, 0.0, 1.0]]
    # the last two reads failed: no truth there
    assert truth_summary(rec) == {"true_final_x_m": 0.4, "true_final_y_m": -0.5, "true_final_yaw_rad": 0.6,
                                  "true_max_yaw_rate_rad_per_s": 2.0}
    assert truth_summary(_record(5)) == {}  # a real base knows no truth


def test_period_counts_count_each_flag_among_the_first_rows():
    rec = _record(6)
    # rows 0..5: late, repeated, late and read failed, nothing, repeated, late (beyond the 5 counted)
    rec.flags[:] = [F_MISSED, F_REPEATED, F_MISSED | F_READ_FAILED, 0, F_REPEATED, F_MISSED]
    assert period_counts(rec, 5) == (2, 2, 1)
    assert period_counts(rec, 0) == (0, 0, 0)
