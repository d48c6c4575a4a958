"""The live world on a pseudo-terminal: the real firmware over the MLX90393 emulator (and the
chip-model fallback) streaming the scene's truth, read by SerialMagnetometer; the
``sim sensor``, ``stream`` and ``record`` commands against it."""

from __future__ import annotations

import os
import pathlib
import select
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from magsticker.cli import main as cli_main
from magsticker.errors import ConfigError, SensorError
from magsticker.robots.pose import Pose
from magsticker.sensors.mlx90393 import MLX90393Settings
from magsticker.sensors.replay import ReplayMagnetometer
from magsticker.sensors.serial import SerialMagnetometer
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.live.emulator import decode_conf
from magsticker.sim.live.firmware_device import make_device
from magsticker.sim.live.world import FixedPose, LiveWorld, ScriptedPath
from magsticker.sim.starts import start_pose
from magsticker.spec.scene import load_scene
from magsticker.units import MM, UT

SRC = Path(__file__).resolve().parents[1] / "src"


@pytest.fixture(scope="module")
def scene():
    return load_scene("paper-disc")


@pytest.fixture(params=["firmware", "model"])
def device(request, scene):
    world = LiveWorld(scene, FixedPose(start_pose(scene)))
    dev = make_device(world, request.param)
    dev.late_limit = 1.0  # field and command tests: no frame skipped however busy the host (test_device_pacing)
    dev.start()
    yield dev
    dev.unplug()
    assert dev.error is None


def read_n(mag, n):
    return [mag.read(timeout=2.0) for _ in range(n)]


def test_fixed_pose_field_matches_truth_within_noise(device, scene):
    world = device.world if hasattr(device, "world") else None
    with SerialMagnetometer(device.port) as mag:
        samples = read_n(mag, 150)
        stats = mag.stats
    assert stats.dropped == 0 and stats.corrupt == 0 and stats.garbage_bytes == 0
    # the truth the sensor was given, from an independent FastWorld on the same scene: the
    # same stickers, chip mounting and arm error (a scene and seed mean one sensor)
    fw = FastWorld(scene)
    pad = start_pose(scene)
    pad_true = Pose(fw.arm_error.to_true(pad.position), fw.arm_error.rotation @ pad.rotation)
    chip = pad_true @ fw.sensor_truth.chip_in_pad
    b = chip.rotation.T @ fw.field_base(chip.position[None], np.array([0.0]))[0] + fw.ambient.hand_field
    expected = fw.sensor_truth.gain_matrix @ b
    f = np.array([s.field for s in samples])
    sd = scene.sensor.settings.noise_sd
    lsb = scene.sensor.settings.lsb
    assert np.linalg.norm(expected) > 100 * UT  # a sticker is there, not just the ambient
    # the mean of 150 samples: noise / sqrt(150), the drift of a few seconds, half an LSB
    tol = 5 * sd / np.sqrt(len(f)) + lsb + 0.05 * UT
    assert np.all(np.abs(f.mean(0) - expected) < tol), (f.mean(0) - expected) / UT
    # the spread is the chip's noise (quantization adds LSB^2/12)
    spread = f.std(0)
    ref = np.sqrt(sd**2 + lsb**2 / 12)
    assert np.all((spread > 0.7 * ref) & (spread < 1.3 * ref)), spread / UT
    if world is None:  # model engine: its samples also carry the logged truth
        return
    # firmware engine: frame seq k is conversion k; the logged evaluation is the field it had
    for s in samples[-5:]:
        ev = world.evaluation(s.seq)
        assert ev is not None and np.all(np.abs(s.field - ev.field) < 6 * sd + lsb)
        # measured before it arrived; a board's delay is a few ms, but on a loaded 2-core host the
        # device thread may fall behind by up to its late_limit (the fixture's 1 s) and catch up
        assert 0 < s.t - ev.t < device.late_limit


