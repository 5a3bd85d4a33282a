"""MCAP logs, read back by readers that share no code with ropod.log.

The full round trip decodes with rosbags (its own MCAP reader and CDR
deserializer, types built from the schemas in the file); a cut file goes
through ropod.log.read, checked against mcap's own summary of the whole file
and decoded by mcap-ros2-support's CDR decoder.
Expected values come from the Response the file was written from.
"""

import itertools
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from ropod.control.faults import FAULT_REASONS
from ropod.log import McapLogger, write_response
from ropod.log import read as read_log
from ropod.params import TABLE_I
from ropod.sim import operator as op
from ropod.sim.closed_loop import simulate

mcap_reader = pytest.importorskip("mcap.reader")
mcap_ros2_decoder = pytest.importorskip("mcap_ros2.decoder")
rosbags_highlevel = pytest.importorskip("rosbags.highlevel")
rosbags_typesys = pytest.importorskip("rosbags.typesys")

WRENCH_TOPICS = {"/ropod/push_true": "push", "/ropod/push_estimated": "f_ext_hat",
                 "/ropod/wrench_applied": "force", "/ropod/wrench_unlimited": "force_unlimited"}
ALL_TOPICS = {"/ropod/odom": "nav_msgs/msg/Odometry", "/ropod/status": "ropod_msgs/msg/Status",
              **{t: "geometry_msgs/msg/WrenchStamped" for t in WRENCH_TOPICS}}
PERIOD_NS = 1_000_000  # the controller's default 1 kHz


def read_rosbags(path: Path) -> tuple[dict, dict[str, list]]:
    """(topic -> (msgtype, count), topic -> [(log_time ns, message)]) via rosbags."""
    with rosbags_highlevel.AnyReader([path]) as reader:
        info = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        messages: dict[str, list] = {c.topic: [] for c in reader.connections}
        for conn, timestamp, raw in reader.messages():
            messages[conn.topic].append((timestamp, reader.deserialize(raw, conn.msgtype)))
    return info, messages


def wrench_xyphi(msg) -> list[float]:
    return [msg.wrench.force.x, msg.wrench.force.y, msg.wrench.torque.z]


def check_odometry(messages: list, response, rows: slice) -> None:
    """Odometry equals the Response rows: pose, yaw quaternion, body twist, frames."""
    msgs = [m for _, m in messages]
    pose = np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in msgs])
    quat = np.array([[m.pose.pose.orientation.x, m.pose.pose.orientation.y,
                      m.pose.pose.orientation.z, m.pose.pose.orientation.w] for m in msgs])
    twist = np.array([[m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z]
                      for m in msgs])
    phi = response.position[rows, 2]
    # float64 values go through CDR unchanged: exact equality
    assert np.array_equal(pose, response.position[rows, :2])
    assert np.array_equal(twist, response.velocity[rows])
    assert {(m.header.frame_id, m.child_frame_id) for m in msgs} == {("odom", "base_link")}
    # a yaw-only rotation: x = y = 0, unit norm (to rounding, 1e-15), and its
    # angle 2 atan2(z, w) is phi (wrapped) to a few ulp of angles of ~10 rad
    assert not quat[:, :2].any()
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.angle(np.exp(1j * (2 * np.arctan2(quat[:, 2], quat[:, 3]) - phi))),
                               0.0, rtol=0, atol=1e-14)


@pytest.fixture(scope="module")
def walk_x():
    """The short run of the issue: a person walks the robot to 0.8 m/s along x (2 s)."""
    return simulate(TABLE_I.value, op.walk("x", 0.8, hold=0.5), 2.0)


@pytest.fixture(scope="module")
def logged(walk_x, tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "walk_x.mcap"
    periods = write_response(path, walk_x)
    return path, periods


def test_round_trip_counts_types_and_timestamps(walk_x, logged):
    path, periods = logged
    n = len(walk_x.timepts)
    assert periods == n == 2000
    info, messages = read_rosbags(path)
    assert info == {topic: (msgtype, n) for topic, msgtype in ALL_TOPICS.items()}
    # the time base is the simulation's t = 0: sample k at k ms, exactly, in
    # log_time and in header.stamp
    expected_ns = [k * PERIOD_NS for k in range(n)]
    for topic, msgs in messages.items():
        assert [ts for ts, _ in msgs] == expected_ns, topic
        assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in msgs] == expected_ns


