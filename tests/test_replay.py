"""Recording to MCAP and playing it back through the Magnetometer interface."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader

from magsticker.errors import SensorError, StaleDataError
from magsticker.robots.pose import Pose
from magsticker.sensors.base import Sample, SensorStats
from magsticker.sensors.recording import POSE_TOPIC, SAMPLE_TOPIC, Recorder, record
from magsticker.sensors.replay import ReplayMagnetometer
from magsticker.sensors.serial import SerialMagnetometer
from magsticker.sim.live.virtual import VirtualSensorDevice, constant_source


def make_samples(n, t0=10.0, dt=0.01):
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        ref = rng.normal(0, 40e-6, 3) if k % 2 else None
        out.append(Sample(t=t0 + k * dt, field=rng.normal(0, 1e-4, 3), temperature=25 + k * 0.1,
                          saturated=(k == 3), seq=k, device_time=k * dt if k else float("nan"),
                          reference=ref))
    return out


def write(path, samples, poses=()):
    with Recorder(path, metadata={"port": "test"}) as rec:
        for s in samples:
            rec.write_sample(s)
        for t, p in poses:
            rec.write_pose(t, p)
        rec.close(SensorStats(received=len(samples), dropped=2))


def test_file_is_self_describing_mcap(tmp_path):
    path = tmp_path / "r.mcap"
    write(path, make_samples(5), [(10.0, Pose.from_xyz([0.5, 0, 0.1]))])
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.name: s for s in summary.schemas.values()}
        assert {c.topic for c in summary.channels.values()} == {SAMPLE_TOPIC, POSE_TOPIC}
        assert all(c.message_encoding == "json" for c in summary.channels.values())
        assert schemas["magsticker.Sample"].encoding == "jsonschema"
        assert "field_T" in json.loads(schemas["magsticker.Sample"].data)["properties"]
        assert "foxglove.PoseInFrame" in schemas
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["magsticker"]["port"] == "test" and meta["magsticker.stats"]["dropped"] == "2"


def test_full_speed_replay_returns_the_recorded_samples(tmp_path):
    path = tmp_path / "r.mcap"
    samples = make_samples(20)
    poses = [(10.0 + k * 0.05, Pose.from_xyz([0.5, 0.01 * k, 0.1])) for k in range(4)]
    write(path, samples, poses)
    with ReplayMagnetometer(path, speed="full") as mag:
        first = mag.read()
        rest = mag.read_available()
        got = [first] + rest
        assert len(got) == 20 and mag.stats.received == 20 and mag.stats.saturated == 1
        for a, b in zip(samples, got):
            assert (a.t, a.seq, a.temperature, a.saturated) == (b.t, b.seq, b.temperature, b.saturated)
            np.testing.assert_array_equal(a.field, b.field)
            assert (a.reference is None) == (b.reference is None)
        assert np.isnan(got[0].device_time) and got[5].device_time == samples[5].device_time
        assert mag.now() == samples[-1].t
        with pytest.raises(SensorError, match="ended after 20 samples"):
            mag.read()
        np.testing.assert_allclose(mag.poses.position_at([10.075])[0], [0.5, 0.015, 0.1])
        assert mag.recorded_stats["dropped"] == "2"


def test_recorded_speed_follows_the_clock(tmp_path):
    path = tmp_path / "r.mcap"
    write(path, make_samples(10, dt=0.5))
    now = [100.0]
    mag = ReplayMagnetometer(path, speed=2.0, clock=lambda: now[0])
    mag.connect()
    assert mag.latest().t == 100.0  # the first sample is due at once
    now[0] = 101.0  # 1 s here = 2 s recorded = 5 samples of 0.5 s
    got = mag.read_available()
    assert [s.seq for s in got] == [0, 1, 2, 3, 4]
    assert [s.t for s in got] == [100.0, 100.25, 100.5, 100.75, 101.0]
    assert mag.read_latest(max_age=0.01).seq == 4
    now[0] = 101.2
    with pytest.raises(StaleDataError):
        mag.read_latest(max_age=0.1)
    with pytest.raises(SensorError, match="no sample within 0 s"):
        mag.read(timeout=0.0)


def test_bad_files_and_arguments(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(SensorError, match="junk.mcap: not a readable"):
        ReplayMagnetometer(junk)
    with pytest.raises(SensorError, match="replay speed must be"):
        ReplayMagnetometer(junk, speed="fast")
    empty = tmp_path / "empty.mcap"
    write(empty, [])
    with pytest.raises(SensorError, match="holds no samples"):
        ReplayMagnetometer(empty)


def test_record_from_a_virtual_device_and_replay(tmp_path):
    field = np.array([10e-6, 20e-6, -30e-6])
    path = tmp_path / "live.mcap"
    with VirtualSensorDevice(constant_source(field), rate_hz=200) as dev, \
            SerialMagnetometer(dev.port) as mag:
        summary = record(mag, path, duration=0.3, metadata={"port": dev.port})
    stats = summary.stats
    assert stats.received >= 30 and stats.dropped == 0 and summary.gaps == ()
    replay = ReplayMagnetometer(path, speed="full")
    got = replay.read_available()
    assert len(got) == stats.received == summary.samples
    seqs = [s.seq for s in got]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    np.testing.assert_allclose(got[-1].field, field, atol=0.25e-6)


def test_unknown_temperature_and_device_time_roundtrip_as_null(tmp_path):
    path = tmp_path / "t.mcap"
    write(path, [Sample(t=1.0, field=np.ones(3) * 1e-5, temperature=float("nan"))])
    with open(path, "rb") as f:
        (_, _, msg), = make_reader(f).iter_messages(topics=[SAMPLE_TOPIC])
    m = json.loads(msg.data)  # strict JSON: no NaN tokens
    assert m["temperature_C"] is None and m["device_time_s"] is None
    (s,) = ReplayMagnetometer(path, speed="full").read_available()
    assert np.isnan(s.temperature) and np.isnan(s.device_time)


def test_a_device_unplugged_mid_recording_is_reported_as_a_gap_and_the_file_keeps_what_came(tmp_path):
    import threading

    path = tmp_path / "unplugged.mcap"
    link = str(tmp_path / "port")  # a stable name: the freed pty may soon be another's
    with VirtualSensorDevice(constant_source(np.array([1e-6, 2e-6, 3e-6])), rate_hz=100, link=link) as dev, \
            SerialMagnetometer(link, reconnect_interval=0.05) as mag:
        timer = threading.Timer(0.6, dev.unplug)
        timer.start()
        summary = record(mag, path, duration=2.0, timeout=0.5)
        timer.join()
    assert summary.gaps  # a loaded machine may stall the device once more before the unplug
    start, end = summary.gaps[-1]
    assert end - start > 0.8  # silent from the unplug to the end of the recording
    assert 20 <= summary.samples <= 80  # up to 0.6 s at 100 Hz came before the unplug
    assert len(ReplayMagnetometer(path, speed="full").read_available()) == summary.samples


def test_record_command_exits_non_zero_and_names_the_gap(tmp_path, capsys):
    import threading

    from magsticker.cli import main

    out = tmp_path / "cli.mcap"
    port = str(tmp_path / "port")  # a stable name: the freed pty may soon be another's
    with VirtualSensorDevice(constant_source(np.array([1e-6, 2e-6, 3e-6])), rate_hz=100, link=port) as dev:
        timer = threading.Timer(1.0, dev.unplug)
        timer.start()
        code = main(["record", "--port", port, "--out", str(out), "--duration", "2.5"])
        timer.join()
    err = capsys.readouterr().err
    assert code == 3
    assert "went silent or was unplugged" in err and "s into the recording" in err
    assert main(["record", "--port", port, "--out", str(out), "--duration", "1"]) == 2  # exists: no --force


def test_log_times_are_the_hosts_wall_clock_and_no_empty_pose_channel(tmp_path):
    import time

    path = tmp_path / "wall.mcap"
    with VirtualSensorDevice(constant_source(np.array([1e-6, 2e-6, 3e-6])), rate_hz=100) as dev, \
            SerialMagnetometer(dev.port) as mag:
        before = time.time()
        record(mag, path, duration=0.3)
        after = time.time()
    with open(path, "rb") as f:
        reader = make_reader(f)
        topics = {c.topic for c in reader.get_summary().channels.values()}
        logs = [msg.log_time * 1e-9 for _, _, msg in reader.iter_messages()]
    assert topics == {SAMPLE_TOPIC}  # no arm, no pose channel
    assert logs and before - 0.5 <= min(logs) and max(logs) <= after + 0.5
    got = ReplayMagnetometer(path, speed="full").read_available()
    assert abs(got[0].t - mag.now()) < 5.0  # the samples keep their own (monotonic) clock