def test_firmware_streams_at_the_scene_rate_with_consecutive_seq(scene):
    world = LiveWorld(scene, FixedPose(start_pose(scene)))
    with make_device(world, "firmware") as dev, SerialMagnetometer(dev.port) as mag:
        samples = read_n(mag, 101)
        dropped = mag.stats.dropped
    seqs = [s.seq for s in samples]
    # in order, and every frame the board skipped because the host held its thread back is
    # counted by the host (none when the machine is idle)
    assert np.all(np.diff(seqs) >= 1)
    assert seqs[-1] - seqs[0] + 1 - len(seqs) <= dropped
    dt = np.diff([s.device_time for s in samples])
    # the firmware's own 100 Hz schedule (each start is when its sleep returned). Its loop runs
    # in CPython on a shared machine, so a stall of the host delays a start, and a stall of more
    # than a period skips ahead rather than bursting (the exact schedule, stalls included, is
    # tested on simulated time in test_firmware.py). On the wall clock: the typical period is
    # the scene's, most periods are on time, none is shorter than a conversion (no burst), and
    # the stream is never faster than its schedule.
    assert abs(np.median(dt) - 0.01) < 2e-4, dt
    assert np.mean(np.abs(dt - 0.01) < 1e-3) >= 0.8, dt
    assert np.all(dt > 0.004) and dt.sum() > 100 * 0.01 - 2e-3, dt
    assert dev.error is None


def test_scripted_path_moves_the_field(scene):
    spec = scene.sticker()
    rot = start_pose(scene).rotation
    a = spec.center + np.array([-25 * MM, 0, 8 * MM])
    b = spec.center + np.array([25 * MM, 0, 8 * MM])
    path = ScriptedPath([a, b], rot, speed=0.5)  # 50 mm at 0.5 m/s: 0.1 s per pass
    world = LiveWorld(scene, path)
    with make_device(world, "firmware") as dev, SerialMagnetometer(dev.port) as mag:
        bz = np.array([s.field[2] for s in read_n(mag, 60)])
    assert bz.max() - bz.min() > 120 * UT  # over the sticker and 25 mm beside it


def test_scripted_path_goes_back_and_forth():
    p = ScriptedPath([[0, 0, 0], [0.01, 0, 0]], np.eye(3), speed=0.01, t0=0.0)
    xs = [p.pad_pose(t).position[0] for t in (0.0, 0.5, 1.0, 1.5, 2.0)]
    assert np.allclose(xs, [0, 0.005, 0.01, 0.005, 0.0])
    with pytest.raises(ConfigError, match="speed must be > 0"):
        ScriptedPath([[0, 0, 0]], np.eye(3), speed=0.0)


HOVER = MLX90393Settings(digital_filter=4, oversampling=1, rate_hz=100.0)  # 7.6 ms, quieter


def test_configure_over_the_pty_switches_the_chip_and_its_noise(device, scene):
    """SerialMagnetometer.configure through a real pty, against the real firmware (its
    command reader, the chip driver writing the emulator's registers) and the chip model:
    the hover settings stay at 100 Hz and their noise is 1/sqrt(2) of the default's
    (twice the averaged conversions)."""
    with SerialMagnetometer(device.port) as mag:
        before = read_n(mag, 100)
        assert mag.settings == scene.sensor.settings
        mag.configure(HOVER, timeout=2.0)
        assert mag.settings is HOVER and mag.rate_hz == 100.0
        after = read_n(mag, 101)
        st = mag.stats
    assert st.dropped == 0 and st.corrupt == 0 and st.garbage_bytes == 0
    assert after[0].seq > before[-1].seq
    dt = np.diff([s.device_time for s in after])
    assert abs(np.median(dt) - 0.01) < 2e-4, dt
    ratio = np.mean(np.std([s.field for s in after], 0) / np.std([s.field for s in before], 0))
    assert 0.55 < ratio < 0.87, ratio  # sqrt(18 / 36) = 0.71
    if hasattr(device, "chip"):  # the firmware engine: the emulated chip's own registers
        f = decode_conf(device.chip.registers)
        assert (f["osr"], f["dig_filt"], f["gain_sel"]) == (1, 4, 7)
        assert device.chip.history[-1].settings == replace(HOVER, rate_hz=1e-3)
    assert device.settings == HOVER and device.rate_hz == 100.0


def test_the_firmware_refuses_a_rate_its_loop_cannot_keep(scene):
    """200 Hz is within the chip's 4.15 ms conversion, not within the firmware's conversion
    + 1 ms: the firmware refuses, says why, and streams on unchanged."""
    world = LiveWorld(scene, FixedPose(start_pose(scene)))
    with make_device(world, "firmware") as dev, SerialMagnetometer(dev.port) as mag:
        mag.read(timeout=2.0)
        with pytest.raises(SensorError, match="refused .*200 Hz.*: the rate is faster than one "
                                              "conversion"):
            mag.configure(MLX90393Settings(rate_hz=200.0), timeout=2.0)
        assert mag.settings == scene.sensor.settings and mag.rate_hz == 100.0
        dt = np.diff([s.device_time for s in read_n(mag, 20)])
        assert decode_conf(dev.chip.registers)["osr"] == 0
    assert abs(np.median(dt) - 0.01) < 2e-4 and dev.error is None


