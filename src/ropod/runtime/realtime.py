"""What a real-time Linux process does before its loop, each step skipped cleanly where not permitted.

:func:`enter` pins the calling process to one CPU (``os.sched_setaffinity``),
raises it to ``SCHED_FIFO`` (``os.sched_setscheduler``, with
``SCHED_RESET_ON_FORK`` so that no process it starts inherits the real-time
policy), collects the garbage once and freezes what survives
(``gc.freeze()``: the cyclic collector will never walk those objects again)
and switches the cyclic collector off. :func:`leave` undoes all of it.

A step the operating system refuses (no ``CAP_SYS_NICE``, an RLIMIT_RTPRIO
of 0, a platform without the call) is skipped and reported in
:attr:`Realtime.applied`; the loop runs either way, only less protected from
the rest of the machine (docs/runtime.md measures both).

CPU choice with ``cpu=None``: the runtime takes the last CPU it may run on,
the loopback server the first, so that on a 2-core machine the two ends of
the link never compete for one core.
"""

from __future__ import annotations

import gc
import os
from dataclasses import dataclass, field

from ..params import ParameterError


@dataclass
class Realtime:
    """What :func:`enter` changed (to undo) and what it achieved, in words (``applied``)."""

    applied: list[str] = field(default_factory=list)
    affinity: set | None = None
    policy: int | None = None
    param: object = None
    gc_enabled: bool = True

    def describe(self) -> str:
        return ", ".join(self.applied)


def pick_cpu(cpu: int | None, last: bool) -> int | None:
    """The CPU to pin to: ``cpu`` if given (must be allowed), else the first/last allowed one."""
    try:
        allowed = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None
    if cpu is None:
        return allowed[-1] if last else allowed[0]
    if cpu not in allowed:
        raise ParameterError(f"cpu = {cpu!r}: must be one of the CPUs this process may use, {allowed}")
    return cpu


def enter(cpu: int | None, priority: int) -> Realtime:
    """Pin to ``cpu`` (None: not pinned), SCHED_FIFO at ``priority`` (0: not raised), freeze the GC."""
    rt = Realtime()
    if cpu is not None:
        try:
            rt.affinity = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {cpu})
            rt.applied.append(f"cpu {cpu}")
        except (AttributeError, OSError) as err:
            rt.affinity = None
            rt.applied.append(f"cpu not pinned ({type(err).__name__})")
    if priority > 0:
        try:
            rt.policy, rt.param = os.sched_getscheduler(0), os.sched_getparam(0)
            os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))
            rt.applied.append(f"SCHED_FIFO {priority}")
        except (AttributeError, OSError) as err:  # PermissionError: not allowed here
            rt.policy = None
            rt.applied.append(f"SCHED_FIFO not permitted ({type(err).__name__})")
    rt.gc_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    rt.applied.append("gc frozen and off")
    return rt


def leave(rt: Realtime) -> None:
    """Undo :func:`enter` (scheduler, affinity, garbage collector)."""
    if rt.policy is not None:
        try:
            os.sched_setscheduler(0, rt.policy, rt.param)
        except OSError:
            pass
    if rt.affinity is not None:
        try:
            os.sched_setaffinity(0, rt.affinity)
        except OSError:
            pass
    gc.unfreeze()
    if rt.gc_enabled:
        gc.enable()


__all__ = ["Realtime", "enter", "leave", "pick_cpu"]
