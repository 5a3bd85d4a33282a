"""The ROS 2 node over real DDS: a node process on its own domain, driven from this process.

One node process for the module (``python -m ropod.ros2 --base sim``), on a
ROS_DOMAIN_ID this run holds a lock on (parallel runs on one machine take
different ones) with discovery on this machine only. The test node drives the
lifecycle through lifecycle_msgs services, pushes the simulated base through
its push input and judges what it receives. Every wait is on a message or a
reply, with a timeout; nothing sleeps a fixed time.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="ROS 2's Python packages are not installed (pip install 'ropod[ros]')")
pytest.importorskip("std_srvs", reason="std_srvs is not installed (pip install 'ropod[ros]')")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import Twist, Wrench, WrenchStamped  # noqa: E402
from lifecycle_msgs.msg import State, Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

from ropod.control.faults import FAULT_BASE, FAULT_REASONS, Fault  # noqa: E402
from ropod.runtime.scenarios import world  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "examples" / "ros2" / "ropod_params.yaml"
# the base the node simulates (scenarios.world, the same call), for the expected values
SIM = world("idle", 1.0).params
EQUIVALENT = SIM.equivalent_decoupled()
OBSERVER_HZ = 1.0
# the push: off-axis (60 deg from x), above the breakaway friction along every direction
PUSH = 60.0 * np.array([math.cos(math.radians(60.0)), math.sin(math.radians(60.0))])
PUSH_TIME = 3.0  # s: Q settles within it unless more than 70 % of the periods are lost
TURN = 10.0  # N m, the second phase's torque (above the yaw friction, 9.3 N m): the path curves


def _lock_domain():
    """A ROS_DOMAIN_ID no other run on this machine holds (a lock file per id, held by this process)."""
    for domain in range(11, 101):
        f = open(f"/tmp/ropod-test-ros-domain-{domain}.lock", "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return domain, f
        except OSError:
            f.close()
    pytest.skip("no free ROS_DOMAIN_ID in 11..100 on this machine")


class Probe:
    """The test's node: clients of the node's services, subscriptions that keep what came."""

    def __init__(self, context):
        self.node = rclpy.create_node("ropod_test_probe", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.got: dict[str, list] = {k: [] for k in ("estimate", "odom", "true_odom", "true_push", "diag", "joints")}
        n = self.node
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        n.create_subscription(WrenchStamped, "/ropod/wrench_estimate", self.got["estimate"].append, qos)
        n.create_subscription(Odometry, "/odom", self.got["odom"].append, qos)
        n.create_subscription(Odometry, "/ropod/sim/true_odom", self.got["true_odom"].append, qos)
        n.create_subscription(WrenchStamped, "/ropod/sim/true_push", self.got["true_push"].append, qos)
        n.create_subscription(DiagnosticArray, "/diagnostics", self.got["diag"].append, qos)
        from sensor_msgs.msg import JointState
        n.create_subscription(JointState, "/joint_states", self.got["joints"].append, qos)
        self.push_pub = n.create_publisher(Wrench, "/ropod/sim/push", 10)
        self.cmd_pub = n.create_publisher(Twist, "/cmd_vel", 10)

    def call(self, srv_type, name: str, request, timeout: float = 60.0):
        client = self.node.create_client(srv_type, name)
        try:
            assert client.wait_for_service(timeout_sec=timeout), f"{name} did not appear within {timeout} s"
            future = client.call_async(request)
            self.executor.spin_until_future_complete(future, timeout_sec=timeout)
            assert future.done(), f"{name} did not answer within {timeout} s"
            return future.result()
        finally:
            self.node.destroy_client(client)

    def transition(self, transition_id: int, timeout: float = 300.0) -> bool:  # configure may compile kernels
        return self.call(ChangeState, "/ropod/change_state",
                         ChangeState.Request(transition=Transition(id=transition_id)), timeout).success

    def state(self) -> int:
        return self.call(GetState, "/ropod/get_state", GetState.Request()).current_state.id

    def set_double(self, name: str, value: float):
        p = ParameterMsg(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))
        return self.call(SetParameters, "/ropod/set_parameters", SetParameters.Request(parameters=[p])).results[0]

    def get(self, name: str):
        return self.call(GetParameters, "/ropod/get_parameters", GetParameters.Request(names=[name])).values[0]

    def wait(self, predicate, timeout: float, what: str):
        give_up = time.monotonic() + timeout
        while time.monotonic() < give_up:
            self.executor.spin_once(timeout_sec=0.05)
            if predicate():
                return
        raise AssertionError(f"{what}: not within {timeout} s")

    def push(self, fx: float, fy: float, mz: float) -> None:
        msg = Wrench()
        msg.force.x, msg.force.y, msg.torque.z = fx, fy, mz
        self.push_pub.publish(msg)


@contextmanager
def _node(config: Path, args: list[str]):
    """A node process on a ROS_DOMAIN_ID of its own (``python -m ropod.ros2 --base sim --config
    config --ros-args args``) and the test's Probe on that domain, until the block ends."""
    domain, lock = _lock_domain()
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; the discovery range above says it
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ.update({"ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    proc = subprocess.Popen([sys.executable, "-m", "ropod.ros2", "--base", "sim", "--config", str(config),
                             "--ros-args", *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    context = rclpy.context.Context()
    rclpy.init(context=context)
    probe = Probe(context)
    probe.proc = proc
    try:
        client = probe.node.create_client(GetState, "/ropod/get_state")
        if not client.wait_for_service(timeout_sec=90.0):  # the node's imports take seconds on a loaded machine
            proc.send_signal(signal.SIGINT)
            out, err = proc.communicate(timeout=30)
            pytest.fail(f"the node did not offer its lifecycle services within 90 s; its output:\n{out}\n{err}")
        probe.node.destroy_client(client)
        yield probe
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        probe.node.destroy_node()
        rclpy.shutdown(context=context)
        lock.close()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


# a loaded test machine gets the plain scheduler and a 2 s watchdog, not SCHED_FIFO on a shared
# core (a 2-core CI machine running the suite has stalled the node's control process past a
# 0.5 s watchdog, which then latched its drive-timeout fault ahead of the safe mode under test)
LOADED_MACHINE = ["-p", "runtime.realtime:=false", "-p", "runtime.drive_timeout:=2.0"]


@pytest.fixture(scope="module")
def ros():
    # the test's parameters over the example file: the estimation-only law (the observer's
    # estimate against the push without the law's feedback), the nominal model equal to the
    # simulated base's (eq. 1 on the equivalent axes), no acceleration limit (IX-B would cap
    # the observer's acceleration below the push's 0.8 m/s^2)
    args = ["-p", "law:=off", "-p", "accel_limit:=off", "-p", "twist_friction:=false", *LOADED_MACHINE,
            "-p", "ros.diagnostics_rate_hz:=10.0"]
    for axis in ("x", "y", "phi"):
        a = EQUIVALENT.axis(axis)
        for name in ("mass", "damping", "coulomb"):
            args += ["-p", f"nominal.{axis}.{name}:={float(getattr(a, name))!r}"]
    with _node(PARAMS, args) as probe:
        yield probe


def test_out_of_range_parameter_is_rejected_with_the_reason(ros):
    # below the descriptor's range (from the schema: mass >= 0.001 kg): refused by its range
    result = ros.set_double("nominal.x.mass", -1.0)
    assert not result.successful and "out of range" in result.reason.lower(), result.reason
    # on the closed range's edge but not allowed (> 0): refused by the config's own validation,
    # which names the field and the rule
    result = ros.set_double("observer.bandwidth_hz", 0.0)
    assert not result.successful, result.reason
    assert "observer.bandwidth_hz" in result.reason and "> 0" in result.reason, result.reason
    assert ros.get("observer.bandwidth_hz").double_value == OBSERVER_HZ  # unchanged
    assert ros.get("nominal.x.mass").double_value == EQUIVALENT.x.mass  # the override from --ros-args


def test_parameters_are_described_with_the_schemas_unit_and_range(ros):
    from rcl_interfaces.srv import DescribeParameters

    from ropod.config import MASS_BOUNDS
    d, = ros.call(DescribeParameters, "/ropod/describe_parameters",
                  DescribeParameters.Request(names=["nominal.x.mass"])).descriptors
    r, = d.floating_point_range
    assert (r.from_value, r.to_value) == MASS_BOUNDS and "kg" in d.description, d
    d, = ros.call(DescribeParameters, "/ropod/describe_parameters",
                  DescribeParameters.Request(names=["observer.order"])).descriptors
    r, = d.integer_range
    assert (r.from_value, r.to_value) == (1, 4), d  # ObserverParams.MAX_ORDER


def test_lifecycle_configure_and_activate(ros):
    assert ros.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert ros.transition(Transition.TRANSITION_CONFIGURE)
    assert ros.state() == State.PRIMARY_STATE_INACTIVE
    assert ros.transition(Transition.TRANSITION_ACTIVATE)
    assert ros.state() == State.PRIMARY_STATE_ACTIVE
    ros.wait(lambda: len(ros.got["odom"]) > 10, 30.0, "odom messages after activation")
    odom = ros.got["odom"][-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")  # REP-105
    joints = ros.got["joints"][-1]
    assert len(joints.name) == SIM.geometry.n_wheels and len(joints.position) == SIM.geometry.n_wheels


def _t(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


@pytest.fixture(scope="module")
def active(ros):
    """The node active (the lifecycle test takes it there; this, when run on its own, too)."""
    if ros.state() == State.PRIMARY_STATE_UNCONFIGURED:
        assert ros.transition(Transition.TRANSITION_CONFIGURE)
    if ros.state() == State.PRIMARY_STATE_INACTIVE:
        assert ros.transition(Transition.TRANSITION_ACTIVATE)
    return ros


@pytest.fixture(scope="module")
def pushed(active):
    ros = active
    """The base pushed off-axis for PUSH_TIME, then with a torque as well for 1 s (the path curves)."""
    for k in ros.got.values():
        k.clear()
    # the push input holds its value: one message sets it (re-sent until the node's world has it)
    ros.push(*PUSH, 0.0)
    ros.wait(lambda: any(m.wrench.force.x != 0.0 for m in ros.got["true_push"]), 10.0, "the push reaching the base")
    t_push = next(_t(m) for m in ros.got["true_push"] if m.wrench.force.x != 0.0)
    ros.wait(lambda: ros.got["true_push"] and _t(ros.got["true_push"][-1]) > t_push + PUSH_TIME, 20.0,
             "the push's time")
    ros.push(*PUSH, TURN)
    ros.wait(lambda: ros.got["true_push"] and ros.got["true_push"][-1].wrench.torque.z != 0.0
             and _t(ros.got["true_push"][-1]) > t_push + PUSH_TIME + 1.0, 20.0, "1 s of push and torque")
    ros.push(0.0, 0.0, 0.0)
    return t_push


def test_wrench_estimate_tracks_the_push_within_the_observers_bandwidth(ros, pushed):
    t_push = pushed
    estimate = {round(_t(m), 4): np.array([m.wrench.force.x, m.wrench.force.y]) for m in ros.got["estimate"]}
    truth = {round(_t(m), 4): m for m in ros.got["true_odom"]}
    times = sorted(t for t in estimate if t_push <= t < t_push + PUSH_TIME and t in truth)
    assert len(times) > 100, len(times)  # 100 Hz for 3 s, some lost on a loaded machine
    omega = 2.0 * math.pi * OBSERVER_HZ
    # the true friction along the push (60 deg): wheel 0 drives at 150 deg, across the motion, so
    # it rolls on its rollers; the other two slide with opposite rim speeds, their friction
    # torques cancel and their forces sum to c_wheel sqrt(3) against the motion: the base goes
    # straight along the push (asserted below), its Coulomb friction J^T (c sign(J u)) with
    # wheel 0's sign zero. Masses and damping are the base's own (EQUIVALENT, isotropic
    # damping for equal wheels), so what the estimate sees besides the push is that friction
    # against the nominal per-axis c_i sign(u_i) of eq. (1) (law off: no motor force)
    u = np.array([PUSH[0], PUSH[1], 0.0]) / np.linalg.norm(PUSH)
    J = np.asarray(SIM.geometry.twist_to_rim)
    rim = J @ u
    signs = np.where(np.abs(rim) < 1e-9, 0.0, np.sign(rim))
    assert np.count_nonzero(signs) == 2
    true_friction = J.T @ (np.array([w.coulomb for w in SIM.wheels]) * signs)
    nominal_friction = np.array([EQUIVALENT.x.coulomb * np.sign(u[0]), EQUIVALENT.y.coulomb * np.sign(u[1])])
    seen = PUSH - (true_friction[:2] - nominal_friction)
    # a loaded machine loses periods, and a lost period does not step the observer's filters
    # (they hold their one-period discretisation): Q then settles later, never sooner; the
    # share of lost periods comes from /diagnostics
    values = {kv.key: kv.value for m in ros.got["diag"] for s in m.status for kv in s.values}
    lost_share = int(values["lost_periods"]) / max(int(values["periods"]), 1)
    settled = 5.0 / (omega * (1.0 - lost_share))  # 5 time constants of the slowed Q
    assert settled < PUSH_TIME - 0.3, (lost_share, settled)  # else the machine is too loaded to judge
    rising, late = [], []
    for t in times:
        v = truth[t].twist.twist
        if t > t_push + 0.5:  # moving: straight along the push
            assert abs(math.degrees(math.atan2(v.linear.y, v.linear.x)) - 60.0) < 1.0, (v.linear.x, v.linear.y)
        # first-order Q at the observer's bandwidth: the step response 1 - exp(-omega t)
        bound = np.linalg.norm(seen) * (1.0 - math.exp(-omega * (t - t_push)))
        if t < t_push + settled:
            rising.append(np.linalg.norm(estimate[t]) - bound)
        else:
            late.append(np.linalg.norm(estimate[t] - seen))
    # tolerances: the message period (10 ms) of the push's onset, at most 60 N x omega x 10 ms =
    # 3.8 N of the bound's rise, while rising; once settled, the velocity low-pass (20 Hz) and the
    # friction sign's 0.01 m/s deadband have passed, the encoder counts' noise through the 1 Hz
    # Q is below 0.1 N, and what is left on average is the part of Q's tail left at 5 time
    # constants, 0.7 % of 74 N = 0.5 N: 1 N; single samples right after a run of lost periods
    # (the filters step across the gap with their one-period discretisation) stray further:
    # 3 N (measured under a load of 5 on 2 cores, 21-33 % of the periods lost: mean 0.36-0.37 N,
    # largest 0.83-2.2 N)
    assert max(rising) < 4.0, (max(rising), lost_share)
    assert len(late) > 10 and np.mean(late) < 1.0 and max(late) < 3.0, (len(late), np.mean(late), max(late),
                                                                         lost_share)


def test_odometry_integrates_the_motion(ros, pushed):
    odom = {round(_t(m), 4): m.pose.pose for m in ros.got["odom"]}
    truth = {round(_t(m), 4): m.pose.pose for m in ros.got["true_odom"]}
    common = sorted(set(odom) & set(truth))
    assert len(common) > 200, len(common)

    def xyyaw(p):
        return np.array([p.position.x, p.position.y, 2.0 * math.atan2(p.orientation.z, p.orientation.w)])
    err = np.array([xyyaw(odom[t]) - xyyaw(truth[t]) for t in common])
    end = xyyaw(truth[common[-1]])
    assert np.hypot(*end[:2]) > 0.5 and abs(end[2]) > 0.1, end  # it went somewhere, and turned
    # tolerance: the encoders' counts (8192 per wheel turn: 4.6e-5 m of rim travel) give the
    # body positions to 1e-4 m and the heading to 2.3e-4 rad at every sample (they do not
    # accumulate); half a count of heading (1.15e-4 rad) along the 4 m path moves X, Y by
    # 4.6e-4 m at most
    assert np.abs(err[:, :2]).max() < 1e-3, np.abs(err[:, :2]).max()
    assert np.abs(err[:, 2]).max() < 1e-3, np.abs(err[:, 2]).max()


def test_stale_cmd_vel_means_zero_reference(active):
    ros = active
    def latest_value(key):
        msgs = [m for m in ros.got["diag"] if m.status]
        values = {kv.key: kv.value for kv in msgs[-1].status[0].values} if msgs else {}
        return values.get(key)
    twist = Twist()
    twist.linear.x = 0.2
    ros.got["diag"].clear()
    ros.wait(lambda: (ros.cmd_pub.publish(twist), latest_value("reference_stale") == "false")[1], 10.0,
             "a fresh cmd_vel")
    sent = time.monotonic()
    ros.wait(lambda: latest_value("reference_stale") == "true", 10.0, "the reference going stale")
    # stale no sooner than the 0.5 s timeout (the diagnostics come at 10 Hz: not much later)
    assert time.monotonic() - sent >= 0.5 - 0.1


def test_a_parameter_changes_live_unless_the_kernel_is_built_with_it(active):
    ros = active
    # nominal.*, desired.* and the gains go through the controller's bumpless path (set_config);
    # the measured mass of the simulated base, 36.5 kg, to 36.0 and back
    assert ros.set_double("nominal.x.mass", 36.0).successful
    assert ros.get("nominal.x.mass").double_value == 36.0
    assert ros.set_double("nominal.x.mass", EQUIVALENT.x.mass).successful
    assert ros.set_double("observer.bandwidth_hz", 2.0).successful
    assert ros.set_double("observer.bandwidth_hz", OBSERVER_HZ).successful
    # the sample time is every filter's discretisation and the runtime's period: refused, with why
    result = ros.set_double("dt", 2e-3)
    assert not result.successful and "dt" in result.reason and "sample time" in result.reason, result.reason
    # the runtime was built with its drive timeout at configure
    result = ros.set_double("runtime.drive_timeout", 0.4)
    assert not result.successful and "runtime.drive_timeout" in result.reason, result.reason
    assert ros.get("runtime.drive_timeout").double_value == 2.0


def test_safe_mode_commands_zero_and_says_so(active):
    ros = active
    command = []
    ros.node.create_subscription(WrenchStamped, "/ropod/wrench_command", command.append,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    ros.push(*PUSH, 0.0)  # law off commands zero anyway: the mode must say it is safe
    reply = ros.call(Trigger, "/ropod/set_mode/safe", Trigger.Request())
    assert reply.success, reply.message
    ros.got["diag"].clear()

    def mode(name):
        return any(kv.key == "mode" and kv.value == name for m in ros.got["diag"] for s in m.status for kv in s.values)
    ros.wait(lambda: mode("safe"), 10.0, "diagnostics in the safe mode")
    warn = [s for m in ros.got["diag"] for s in m.status if any(kv.value == "safe" for kv in s.values)][-1]
    assert warn.level == DiagnosticStatus.WARN and "safe mode" in warn.message, warn.message
    # the controller's own safe state, with the operator's reason (not "controller is not active")
    values = {kv.key: kv.value for kv in warn.values}
    assert values["fault"] == str(Fault.SAFE_REQUESTED), values
    assert values["reason"] == "safe state requested by the operator" and values["reason"] in warn.message, values
    n = len(command)
    ros.wait(lambda: len(command) > n + 5, 10.0, "wrench commands in the safe mode")
    assert all(m.wrench.force.x == 0.0 and m.wrench.force.y == 0.0 and m.wrench.torque.z == 0.0
               for m in command[n + 1:])
    reply = ros.call(Trigger, "/ropod/set_mode/compliant", Trigger.Request())
    assert reply.success, reply.message
    ros.push(0.0, 0.0, 0.0)


def test_cmd_vel_drives_the_base_and_a_stale_one_brings_it_to_rest(active):
    # the law that follows a reference (eq. 5 with x_ref; the fixture's law is off): a new
    # configuration, then 0.2 m/s along x commanded; tests/test_reference.py derives the tolerance
    # (the felt friction's deadband, 10 mm/s, 50 mrad/s, while the model mismatch is below F_c,d:
    # here the nominal model is the simulated base's equivalent one) and judges it in-process
    ros = active
    assert ros.transition(Transition.TRANSITION_DEACTIVATE)
    assert ros.transition(Transition.TRANSITION_CLEANUP)
    law = ParameterMsg(name="law", value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="impedance"))
    assert ros.call(SetParameters, "/ropod/set_parameters", SetParameters.Request(parameters=[law])).results[0].successful
    assert ros.set_double("accel_limit", 0.5).successful  # the reference's ramp (docs/safety.md)
    assert ros.transition(Transition.TRANSITION_CONFIGURE)
    assert ros.transition(Transition.TRANSITION_ACTIVATE)
    twist = Twist()
    twist.linear.x = 0.2
    odom = ros.got["true_odom"]
    odom.clear()
    ros.wait(lambda: (ros.cmd_pub.publish(twist), len(odom) > 2)[1], 20.0, "true odometry while commanded")
    t0 = _t(odom[0])
    # the reference ramps at 0.5 m/s^2 (0.4 s) and the observer's Q (1 Hz) settles within a second more;
    # judged over the last of 4 s, not 3: the stamps are the wall clock's, and on a loaded machine the
    # real-time base loses periods, so the simulated time behind 3 s of stamps can fall short of the
    # settling (a peak of 10.7 mm/s was seen once at 3 s)
    ros.wait(lambda: (ros.cmd_pub.publish(twist), _t(odom[-1]) > t0 + 4.0)[1], 30.0, "4 s of cmd_vel")
    last = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z]
                     for m in odom if _t(m) > _t(odom[-1]) - 1.0])
    err = np.abs(last - (0.2, 0.0, 0.0)).max(axis=0)
    assert last.shape[0] > 10 and np.all(err < (0.01, 0.01, 0.05)), err
    # no more cmd_vel (the stamps are the wall clock's, so is the last publication's time): stale
    # after 0.5 s, the reference ramps to zero in 0.4 s and the base follows it to within the deadband,
    # which the felt friction brakes at >= 0.28 m/s^2 in 0.04 s: at rest 1 s after; judged from 2 s
    t_stop = time.time()
    ros.wait(lambda: _t(odom[-1]) > t_stop + 3.0, 30.0, "3 s without cmd_vel")
    rest = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z]
                     for m in odom if _t(m) > t_stop + 2.0])
    assert rest.shape[0] > 10 and np.abs(rest).max() < 1e-3, np.abs(rest).max(axis=0)


