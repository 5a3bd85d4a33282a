"""The lifecycle node: the compliant controller on a base, as a ROS 2 robot's stack sees it.

Transitions (``rclpy.lifecycle``) are the controller's:

* **configure**: the parameters are validated as a config file is
  (:mod:`ropod.ros2.parameters`), the design criteria of ``ropod check``
  (:func:`ropod.analysis.criteria.check`) must pass, else the transition fails
  and ``/diagnostics`` names the field or criterion; then the runtime process
  starts (:mod:`ropod.ros2.bridge`: the base, the controller, its kernels
  compiled or loaded) and the publishers are made;
* **activate**: the 1 kHz loop runs on the base; state is published at
  ``ros.publish_rate_hz``;
* **deactivate**: the safe state: the run ends with a zero write and the
  drives disabled;
* **cleanup**: the runtime process ends; **shutdown** (and SIGINT or SIGTERM at
  any point, :func:`main`): the safe state first, then the rest.

Parameters change while unconfigured; once configured (inactive or active) a change
goes through the controller's bumpless path (``CompliantController.set_config``):
the dynamics, gains and safety layer; what the running kernel, the runtime process
or the base were built with (the per-axis law, the sample time, the observer's
order, the wheels, ``runtime.*``, ``ros.*``, ``encoders.*``, ``max_dt``) is
refused with the reason, as is a change that breaks a rule.
"""

from __future__ import annotations

import dataclasses
import json
import signal
import threading
import time
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, Wrench, WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

from ..control.controller import live_change_refusal
from ..control.wheel_nominal import WheelNominal
from ..params import AXES, ParameterError
from . import topics
from .bridge import BASES, RuntimeProcess
from .parameters import declarations, validate
from .services import IDENTIFY_TIMEOUT, create_services

NODE_NAME = "ropod"
CRITERIA_LAWS = ("impedance", "admittance", "force-feedback")  # the laws ropod check judges
# what the runtime process and its base were built with at configure (the runner's max_dt is its
# drive timeout's): a change takes a cleanup and a configure
BUILT_WITH = ("runtime", "ros", "encoders", "max_dt")


def check_design(setup) -> None:
    """``ropod check``'s verdict on a setup: ParameterError naming the first failed criterion."""
    if setup.controller.law not in CRITERIA_LAWS:
        return
    from ..analysis.criteria import check
    for report in check(setup.controller, setup.real):
        for c in report.criteria:
            if c.used_by_exit_code and not c.passed:
                raise ParameterError(field=f"criterion {c.name} ({c.axis})", value=f"margin {c.margin:.4g}",
                                     rule=c.rule)


def _coerce(value, declaration):
    """A file's value in the parameter's type (a YAML or TOML integer for a real-valued field)."""
    from rcl_interfaces.msg import ParameterType
    t = declaration.descriptor.type
    if t == ParameterType.PARAMETER_DOUBLE and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if t == ParameterType.PARAMETER_DOUBLE_ARRAY and isinstance(value, list) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return [float(v) for v in value]
    return value


