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
import math

import numpy as np

from .._jit import entry_point
from ..params import ParameterError, RobotParams, check_update_input
from ..kinematics import CastorGeometry, same_base
from .castor import CastorRows, castor_wheels
from .config import ControllerConfig
from .faults import FAULT_REASONS, Fault
from .gravity import IMU_SAMPLE, gravity_update, unheld_gravity
from .axle_probe import axle_from_row
from .records import MASS_CHECK_STATE, state_record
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
        # slope compensation (control/gravity.py): the estimator's records and the IMU check
        self._slope = None if config.slope is None else config.slope.records()
        self._imu = np.zeros(IMU_SAMPLE)
        self._gravity = self._first_gravity_update
        fields = self.kernel_state.view(np.ndarray)  # plain views of the fields the hold check reads
        self._alloc_scale, self._gravity_hat = fields["alloc_scale"], fields["gravity"][0]
        if config.slope is not None:
            self._hold_periods = max(1, round(config.slope.hold_time / config.dt))
        self._unheld = 0
        self._mass_check = config.mass_check is not None
        g = config.wheel_geometry
        self._castor = CastorRows(g, config.wheel_nominal.damping) if isinstance(g, CastorGeometry) else None
        self._pivots = None
        self.reset()
        # found at the first update, not here: a simulation configures a controller for its records
        # and never calls update, so a cold start would compile this kernel for nothing
        self._update = self._first_update
        self._castor_wheels = self._first_castor_wheels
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
        """New nominal parameters (e.g. after identifying a load), bumpless while active (:meth:`set_config`)."""
        self.set_config(dataclasses.replace(self.config, nominal=nominal))

    def set_config(self, config: ControllerConfig, bumpless: bool = True) -> None:
        """A new configuration of the same kernel, bumpless while active (``bumpless`` False: whole
        from the next period, an offset still decaying dropped too).

        What may change: the nominal and desired dynamics, the observer's bandwidth, the gains
        (force feedback's K, the position loops, a hold's bandwidth), the safety layer (fades,
        sustain rule, acceleration limits) and the rest of the parameter record; what may not
        (:func:`live_change_refusal`: the per-axis law, the sample time, the observer's order,
        the wheels' layout; the per-wheel model's levels may change) raises ParameterError with
        the reason.

        Bumpless rule: while active, the next update computes the wrench with the old and with
        the new parameters from the same state and applies the old one, so the switch itself
        adds no step; the offset F_old - F_new then decays by exp(-dt / bumpless_time) per
        period, which adds at most |F_old - F_new| (1 - exp(-dt / bumpless_time)) to any
        period's change of the commanded wrench (0.2 % of the offset at 1 ms and 0.5 s).
        """
        if self.config is None:
            raise RuntimeError("configure() the controller before set_config()")
        if not isinstance(config, ControllerConfig):
            raise ParameterError(f"config = {config!r}: must be a ControllerConfig")
        refusal = live_change_refusal(self.config, config)
        if refusal is not None:
            fields, why = refusal
            raise ParameterError(field=" / ".join(fields), value="(changed)",
                                 rule=f"cannot change on a configured controller: {why}; configure() anew")
        if not bumpless:
            self._old_params = None
            self.state["bump"] = 0.0
        elif self.active and self._old_params is None:  # two changes in one period: the applied one is the old
            self._old_params = self.params
        self.config, self.params = config, config.kernel_params()
        if self._castor is not None:  # the per-wheel damping the castor rows' (W1) terms take each period
            self._castor.damping[:] = config.wheel_nominal.damping
        if not (self.active and bumpless):  # else the switch period carries the new levels (update)
            self.wheels["coulomb_nominal"] = config.wheel_table()["coulomb_nominal"]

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
        self.kernel_state["probe_ratio"] = math.nan  # not judged yet
        self.mismatch_time = math.nan  # when the mass check judged a mismatch (s), NaN: never
        self.fell_back = False  # the mass check switched to its fallback model
        self.axle_time = math.nan  # when the axle probe found a fixed axle (s), NaN: never
        self.found_axle = None  # the FixedAxle it found, now the configuration's axle
        if self._slope is not None:  # the estimate restarts from the next reading
            self._slope[1][:] = 0
            self._slope[2][0].repeats = 0
        for name in ("rim_speed", "rim_prev", "force"):
            self.wheels[name] = 0.0
        self._io[:] = 0.0
        self._refs_set = False

    @property
    def pivots(self):
        """On a castor base, the pivot angles (rad, one per drive) the wheels' rows follow: the
        last reading an update took (the caller's own array where it was a float64 one of the
        right shape, else a copy); None before the first and on an omni-wheel base."""
        return self._pivots

    @property
    def allocates(self) -> bool:
        """Whether the wrench is allocated to ``wheels`` (``config.geometry`` given)."""
        return bool(self.params[0]["allocate"])

    def update(self, t: float, position, v_ref=None, a_ref=None, imu=None, pivots=None) -> np.ndarray:
        """One period: the body wrench (3,) to apply until the next call.

        imu: with slope compensation (``config.slope``), the IMU's reading of this period,
        accelerometer x, y, z (m/s^2) and gyro z (rad/s), ``base_link`` axes; without it,
        unused. pivots: on a castor base (``config.geometry`` a CastorGeometry), the pivot
        encoders' angles of this period (rad, one per drive); missing, of another count or
        not finite: the safe state (``Fault.PIVOTS_INVALID``); elsewhere unused. The
        returned array is the controller's own output buffer, overwritten by the next
        update (a real-time update allocates nothing): copy it to keep it. A bool, string
        or complex time or position raises ParameterError.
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
            if self._slope is not None and imu is not None:
                reading = np.asarray(imu, dtype=np.float64)
                if reading.shape != (IMU_SAMPLE,):
                    raise ValueError("imu must be four numbers")
                self._imu[:] = reading
        except (TypeError, ValueError):
            self.fault = int(enter_safe_state(self.state, self.wheels, self._out, Fault.INPUT_SHAPE.value))
            return self._out
        if self._castor is not None and self.fault == Fault.NONE and not self._read_pivots(pivots):
            self.fault = int(enter_safe_state(self.state, self.wheels, self._out, Fault.PIVOTS_INVALID.value))
            return self._out
        if self._slope is not None and self.fault == Fault.NONE:  # (a latched fault stays: the kernel's)
            code = Fault.IMU_MISSING if imu is None else self._gravity(
                *self._slope, self.params, self.kernel_state, t, position, self._imu, self.config.dt)
            if code != Fault.NONE:
                self.fault = int(enter_safe_state(self.state, self.wheels, self._out, int(code)))
                return self._out
        if self._old_params is not None:  # bumpless switch (set_nominal)
            state, wheels = self.kernel_state.copy(), self.wheels.copy()
            self._update(self._old_params, state, wheels, t, position, self._io)
            old = self._out.copy()
            # the new nominal's wheel ceiling (control/assist.py) from this period on
            self.wheels["coulomb_nominal"] = wheels["coulomb_nominal"] = self.config.wheel_table()["coulomb_nominal"]
            if self._castor is not None:  # the new levels' per-axis terms at this period's pivots
                c = self._castor
                self._castor_wheels(self.wheels, self.params, c.positions, self._pivots, c.distance, c.offset,
                                    c.damping, c.J, c.F)
            self.fault = self._update(self.params, self.kernel_state, self.wheels, t, position, self._io)
            self._old_params = None
            if self.fault == Fault.NONE:
                self.state["bump"] += old - self._out
                self.state["f_cmd"] = old
                self.wheels[:] = wheels
                self._out[:] = old
        else:
            self.fault = self._update(self.params, self.kernel_state, self.wheels, t, position, self._io)
        if self._slope is not None:
            self._judge_hold()
        if self._mass_check and self.kernel_state[0]["mass_mismatch"]:
            self._mass_mismatch(t)
        if self.config.axle_probe is not None and self.kernel_state[0]["axle_blocked"]:
            self._axle_found(t)
        return self._out

    def _read_pivots(self, pivots) -> bool:
        """The wheels' rows at these pivot angles (control/castor.py); False if they cannot be read."""
        c = self._castor
        angles = pivots
        if (angles.__class__ is not np.ndarray or angles.dtype != np.float64 or angles.shape != c.angles.shape
                or not (angles.flags.c_contiguous and angles.flags.writeable)):  # the compiled rows' type
            try:
                if len(pivots) != c.n_drives:
                    return False
                c.angles[:] = pivots
            except (TypeError, ValueError):
                return False
            angles = c.angles
        self._pivots = angles
        return self._castor_wheels(self.wheels, self.params, c.positions, angles, c.distance, c.offset, c.damping,
                                   c.J, c.F)

    def _mass_mismatch(self, t: float) -> None:
        """(C2) judged a mismatch: fall back to the configured base model (its axle dropped, the
        check restarted on it), or without one enter the safe state.

        Not bumpless: the bumpless offset would hold, and decay over ``bumpless_time``, the
        wrench that moved the pair, which on the base that lost its cart is a surge (driven
        along a reference at 0.5 m/s, nobody holding it: 1.23 m/s peak bumpless, 0.92 m/s
        without; the switch's own step 4.7 N)."""
        self.mismatch_time = t
        fallback = self.config.mass_check.fallback
        if fallback is None:
            self.trip(Fault.MASS_MISMATCH)
            return
        self.set_config(dataclasses.replace(self.config, nominal=fallback, axle=None), bumpless=False)
        for name in MASS_CHECK_STATE:
            self.kernel_state[name] = 0
        self.fell_back = True

    def _axle_found(self, t: float) -> None:
        """(C3) a blocked direction: from the next period on, the axle found is the declared one
        (C1 on the nominal masses, bumplessly), the probe stops."""
        self.axle_time = t
        self.found_axle = axle_from_row(self.kernel_state[0]["axle_row"])
        self.set_config(dataclasses.replace(self.config, axle=self.found_axle, axle_probe=None))

    def _judge_hold(self) -> None:
        """On a slope: the safe state (SLOPE_TOO_STEEP, braked) once the wheels' limits have left more
        gravity unheld than the nominal friction holds for ``slope.hold_time``."""
        if self.fault != Fault.NONE or not self.allocates:
            self._unheld = 0
            return
        nominal = self.config.nominal  # the friction that holds the rest
        short = unheld_gravity(float(self._alloc_scale[0]), self._gravity_hat) > min(nominal.x.coulomb,
                                                                                     nominal.y.coulomb)
        self._unheld = self._unheld + 1 if short else 0
        if self._unheld >= self._hold_periods:
            self.trip(Fault.SLOPE_TOO_STEEP)

    def _first_update(self, *args):
        """The first update after configure: find the compiled kernel (about 1 ms from the cache,
        a compile on a cold one), run it; later updates call it directly. A real-time loop makes
        one update before its first period (:mod:`ropod.runtime.runner` does)."""
        self._update = _compiled_update(self.params, self.kernel_state, self.wheels, self._io)
        return self._update(*args)

    def _first_castor_wheels(self, *args):
        """As :meth:`_first_update`, for the castor base's wheel rows (control/castor.py): numba's
        dispatcher types the two record arrays on every call (about 10 us), the entry point not."""
        self._castor_wheels = entry_point(castor_wheels, *args)
        return self._castor_wheels(*args)

    def _first_gravity_update(self, *args):
        """As :meth:`_first_update`, for the slope estimate's kernel (control/gravity.py)."""
        self._gravity = entry_point(gravity_update, *args)
        return self._gravity(*args)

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
    def brake(self) -> bool:
        """Whether the base's brake should hold now (with slope compensation; False without): the
        controller is not in control (safe state or inactive) on a slope steeper than
        ``slope.brake_slope`` as last estimated from a trusted reading, or the wheels could not
        hold gravity (SLOPE_TOO_STEEP). On a slope the safe state is braked, not free wheels."""
        if self._slope is None:
            return False
        if self.fault == Fault.SLOPE_TOO_STEEP:
            return True
        # (a NaN estimate is no evidence of a level floor: braked)
        return self.fault != Fault.NONE and not self.slope_estimate <= self.config.slope.brake_slope

    @property
    def slope_estimate(self) -> float:
        """The floor's slope as estimated in the last update (rad); NaN without slope compensation."""
        return float("nan") if self._slope is None else float(self._slope[1].view(np.ndarray)["slope"][0])

    @property
    def gravity_hat(self) -> np.ndarray:
        """Gravity's body wrench as estimated in the last update (N, N, N m): what the motors hold."""
        return self.state["gravity"].copy()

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