def test_configure_refuses_a_design_that_fails_a_criterion():
    # what configure runs before it starts anything: ropod check's criteria. A heavier nominal
    # y mass with a large force-feedback gain breaks the corrected eq. (27) on the Table I
    # base: (M_r - M_n) K + M_r = (36.5 - 80) 2 + 36.5 = -50.5 < 0 (tests/test_criteria.py)
    from ropod.config import parse_setup
    from ropod.params import AXES, TABLE_I, ParameterError
    from ropod.ros2.node import check_design
    real = {a: vars(TABLE_I.value.axis(a)) for a in AXES}
    setup = parse_setup({"law": "force-feedback", "force_gain": 2.0, "nominal": {"y": {"mass": 80.0}},
                         "real": real})
    with pytest.raises(ParameterError, match=r"eq\. \(27\) mass \(corrected sign\) \(y\)"):
        check_design(setup)


def test_state_queue_counts_what_the_executor_missed():
    from ropod.ros2.queue import StateQueue, state_dtype
    q = StateQueue(state_dtype(3), rows=4)
    try:
        for k in range(1, 11):  # ten rows into a ring of four, nobody reading
            q.next_row()["periods"] = k
            q.commit()
        rows = q.drain()
        # the newest four are there, the six before them were overwritten and are counted
        assert rows["periods"].tolist() == [7, 8, 9, 10] and q.dropped == 6
        q.next_row()["periods"] = 11
        q.commit()
        assert q.drain()["periods"].tolist() == [11] and q.dropped == 6
    finally:
        rows = None
        q.close()