class CompliantBaseNode(LifecycleNode):
    """The lifecycle node (module docstring). base: ``sim`` or ``loopback``; overrides: parameter
    values by name (from ``--config``), over the schema's defaults and under the command line's;
    cart: a cart docked on the simulated base (the config file's ``[cart]``, :func:`cart_from`);
    context: rclpy's (None: the default one)."""

    def __init__(self, base: str = "sim", overrides: dict | None = None, name: str = NODE_NAME, cart=None,
                 context=None):
        if base not in BASES:
            raise ParameterError(field="--base", value=base, rule=f"must be one of {', '.join(BASES)}")
        self._decls = {d.name: d for d in declarations()}
        overrides = overrides or {}
        for key in overrides:
            if key not in self._decls:
                raise ParameterError(field=key, value=overrides[key], rule="unknown field")
        super().__init__(name, context=context)
        self.base = base
        self.cart = cart  # the config file's cart, docked on the simulated base (no parameters)
        # the file's values stand in for the defaults: a parameter given on the command line
        # (--ros-args -p, --params-file) wins over both
        for d in self._decls.values():
            value = _coerce(overrides[d.name], d) if d.name in overrides else d.default
            try:
                self.declare_parameter(d.name, value, d.descriptor)
            except InvalidParameterTypeException:
                self.destroy_node()
                raise ParameterError(field=d.name, value=value if d.name in overrides else "(command line)",
                                     rule=f"must be a {Parameter.Type(d.descriptor.type).name.lower()}") from None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._redeclare)
        self.phase = "unconfigured"
        self.runtime: RuntimeProcess | None = None
        self.setup = self.settings = None
        self.row = None          # the newest state row
        self.final = None        # the summary of a run that ended
        self.note = ""           # what /diagnostics adds (a failed transition's reason)
        self._entities: list = []
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", topics.DIAGNOSTICS_QOS)
        rate = self.get_parameter("ros.diagnostics_rate_hz").value
        period = 1.0 / rate if isinstance(rate, float) and 0.0 < rate <= 100.0 else 1.0
        self._diagnostics_timer = self.create_timer(period, self.publish_diagnostics)
        self.service_handles = create_services(self)

    # --- parameters ------------------------------------------------------
    def values(self) -> dict:
        return {name: self.get_parameter(name).value if self.has_parameter(name) else None for name in self._decls}

    def _redeclare(self, params) -> None:
        """A field set to not set (``ros2 param delete``: how a feature section is switched off) is
        undeclared by rclpy; declared again, not set, it can be given again later."""
        for p in params:
            if p.name in self._decls and not self.has_parameter(p.name):
                self.declare_parameter(p.name, None, self._decls[p.name].descriptor, ignore_override=True)

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {p.name: p.value for p in params if p.name in self._decls}  # not rclpy's own (use_sim_time)
        if not changes:
            return SetParametersResult(successful=True)
        try:
            setup, settings = validate({**self.values(), **changes}, self._decls)
            if self.phase != "unconfigured":
                self._check_live(changes, setup)
                check_design(setup)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        if self.phase != "unconfigured":
            self.runtime.send("config", setup.controller)  # bumpless (CompliantController.set_config)
            self.setup = setup
        return SetParametersResult(successful=True)

    def _check_live(self, changes: dict, setup) -> None:
        """ParameterError naming the first changed parameter that cannot change while configured, and why."""
        def first(fields):
            return next((n for n in sorted(changes) if any(n == f or n.startswith(f + ".") for f in fields)), None)
        built = first(BUILT_WITH)
        if built is not None:
            raise ParameterError(field=built, value=changes[built], rule="the runtime process and its base "
                                 "are built with it at configure: clean the node up and configure it again")
        refusal = live_change_refusal(self.setup.controller, setup.controller)
        if refusal is not None:
            fields, why = refusal
            name = first(fields) or fields[0]
            raise ParameterError(field=name, value=changes.get(name, "(changed)"),
                                 rule=f"cannot change while configured: {why}; clean the node up and "
                                      "configure it again")

    # --- transitions ------------------------------------------------------
    def _fail(self, what: str, err: Exception) -> TransitionCallbackReturn:
        self.note = f"{what} failed: {err}"
        self.get_logger().error(self.note)
        self.publish_diagnostics()
        return TransitionCallbackReturn.FAILURE

    def on_configure(self, state) -> TransitionCallbackReturn:
        try:
            setup, settings = validate(self.values(), self._decls)
            setup = dataclasses.replace(setup, cart=self.cart)
            check_design(setup)
        except ParameterError as err:
            return self._fail("configure", err)
        dt = setup.controller.dt
        every = max(1, round(1.0 / (settings.publish_rate_hz * dt)))
        try:
            self.runtime = RuntimeProcess(setup, self.base, every, settings.queue_rows, settings.cmd_vel_timeout)
        except (ParameterError, RuntimeError, TimeoutError) as err:
            return self._fail("configure", err)
        self.setup, self.settings, self.note, self.final, self.row = setup, settings, "", None, None
        self.destroy_timer(self._diagnostics_timer)  # at the configured rate from now on
        self._diagnostics_timer = self.create_timer(1.0 / settings.diagnostics_rate_hz, self.publish_diagnostics)
        self.joints = topics.WheelJoints(self.runtime.geometry, settings.base_frame)
        pub = self.create_lifecycle_publisher
        self.estimate_pub = pub(WrenchStamped, "~/wrench_estimate", topics.STATE_QOS)
        self.command_pub = pub(WrenchStamped, "~/wrench_command", topics.STATE_QOS)
        self.odom_pub = pub(Odometry, "odom", topics.STATE_QOS)
        self.joints_pub = pub(JointState, "joint_states", topics.STATE_QOS)
        self._entities = [self.estimate_pub, self.command_pub, self.odom_pub, self.joints_pub,
                          self.create_subscription(Twist, "cmd_vel", self._on_cmd_vel, topics.COMMAND_QOS),
                          self.create_timer(every * dt, self.publish_state)]
        if self.base == "sim":  # the simulated world: its push input and what only it knows
            self.true_odom_pub = pub(Odometry, "~/sim/true_odom", topics.STATE_QOS)
            self.true_push_pub = pub(WrenchStamped, "~/sim/true_push", topics.STATE_QOS)
            self._entities += [self.true_odom_pub, self.true_push_pub,
                               self.create_subscription(Wrench, "~/sim/push", self._on_push, topics.COMMAND_QOS)]
        self.phase = "inactive"
        self.get_logger().info(f"configured: {setup.controller.law} on the {self.base} base, state at "
                               f"{1.0 / (every * dt):g} Hz")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        try:
            self.runtime.start()
        except (RuntimeError, TimeoutError) as err:
            return self._fail("activate", err)
        self.final, self.note = None, ""
        self.phase = "active"
        self.get_logger().info("active: the loop runs on the base")
        return super().on_activate(state)

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.safe_state()
        self.phase = "inactive"
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._release()
        self.phase = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        self.safe_state()
        self._release()
        self.phase = "finalized"
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state) -> TransitionCallbackReturn:
        self.safe_state()
        self._release()
        self.phase = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def safe_state(self) -> dict | None:
        """End the run if there is one (zero write, drives disabled); its summary."""
        if self.runtime is not None and self.runtime.running and self.runtime.alive:
            self.final = self.runtime.stop()
            self.get_logger().info("safe state: zero wheel forces written, drives disabled")
        return self.final

    def _release(self) -> None:
        for entity in self._entities:
            if hasattr(entity, "cancel"):
                self.destroy_timer(entity)
            elif hasattr(entity, "publish"):
                self.destroy_lifecycle_publisher(entity)
            else:
                self.destroy_subscription(entity)
        self._entities = []
        self.row = None  # no loop: no state to report
        if self.runtime is not None:
            self.runtime.close()
            self.runtime = None

    # --- inputs -------------------------------------------------------------
    def _on_cmd_vel(self, msg: Twist) -> None:
        if self.runtime is not None:
            self.runtime.set_reference((msg.linear.x, msg.linear.y, msg.angular.z))

    def _on_push(self, msg: Wrench) -> None:
        if self.runtime is not None:
            self.runtime.send("push", (msg.force.x, msg.force.y, msg.torque.z))

    # --- outputs ------------------------------------------------------------
    def publish_state(self) -> None:
        runtime = self.runtime
        if runtime is None:
            return
        for msg in runtime.poll_replies():
            if msg[0] == "stopped" and msg[1] is not None:  # the run ended by itself (the base was lost)
                self.final = msg[1]
                runtime.running = False
                self.get_logger().error(f"the run ended: {msg[1]['end_fault_reason']}"
                                        + (f" ({msg[1]['base_error']})" if msg[1]["base_error"] else ""))
                self.publish_diagnostics()
        rows = runtime.queue.drain()
        if not rows.size:
            return
        self.row = rows[-1]
        if self.phase != "active":
            return
        s = self.settings
        for row in rows:
            stamp = topics.stamp_of(float(row["stamp"]))
            self.estimate_pub.publish(topics.wrench(row["f_ext_hat"], stamp, s.base_frame))
            self.command_pub.publish(topics.wrench(row["force"], stamp, s.base_frame))
            self.odom_pub.publish(topics.odometry(row, stamp, s.odom_frame, s.base_frame))
            self.joints_pub.publish(self.joints.message(row, stamp))
            if self.base == "sim":
                self.true_odom_pub.publish(topics.odometry(row, stamp, s.odom_frame, s.base_frame, truth=True))
                self.true_push_pub.publish(topics.wrench(row["true_push"], stamp, s.base_frame))

    def publish_diagnostics(self) -> None:
        dropped = self.runtime.queue.dropped if self.runtime is not None else 0
        self.diagnostics_pub.publish(topics.diagnostics(topics.stamp_of(time.time()), self.phase, self.row,
                                                        dropped, self.final, self.note))

    # --- services (ropod.ros2.services) ---------------------------------------
    def set_mode(self, mode: str) -> tuple[bool, str]:
        if self.phase != "active" or not self.runtime.running:
            return False, f"the node is {self.phase}" + ("" if self.phase != "active" else
                                                          " but its run ended (see /diagnostics)") + \
                ": a mode acts while the loop runs (activate first)"
        self.runtime.send("mode", mode)
        _, ok, text = self.runtime.wait_for("mode", 5.0)
        return ok, text

    def identify(self, apply: bool) -> tuple[bool, str]:
        if self.phase != "inactive":
            return False, (f"the node is {self.phase}: the procedure moves the base itself, so it runs only "
                           "while the node is inactive (configured, not active)")
        self.runtime.send("identify")
        _, nominal, fit = self.runtime.wait_for("identified", IDENTIFY_TIMEOUT)
        if nominal is None:
            return False, f"identification failed: {fit}"
        applied = False
        if apply:
            if isinstance(nominal, WheelNominal):  # castor drives: each wheel's friction, the damping shared
                parameters = [Parameter("wheel_nominal.coulomb", value=[float(c) for c in nominal.coulomb]),
                              Parameter("wheel_nominal.damping", value=[float(nominal.damping[0])])]
            else:
                parameters = [Parameter(f"nominal.{a}.{k}", value=float(getattr(nominal.axis(a), k)))
                              for a in AXES for k in ("mass", "damping", "coulomb")]
            result = self.set_parameters_atomically(parameters)  # all of the fit or none of it
            if not result.successful:
                return False, json.dumps({"fit": fit, "applied": False, "reason": result.reason})
            applied = True
        return True, json.dumps({"fit": fit, "applied": applied})

    def lose_base(self) -> tuple[bool, str]:
        if self.runtime is None:
            return False, f"the node is {self.phase}: no base yet (configure first)"
        self.runtime.send("lose_base")
        return True, "the simulated base stops answering from its next read"

    def undock(self) -> tuple[bool, str]:
        if self.runtime is None:
            return False, f"the node is {self.phase}: no base yet (configure first)"
        if self.cart is None:
            return False, "no cart is docked (the --config file has no [cart])"
        self.runtime.send("undock")
        return True, "the cart comes off the simulated base (until the next configure)"


