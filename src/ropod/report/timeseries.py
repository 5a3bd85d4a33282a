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