def test_diagnostics_report_an_injected_base_fault(active):
    ros = active
    ros.got["diag"].clear()
    assert ros.call(Trigger, "/ropod/sim/lose_base", Trigger.Request()).success

    def error():
        for m in ros.got["diag"]:
            for s in m.status:
                if s.level == DiagnosticStatus.ERROR:
                    return s
        return None
    ros.wait(lambda: error() is not None, 15.0, "an ERROR on /diagnostics")
    values = {kv.key: kv.value for kv in error().values}
    assert values["fault"] == str(FAULT_BASE) and values["reason"] == FAULT_REASONS[FAULT_BASE], values
    assert "injected" in values["base_error"], values


def test_cleanup_identify_and_sigint_ending_in_the_safe_state(active):
    ros = active
    # cleanup and a new configuration (a new runtime process), a new run on the base (it
    # answers again once enabled), then Ctrl-C while it runs
    assert ros.transition(Transition.TRANSITION_DEACTIVATE)
    assert ros.transition(Transition.TRANSITION_CLEANUP)
    assert ros.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert ros.set_double("observer.bandwidth_hz", 2.0).successful  # unconfigured: every field may change
    assert ros.transition(Transition.TRANSITION_CONFIGURE)
    # inactive: the quick mass procedure on the base, its fit applied to nominal.*
    reply = ros.call(SetBool, "/ropod/identify", SetBool.Request(data=True), timeout=300.0)
    assert reply.success, reply.message
    answer = json.loads(reply.message)
    assert answer["applied"], answer
    for axis, key in (("x", "mass_kg"), ("y", "mass_kg"), ("phi", "mass_kg_m2")):
        assert ros.get(f"nominal.{axis}.mass").double_value == answer["fit"][axis][key]
    # along x the omni base's equivalent axis is exact (equal wheels, symmetric layout), so the
    # procedure's own accuracy holds there: largest underestimate 4.0 % over its 200 property-test
    # plants (identify/quick_mass.py); y and yaw couple through the wheels and are not judged here
    assert answer["fit"]["x"]["mass_kg"] == pytest.approx(SIM.mass, rel=0.04), answer["fit"]["x"]
    assert ros.transition(Transition.TRANSITION_ACTIVATE)
    n = len(ros.got["odom"])
    ros.wait(lambda: len(ros.got["odom"]) > n + 10, 20.0, "odom from the new run")
    ros.push(*PUSH, 0.0)  # the base is moving when the signal comes
    ros.proc.send_signal(signal.SIGINT)
    out, err = ros.proc.communicate(timeout=30)
    assert ros.proc.returncode == 0, err[-3000:]
    end = json.loads(out.strip().splitlines()[-1])
    assert end["safe_state"] and end["last_run"] is not None, end
    run = end["last_run"]
    # the run's closing write: zero force on every wheel, then the drives disabled
    assert run["enabled_after"] is False and run["applied_wheel_force_after"] == [0.0] * SIM.geometry.n_wheels, run
    assert run["end_fault"] == 0, run  # ended by the signal, not by a fault