def overrides_from(path: Path | None) -> dict:
    """Parameter values from ``--config``: a ROS 2 parameter file or a ropod TOML/YAML config file."""
    if path is None:
        return {}
    import yaml

    from ..config import load_setup, read_config_text
    from .parameters import file_values, is_parameter_file, read_parameter_file
    path = Path(path)
    if path.suffix in (".yaml", ".yml"):
        try:
            data = yaml.safe_load(read_config_text(path, field="--config"))
        except yaml.YAMLError:
            data = None
        if is_parameter_file(data):
            return read_parameter_file(path, NODE_NAME)
    load_setup(path)  # the file's own errors, with its field names, before any node starts
    if path.suffix == ".toml":
        import tomllib
        data = tomllib.loads(read_config_text(path))
    else:
        data = yaml.safe_load(read_config_text(path)) or {}
    return file_values(data)


def cart_from(path: Path | None):
    """The cart a ropod config file docks on the simulated base (its ``[cart]``), None without one
    or for a ROS 2 parameter file."""
    if path is None or Path(path).suffix not in (".toml", ".yaml", ".yml"):
        return None
    from ..config import load_setup
    try:
        return load_setup(Path(path)).cart
    except ParameterError:  # a ROS 2 parameter file is no ropod config (overrides_from read it)
        return None


