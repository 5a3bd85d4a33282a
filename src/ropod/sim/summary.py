"""Figures of one axis of a simulated response: travel, speeds, push and assistance peaks,
and how well the observer estimated the push (what ``ropod simulate`` prints)."""

from __future__ import annotations

import numpy as np

from ..params import AXES
from .response import Response


def response_summary(response: Response, axis: str) -> dict:
    """JSON-ready figures of ``axis`` of ``response``, units in the keys (m or rad, N or N m).

    travel: the final position; peak and final speed; peak true push and peak assistance
    (the controller's force); push_estimate_rms_error: RMS of the observer's estimate minus
    the true push over the periods with a push (0 if there is none); fault: the reason of
    the first fault.
    """
    r = response
    i = AXES.index(axis)
    unit = {"x": ("m", "N"), "y": ("m", "N"), "phi": ("rad", "N_m")}[axis]
    pushing = np.abs(r.push[:, i]) > 0
    est_err = (float(np.sqrt(np.mean((r.f_ext_hat[pushing, i] - r.push[pushing, i]) ** 2)))
               if pushing.any() else 0.0)
    return {
        "axis": axis,
        "duration_s": float(r.timepts[-1] + (r.timepts[1] - r.timepts[0])),
        f"travel_{unit[0]}": float(r.position[-1, i]),
        f"peak_speed_{unit[0]}_per_s": float(np.abs(r.velocity[:, i]).max()),
        f"final_speed_{unit[0]}_per_s": float(r.velocity[-1, i]),
        f"peak_push_{unit[1]}": float(np.abs(r.push[:, i]).max()),
        f"peak_assist_{unit[1]}": float(np.abs(r.force[:, i]).max()),
        f"push_estimate_rms_error_{unit[1]}": est_err,
        "fault": r.reason,
    }


# "started to move": faster than this along the pushed axis (m/s, rad/s); "has clearly moved":
# farther than this from where it stood (m, rad)
START_SPEED = 1e-3
START_TRAVEL = 5e-3


def start_push(response: Response, axis: str, speed: float = START_SPEED,
               travel: float = START_TRAVEL) -> tuple[float | None, float | None]:
    """The push on ``axis`` (N or N m) in the first period the speed along it exceeds ``speed``,
    and in the first period the base is farther than ``travel`` from its start; None where it
    never is."""
    i = AXES.index(axis)
    out = []
    for signal, threshold in ((response.velocity[:, i], speed), (response.position[:, i] - response.position[0, i],
                                                                   travel)):
        beyond = np.nonzero(np.abs(signal) > threshold)[0]
        out.append(float(response.push[beyond[0], i]) if len(beyond) else None)
    return out[0], out[1]


__all__ = ["START_SPEED", "START_TRAVEL", "response_summary", "start_push"]