def test_diagnostics_say_when_an_axle_was_found_and_when_the_mass_check_fell_back():
    from ropod.ros2 import topics
    from ropod.ros2.queue import state_dtype
    row = np.zeros(1, state_dtype(3))[0]

    def values():
        status = topics.diagnostics(topics.stamp_of(0.0), "active", row, 0, None).status[0]
        return {kv.key: kv.value for kv in status.values}
    row["axle_found"], row["fallback_s"] = (1.5, -0.45, 0.0, 0.1), math.nan
    assert values()["axle_found"] == ("at 1.500 s: the line through (-0.450, 0.000) m, heading 0.100 rad (base_link), "
                                    "now declared")
    assert values()["mass_check_fallback"] == "none"
    row["axle_found"], row["fallback_s"] = math.nan, 2.75
    assert values()["axle_found"] == "none" and values()["mass_check_fallback"] == "at 2.750 s"


CASTOR = ROOT / "examples" / "castor.toml"


def _rolling_speed(geometry, pivots, twist) -> np.ndarray:
    """Each castor wheel's rolling speed (m/s; left, right per drive) by hand: the pivot moves with
    the base, ``v_p = v + w x r``; the castor turns at ``W`` such that its axle, ``offset`` behind
    the pivot, does not slide sideways, ``n . v_p - offset W = 0`` (``h`` its heading, ``n`` its
    left); a wheel ``d / 2`` to the left (right) of the axle's centre rolls at ``h . v_p - (+) W d / 2``."""
    v, w = np.array(twist[:2]), twist[2]
    out = []
    for (x, y), beta in zip(geometry.positions, pivots):
        h, n = np.array([math.cos(beta), math.sin(beta)]), np.array([-math.sin(beta), math.cos(beta)])
        v_p = v + w * np.array([-y, x])
        turn = (n @ v_p) / geometry.offset
        out += [h @ v_p - turn * geometry.distance / 2, h @ v_p + turn * geometry.distance / 2]
    return np.array(out)


