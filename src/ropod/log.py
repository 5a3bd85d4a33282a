"""Record a run to MCAP with ROS 2 message schemas (Foxglove, rosbag2 tooling).

One file per run, profile ``ros2``: every channel carries CDR messages
(``message_encoding = "cdr"``) described by a ``ros2msg`` schema, the
concatenated ``.msg`` text rosbag2 itself writes (dependencies after
``=====...`` / ``MSG: pkg/Type`` separators), so Foxglove, ``ros2 bag`` and
independent readers decode it without a ROS installation.

Topics (one message each per logged period):

=========================  ==============================  ===========================
topic                      type                            content
=========================  ==============================  ===========================
``/ropod/odom``            nav_msgs/msg/Odometry           pose x, y (m), yaw (rad, as a
                                                           quaternion) in ``odom``;
                                                           twist (m/s, rad/s) in
                                                           ``base_link``; covariances 0
``/ropod/push_true``       geometry_msgs/msg/WrenchStamped true push (simulation only)
``/ropod/push_estimated``  geometry_msgs/msg/WrenchStamped observer estimate F_hat_ext
``/ropod/wrench_applied``  geometry_msgs/msg/WrenchStamped controller wrench (applied)
``/ropod/wrench_unlimited`` geometry_msgs/msg/WrenchStamped wrench before the acceleration
                                                           limit (when given)
``/ropod/status``          ropod_msgs/msg/Status           fault code and reason, aid
                                                           factor per axis, wheel forces
=========================  ==============================  ===========================

Wrenches are in ``base_link`` (REP-103): force.x, force.y in N and torque.z in
N m carry the axes x, y, phi; force.z, torque.x, torque.y are 0. The odometry
pose is the integral of the body twist the base reports (the decoupled axes
of :mod:`ropod.plant.decoupled` do not rotate the translation), with the
orientation ``q = (0, 0, sin(phi/2), cos(phi/2))``.

Time base: a period logged at ``t`` seconds since the run's time base (the
simulation's t = 0, or the runtime's clock at start) gets
``log_time = publish_time = round(t * 1e9) + time_offset_ns`` nanoseconds and
the same instant as ``header.stamp`` (sec, nanosec). ``time_offset_ns``
defaults to 0 (times count from the run's start); a runtime may pass
``time.time_ns()`` at start to anchor the file to UNIX time.

Crash tolerance: messages are grouped in chunks of ``chunk_duration`` seconds
of run time (default 0.1 s, 100 periods at 1 kHz), always whole periods. When
a chunk is complete it is compressed, written with its message index and
flushed to the operating system, so a process that dies leaves a file whose
every complete chunk is readable; only the summary, the footer and at most
the last ``chunk_duration`` of data are lost (the runtime's logger process
adds its 50 ms poll: well under the second a cut may cost). The flush does
not ``fsync``: a power cut may lose what the OS had not yet written.

A cut file has no footer, so mcap's ordinary ``make_reader`` finds no
summary, and its linear reader stops with an exception somewhere in the
torn record. :func:`read` walks the file record by record instead (each
record says its length), keeps every record that is whole, decodes the
messages of those (chunk CRCs checked) and says where the file was cut;
``ropod log info FILE`` prints the same.

Costs (measured on the 2-core development machine, Python 3.11, 20 000
periods): :meth:`McapLogger.log` takes a median 77 µs per period with all six
topics (about 12 µs per message, nearly all in the ``mcap`` writer; the CDR
packing here is under 1 µs), and the period that closes a chunk about 0.9 ms
more (zstd, lz4 or none alike: it is the chunk's indexing in Python). That is
8 % of a 1 kHz period plus a 1 ms spike every 0.1 s: a 1 kHz runtime should
log from another thread or thin the log (``every``).

Needs the optional extra ``log`` (``pip install ropod[log]``, the ``mcap``
package); it is imported only when a file is opened.
"""

from __future__ import annotations

import io
import math
import re
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from os import PathLike
from typing import Self

from . import __version__
from .control.faults import FAULT_REASONS
from .params import ParameterError, check_finite, check_positive

PROFILE = "ros2"
FRAME_ODOM = "odom"
FRAME_BASE = "base_link"

TOPIC_ODOM = "/ropod/odom"
TOPIC_PUSH_TRUE = "/ropod/push_true"
TOPIC_PUSH_ESTIMATED = "/ropod/push_estimated"
TOPIC_WRENCH_APPLIED = "/ropod/wrench_applied"
TOPIC_WRENCH_UNLIMITED = "/ropod/wrench_unlimited"
TOPIC_STATUS = "/ropod/status"

