"""ROS 2 recordings: read back by readers this project did not write (rosbags, mcap-ros2)."""

from __future__ import annotations

import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from magsticker.robots.pose import Pose
from magsticker.sensors import ros2_msgs as m
from magsticker.sensors.base import Sample, SensorStats
from magsticker.sensors.mlx90393 import MLX90393Settings
from magsticker.sensors.ros2_recording import Ros2Recorder
from magsticker.sensors.serial import SerialMagnetometer
from magsticker.sim.live.virtual import VirtualSensorDevice, constant_source

WALL = 1.7e9  # s: a wall-clock offset with nanoseconds that a float would blur


def samples(n, t0=5.0, dt=0.01):
    rng = np.random.default_rng(1)
    return [Sample(t=t0 + k * dt, field=rng.normal(0, 1e-4, 3), seq=k) for k in range(n)]


def write(path, ss, poses=(), mag=None):
    with Ros2Recorder(path, metadata={"port": "test"}, wall_offset=WALL, mag=mag) as rec:
        for s in ss:
            rec.write_sample(s)
        for t, p in poses:
            rec.write_pose(t, p)
        rec.close(SensorStats(received=len(ss), dropped=1))


def rosbags_messages(path: Path):
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        return [(c.topic, c.msgtype, t, reader.deserialize(raw, c.msgtype))
                for c, t, raw in reader.messages()]


def test_rosbags_reads_the_field_pose_and_status_with_their_values_and_stamps(tmp_path):
    path = tmp_path / "r.mcap"
    ss = samples(20)
    pose = Pose.from_quaternion([0.4, -0.1, 0.2], [0, 0, np.sin(0.3), np.cos(0.3)])
    write(path, ss, [(5.05, pose)])
    got = rosbags_messages(path)
    by = {}
    for topic, typ, t, msg in got:
        by.setdefault((topic, typ), []).append((t, msg))
    fields = by[(m.FIELD_TOPIC, "sensor_msgs/msg/MagneticField")]
    assert len(fields) == 20
    for s, (t, msg) in zip(ss, fields):
        v = msg.magnetic_field
        np.testing.assert_array_equal([v.x, v.y, v.z], s.field)  # float64 end to end
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert stamp == t == round((s.t + WALL) * 1e9)  # log time = the header's wall-clock stamp
        assert msg.header.frame_id == m.CHIP_FRAME
    (t, p), = by[(m.PAD_POSE_TOPIC, "geometry_msgs/msg/PoseStamped")]
    np.testing.assert_allclose([p.pose.position.x, p.pose.position.y, p.pose.position.z], [0.4, -0.1, 0.2])
    np.testing.assert_allclose([p.pose.orientation.z, p.pose.orientation.w], [np.sin(0.3), np.cos(0.3)])
    (_, status), = by[(m.STATUS_TOPIC, "diagnostic_msgs/msg/DiagnosticArray")]
    values = {kv.key: kv.value for kv in status.status[0].values}
    assert values["received"] == "20" and values["dropped"] == "1" and status.status[0].level == 1


def test_mcap_ros2_decoder_reads_the_same_values(tmp_path):
    path = tmp_path / "r.mcap"
    ss = samples(7)
    write(path, ss)
    got = [r for r in read_ros2_messages(str(path)) if r.channel.topic == m.FIELD_TOPIC]
    assert [r.schema.name for r in got] == ["sensor_msgs/msg/MagneticField"] * 7
    for s, r in zip(ss, got):
        f = r.ros_msg.magnetic_field
        np.testing.assert_array_equal([f.x, f.y, f.z], s.field)
        assert r.log_time_ns == round((s.t + WALL) * 1e9)


def test_definitions_match_the_standard_ones():
    store = get_typestore(Stores.ROS2_HUMBLE)

    def fields_of(text, name):
        from rosbags.typesys import get_types_from_msg

        types = {}
        for i, part in enumerate(text.split("=" * 80 + "\n")):
            if i == 0:
                types.update(get_types_from_msg(part, name))
            else:
                head, body = part.split("\n", 1)
                pkg, typ = head.removeprefix("MSG: ").split("/")
                types.update(get_types_from_msg(body, f"{pkg}/msg/{typ}"))
        return types

    for name, text in m.MSGDEFS.items():
        ours = fields_of(text, name)
        for typ, (_, ours_fields) in ours.items():
            theirs = store.fielddefs[typ][1]
            assert [f[0] for f in ours_fields] == [f[0] for f in theirs], typ


def test_covariance_is_the_chips_noise_model():
    st = MLX90393Settings()
    cov = np.array(m.field_covariance(st)).reshape(3, 3)
    np.testing.assert_allclose(np.sqrt(np.diag(cov)), np.sqrt(st.noise_sd ** 2 + st.lsb ** 2 / 12))
    assert np.count_nonzero(cov - np.diag(np.diag(cov))) == 0
    assert 0.1e-6 < np.sqrt(cov[0, 0]) < 5e-6  # about a microtesla, as the datasheet says
    assert m.field_covariance(None) == (0.0,) * 9  # ROS: all zeros means unknown


def test_sticker_estimate_carries_the_position_covariance_and_an_unknown_rotation():
    cov = np.diag([1e-8, 4e-8, 9e-8])
    msg = m.sticker_pose(2.0, np.array([0.5, 0.0, 0.01]), np.eye(3), cov, WALL)
    c = np.array(msg.pose.covariance).reshape(6, 6)
    np.testing.assert_array_equal(c[:3, :3], cov)
    assert np.all(np.diag(c)[3:] == m.UNKNOWN_ROTATION_VARIANCE)
    assert msg.header.stamp.ns == round((2.0 + WALL) * 1e9)