def test_joint_states_of_castor_drives_name_every_wheel_and_pivot():
    from ropod.kinematics import CastorGeometry
    from ropod.ros2 import topics
    from ropod.ros2.queue import state_dtype
    g = CastorGeometry()
    joints = topics.WheelJoints(g, "base_link")
    row = np.zeros(1, state_dtype(8, 4))[0]
    row["wheel_angle"], row["velocity"] = np.arange(8) * 0.5, (0.3, -0.2, 0.4)
    row["pivots"], row["wheel_force"], row["t"] = (0.1, 1.2, -2.0, 3.0), np.arange(8) - 4.0, 1.0
    first = joints.message(row, topics.stamp_of(1.0))
    assert first.name[:2] == ["drive_0_left_wheel_joint", "drive_0_right_wheel_joint"]
    assert first.name[8:] == [f"drive_{d}_pivot_joint" for d in range(4)] and len(first.name) == 12
    assert list(first.position) == [*row["wheel_angle"], *row["pivots"]]  # the encoders' own readings
    # the wheels' speed from the twist at the pivots read, against the kinematics by hand
    np.testing.assert_allclose(first.velocity[:8], _rolling_speed(g, row["pivots"], row["velocity"]) / g.wheel_radius,
                               rtol=1e-12, atol=1e-12)
    assert list(first.velocity[8:]) == [0.0] * 4  # no earlier message: no rate yet
    np.testing.assert_allclose(first.effort, [*(row["wheel_force"] * g.wheel_radius), 0.0, 0.0, 0.0, 0.0])
    row["pivots"], row["t"] = (0.2, 1.0, -2.0, 3.5), 1.01
    second = joints.message(row, topics.stamp_of(1.01))
    np.testing.assert_allclose(second.velocity[8:], [10.0, -20.0, 0.0, 50.0], rtol=1e-9)  # rad/s over 10 ms
    # a pivot encoder reads within +-pi: drive 3 turning through pi by 0.1 rad in 10 ms
    row["pivots"], row["t"] = (0.2, 1.0, -2.0, 3.5 + 0.1 - 2.0 * math.pi), 1.02
    third = joints.message(row, topics.stamp_of(1.02))
    np.testing.assert_allclose(third.velocity[8:], [0.0, 0.0, 0.0, 10.0], rtol=1e-9, atol=1e-9)