ODOMETRY = "nav_msgs/msg/Odometry"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
STATUS = "ropod_msgs/msg/Status"

TOPICS = {
    TOPIC_ODOM: ODOMETRY,
    TOPIC_PUSH_TRUE: WRENCH_STAMPED,
    TOPIC_PUSH_ESTIMATED: WRENCH_STAMPED,
    TOPIC_WRENCH_APPLIED: WRENCH_STAMPED,
    TOPIC_WRENCH_UNLIMITED: WRENCH_STAMPED,
    TOPIC_STATUS: STATUS,
}
"""Topic -> ROS 2 message type of every channel a log may contain."""

# The .msg definitions (ROS 2 Humble, comments dropped) of the logged types
# and everything they depend on; ropod_msgs/Status is this project's own.
MSG_DEFINITIONS = {
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/msg/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/msg/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/msg/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/msg/PoseWithCovariance": "Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/msg/Twist": "Vector3 linear\nVector3 angular\n",
    "geometry_msgs/msg/TwistWithCovariance": "Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/msg/Wrench": "Vector3 force\nVector3 torque\n",
    "geometry_msgs/msg/WrenchStamped": "std_msgs/Header header\nWrench wrench\n",
    "nav_msgs/msg/Odometry": (
        "std_msgs/Header header\nstring child_frame_id\n"
        "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n"
    ),
    STATUS: (
        "# Status of the ropod compliant controller in one control period.\n"
        "std_msgs/Header header      # stamp: the period's time; frame_id: base_link\n"
        "int32 fault_code            # 0 = ok; codes of ropod.control.faults.Fault\n"
        "string fault_reason         # human-readable reason, \"ok\" when fault_code is 0\n"
        "float64 aid_factor_x        # speed fade alpha on x (1 = full assistance)\n"
        "float64 aid_factor_y        # speed fade alpha on y\n"
        "float64 aid_factor_phi      # speed fade alpha on phi\n"
        "float64[] wheel_force       # N along each wheel's drive direction\n"
    ),
}

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}
_SEPARATOR = "=" * 80


def _field_types(msgtype: str) -> list[str]:
    """Full names of the non-primitive field types of ``msgtype``, in field order."""
    package = msgtype.split("/")[0]
    names = []
    for line in MSG_DEFINITIONS[msgtype].splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        base = re.sub(r"\[.*\]$", "", line.split()[0])
        if base in _PRIMITIVES:
            continue
        pkg, _, name = base.rpartition("/")
        names.append(f"{pkg or package}/msg/{name}")
    return names


def schema_text(msgtype: str) -> str:
    """The ``ros2msg`` schema of ``msgtype``: its .msg text, then each dependency once.

    Dependencies follow depth first, each after an 80-character ``=`` line and
    ``MSG: pkg/Type`` (the layout rosbag2 writes and Foxglove parses).
    """
    order: list[str] = []

    def visit(name: str) -> None:
        for dep in _field_types(name):
            if dep not in order:
                order.append(dep)
                visit(dep)

    visit(msgtype)
    parts = [MSG_DEFINITIONS[msgtype]]
    for dep in order:
        pkg, _, name = dep.split("/")
        parts.append(f"{_SEPARATOR}\nMSG: {pkg}/{name}\n{MSG_DEFINITIONS[dep]}")
    return "".join(parts)


# --- CDR (XCDR1, little endian) ----------------------------------------------
# A message is the 4-byte encapsulation header, then its fields, each aligned
# to its size counted from the end of the encapsulation header. Every field
# after the stamp is either a constant string (the frames) or float64s, so a
# message is: stamp + constant bytes + packed doubles.
_ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE
_STAMP = struct.Struct("<4siI")  # encapsulation, header.stamp.sec (int32), .nanosec (uint32)
_STAMP_END = 8  # offset after the stamp


def _cdr_string(text: str, offset: int, align_next: int) -> tuple[bytes, int]:
    """A CDR string at ``offset`` (4-aligned), padded so the next field is ``align_next``-aligned.

    Returns the bytes (uint32 length incl. NUL, characters, NUL, padding) and the
    offset after them.
    """
    if offset % 4:
        raise ValueError(f"offset = {offset}: a CDR string starts 4-aligned")
    data = text.encode() + b"\x00"
    end = offset + 4 + len(data)
    pad = -end % align_next
    return struct.pack("<I", len(data)) + data + b"\x00" * pad, end + pad


