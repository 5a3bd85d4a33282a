"""Fault injection between a base and whoever drives it.

:class:`FaultyBase` wraps a :class:`ropod.interface.WheelBase` and corrupts
what passes through it on a schedule of read indices (read ``k`` is the k-th
call of ``read()``, 0-based; with a runner on time that is period k). Each
:class:`Fault` acts on reads ``start <= k < stop``:

=================  ==========================================================
kind               what the reader gets
=================  ==========================================================
``"nan"``          wheel ``wheel``'s angle is NaN (``value`` = inf: infinite)
``"stuck"``        every angle frozen at its value at ``start``; time goes on
``"jump"``         wheel ``wheel``'s angle offset by ``value`` rad (a wrap or
                   glitch); from ``start`` on, for good, if ``stop`` is None
``"drop"``         no sample: ``read()`` raises ``TimeoutError``
``"duplicate"``    the previous sample again (same timestamp and angles)
``"time_back"``    the timestamp minus ``value`` s
``"slow"``         the read takes ``value`` s longer (advances ``clock``, a
                   :class:`ropod.runtime.runner.VirtualClock`): missed deadlines
``"lost"``         ``value`` periods (default 1) were lost before the read:
                   the drives held the last command through them (the inner
                   base is stepped with it), the sample is that much later
=================  ==========================================================

Writes pass through unchanged (motor faults, loads and walls are the
simulated base's own controls, :mod:`ropod.sim.wheel_base`); the last one is
kept for ``"lost"``. The inner base's optional parts, an IMU (``read_imu``) and
a brake (``set_brake``), pass through as they are: the faults act on the wheel
samples, so a drive lost on a slope still has its own IMU and brake line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import ParameterError

KINDS = ("nan", "stuck", "jump", "drop", "duplicate", "time_back", "slow", "lost")


@dataclass(frozen=True)
class Fault:
    """One injected fault: ``kind`` on reads ``start <= k < stop`` (stop None: forever).

    wheel: the wheel it acts on (``nan``, ``jump``); value: rad (``jump``), s
    (``time_back``, ``slow``), the non-finite value for ``nan`` (NaN or inf), or
    the number of lost periods before each read (``lost``, an integer >= 1; NaN: 1).
    """

    kind: str
    start: int
    stop: int | None = None
    wheel: int = 0
    value: float = math.nan

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ParameterError(f"kind = {self.kind!r}: must be one of {KINDS}")
        if not (isinstance(self.start, int) and self.start >= 0):
            raise ParameterError(f"start = {self.start!r}: must be an integer >= 0 (a read index)")
        if self.stop is not None and not (isinstance(self.stop, int) and self.stop > self.start):
            raise ParameterError(f"stop = {self.stop!r}: must be None or an integer > start")
        if self.kind in ("jump", "time_back", "slow") and not math.isfinite(self.value):
            raise ParameterError(f"value = {self.value!r}: {self.kind} needs a finite value")
        if self.kind == "nan" and math.isfinite(self.value):
            raise ParameterError(f"value = {self.value!r}: nan injects NaN or +-inf")
        if self.kind == "lost" and not math.isnan(self.value) and not (
                self.value >= 1 and float(self.value).is_integer()):
            raise ParameterError(f"value = {self.value!r}: lost needs a whole number of periods >= 1")

    def active(self, k: int) -> bool:
        return self.start <= k and (self.stop is None or k < self.stop)


class FaultyBase:
    """A :class:`ropod.interface.WheelBase` that corrupts its inner base's samples (module docstring)."""

    def __init__(self, inner, faults, clock=None):
        self.inner = inner
        self.dt = inner.dt
        self.geometry = inner.geometry
        self.faults = tuple(faults)
        for f in self.faults:
            if not isinstance(f, Fault):
                raise ParameterError(f"faults: {f!r} is not a Fault")
            if f.kind == "slow" and clock is None:
                raise ParameterError("a 'slow' fault needs the runner's clock (clock=)")
            if f.wheel not in range(self.geometry.n_wheels):
                raise ParameterError(f"wheel = {f.wheel!r}: must be 0..{self.geometry.n_wheels - 1}")
        self.clock = clock
        for part in ("read_imu", "set_brake"):  # the optional parts of the protocol, where the base has them
            if callable(getattr(inner, part, None)):
                setattr(self, part, getattr(inner, part))
        # the faults of each read index (bounded ones), and those without an end
        self._at: dict[int, list[Fault]] = {}
        self._open = [f for f in self.faults if f.stop is None]
        for f in self.faults:
            for k in range(f.start, f.stop or f.start):
                self._at.setdefault(k, []).append(f)
        self.reads = 0
        self._command = np.zeros(self.geometry.n_wheels)
        self._last = None
        self._frozen = None

    @property
    def truth(self):
        return getattr(self.inner, "truth", None)

    def read(self) -> tuple[float, np.ndarray]:
        k = self.reads
        self.reads += 1
        active = [f for f in (*self._at.get(k, ()), *self._open) if f.active(k)]
        for f in active:
            if f.kind == "lost":
                for _ in range(1 if math.isnan(f.value) else int(f.value)):
                    self.inner.write(self._command)  # the drives hold it through the lost period
        t, angle = self.inner.read()
        for f in active:
            if f.kind == "drop":
                raise TimeoutError(f"injected: sample {k} dropped")
            if f.kind == "duplicate" and self._last is not None:
                return self._last[0], self._last[1].copy()
            if f.kind == "nan":
                angle[f.wheel] = f.value
            elif f.kind == "stuck":
                if self._frozen is None:
                    self._frozen = angle.copy()
                angle[:] = self._frozen
            elif f.kind == "jump":
                angle[f.wheel] += f.value
            elif f.kind == "time_back":
                t -= f.value
            elif f.kind == "slow":
                self.clock.advance(f.value)
        self._last = (t, angle.copy())
        return t, angle

    def write(self, wheel_force) -> None:
        self.inner.write(wheel_force)
        self._command[:] = wheel_force

    def enable(self) -> None:
        self.inner.enable()

    def disable(self) -> None:
        self.inner.disable()


__all__ = ["Fault", "FaultyBase", "KINDS"]