CASTOR = ROOT / "examples" / "castor.toml"


@pytest.mark.slow
def test_the_node_runs_a_castor_base_from_its_config():
    """examples/castor.toml on the node: its simulated world has the four castor drives; pushed
    along x the castors stay, pushed along y they swing round to trail the push, the odometry on
    the castors' Jacobian follows the true path, and the joint states name every wheel and pivot;
    inactive, ~/identify runs the per-drive procedure and applies it."""
    with _node(CASTOR, LOADED_MACHINE) as ros:
        assert ros.transition(Transition.TRANSITION_CONFIGURE)
        assert ros.transition(Transition.TRANSITION_ACTIVATE)
        ros.wait(lambda: len(ros.got["joints"]) > 10, 30.0, "joint states after activation")
        assert len(ros.got["joints"][-1].name) == 12  # 8 wheels, 4 pivots
        # along x 40 N, above the castors' breakaway along their wheels (29 N, the summed rolling
        # friction); along y 110 N, above the 102 N that starts the base sideways with its castors
        # along x (they must swivel about their 1 cm offset first; ropod.analysis.castor.breakaway
        # ramped at 20 N/s)
        for push, axis in (((40.0, 0.0, 0.0), 0), ((0.0, 110.0, 0.0), 1)):
            for k in ros.got.values():
                k.clear()
            ros.push(*push)
            ros.wait(lambda: any(abs(m.wrench.force.x - push[0]) + abs(m.wrench.force.y - push[1]) < 1e-9
                                 for m in ros.got["true_push"]), 10.0, "the push reaching the base")
            t_push = next(_t(m) for m in ros.got["true_push"]
                          if abs(m.wrench.force.x - push[0]) + abs(m.wrench.force.y - push[1]) < 1e-9)
            ros.wait(lambda: ros.got["odom"] and _t(ros.got["odom"][-1]) > t_push + 1.5, 20.0, "1.5 s of push")
            odom, truth = ros.got["odom"][-1].pose.pose.position, ros.got["true_odom"][-1].pose.pose.position
            start = ros.got["true_odom"][0].pose.pose.position
            moved = np.array([truth.x - start.x, truth.y - start.y])
            # the base goes along the push, at least 0.2 m in 1.5 s, hardly across it
            assert moved[axis] > 0.2 and abs(moved[1 - axis]) < 0.2 * moved[axis], (
                moved, len(ros.got["true_odom"]), _t(ros.got["true_odom"][0]) - t_push,
                _t(ros.got["true_odom"][-1]) - t_push, ros.got["true_push"][-1].wrench.force,
                [kv.value for m in ros.got["diag"][-1:] for st in m.status for kv in st.values])
            # the encoders' odometry on J(beta) against the simulator's truth: within 2 % of the
            # path (the pivots' quantisation, 2.3e-4 rad a count, through the 1 cm offset)
            assert math.hypot(odom.x - truth.x, odom.y - truth.y) < 0.02 * math.hypot(truth.x, truth.y) + 1e-3
            pivots = np.array(ros.got["joints"][-1].position[8:])
            if axis == 0:  # the castors along the push from the start: they stay
                assert np.abs(pivots).max() < 0.05, pivots
            else:  # they trail the push: along +-y, |sin beta| near 1
                assert np.abs(np.sin(pivots)).min() > 0.95, pivots
            ros.push(0.0, 0.0, 0.0)  # let go: the next push starts from rest
            ros.wait(lambda: ros.got["true_odom"] and _t(ros.got["true_odom"][-1]) > t_push + 2.0 and math.hypot(
                ros.got["true_odom"][-1].twist.twist.linear.x, ros.got["true_odom"][-1].twist.twist.linear.y) < 1e-3,
                30.0, "the base at rest after the push")
        assert ros.transition(Transition.TRANSITION_DEACTIVATE)
        # inactive again: the per-drive procedure on the castor drives, its fit applied to wheel_nominal.*
        # (the simulated drives are even: Table I's 26.87 N shared by eight wheels, 3.359 N each)
        reply = ros.call(SetBool, "/ropod/identify", SetBool.Request(data=True), timeout=300.0)
        assert reply.success, reply.message
        answer = json.loads(reply.message)
        assert answer["applied"] and len(answer["fit"]["wheels"]) == 8, answer
        lower = [w["coulomb_N"]["lower"] for w in answer["fit"]["wheels"]]
        assert list(ros.get("wheel_nominal.coulomb").double_array_value) == pytest.approx(lower, rel=1e-12)
        # each level within 3 % of the drives' (2.5 % the worst of the uneven bases measured, docs/theory.md)
        assert [w["coulomb_N"]["value"] for w in answer["fit"]["wheels"]] == pytest.approx([26.87 / 8] * 8, rel=0.03)