# WrenchStamped: stamp, frame_id, wrench (6 float64)
_WRENCH_FRAME, _ = _cdr_string(FRAME_BASE, _STAMP_END, 8)
_WRENCH = struct.Struct("<3d3d")
# Odometry: stamp, frame_id, child_frame_id, pose (3 + 4 + 36 float64), twist (6 + 36 float64);
# the covariances are zero (pad bytes "288x" = 36 float64 zeros)
_ODOM_FRAME, _odom_offset = _cdr_string(FRAME_ODOM, _STAMP_END, 4)
_ODOM_CHILD, _ = _cdr_string(FRAME_BASE, _odom_offset, 8)
_ODOM = struct.Struct("<3d4d288x3d3d288x")
# Status: stamp, frame_id, fault_code (int32), fault_reason, 3 aid factors, wheel_force[]
_STATUS_FRAME, _STATUS_CODE_OFFSET = _cdr_string(FRAME_BASE, _STAMP_END, 4)
_STATUS_CODE = struct.Struct("<i")
_STATUS_REASON_OFFSET = _STATUS_CODE_OFFSET + 4


def _status_struct(n_wheels: int) -> struct.Struct:
    """aid factors (3 float64, 8-aligned), wheel_force: uint32 count, pad 4 (before a first element), float64s."""
    return struct.Struct(f"<3dI4x{n_wheels}d" if n_wheels else "<3dI")


def _require_mcap():
    """The ``mcap`` writer module, or an ImportError that names the extra to install."""
    try:
        from mcap import writer
    except ImportError as err:
        raise ImportError("ropod.log needs the 'mcap' package: pip install ropod[log]") from err
    return writer


