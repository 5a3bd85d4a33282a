"""A closed loop's time response: the type the simulator, the runtime's record and the report share.

It sits below both ``sim`` and ``runtime`` (neither imports the other's internals).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control.faults import FAULT_REASONS
from ..params import AXES


@dataclass(frozen=True)
class Response:
    """Time response of the closed loop (python-control style: named fields).

    timepts (N,) s; position, velocity (N, 3) true plant state (m, m, rad /
    m/s, m/s, rad/s); push (N, 3) the true push (N, N, N m); f_ext_hat (N, 3)
    the observer's estimate; force (N, 3) the controller's applied wrench;
    force_unlimited (N, 3) the wrench it would have commanded without the
    acceleration limit (same state; before wheel limits); aid_factor (N, 3)
    the speed fade alpha; wheel_force (N, n_wheels) N along each drive
    direction; fault (N,) the fault code per sample; first_fault the first seen;
    world_pose (N, 3) world X, Y (m) and yaw (rad) of the omni-wheel plant
    (None for the decoupled plant, whose axes are not a rigid body's pose).
    """

    timepts: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    push: np.ndarray
    f_ext_hat: np.ndarray
    force: np.ndarray
    force_unlimited: np.ndarray
    aid_factor: np.ndarray
    wheel_force: np.ndarray
    fault: np.ndarray
    first_fault: int
    world_pose: np.ndarray | None = None

    @property
    def reason(self) -> str:
        return FAULT_REASONS[self.first_fault]

    def signals(self) -> dict[str, np.ndarray]:
        """Flat named columns with units, for CSV/JSON output."""
        cols = {"time_s": self.timepts}
        units = {"position": ("m", "m", "rad"), "velocity": ("m_per_s", "m_per_s", "rad_per_s"),
                 "push": ("N", "N", "N_m"), "f_ext_hat": ("N", "N", "N_m"), "force": ("N", "N", "N_m"),
                 "force_unlimited": ("N", "N", "N_m"), "aid_factor": ("1", "1", "1")}
        for name, u in units.items():
            arr = getattr(self, name)
            for i, axis in enumerate(AXES):
                cols[f"{name}_{axis}_{u[i]}"] = arr[:, i]
        for j in range(self.wheel_force.shape[1]):
            cols[f"wheel_force_{j}_N"] = self.wheel_force[:, j]
        if self.world_pose is not None:
            for i, name in enumerate(("X_m", "Y_m", "yaw_rad")):
                cols[f"world_{name}"] = self.world_pose[:, i]
        cols["fault"] = self.fault.astype(float)
        return cols


__all__ = ["Response"]
