"""The figures ``ropod simulate`` prints (ropod.sim.summary) on a response made by hand."""

import math

import numpy as np
import pytest

from ropod.control.controller import FAULT_REASONS
from ropod.sim.response import Response
from ropod.sim.summary import response_summary


def test_response_summary_of_the_pushed_axis():
    # Four 1 ms samples, pushed along y only (an off-axis push: x stays untouched). Push
    # 0, 10, -20, 0 N against the estimate 1, 8, -17, 2 N: over the two pushed samples the
    # error is -2 and 3 N, RMS sqrt((4 + 9) / 2) = sqrt(6.5). Exact: sums of a few decimals.
    zeros = np.zeros((4, 3))
    push, estimate, position, velocity, force = (zeros.copy() for _ in range(5))
    push[:, 1] = [0.0, 10.0, -20.0, 0.0]
    estimate[:, 1] = [1.0, 8.0, -17.0, 2.0]
    position[:, 1] = [0.0, 0.001, 0.003, 0.004]
    velocity[:, 1] = [0.0, 1.0, -2.5, 0.5]
    force[:, 1] = [0.0, 4.0, -9.0, 1.0]
    r = Response(timepts=np.arange(4) * 1e-3, position=position, velocity=velocity, push=push,
                 f_ext_hat=estimate, force=force, force_unlimited=force, aid_factor=np.ones((4, 3)),
                 wheel_force=np.zeros((4, 3)), fault=np.zeros(4, dtype=int), first_fault=0)
    s = response_summary(r, "y")
    assert s == {"axis": "y", "duration_s": pytest.approx(4e-3, abs=1e-15), "travel_m": 0.004,
                 "peak_speed_m_per_s": 2.5, "final_speed_m_per_s": 0.5, "peak_push_N": 20.0,
                 "peak_assist_N": 9.0, "push_estimate_rms_error_N": pytest.approx(math.sqrt(6.5), rel=1e-15),
                 "fault": FAULT_REASONS[0]}
    # not pushed: no estimate error to speak of; yaw in rad and N m
    phi = response_summary(r, "phi")
    assert phi["push_estimate_rms_error_N_m"] == 0.0 and phi["travel_rad"] == 0.0