class McapLogger:
    """Streaming MCAP writer of one run, one :meth:`log` call per control period.

    Inputs per period (:meth:`log`): time t (s since the run's time base) and the
    period's signals, each per axis x, y, phi: position (m, m, rad), velocity
    (m/s, m/s, rad/s), estimated push f_ext_hat, applied wrench force, optional
    true push and wrench before the acceleration limit (N, N, N m), aid factor
    (1), the wheel forces (N, one per wheel) and the fault code (with an
    optional reason; default: the controller's :data:`FAULT_REASONS` text).
    Output: the MCAP file described in :mod:`ropod.log`.
    State: the open file, the registered channels and the start time of the
    chunk being filled.

    ``chunk_duration`` (s of run time, > 0) sets how much a crash can lose;
    ``compression`` is ``"zstd"``, ``"lz4"`` or ``"none"``; ``time_offset_ns``
    is added to every timestamp; ``metadata`` entries (str -> str) are stored
    in the file's ``ropod`` metadata record with the time base and units.
    """

    def __init__(self, path: str | PathLike | None = None, *, chunk_duration: float = 0.1,
                 compression: str = "zstd", time_offset_ns: int = 0,
                 metadata: Mapping[str, str] | None = None) -> None:
        self.chunk_duration = check_positive("chunk_duration", chunk_duration)
        if compression not in ("zstd", "lz4", "none"):
            raise ParameterError(f"compression = {compression!r}: must be 'zstd', 'lz4' or 'none'")
        self.compression = compression
        if int(time_offset_ns) != time_offset_ns or time_offset_ns < 0:
            raise ParameterError(f"time_offset_ns = {time_offset_ns!r}: must be an integer >= 0")
        self.time_offset_ns = int(time_offset_ns)
        self.metadata = dict(metadata or {})
        self._writer = None
        if path is not None:
            self.open(path)

    def open(self, path: str | PathLike) -> McapLogger:
        """Start a new file at ``path`` (overwritten) and write its header and metadata."""
        if self._writer is not None:
            raise RuntimeError("McapLogger.open: a file is already open; close() it first")
        writer = _require_mcap()
        self._file = open(path, "wb")  # noqa: SIM115 (open across log calls, closed in close)
        # chunks end by run time (see log); the byte limit only guards against
        # unexpectedly large periods
        self._writer = writer.Writer(self._file, chunk_size=64 * 2**20,
                                     compression=writer.CompressionType[self.compression.upper()])
        self._writer.start(profile=PROFILE, library=f"ropod/{__version__}")
        self._writer.add_metadata("ropod", {
            "time_base": "log_time = round(t * 1e9) + time_offset_ns; t in s since the run's time base",
            "time_offset_ns": str(self.time_offset_ns),
            "axes": "x, y, phi (REP-103, base_link)",
            "units": "m, rad, m/s, rad/s, N, N m; aid factor 1",
            "chunk_duration_s": repr(self.chunk_duration),
            **self.metadata,
        })
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._reasons: dict[tuple[int, str], bytes] = {}
        self._status_layout: struct.Struct | None = None
        self._chunk_start_ns: int | None = None
        self._chunk_ns = round(self.chunk_duration * 1e9)
        return self

    def _channel(self, topic: str) -> int:
        """Channel id of ``topic``, registering its schema and channel on first use."""
        msgtype = TOPICS[topic]
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self._writer.register_schema(
                msgtype, "ros2msg", schema_text(msgtype).encode())
        channel = self._writer.register_channel(topic, "cdr", self._schemas[msgtype])
        self._channels[topic] = channel
        return channel

    def _write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        channel = self._channels.get(topic) or self._channel(topic)
        self._writer.add_message(channel, stamp_ns, data, stamp_ns)

    def _status_tail(self, code: int, reason: str) -> bytes:
        """fault_code and fault_reason, padded so the aid factors start 8-aligned (cached)."""
        key = (code, reason)
        tail = self._reasons.get(key)
        if tail is None:
            text, _ = _cdr_string(reason, _STATUS_REASON_OFFSET, 8)
            tail = self._reasons[key] = _STATUS_CODE.pack(code) + text
        return tail

    def log(self, t: float, *, position, velocity, f_ext_hat, force, aid_factor, wheel_force,
            fault: int = 0, reason: str | None = None, push=None, force_unlimited=None) -> None:
        """Record one period at ``t`` s (the runtime's clock, not a possibly faulty sample time).

        Per-axis arguments are three numbers (x, y, phi); wheel_force any number
        of wheels (constant over a run). ``push`` and ``force_unlimited`` are
        written only when given.
        """
        if self._writer is None:
            raise RuntimeError("McapLogger.log: no file is open")
        ns = round(check_finite("t", t) * 1e9) + self.time_offset_ns
        if ns < 0:
            raise ParameterError(f"t = {t!r}: the timestamp must be >= 0 ns (see time_offset_ns)")
        if self._chunk_start_ns is None:
            self._chunk_start_ns = ns
        elif ns - self._chunk_start_ns >= self._chunk_ns:
            # the chunk holds chunk_duration of whole periods: write it out now
            self._writer.flush()
            self._chunk_start_ns = ns
        stamp = _STAMP.pack(_ENCAPSULATION, *divmod(ns, 1_000_000_000))

        x, y, phi = position
        vx, vy, wz = velocity
        pose = (x, y, 0.0, 0.0, 0.0, math.sin(0.5 * phi), math.cos(0.5 * phi))
        self._write(TOPIC_ODOM, ns, stamp + _ODOM_FRAME + _ODOM_CHILD
                    + _ODOM.pack(*pose, vx, vy, 0.0, 0.0, 0.0, wz))
        wrenches = ((TOPIC_PUSH_TRUE, push), (TOPIC_PUSH_ESTIMATED, f_ext_hat),
                    (TOPIC_WRENCH_APPLIED, force), (TOPIC_WRENCH_UNLIMITED, force_unlimited))
        for topic, wrench in wrenches:
            if wrench is not None:
                fx, fy, tz = wrench
                self._write(topic, ns, stamp + _WRENCH_FRAME + _WRENCH.pack(fx, fy, 0.0, 0.0, 0.0, tz))

        code = int(fault)
        if reason is None:
            reason = FAULT_REASONS.get(code, f"unknown fault code {code}")
        n_wheels = len(wheel_force)
        if self._status_layout is None:
            self._status_layout = _status_struct(n_wheels)
            self._n_wheels = n_wheels
        elif n_wheels != self._n_wheels:
            raise ParameterError(f"wheel_force: {n_wheels} values, the run started with {self._n_wheels}")
        self._write(TOPIC_STATUS, ns, stamp + _STATUS_FRAME + self._status_tail(code, reason)
                    + self._status_layout.pack(*aid_factor, n_wheels, *wheel_force))

    def close(self) -> None:
        """Write the last chunk, the summary (indexes, statistics) and the footer; close the file."""
        if self._writer is None:
            return
        try:
            self._writer.finish()
        finally:
            self._file.close()
            self._writer = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


