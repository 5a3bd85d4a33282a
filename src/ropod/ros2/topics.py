"""What the node publishes and subscribes: names, types, frames (REP-103/105) and QoS, and the messages.

=========================  ================================  ===========  ===========================
topic                      type                              frame        from a state row
=========================  ================================  ===========  ===========================
``~/wrench_estimate``      geometry_msgs/WrenchStamped       base_link    the estimated push F_hat
``~/wrench_command``       geometry_msgs/WrenchStamped       base_link    the commanded body wrench
``odom``                   nav_msgs/Odometry                 odom ->      pose from the encoders,
                                                             base_link    twist in base_link
``joint_states``           sensor_msgs/JointState            base_link    wheel angle, speed, torque;
                                                                          castor pivots' angle, rate
``/diagnostics``           diagnostic_msgs/DiagnosticArray   (none)       fault, reason, counts, aid
``cmd_vel`` (in)           geometry_msgs/Twist               base_link    the reference velocity
``~/sim/push`` (in, sim)   geometry_msgs/Wrench              base_link    an added push on the base
``~/sim/true_odom`` (sim)  nav_msgs/Odometry                 odom ->      the simulator's true pose
                                                             base_link    and twist
``~/sim/true_push`` (sim)  geometry_msgs/WrenchStamped       base_link    the push the base got
=========================  ================================  ===========  ===========================

QoS: the state topics are reliable, volatile, depth 10 (what ``ros2 topic
echo``, ``ros2 bag`` and Nav2 ask for; a best-effort subscriber is served
too). ``cmd_vel`` is subscribed best-effort with depth 1: only the newest
reference matters, and a best-effort subscription accepts reliable and
best-effort publishers alike. ``/diagnostics`` is reliable, depth 10, like
the diagnostic aggregator's.
"""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from ..control.faults import FAULT_NONE, FAULT_REASONS, Fault
from ..kinematics import CastorGeometry, angle_step, castor_jacobian
from .bridge import MODES

STATE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
COMMAND_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
DIAGNOSTICS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


def stamp_of(t: float):
    """A ``builtin_interfaces/Time`` of ``t`` s (wall clock)."""
    from builtin_interfaces.msg import Time
    sec = math.floor(t)
    return Time(sec=int(sec), nanosec=min(int(round((t - sec) * 1e9)), 999_999_999))


def wrench(row_field, stamp, frame: str) -> WrenchStamped:
    """A body wrench (N, N, N m on x, y, yaw) as WrenchStamped in ``frame``."""
    msg = WrenchStamped()
    msg.header.stamp, msg.header.frame_id = stamp, frame
    msg.wrench.force.x, msg.wrench.force.y = float(row_field[0]), float(row_field[1])
    msg.wrench.torque.z = float(row_field[2])
    return msg


def odometry(row, stamp, odom_frame: str, base_frame: str, truth: bool = False) -> Odometry:
    """Pose (odom frame) and twist (base frame) from the encoders; covariances unknown (zero).

    truth: the simulator's true pose and twist instead (``~/sim/true_odom``).
    """
    msg = Odometry()
    msg.header.stamp, msg.header.frame_id, msg.child_frame_id = stamp, odom_frame, base_frame
    x, y, yaw = (float(v) for v in row["true_pose" if truth else "pose"])
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
    v = row["true_velocity" if truth else "velocity"]
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = float(v[0]), float(v[1])
    msg.twist.twist.angular.z = float(v[2])
    return msg