def test_round_trip_values_exact(walk_x, logged):
    path, _ = logged
    _, messages = read_rosbags(path)
    every = slice(None)
    check_odometry(messages["/ropod/odom"], walk_x, every)
    for topic, field in WRENCH_TOPICS.items():
        msgs = [m for _, m in messages[topic]]
        assert np.array_equal([wrench_xyphi(m) for m in msgs], getattr(walk_x, field)), topic
        assert not any(m.wrench.force.z or m.wrench.torque.x or m.wrench.torque.y for m in msgs)
        assert {m.header.frame_id for m in msgs} == {"base_link"}
    status = [m for _, m in messages["/ropod/status"]]
    assert np.array_equal([m.fault_code for m in status], walk_x.fault)
    assert [m.fault_reason for m in status] == [FAULT_REASONS[c] for c in walk_x.fault]
    assert np.array_equal([[m.aid_factor_x, m.aid_factor_y, m.aid_factor_phi] for m in status],
                          walk_x.aid_factor)
    assert np.array_equal(np.stack([m.wheel_force for m in status]), walk_x.wheel_force)
    # the run is not trivial: the person pushed and the robot moved
    assert walk_x.push[:, 0].max() > 10.0 and walk_x.velocity[:, 0].max() > 0.5


def test_every_keeps_every_nth_sample(walk_x, tmp_path):
    path = tmp_path / "every.mcap"
    assert write_response(path, walk_x, every=10) == 200
    _, messages = read_rosbags(path)
    assert [ts for ts, _ in messages["/ropod/odom"]] == [10 * k * PERIOD_NS for k in range(200)]
    assert np.array_equal([wrench_xyphi(m) for _, m in messages["/ropod/push_estimated"]],
                          walk_x.f_ext_hat[::10])


def test_schemas_are_the_standard_ros2_definitions(logged):
    # RIHS01 hashes (type structure) of the types rosbags built from the file's
    # schemas equal those of its bundled ROS 2 Humble definitions
    humble = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_HUMBLE)
    with rosbags_highlevel.AnyReader([logged[0]]) as reader:
        for msgtype in ("nav_msgs/msg/Odometry", "geometry_msgs/msg/WrenchStamped"):
            assert reader.typestore.hash_rihs01(msgtype) == humble.hash_rihs01(msgtype)
    with open(logged[0], "rb") as f:
        reader = mcap_reader.make_reader(f)
        assert reader.get_header().profile == "ros2"
        (metadata,) = reader.iter_metadata()
    assert metadata.name == "ropod" and metadata.metadata["source"] == "ropod.sim.closed_loop.simulate"
    assert metadata.metadata["time_base"].startswith("log_time = round(t * 1e9)")


def test_streaming_logger_alignment_with_varying_reasons_and_wheels(tmp_path):
    # fault reasons of every length mod 8 move the padding before the aid
    # factors; 0 and 4 wheels exercise the empty and non-empty sequence
    reasons = ["", "a", "ab", "abc", "abcd", "abcde", "abcdef", "abcdefg"]
    for wheels in ([], [1.5, -2.5, 3.5, -4.5]):
        path = tmp_path / f"status_{len(wheels)}.mcap"
        with McapLogger(path) as logger:
            for k, reason in enumerate(reasons):
                logger.log(k * 1e-3, position=[0.0, 0.0, 0.0], velocity=[0.0, 0.0, 0.0],
                           f_ext_hat=[0.0, 0.0, 0.0], force=[0.0, 0.0, 0.0],
                           aid_factor=[0.25 * k, -1.0, 1e300], wheel_force=wheels, fault=k, reason=reason)
            logger.log(0.01, position=[0.0, 0.0, 0.0], velocity=[0.0, 0.0, 0.0], f_ext_hat=[0.0, 0.0, 0.0],
                       force=[0.0, 0.0, 0.0], aid_factor=[1.0, 1.0, 1.0], wheel_force=wheels, fault=3)
        info, messages = read_rosbags(path)
        assert "/ropod/push_true" not in info and "/ropod/wrench_unlimited" not in info  # not given
        status = [m for _, m in messages["/ropod/status"]]
        assert [m.fault_reason for m in status] == reasons + [FAULT_REASONS[3]]
        assert [m.fault_code for m in status] == list(range(8)) + [3]
        assert [[m.aid_factor_x, m.aid_factor_y, m.aid_factor_phi] for m in status[:8]] == \
            [[0.25 * k, -1.0, 1e300] for k in range(8)]
        assert all(m.wheel_force.tolist() == wheels for m in status)


@pytest.fixture(scope="module")
def streamed(tmp_path_factory):
    """A 5 s turn (walk on phi to 2 rad/s) logged period by period as a runtime would (no true push)."""
    response = simulate(TABLE_I.value, op.walk("phi", 2.0, hold=1.0), 5.0)
    path = tmp_path_factory.mktemp("log") / "stream.mcap"
    with McapLogger(path, metadata={"source": "test"}) as logger:
        for k, t in enumerate(response.timepts):
            logger.log(t, position=response.position[k], velocity=response.velocity[k],
                       f_ext_hat=response.f_ext_hat[k], force=response.force[k],
                       force_unlimited=response.force_unlimited[k], aid_factor=response.aid_factor[k],
                       wheel_force=response.wheel_force[k], fault=response.fault[k])
    return response, path