MAGIC = b"\x89MCAP0\r\n"
_OPCODE_FOOTER = 0x02
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, content length


@dataclass(frozen=True)
class LogContents:
    """What :func:`read` found in an MCAP file.

    size: bytes in the file; complete: it ends with its footer (closed
    properly); cut_at: byte offset of the first record that is not whole (the
    file was cut there; None if every record is whole); messages: topic ->
    list of (log_time ns, CDR bytes) in file order; metadata: name -> entries.
    """

    size: int
    complete: bool
    cut_at: int | None
    messages: dict[str, list[tuple[int, bytes]]]
    metadata: dict[str, dict[str, str]]

    def fault_codes(self) -> list[tuple[int, int]]:
        """(log_time ns, fault code) of every ``/ropod/status`` message."""
        at = 4 + _STATUS_CODE_OFFSET  # after the 4-byte encapsulation header
        return [(t, _STATUS_CODE.unpack_from(data, at)[0]) for t, data in self.messages.get(TOPIC_STATUS, [])]

    def first_fault(self) -> tuple[int, int] | None:
        """(log_time ns, fault code) of the first status message with a fault; None if none has one."""
        return next(((t, code) for t, code in self.fault_codes() if code), None)


def _whole_records_end(data: bytes) -> tuple[int, bool]:
    """(end of the last whole record, whether the footer and closing magic are there)."""
    pos = len(MAGIC)
    while pos + _RECORD_HEAD.size <= len(data):
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        end = pos + _RECORD_HEAD.size + length
        if end > len(data):
            break
        pos = end
        if opcode == _OPCODE_FOOTER:
            return pos, data[pos:pos + len(MAGIC)] == MAGIC
    return pos, False


def read(path: str | PathLike) -> LogContents:
    """Every complete message of an MCAP file, closed or cut anywhere (a crash, a power cut).

    Raises ``ValueError`` naming the file if it is not MCAP at all (no magic).
    """
    _require_mcap()
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as f:
        data = f.read()
    if data[:len(MAGIC)] != MAGIC:
        raise ValueError(f"{path}: not an MCAP file (its first bytes are not the MCAP magic)")
    end, complete = _whole_records_end(data)
    topics: dict[int, str] = {}
    messages: dict[str, list[tuple[int, bytes]]] = {}
    metadata: dict[str, dict[str, str]] = {}
    reader = StreamReader(io.BytesIO(data[len(MAGIC):end]), skip_magic=True, validate_crcs=True)
    try:
        for record in reader.records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
                messages.setdefault(record.topic, [])
            elif isinstance(record, Message):
                messages[topics[record.channel_id]].append((record.log_time, record.data))
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
    except EndOfFile:
        pass  # the whole records end here (no footer: the file was cut)
    return LogContents(len(data), complete, None if end == len(data) or complete else end, messages,
                       metadata)


def write_response(path: str | PathLike, response, *, every: int = 1, chunk_duration: float = 0.1,
                   compression: str = "zstd", metadata: Mapping[str, str] | None = None) -> int:
    """Write a simulated :class:`ropod.sim.closed_loop.Response` to an MCAP file.

    Logs every ``every``-th recorded sample (an integer >= 1) at its ``timepts``
    (s, time base: the simulation's t = 0), all topics including the true push
    and the unlimited wrench. Returns the number of periods written.
    """
    if int(every) != every or every < 1:
        raise ParameterError(f"every = {every!r}: must be an integer >= 1")
    every = int(every)
    columns = [getattr(response, name)[::every].tolist() for name in (
        "timepts", "position", "velocity", "push", "f_ext_hat", "force", "force_unlimited",
        "aid_factor", "wheel_force", "fault")]
    with McapLogger(path, chunk_duration=chunk_duration, compression=compression,
                    metadata={"source": "ropod.sim.closed_loop.simulate", **(metadata or {})}) as logger:
        for t, pos, vel, push, f_hat, force, unlimited, aid, wheel, fault in zip(*columns):
            logger.log(t, position=pos, velocity=vel, f_ext_hat=f_hat, force=force, aid_factor=aid,
                       wheel_force=wheel, fault=fault, push=push, force_unlimited=unlimited)
    return len(columns[0])


__all__ = [
    "FRAME_BASE",
    "FRAME_ODOM",
    "LogContents",
    "MSG_DEFINITIONS",
    "TOPICS",
    "McapLogger",
    "read",
    "schema_text",
    "write_response",
]