def test_unknown_engine_is_refused(scene):
    world = LiveWorld(scene, FixedPose(start_pose(scene)))
    with pytest.raises(ConfigError, match="engine must be one of"):
        make_device(world, "magic")


@pytest.fixture
def firmware_port(scene):
    world = LiveWorld(scene, FixedPose(start_pose(scene)))
    dev = make_device(world, "firmware")
    dev.late_limit = 1.0  # command tests: no frame skipped however busy the host (test_device_pacing)
    with dev:
        yield dev.port
    assert dev.error is None


def test_record_command_writes_mcap_that_replays(firmware_port, tmp_path, capsys):
    out = tmp_path / "rec.mcap"
    assert cli_main(["record", "--port", firmware_port, "--out", str(out), "--duration", "1.0"]) == 0
    printed = capsys.readouterr().out
    assert "samples, dropped 0, corrupt 0" in printed
    written = int(printed.split(": ")[1].split(" samples")[0])
    with ReplayMagnetometer(out, speed="full") as rep:
        n = len(rep)
        samples = [rep.read() for _ in range(n)]
    # every sample the command counted is in the file; the rate itself is the device's, checked
    # in test_firmware_streams_at_the_scene_rate_with_consecutive_seq (a CPU-starved emulated
    # firmware on a loaded 2-core machine streams slower than a board would, then catches up
    # on the frames it owes, up to late_limit = 1 s of them, faster: 131 in 1 s seen)
    assert n == written and 10 <= n <= 200
    seqs = [s.seq for s in samples]
    assert seqs == list(range(seqs[0], seqs[0] + n))
    assert all(np.linalg.norm(s.field) > 100 * UT for s in samples)


def test_stream_command_shows_the_port(firmware_port, capsys):
    assert cli_main(["stream", "--port", firmware_port, "--duration", "0.6"]) == 0
    out = capsys.readouterr().out  # not a terminal: one line per sample after a header
    assert out.startswith("# t_s x_uT y_uT z_uT")
    received = int(out.split("received ")[-1].split(",")[0])
    assert received >= 30


def test_sim_sensor_command_prints_port_first_and_stops_on_ctrl_c(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(SRC))
    proc = subprocess.Popen([sys.executable, "-m", "magsticker.cli", "sim", "sensor", "paper-disc",
                             "--offset-mm", "0", "0", "8"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env, text=True)
    try:
        got = {}
        reader = threading.Thread(target=lambda: got.setdefault("line", proc.stdout.readline()))
        reader.start()
        reader.join(60)
        line = got.get("line", "")
        assert line.startswith("port: "), (line, proc.poll())
        with SerialMagnetometer(line.split(" ", 1)[1].strip()) as mag:
            bz = np.median([s.field[2] for s in read_n(mag, 20)])
        assert bz > 150 * UT  # 8 mm above the disc's centre (about 190 uT)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0  # it stops; how fast is not this test's (a loaded host is slow)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_sim_sensor_stopped_during_its_start_up_exits_cleanly_even_with_sigint_ignored(sig):
    # a background job of a non-interactive shell starts with SIGINT ignored: a stop sent
    # while the sensor is still starting up (before it prints its port) once went unheard
    env = dict(os.environ, PYTHONPATH=str(SRC))
    proc = subprocess.Popen([sys.executable, "-m", "magsticker.cli", "sim", "sensor", "paper-disc"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # until the command has installed its handlers
            status = pathlib.Path(f"/proc/{proc.pid}/status").read_text()
            caught = int(next(ln for ln in status.splitlines() if ln.startswith("SigCgt:")).split()[1], 16)
            if caught >> (sig - 1) & 1:
                break
            time.sleep(0.01)
        # the handler is there before the start-up is done: nothing printed yet
        assert not select.select([proc.stdout], [], [], 0)[0], "the stop handler came only after the start-up"
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=60)
        assert proc.returncode == 0, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_bad_cli_input_exits_non_zero_with_the_reason(capsys):
    assert cli_main(["sim", "sensor", "paper-disc", "--path-mm", "1,2;3"]) == 2
    assert "--path-mm must be two or more 'x,y,z' points" in capsys.readouterr().err
