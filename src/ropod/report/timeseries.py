"""Time-series figure of one simulated run (for `ropod simulate --plot`)."""

from __future__ import annotations

from matplotlib.figure import Figure

from ..params import AXES
from ..sim.response import Response
from .plots import UNITS


def response_figure(r: Response, axis: str, title: str = "") -> Figure:
    """Velocity; true push, estimated push and assistance on ``axis``."""
    i = AXES.index(axis)
    speed_unit, force_unit = UNITS[axis].speed, UNITS[axis].force
    fig = Figure(figsize=(7.0, 5.0), layout="constrained")
    ax_v, ax_f = fig.subplots(2, 1, sharex=True)
    ax_v.plot(r.timepts, r.velocity[:, i], color="tab:blue")
    ax_v.set_ylabel(f"velocity [{speed_unit}]")
    ax_v.set_title(title or f"{axis} axis")
    ax_f.plot(r.timepts, r.push[:, i], label="true push", color="black")
    ax_f.plot(r.timepts, r.f_ext_hat[:, i], label="estimated push", color="tab:orange")
    ax_f.plot(r.timepts, r.force[:, i], label="assistance (controller)", color="tab:red")
    ax_f.set_xlabel("time [s]")
    ax_f.set_ylabel(f"force [{force_unit}]")
    ax_f.legend(fontsize=8)
    for ax in (ax_v, ax_f):
        ax.grid(True, alpha=0.3)
    return fig


def incline_figure(run, title: str = "") -> Figure:
    """A run on a floor (:class:`ropod.sim.incline.InclineResponse`): the slope and its estimate;
    the planar speed; along the floor's descent in the body frame, gravity, what the motors held
    against it, the person's push and the estimated push."""
    import numpy as np

    r = run.response
    t = r.timepts
    fig = Figure(figsize=(7.0, 7.0), layout="constrained")
    ax_s, ax_v, ax_f = fig.subplots(3, 1, sharex=True)
    ax_s.plot(t, np.degrees(run.slope), color="black", label="floor (true)")
    compensated = bool(np.isfinite(run.slope_estimate).any())
    if compensated:
        ax_s.plot(t, np.degrees(run.slope_estimate), color="tab:green", linestyle="--", label="estimate (IMU + encoders)")
    ax_s.set_ylabel("slope [deg]")
    ax_s.legend(fontsize=8, loc="best")
    ax_s.set_title(title or "on a slope")
    ax_v.plot(t, np.hypot(r.velocity[:, 0], r.velocity[:, 1]), color="tab:blue", label="planar speed")
    if run.braked.any():
        ax_v.fill_between(t, 0, 1, where=run.braked, transform=ax_v.get_xaxis_transform(), color="tab:red",
                          alpha=0.15, label="braked")
    ax_v.set_ylabel("speed [m/s]")
    ax_v.legend(fontsize=8, loc="best")
    # the descent's direction in the body frame (the true gravity's), per sample
    g = np.hypot(run.gravity[:, 0], run.gravity[:, 1])
    ux = np.divide(run.gravity[:, 0], g, out=np.ones_like(g), where=g > 0)
    uy = np.divide(run.gravity[:, 1], g, out=np.zeros_like(g), where=g > 0)

    def along(v):
        return v[:, 0] * ux + v[:, 1] * uy

    ax_f.plot(t, g, color="black", label="gravity (true)")
    if compensated:
        ax_f.plot(t, along(run.gravity_hat), color="tab:green", linestyle="--", label="gravity held (motors)")
    ax_f.plot(t, along(r.push), color="tab:purple", label="person's push")
    ax_f.plot(t, along(r.f_ext_hat), color="tab:orange", alpha=0.8, label="estimated push")
    ax_f.set_ylabel("force along the descent [N]")
    ax_f.set_xlabel("time [s]")
    ax_f.legend(fontsize=8, loc="lower right", framealpha=0.8)
    for ax in (ax_s, ax_v, ax_f):
        ax.grid(True, alpha=0.3)
    return fig