def main(config: Path | None = None, base: str = "sim", ros_args: list[str] | None = None) -> int:
    """Run the node until SIGINT or SIGTERM (then: safe state, cleanup); the exit code.

    Prints one JSON line at the end: how the node ended (the last run's summary,
    whether the drives were left disabled with zero force).
    """
    if base not in BASES:
        raise ParameterError(field="--base", value=base, rule=f"must be one of {', '.join(BASES)}")
    overrides = overrides_from(config)
    decls = {d.name: d for d in declarations()}
    for key, value in overrides.items():  # the file's errors before any node starts
        if key not in decls:
            raise ParameterError(field=key, value=value, rule="unknown field")
    validate({**{n: d.default for n, d in decls.items()},
              **{k: _coerce(v, decls[k]) for k, v in overrides.items()}}, decls)
    rclpy.init(args=["ropod", *(ros_args or [])], signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        node = CompliantBaseNode(base, overrides, cart=cart_from(config))
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        node.get_logger().info(f"unconfigured; lifecycle services under /{node.get_name()}/ "
                               "(configure, activate, deactivate, cleanup, shutdown)")
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
        final = node.safe_state()  # the safe state first, whatever else follows
        node.phase = "finalized"
        node.note = "shut down (signal)"
        node.publish_diagnostics()
        deadline = time.monotonic() + 0.3  # let the last diagnostics leave
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        node._release()
        print(json.dumps({"shutdown": "signal", "safe_state": True,
                          "last_run": final}, default=float), flush=True)
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)


__all__ = ["CompliantBaseNode", "NODE_NAME", "cart_from", "check_design", "main", "overrides_from"]
