"""Pieces shared by the report's figures: units per axis and the force-versus-speed plot."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..params import AxisParams


class AxisUnits(NamedTuple):
    speed: str
    force: str
    mass: str
    damping: str


UNITS = {"x": AxisUnits("m/s", "N", "kg", "N s/m"), "y": AxisUnits("m/s", "N", "kg", "N s/m"),
         "phi": AxisUnits("rad/s", "N m", "kg m^2", "N m s/rad")}


def force_speed_plot(ax, axis: str, speeds, forces, damping: float, coulomb: float, *,
                     points: str, fit: str, ylabel: str, title: str,
                     lines: tuple[tuple[str | None, AxisParams, str, str], ...], fontsize: int = 8) -> None:
    """Force at constant speed (points), its line fit (red) and reference lines.

    lines: (label or None, parameters whose damping and Coulomb draw the line,
    line style, colour) each, e.g. eq. (28) bounds or Table I.
    """
    unit = UNITS[axis]
    v = np.linspace(0.0, np.max(speeds) * 1.05, 50)
    # reference lines wide and underneath, the fit thin on top: where they coincide both stay visible
    ax.plot(speeds, forces, "o", color="tab:blue", label=points, zorder=4)
    ax.plot(v, damping * v + coulomb, "-", color="tab:red", lw=1.2, label=fit, zorder=3)
    for label, params, style, colour in lines:
        ax.plot(v, params.damping * v + params.coulomb, style, color=colour, lw=2.4, alpha=0.8, label=label,
                zorder=2)
    ax.set_xlabel(f"velocity [{unit.speed}]")
    ax.set_ylabel(f"{ylabel} [{unit.force}]")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=fontsize)
