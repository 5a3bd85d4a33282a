"""The compiled kernels give the very floats they gave before their rewrite on named records.

tests/pinned_cases.py runs each kernel (closed loop on both plants and every law,
a batch, quick mass, friction tracking, per-wheel identification, the simulated
wheel base) and tests/data/pinned.npz holds its outputs from the flat-array
kernels. Equality is exact: restructuring code (records instead of index
constants, smaller functions) must not reorder a single floating-point
operation; a change that does is a change of behaviour and needs its own
justification and a new reference.
"""

import numpy as np
import pytest
from pinned_cases import PATH, cases, flat


@pytest.fixture(scope="module")
def now():
    return flat(cases())


def test_every_pinned_trajectory_is_reproduced_bit_for_bit(now):
    pinned = np.load(PATH)
    assert sorted(now) == sorted(pinned.files)
    differ = [name for name in pinned.files
              if not np.array_equal(now[name], pinned[name], equal_nan=True)]
    assert not differ, f"changed: {differ}"


def test_the_pinned_cases_exercise_every_law_and_move_every_axis(now):
    # a pin of a base at rest would pin nothing: every closed-loop case moves on x, y and yaw
    for case in ("impedance_decoupled", "admittance_decoupled", "force_feedback_decoupled",
                 "impedance_omni", "admittance_omni"):
        travel = np.ptp(now[f"{case}.position"], axis=0)
        assert np.all(travel > [1e-3, 1e-3, 1e-3]), (case, travel)
    assert np.ptp(now["wheel_base.angles"]) > 0.01