def test_streaming_chunks_hold_100_ms(streamed):
    response, path = streamed
    with open(path, "rb") as f:
        summary = mcap_reader.make_reader(f).get_summary()
    chunks = summary.chunk_indexes
    # 5000 periods in chunks of 100 periods (0 ... 99 ms of run time each)
    assert len(chunks) == 50
    assert all(c.message_end_time - c.message_start_time == 99 * PERIOD_NS for c in chunks)
    assert all(a.message_end_time < b.message_start_time for a, b in itertools.pairwise(chunks))
    assert summary.statistics.message_count == 5 * 5000
    # the yaw really turned (quaternions far from identity are checked below)
    assert np.ptp(response.position[:, 2]) > 2.0


def cut_offsets(size: int) -> list[int]:
    """20 seeded cut positions: 14 anywhere, 3 in the last 1.5 kB (the summary and footer), 3 near the start."""
    rng = np.random.default_rng(20)
    return sorted({*rng.integers(16, size - 1, 14).tolist(), *rng.integers(size - 1500, size, 3).tolist(),
                   *rng.integers(9, 400, 3).tolist()})


def test_cut_file_gives_every_complete_message_and_where_it_was_cut(streamed, tmp_path):
    # ropod.log.read on the file cut at 20 seeded offsets. Expected, independently: mcap's
    # own summary of the whole file says where each chunk ends; every message of every
    # chunk that ends before the cut must come back (the CDR decoded by mcap-ros2, the
    # values exactly those logged), nothing after it, and the file's cut is reported at
    # the end of the last whole record, at or before the cut. A chunk holds 0.1 s, so a
    # cut loses at most that (the acceptance: at most the last second).
    response, path = streamed
    data = path.read_bytes()
    with open(path, "rb") as f:
        chunks = mcap_reader.make_reader(f).get_summary().chunk_indexes
    whole = read_log(path)
    assert whole.complete and whole.cut_at is None
    assert {t: len(m) for t, m in whole.messages.items()} == dict.fromkeys(
        ("/ropod/odom", "/ropod/push_estimated", "/ropod/wrench_applied", "/ropod/wrench_unlimited",
         "/ropod/status"), 5000)
    decoder = mcap_ros2_decoder.DecoderFactory()
    offsets = cut_offsets(len(data))
    assert len(offsets) == 20
    for cut in offsets:
        cut_path = tmp_path / "cut.mcap"
        cut_path.write_bytes(data[:cut])
        got = read_log(cut_path)
        assert not got.complete and got.cut_at is not None and got.cut_at <= cut, cut
        done = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
        periods = int(done[-1].message_end_time // PERIOD_NS) + 1 if done else 0
        lost_s = 5.0 - periods * 1e-3
        cut_chunk = next((c for c in chunks if c.chunk_start_offset + c.chunk_length > cut), None)
        if cut_chunk is not None:  # the cut is inside the data: what is lost is the torn chunk
            assert lost_s - (5.0 - cut_chunk.message_start_time * 1e-9) <= 0.1 + 1e-9, cut
        for topic, msgs in got.messages.items():
            assert [ts for ts, _ in msgs] == [k * PERIOD_NS for k in range(periods)], (cut, topic)
        odom = got.messages.get("/ropod/odom", [])
        if odom:
            decode = decoder.decoder_for("cdr", mcap_reader_schema(path, "nav_msgs/msg/Odometry"))
            check_odometry([(ts, decode(raw)) for ts, raw in odom], response, slice(0, len(odom)))
        codes = [code for _, code in got.fault_codes()]
        assert codes == response.fault[:len(codes)].tolist()


def mcap_reader_schema(path, name):
    """The schema record named ``name`` of the complete file (for mcap-ros2's decoder)."""
    with open(path, "rb") as f:
        return next(s for s in mcap_reader.make_reader(f).get_summary().schemas.values() if s.name == name)


def test_read_rejects_what_is_not_mcap(tmp_path):
    bad = tmp_path / "not.mcap"
    bad.write_bytes(b"hello world, not a log")
    with pytest.raises(ValueError, match="not an MCAP file"):
        read_log(bad)


def test_bad_arguments_name_the_rule(tmp_path):
    with pytest.raises(ValueError, match="chunk_duration"):
        McapLogger(chunk_duration=0.0)
    with pytest.raises(ValueError, match="compression"):
        McapLogger(compression="gzip")
    with McapLogger(tmp_path / "t.mcap") as logger, pytest.raises(ValueError, match="t = nan"):
        logger.log(math.nan, position=[0, 0, 0], velocity=[0, 0, 0], f_ext_hat=[0, 0, 0],
                   force=[0, 0, 0], aid_factor=[1, 1, 1], wheel_force=[0, 0, 0])
    with McapLogger(tmp_path / "w.mcap") as logger, pytest.raises(ValueError, match="started with 3"):
        for wheels in ([0.0] * 3, [0.0] * 4):
            logger.log(0.0, position=[0, 0, 0], velocity=[0, 0, 0], f_ext_hat=[0, 0, 0],
                       force=[0, 0, 0], aid_factor=[1, 1, 1], wheel_force=wheels)
    with pytest.raises(RuntimeError, match="no file is open"):
        logger.log(0.0, position=[0, 0, 0], velocity=[0, 0, 0], f_ext_hat=[0, 0, 0],
                   force=[0, 0, 0], aid_factor=[1, 1, 1], wheel_force=[0, 0, 0])


def test_missing_extra_names_the_install_command(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "mcap", None)  # as if mcap were not installed
    with pytest.raises(ImportError, match=r"pip install ropod\[log\]"):
        McapLogger(tmp_path / "x.mcap")
    assert not (tmp_path / "x.mcap").exists()


def test_runtime_log_survives_the_runtime_being_killed(tmp_path):
    # `ropod run` is SIGKILLed mid-run: its logger process (a separate process reading
    # the record from shared memory) notices its parent is gone, writes every period
    # the runtime finished and closes the file, so an independent reader sees a
    # complete, indexed file: summary present, messages in time order.
    import os
    import signal
    import subprocess
    import sys
    import time

    from mcap.reader import make_reader

    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "ropod.cli", "run", "--sim", "--duration", "30",
                             "--no-live", "--mcap", str(path)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        while (not path.exists() or path.stat().st_size < 100_000) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert path.exists(), "the run never started logging"
        os.kill(proc.pid, signal.SIGKILL)
        killed_at = time.monotonic()
    finally:
        proc.wait(30)
    # the logger closes the file within a poll or two
    while time.monotonic() - killed_at < 30:
        with open(path, "rb") as fh:
            if fh.read()[-8:] == b"\x89MCAP0\r\n":  # the closing magic: footer written
                break
        time.sleep(0.1)
    reader = make_reader(open(path, "rb"))
    times = [msg.log_time for _, _, msg in reader.iter_messages(topics=["/ropod/status"])]
    assert len(times) > 100
    assert all(b > a for a, b in zip(times, times[1:]))
    summary = reader.get_summary()
    assert summary is not None and summary.statistics.message_count >= 5 * len(times) - 5


def test_log_info_says_where_a_file_was_cut(streamed, tmp_path):
    # `ropod log info` on the stream file cut in the middle of its data: not complete,
    # cut at the end of the last whole record (at or before the cut), and as many
    # messages per topic as ropod.log.read returns; a missing file is one clear error.
    import json

    from typer.testing import CliRunner

    from ropod.cli import app

    _, path = streamed
    data = path.read_bytes()
    cut_path = tmp_path / "cut.mcap"
    cut_path.write_bytes(data[:len(data) // 2])
    res = CliRunner().invoke(app, ["log", "info", str(cut_path), "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.output)
    got = read_log(cut_path)
    assert info["complete"] is False and info["cut_at_byte"] == got.cut_at <= len(data) // 2
    assert info["/ropod/odom messages"] == len(got.messages["/ropod/odom"]) > 0
    assert info["first_fault"] == "none"
    res = CliRunner().invoke(app, ["log", "info", str(tmp_path / "missing.mcap")])
    assert res.exit_code == 2 and "missing.mcap" in res.output and "Traceback" not in res.output


def test_first_fault_is_the_first_nonzero_code_and_its_time(tmp_path):
    # status messages at 0, 1, 2, 3 ms with codes 0, 0, 5, 2: the first fault is code 5 at 2 ms
    # (log times are the period times in ns); a log without a fault has none
    zero = [0.0, 0.0, 0.0]
    for name, codes, expected in (("faulty", [0, 0, 5, 2], (2_000_000, 5)), ("clean", [0, 0], None)):
        path = tmp_path / f"{name}.mcap"
        with McapLogger(path) as logger:
            for k, code in enumerate(codes):
                logger.log(k * 1e-3, position=zero, velocity=zero, f_ext_hat=zero, force=zero,
                           aid_factor=[1.0, 1.0, 1.0], wheel_force=[], fault=code)
        assert read_log(path).first_fault() == expected