def test_a_section_given_at_its_defaults_switches_its_feature_on(tmp_path):
    """A config section that switches a feature on by being there ([castor], [slope], [axle_probe])
    reaches the node's setup even with every field at its default, or with none; without it, off.
    A [cart] is the simulated world's: no parameter, docked on the node's simulated base."""
    from ropod.kinematics import CastorGeometry
    from ropod.params import ParameterError
    from ropod.ros2.node import _coerce, cart_from, overrides_from
    from ropod.ros2.parameters import declarations, validate
    decls = {d.name: d for d in declarations()}

    def controller(path):
        values = {n: d.default for n, d in decls.items()}
        values.update({k: _coerce(v, decls[k]) for k, v in overrides_from(path).items()})
        return validate(values, decls)[0].controller

    assert isinstance(controller(CASTOR).geometry, CastorGeometry)  # its drives at the defaults' values
    path = tmp_path / "features.toml"
    path.write_text("[slope]\n[axle_probe]\nratio = 0.05\nsettle = 0.5\n")  # empty; at its defaults
    c = controller(path)
    assert c.slope is not None and c.axle_probe is not None and c.axle_probe.ratio == 0.05
    path.write_text("planar_friction = false\n")
    c = controller(path)
    assert c.slope is None and c.axle_probe is None and c.mass_check is None and c.standstill is None
    # the simulator's world is no parameter: the node docks the file's cart on its simulated base
    undeclared = ROOT / "examples" / "cart-undeclared.toml"
    assert not any(k.startswith("cart.") for k in overrides_from(undeclared))
    assert controller(undeclared).axle_probe is not None and cart_from(undeclared).mass == 150.0
    assert cart_from(PARAMS) is None  # a ROS 2 parameter file has no cart
    with pytest.raises(ParameterError, match="wheel_force"):  # the docked base checks its wheel forces
        world("idle", 1.0, cart=cart_from(undeclared)).write([1.0, 2.0])


UNDECLARED = ROOT / "examples" / "cart-undeclared.toml"
EXAMPLE_CART = ROOT / "examples" / "cart.toml"


@pytest.mark.slow
def test_the_node_docks_the_configs_cart_and_says_when_the_probe_found_its_axle():
    """examples/cart-undeclared.toml on the node: the file's 150 kg cart docked on the simulated
    base (its fixed wheels 0.45 m behind the centre), no axle declared, the axle probe on. Pushed
    60 N sideways at the base's centre, the pair turns about the axle (its centre does not slide
    sideways) and /diagnostics says when the probe found the axle, and where."""
    with _node(UNDECLARED, LOADED_MACHINE + ["-p", "ros.diagnostics_rate_hz:=10.0"]) as ros:
        assert ros.transition(Transition.TRANSITION_CONFIGURE)
        assert ros.transition(Transition.TRANSITION_ACTIVATE)
        ros.wait(lambda: len(ros.got["true_odom"]) > 10, 30.0, "the simulated base's state")
        wall0 = _t(ros.got["odom"][0]) - 0.01  # the run's start: its first row is one publishing period in
        ros.push(0.0, 60.0, 0.0)
        ros.wait(lambda: any(m.wrench.force.y == 60.0 for m in ros.got["true_push"]), 10.0, "the push reaching the base")
        t_push = next(_t(m) for m in ros.got["true_push"] if m.wrench.force.y == 60.0)
        ros.wait(lambda: ros.got["true_odom"] and _t(ros.got["true_odom"][-1]) > t_push + 3.0, 30.0, "3 s of push")
        ros.push(0.0, 0.0, 0.0)
        poses = np.array([(m.pose.pose.position.x, m.pose.pose.position.y,
                           2.0 * math.atan2(m.pose.pose.orientation.z, m.pose.pose.orientation.w))
                          for m in ros.got["true_odom"] if _t(m) >= t_push])
        values = [{kv.key: kv.value for st in m.status for kv in st.values} for m in ros.got["diag"]]
    # the axle's centre in the world, 0.45 m behind the base's centre: it rolls along the
    # wheels' heading and does not slide across it (its sideways travel within the tyres'
    # deflection and the 10 ms message period's finite difference: 1 cm, against the base's
    # centre swinging through more than 0.15 m in the 3 s)
    heading = poses[:, 2]
    centre = poses[:, :2] - 0.45 * np.column_stack([np.cos(heading), np.sin(heading)])
    across = np.column_stack([-np.sin(heading[:-1]), np.cos(heading[:-1])])
    sideways = np.abs(np.sum(np.diff(centre, axis=0) * across, axis=1)).sum()
    swung = np.linalg.norm(poses[-1, :2] - poses[0, :2])
    assert abs(heading[-1] - heading[0]) > 0.3 and swung > 0.15 and sideways < 0.01, (heading[-1], swung, sideways)
    found = [v["axle_found"] for v in values if v.get("axle_found", "none") != "none"]
    assert found, [v.get("axle_found") for v in values][-3:]
    m = re.match(r"at ([-\d.]+) s: the line through \(([-\d.]+), ([-\d.]+)\) m, heading ([-\d.]+) rad", found[-1])
    assert m, found[-1]
    t_found, x, y, h = (float(g) for g in m.groups())
    assert t_found - (t_push - wall0) <= 2.0, (t_found, t_push - wall0)  # within 2 s of the push
    # the cart's axle: its wheels at x = -0.45 m, rolling along x (0.1 m, 0.1 rad: a fifth of the
    # carts' axle spread, as the closed-loop tests; the heading is a line's, up to a half turn)
    assert abs(x + 0.45) < 0.1 and abs(y) < 0.1 and abs(math.sin(h)) < 0.1, found[-1]


