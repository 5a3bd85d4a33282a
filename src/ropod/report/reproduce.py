"""`ropod reproduce`: every reproduced table and figure, written into one report."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Callable

from ..analysis.felt import measure_felt, runs_per_axis
from ..control import ControllerConfig
from ..params import AXES, TABLE_I
from .bode import bode_section, map_section
from .breakaway import breakaway_section
from .castor import castor_section
from .coupling import coupling_section
from .docked import docked_section
from .felt import felt_section
from .identification import encoders, identification_runs, identification_section
from .safety import safety_section
from .section import Section, write_report
from .slopes import slopes_section

# The reproduction's sensors, the identification's: default resolution and half a
# count of seeded noise, so the fits see realistic encoder flicker.
ENCODERS = encoders()


def planned_runs() -> int:
    """Number of closed-loop simulations :func:`reproduce` will run (for progress bars)."""
    return sum(runs_per_axis(a) for a in AXES) + identification_runs() + 8


def _second_process() -> ProcessPoolExecutor | None:
    """A process beside this one for the omni-wheel section, where the machine has a second core.

    A fresh (spawned) interpreter, not a fork: the progress display runs a thread. It shares
    the kernel cache, so what it compiles is compiled once; the section is computed the same
    there as here (fixed seeds), only at the same time as the decoupled ones.
    """
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) if cores > 1 else None


def _rendered_coupling_section() -> Section:
    return coupling_section().render()


def _rendered_docked_section() -> Section:
    return docked_section().render()


def _rendered_castor_section() -> Section:
    return castor_section().render()


def sections(progress: Callable[[], None] | None = None) -> list[Section]:
    """Every reproduced table and figure, as report sections, their figures drawn.

    The contact-plant sections (their own closed loops and per-wheel kernels: about half of a cold
    start's compiling, and the longest sections warm: the three axes on uneven wheels, the
    docked cart, the castor base) run in a second process while this one runs the decoupled sections and draws
    their figures (a third of a warm run's time when drawn after all sections).
    """
    config = ControllerConfig().without_safety()  # Section VIII ran without the safety features
    pool = _second_process()
    try:
        coupling = pool.submit(_rendered_coupling_section) if pool is not None else None
        docked = pool.submit(_rendered_docked_section) if pool is not None else None
        castor = pool.submit(_rendered_castor_section) if pool is not None else None
        felts = {axis: measure_felt(TABLE_I.value, config, axis, encoders=ENCODERS, progress=progress)
                 for axis in AXES}
        out = [identification_section(progress).render(), felt_section(felts, config).render()]
        for make in (bode_section, map_section, safety_section, slopes_section, breakaway_section):
            out.append(make().render())
            if progress:
                progress()
        out.append(coupling.result() if coupling is not None else _rendered_coupling_section())
        out.append(docked.result() if docked is not None else _rendered_docked_section())
        if progress:
            progress()
        out.append(castor.result() if castor is not None else _rendered_castor_section())
        if progress:
            progress()
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    if progress:
        progress()
    return out


def reproduce(out_dir: Path, progress: Callable[[], None] | None = None) -> tuple[Path, list[Section]]:
    """Regenerate the reproduced tables and figures; return the report path and sections."""
    made = sections(progress)
    return write_report(made, out_dir), made
