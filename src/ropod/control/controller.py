"""The composed compliant controller: encoders -> observer -> compliant law -> body wrench.

Lifecycle: ``configure(config)`` -> ``activate()`` -> ``update(...)`` every period
-> ``deactivate()``. The per-step work is one compiled kernel
(:func:`ropod.control.step.controller_step`) over the records of
:mod:`ropod.control.records`, which serves one robot in real time and batches
of robots in sweeps alike; this module is the lifecycle around it, for one robot.

Safe state: zero force and torque on every axis. A holonomic base on free
wheels can always be pushed by hand, so "no assistance" is the state that
cannot hurt anyone. The controller enters it, latches it and reports why when
its inputs cannot be trusted (see :class:`~ropod.control.faults.Fault`); only
``activate()`` (a deliberate re-start, which re-initialises the observer) leaves it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._jit import JIT
from ..params import ParameterError, RobotParams, check_update_input
from .config import ControllerConfig
from .faults import FAULT_REASONS, Fault
from .records import state_record
from .step import controller_update, enter_safe_state

class CompliantController:
    """Force-sensorless compliant controller for one holonomic base.

    Inputs per period: time t (s), encoder positions (x, y in m, phi in rad),
    optional reference velocity/acceleration (default x_ref = 0).
    Output: body force x, y (N) and torque phi (N m), finite always; zeros in
    the safe state. State: ``state``, the kernel's state record (records.STATE:
    observer filters, last position, last commanded force, fault ...; a view of
    ``kernel_state``, the (1,) array the kernel takes), and
    ``wheels``, its wheel records (records.WHEEL, forces of the last update);
    ``fault``, the int code of a :class:`~ropod.control.faults.Fault`.
    ``f_ext_hat`` is the estimated push (N, N, N m).
    """

    def __init__(self, config: ControllerConfig | None = None):
        self.config: ControllerConfig | None = None
        self.active = False
        self._io = np.zeros((3, 3))  # v_ref, a_ref, output (see controller_update)
        self._out = self._io[2]
        self._refs_set = False
        self._old_params = None
        self.fault = Fault.INACTIVE
        if config is not None:
            self.configure(config)

    def configure(self, config: ControllerConfig) -> None:
        if not isinstance(config, ControllerConfig):
            raise ParameterError(f"config = {config!r}: must be a ControllerConfig")
        self.config = config
        self.params = config.kernel_params()
        self.wheels = config.wheel_table()
        self.kernel_state = state_record()
        self.state = self.kernel_state[0]  # a view: the record the kernel writes
        self._update = _compiled_update(self.params, self.kernel_state, self.wheels, self._io)
        self.active = False
        self.fault = Fault.INACTIVE

    def activate(self) -> None:
        """Start (or re-start after a fault): clear state; the next sample initialises."""
        if self.config is None:
            raise RuntimeError("configure() the controller before activate()")
        self.reset()
        self.active = True
        self.fault = Fault.NONE

    def set_nominal(self, nominal: RobotParams) -> None:
        """New nominal parameters (e.g. after identifying a load), bumpless while active.

        The new configuration is validated first. While active, the next update
        computes the force with the old and with the new parameters from the
        same state, applies the old one, and lets the difference decay with
        ``bumpless_time``: no jump in commanded force.
        """
        new = dataclasses.replace(self.config, nominal=nominal)
        if not self.active:
            self.config, self.params = new, new.kernel_params()
            self.wheels["coulomb_nominal"] = new.wheel_table()["coulomb_nominal"]
            return
        self._old_params = self.params
        self.config, self.params = new, new.kernel_params()

    def trip(self, code: int) -> None:
        """Enter the safe state from outside (a runtime's verdict), latched like any fault.

        code: a :class:`~ropod.control.faults.Fault` other than ``Fault.NONE``. The
        output buffer becomes zero now; updates return zero until ``activate()``.
        """
        if code not in FAULT_REASONS or code == Fault.NONE:
            raise ParameterError(f"code = {code!r}: must be a Fault other than Fault.NONE (0)")
        self.fault = int(enter_safe_state(self.state, self.wheels, self._out, int(code)))

    def deactivate(self) -> None:
        self.active = False
        self.fault = Fault.INACTIVE
        self._out[:] = 0.0

    def reset(self) -> None:
        self.kernel_state[:] = 0
        for name in ("rim_speed", "rim_prev", "force"):
            self.wheels[name] = 0.0
        self._io[:] = 0.0
        self._refs_set = False

    @property
    def allocates(self) -> bool:
        """Whether the wrench is allocated to ``wheels`` (``config.geometry`` given)."""
        return bool(self.params[0]["allocate"])

    def update(self, t: float, position, v_ref=None, a_ref=None) -> np.ndarray:
        """One period: the body wrench (3,) to apply until the next call.

        The returned array is the controller's own output buffer, overwritten
        by the next update (a real-time update allocates nothing): copy it to
        keep it. A bool, string or complex time or position raises ParameterError.
        """
        check_update_input(t, position)
        if not self.active:
            self._out[:] = 0.0
            return self._out
        try:
            t = float(t)
            # the compiled update takes exactly a C-contiguous float64 (3,) array
            if (position.__class__ is not np.ndarray or position.dtype != np.float64
                    or position.strides != _CONTIGUOUS):
                position = np.ascontiguousarray(position, dtype=np.float64)
            if position.shape != (3,):
                raise ValueError("position must be three numbers")
            if v_ref is not None or a_ref is not None or self._refs_set:
                self._io[0] = 0.0 if v_ref is None else v_ref
                self._io[1] = 0.0 if a_ref is None else a_ref
                self._refs_set = v_ref is not None or a_ref is not None
        except (TypeError, ValueError):
            self.fault = int(enter_safe_state(self.state, self.wheels, self._out, Fault.INPUT_SHAPE.value))
            return self._out
        if self._old_params is not None:  # bumpless switch (set_nominal)
            state, wheels = self.kernel_state.copy(), self.wheels.copy()
            self._update(self._old_params, state, wheels, t, position, self._io)
            old = self._out.copy()
            # the new nominal's wheel ceiling (control/assist.py) from this period on
            self.wheels["coulomb_nominal"] = wheels["coulomb_nominal"] = self.config.wheel_table()["coulomb_nominal"]
            self.fault = self._update(self.params, self.kernel_state, self.wheels, t, position, self._io)
            self._old_params = None
            if self.fault == Fault.NONE:
                self.state["bump"] += old - self._out
                self.state["f_cmd"] = old
                self.wheels[:] = wheels
                self._out[:] = old
            return self._out
        self.fault = self._update(self.params, self.kernel_state, self.wheels, t, position, self._io)
        return self._out

    @property
    def output(self) -> np.ndarray:
        """The wrench of the last update (N, N, N m; zero in the safe state): the live buffer."""
        return self._out

    @property
    def reason(self) -> str:
        return FAULT_REASONS[self.fault]

    @property
    def in_safe_state(self) -> bool:
        return self.fault != Fault.NONE

    @property
    def f_ext_hat(self) -> np.ndarray:
        return self.state["f_hat"].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.state["vel"].copy()

    @property
    def wheel_forces(self) -> np.ndarray:
        """Wheel forces (N along each drive direction) of the last update (empty without allocation)."""
        return self.wheels["force"].copy() if self.allocates else np.zeros(0)

    @property
    def aid_factor(self) -> np.ndarray:
        """The fades' factor alpha per axis of the last update (Section IX-A: speed and
        yaw rate); the aid applied is this times the sustain rule's factor on x and y."""
        return self.state["alpha"].copy()


_CONTIGUOUS = (8,)  # strides of a C-contiguous float64 (3,) array


_ENTRY_POINTS: dict = {}


def _compiled_update(params, state, wheels, io):
    """controller_update's compiled specialisation for these records, called without numba's dispatcher.

    The dispatcher types every argument on every call; for a structured dtype that is a
    Python-level lookup of ~0.5 us per record array (a plain float array has a C fast
    path), so the real-time update calls the compiled entry point of the one
    specialisation its arguments have (their types never change for a configured
    controller; ``update`` hands it a C-contiguous float64 position). Looked up once per
    process (finding it costs ~0.7 ms, more than a short simulation). Without numba: the
    Python function.
    """
    if not JIT:
        return controller_update
    key = (params.dtype, state.dtype, wheels.dtype)
    if key not in _ENTRY_POINTS:
        from numba import typeof
        signature = tuple(typeof(a) for a in (params, state, wheels, 0.0, np.zeros(3), io))
        _ENTRY_POINTS[key] = controller_update.compile(signature)
    return _ENTRY_POINTS[key]