class WheelJoints:
    """Joint states from a row: each wheel's encoder angle (rad), its speed (rad/s) and torque
    ``f r`` (N m); on castor drives also each pivot's angle (rad), rate (rad/s) and no torque
    (the pivots turn freely).

    The angles are the encoders' readings; a period whose read failed repeats the last ones read.
    Omni wheels ``wheel_{j}_joint``: speed ``J v / r`` of the controller's twist. Castor drives
    ``drive_{d}_left_wheel_joint``, ``drive_{d}_right_wheel_joint`` (2N), then
    ``drive_{d}_pivot_joint`` (N): the wheels' speed ``J(beta) v / r`` at the pivots read, the
    pivots' rate their change since the last message over its time.
    """

    def __init__(self, geometry, base_frame: str):
        self.radius = geometry.wheel_radius
        self.base_frame = base_frame
        self._angle = None  # the last wheel angles read (a period whose read failed has none: NaN)
        self.castor = geometry if isinstance(geometry, CastorGeometry) else None
        if self.castor is None:
            self.rim_to_angle = np.asarray(geometry.twist_to_rim) / geometry.wheel_radius
            self.names = [f"wheel_{j}_joint" for j in range(geometry.n_wheels)]
        else:
            n = geometry.n_drives
            self.names = [f"drive_{d}_{side}_wheel_joint" for d in range(n) for side in ("left", "right")]
            self.names += [f"drive_{d}_pivot_joint" for d in range(n)]
            self._last = None  # (t, pivots) of the last message

    def message(self, row, stamp) -> JointState:
        msg = JointState()
        msg.header.stamp, msg.header.frame_id = stamp, self.base_frame
        msg.name = self.names
        effort = np.asarray(row["wheel_force"]) * self.radius
        angle = np.array(row["wheel_angle"])
        if np.isfinite(angle).all():
            self._angle = angle
        elif self._angle is not None:  # the read failed: the wheels stand where they were last read
            angle = self._angle
        if self.castor is None:
            msg.position = angle.tolist()
            msg.velocity = (self.rim_to_angle @ row["velocity"]).tolist()
            msg.effort = effort.tolist()
            return msg
        g, pivots, t = self.castor, np.array(row["pivots"]), float(row["t"])
        rows = castor_jacobian(g.positions, pivots, g.distance, g.offset) if np.isfinite(pivots).all() \
            else np.full((2 * g.n_drives, 3), math.nan)
        rate = np.zeros(g.n_drives)
        if self._last is not None and t > self._last[0]:
            rate = angle_step(pivots, self._last[1]) / (t - self._last[0])  # (the readings may wrap at +-pi)
        self._last = (t, pivots)
        msg.position = [*angle.tolist(), *pivots.tolist()]
        msg.velocity = [*(rows @ row["velocity"] / self.radius).tolist(), *rate.tolist()]
        msg.effort = [*effort.tolist(), *(0.0,) * g.n_drives]
        return msg


def diagnostics(stamp, node_state: str, row, dropped: int, final: dict | None,
                note: str = "") -> DiagnosticArray:
    """One DiagnosticStatus ``ropod: compliant base``: ERROR when the controller is in its safe state
    after a fault, WARN when it is not running or in the safe mode (the safe state the operator
    requested, ``Fault.SAFE_REQUESTED``, with its reason), OK otherwise.

    row: the newest state row (None before the first); final: the summary of a run that
    ended (the base lost, or the node deactivated); note: what the node adds (e.g. a
    configure that failed and why).
    """
    status = DiagnosticStatus(name="ropod: compliant base", hardware_id="ropod")
    values = {"lifecycle_state": node_state, "queue_rows_dropped": str(dropped)}
    fault = FAULT_NONE
    if row is not None:
        fault = int(row["fault"])
        values.update({
            "mode": MODES[int(row["mode"])], "periods": str(int(row["periods"])),
            "deadline_misses": str(int(row["deadline_misses"])), "lost_periods": str(int(row["lost_periods"])),
            "read_failures": str(int(row["read_failures"])),
            "reference_stale": "true" if row["reference_stale"] else "false",
            **{f"aid_factor_{a}": f"{float(v):.3f}" for a, v in zip(("x", "y", "phi"), row["aid_factor"])}})
        found, fallback = row["axle_found"], float(row["fallback_s"])
        values["axle_found"] = ("none" if math.isnan(found[0]) else
                                f"at {found[0]:.3f} s: the line through ({found[1]:.3f}, {found[2]:.3f}) m, "
                                f"heading {found[3]:.3f} rad (base_link), now declared")
        values["mass_check_fallback"] = "none" if math.isnan(fallback) else f"at {fallback:.3f} s"
    if final is not None:
        fault = fault or int(final["end_fault"])
        values.update({"run_ended": "true", "base_error": str(final.get("base_error") or "")})
        for key in ("deadline_misses", "lost_periods", "read_failures", "periods"):
            values[key] = str(final[key])
    values["fault"] = str(fault)
    values["reason"] = FAULT_REASONS.get(fault, str(fault))
    if fault != FAULT_NONE and fault != Fault.SAFE_REQUESTED:
        status.level = DiagnosticStatus.ERROR
        status.message = f"safe state: {FAULT_REASONS.get(fault, fault)}"
    elif node_state != "active" or (row is not None and MODES[int(row["mode"])] == "safe"):
        status.level = DiagnosticStatus.WARN
        status.message = f"not assisting ({node_state}" + (", safe mode" if row is not None and
                                                            MODES[int(row["mode"])] == "safe" else "") + ")"
        if fault == Fault.SAFE_REQUESTED:
            status.message += f": {FAULT_REASONS[fault]}"
    else:
        status.level = DiagnosticStatus.OK
        status.message = "assisting"
    if note:
        status.message += f"; {note}"
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = stamp
    return msg


__all__ = ["COMMAND_QOS", "DIAGNOSTICS_QOS", "STATE_QOS", "WheelJoints", "diagnostics", "odometry",
           "stamp_of", "wrench"]