def live_change_refusal(old: ControllerConfig, new: ControllerConfig) -> tuple[tuple[str, ...], str] | None:
    """Why ``new`` cannot replace ``old`` on a configured controller (``set_config``), or None.

    (the fields, as the config file names them; the reason). The state the kernel carries
    from period to period means what these fields say, so they change only with ``configure``:
    """
    if not np.array_equal(old.kernel_params()["law"], new.kernel_params()["law"]):
        return (("law", "compliant_axes", "hold_bandwidth_hz"),
                "the law of an axis is the structure of its state (an admittance's reference model and "
                "position loop, a hold's position, nothing for a law that is off)")
    if new.dt != old.dt:
        return ("dt",), "the sample time is every filter's discretisation and the runtime's period"
    if new.observer.order != old.observer.order:
        return ("observer.order",), "the observer's order is the number of its filter stages in the state"
    if new.slope != old.slope:
        return ("slope",), "the slope estimate's filters and IMU check are state of the configured controller"
    for name in ("geometry", "wheel_limits", "rim_speed_margin"):
        if getattr(new, name) != getattr(old, name):
            return ((name,), "the wheel records (the allocation's layout and limits) carry the wheels' state")
    a, b = old.wheel_nominal, new.wheel_nominal
    # its levels (Coulomb, damping) may change, as the per-axis nominal's: a new identification
    # (on the same layout at any pivot angles: a castor base's geometry carries the angles it was read at)
    if (a is None) != (b is None) or (a is not None and (not same_base(a.geometry, b.geometry) or (
            dataclasses.replace(b, coulomb=a.coulomb, damping=a.damping, roller_damping=a.roller_damping,
                                geometry=a.geometry) != a))):
        return (("wheel_nominal",), "whether there is a per-wheel model, its layout, deadband and release are the "
                "wheel records' (their levels may change)")
    return None


def _compiled_update(params, state, wheels, io):
    """controller_update's entry point for these records (:func:`ropod._jit.entry_point`): the
    real-time update hands it exactly these types (a C-contiguous float64 position)."""
    return entry_point(controller_update, params, state, wheels, 0.0, np.zeros(3), io)