def test_copy_into_fills_a_message_tree_the_way_rclpy_messages_are_filled():
    def new(type_name):  # rclpy messages: attributes preset to empty values
        return SimpleNamespace(key="", value="") if type_name.endswith("KeyValue") else SimpleNamespace(
            level=0, name="", message="", hardware_id="", values=[])

    target = SimpleNamespace(header=SimpleNamespace(stamp=SimpleNamespace(sec=0, nanosec=0), frame_id=""),
                             status=[])
    msg = m.diagnostics(1.0, SensorStats(received=3, corrupt=1), WALL, hardware_id="loop://")
    m.copy_into(target, msg, new)
    assert target.header.stamp.sec == int(WALL + 1.0)
    (st,) = target.status
    assert st.hardware_id == "loop://" and st.level == 1 and {"received": "3"}.items() <= {
        kv.key: kv.value for kv in st.values}.items()


def test_record_command_writes_ros2_that_matches_what_the_device_streamed(tmp_path, capsys):
    from magsticker.cli import main

    field = np.array([10e-6, -20e-6, 30e-6])
    out = tmp_path / "rec.mcap"
    before = time.time()
    with VirtualSensorDevice(constant_source(field), rate_hz=100) as dev:
        assert main(["record", "--port", dev.port, "--out", str(out), "--duration", "0.5",
                     "--format", "ros2"]) == 0
    after = time.time()
    written = int(capsys.readouterr().out.split(": ")[1].split(" samples")[0])
    got = [(t, msg) for topic, _, t, msg in rosbags_messages(out) if topic == m.FIELD_TOPIC]
    assert len(got) == written >= 20
    for t, msg in got:
        v = msg.magnetic_field
        np.testing.assert_allclose([v.x, v.y, v.z], field, atol=0.25e-6)  # the chip's LSB
        assert before - 0.1 < t / 1e9 < after + 0.1  # the host's wall clock
        assert msg.magnetic_field_covariance[0] > 0  # the noise of the chip's settings
    stamps = [t for t, _ in got]
    assert stamps == sorted(stamps)


def test_an_unknown_format_is_refused_before_the_file_is_made(tmp_path):
    from magsticker.errors import ConfigError
    from magsticker.sensors.recording import record

    with VirtualSensorDevice(constant_source(np.zeros(3)), rate_hz=100) as dev, SerialMagnetometer(dev.port) as mag, \
            pytest.raises(ConfigError, match="format must be"):
        record(mag, tmp_path / "x.mcap", duration=0.1, format="ros1")
    assert not (tmp_path / "x.mcap").exists()


STANDINS = Path(__file__).parent / "ros2_standins"


@pytest.fixture
def rclpy_standin(monkeypatch):
    """ROS 2's Python side as the bridge calls it (this machine has no ROS 2 install)."""
    import sys

    monkeypatch.syspath_prepend(str(STANDINS))
    yield __import__("rclpy")
    for name in [n for n in sys.modules if n.split(".")[0] in
                 ("rclpy", "sensor_msgs", "geometry_msgs", "diagnostic_msgs", "_message")]:
        del sys.modules[name]


def test_ros2_sensor_publishes_what_the_device_streamed(rclpy_standin, capsys):
    from magsticker.cli import main

    field = np.array([12e-6, -22e-6, 32e-6])
    before = time.time()
    with VirtualSensorDevice(constant_source(field), rate_hz=100) as dev:
        assert main(["ros2", "sensor", "--port", dev.port, "--duration", "0.5"]) == 0
    out = capsys.readouterr().out
    got = [msg for topic, msg in rclpy_standin.PUBLISHED if topic == m.FIELD_TOPIC]
    assert len(got) >= 20 and f"'{m.FIELD_TOPIC}': {len(got)}" in out
    for msg in got:
        v = msg.magnetic_field
        np.testing.assert_allclose([v.x, v.y, v.z], field, atol=0.25e-6)
        assert msg.header.frame_id == m.CHIP_FRAME and msg.header.stamp.sec >= int(before)
        assert len(msg.magnetic_field_covariance) == 9 and msg.magnetic_field_covariance[0] > 0
    status = [msg for topic, msg in rclpy_standin.PUBLISHED if topic == m.STATUS_TOPIC]
    kv = {k.key: k.value for k in status[-1].status[0].values}
    assert int(kv["received"]) >= len(got) and kv["dropped"] == "0"
    assert not rclpy_standin.ok()  # the node shut down


def test_ros2_localize_publishes_samples_poses_and_the_trusted_estimate(rclpy_standin, capsys):
    from magsticker.cli import main

    assert main(["ros2", "localize", "paper-disc", "--seed", "3"]) == 0
    assert capsys.readouterr().out.startswith("ok")
    topics = [t for t, _ in rclpy_standin.PUBLISHED]
    assert topics.count(m.FIELD_TOPIC) > 100 and topics.count(m.PAD_POSE_TOPIC) >= 3
    (est,) = [msg for t, msg in rclpy_standin.PUBLISHED if t == m.STICKER_TOPIC]
    p = est.pose.pose.position
    truth = truth_center("paper-disc", 3)
    assert np.linalg.norm(np.array([p.x, p.y, p.z]) - truth) < 1e-3  # the fast world's sub-mm estimate
    cov = np.array(est.pose.covariance).reshape(6, 6)
    assert 0 < cov[0, 0] < (0.5e-3) ** 2


def test_ros2_without_a_ros_install_is_one_line_saying_so(capsys):
    from magsticker.cli import main

    assert main(["ros2", "localize", "paper-disc"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "source a ROS 2 install" in err[0]


def truth_center(scene_name, seed):
    from magsticker.sim.fast_world import FastWorld
    from magsticker.spec.scene import load_scene

    return FastWorld.at_start(load_scene(scene_name), trial_seed=seed).sticker_truth_in_arm_frame()[0]
