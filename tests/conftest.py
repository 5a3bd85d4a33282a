"""Shared fixtures: the thesis robot and the period of its control loop."""

import numpy as np
import pytest

from ropod.params import SAMPLE_TIME, TABLE_I


@pytest.fixture
def real():
    """Table I as the simulated robot (only the simulator knows it)."""
    return TABLE_I.value


def settled(timepts: np.ndarray, start: float, stop: float) -> np.ndarray:
    """Mask of samples in [start, stop) s."""
    return (timepts >= start) & (timepts < stop)


DT = SAMPLE_TIME