def test_a_feature_section_is_switched_off_by_deleting_its_fields(tmp_path):
    """``ros2 param delete`` of a feature section's field (set to not set): the section is gone,
    the field stays declared (so later sets, and configure, still read it) and can be given again."""
    from rclpy.parameter import Parameter

    from ropod.ros2.node import CompliantBaseNode
    from ropod.ros2.parameters import validate
    context = rclpy.context.Context()
    rclpy.init(context=context, args=["ropod_test", "--ros-args", "-p", "slope.tau:=0.05"])
    try:
        node = CompliantBaseNode("sim", {}, name="ropod_feature_test", context=context)
        slope = lambda: validate(node.values(), node._decls)[0].controller.slope  # noqa: E731
        assert slope() is not None and slope().tau == 0.05  # the command line gave it
        assert node.set_parameters([Parameter("slope.tau", Parameter.Type.NOT_SET)])[0].successful
        assert node.has_parameter("slope.tau") and slope() is None  # declared, not set: no section
        assert node.set_parameters([Parameter("observer.bandwidth_hz", value=2.0)])[0].successful
        assert node.set_parameters([Parameter("slope.tau", value=0.08)])[0].successful
        assert slope().tau == 0.08
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    # a ROS 2 parameter file's empty section gives it too; a cart there is refused with the way to give one
    from ropod.params import ParameterError
    from ropod.ros2.parameters import read_parameter_file
    path = tmp_path / "p.yaml"
    path.write_text("/**:\n  ros__parameters:\n    slope: {}\n")
    assert "slope.tau" in read_parameter_file(path, "ropod")
    path.write_text("/**:\n  ros__parameters:\n    cart: {mass: 100.0}\n")
    with pytest.raises(ParameterError, match=r"\[cart\]"):
        read_parameter_file(path, "ropod")


def test_the_contact_worlds_say_whether_their_drives_are_enabled():
    # the node's final line reports the drives disabled after the safe state (enabled_after)
    from ropod.kinematics import CastorGeometry
    from ropod.ros2.bases import LosableBase
    from ropod.ros2.node import cart_from
    for base in (world("idle", 1.0, castor=CastorGeometry()), world("idle", 1.0, cart=cart_from(UNDECLARED))):
        sim = LosableBase(base)
        assert sim.inner.enabled is False
        sim.enable()
        assert sim.inner.enabled is True
        sim.disable()
        assert sim.inner.enabled is False


@pytest.mark.slow
def test_the_node_undocks_the_cart_and_the_mass_check_falls_back():
    """examples/cart.toml on the node (150 kg cart, its axle declared, the pair's nominal model, the
    mass check with the base's own model as fallback): driven along the wheels by cmd_vel at
    0.5 m/s, nobody holding it, the cart comes off (~/sim/undock). /diagnostics says the check
    fell back (not before the cart came off), the base stays below the speed fade's 1.25 m/s and
    is back on the reference within 2 s (the 0.5 s latency is tests/test_mass_check.py's: the
    message's time is the simulated base's clock, which stops in lost periods)."""
    with _node(EXAMPLE_CART, LOADED_MACHINE + ["-p", "ros.diagnostics_rate_hz:=10.0"]) as ros:
        assert not ros.call(Trigger, "/ropod/sim/undock", Trigger.Request()).success  # not configured yet
        assert ros.transition(Transition.TRANSITION_CONFIGURE)
        assert ros.transition(Transition.TRANSITION_ACTIVATE)
        ros.wait(lambda: len(ros.got["odom"]) > 10, 30.0, "odometry after activation")
        twist = Twist()
        twist.linear.x = 0.5
        odom = ros.got["true_odom"]
        ros.wait(lambda: (ros.cmd_pub.publish(twist), _t(odom[-1]) > _t(odom[0]) + 4.0)[1], 30.0, "4 s of cmd_vel")

        def fallback():
            return [kv.value for m in ros.got["diag"] for st in m.status for kv in st.values
                    if kv.key == "mass_check_fallback"]
        assert fallback() and set(fallback()) == {"none"}  # docked on the right model: no fallback
        reply = ros.call(Trigger, "/ropod/sim/undock", Trigger.Request())
        assert reply.success, reply.message
        t_undock = _t(odom[-1])  # at most the loop's pipeline before the cart came off
        ros.wait(lambda: (ros.cmd_pub.publish(twist), fallback()[-1] != "none")[1], 20.0,
                 "the mass check's fallback on /diagnostics")
        ros.wait(lambda: (ros.cmd_pub.publish(twist), _t(odom[-1]) > t_undock + 3.0)[1], 30.0, "3 s after undocking")
    speed = np.array([(_t(m) - t_undock, math.hypot(m.twist.twist.linear.x, m.twist.twist.linear.y)) for m in odom])
    before, after = speed[(speed[:, 0] > -1.0) & (speed[:, 0] < 0.0), 1], speed[speed[:, 0] >= 0.0]
    assert np.abs(before - 0.5).max() < 0.05  # docked, on its reference
    # measured 0.78 m/s peak (1.23 in-process with the bumpless switch it had, 1.30 over DDS)
    assert after[:, 1].max() <= 1.25, after[:, 1].max()
    assert np.abs(after[after[:, 0] > 2.0, 1] - 0.5).max() < 0.05  # back on the reference, no ring
