"""Faults mid-task: what the estimators do when the hardware fails under them.

Each test injects one fault through the same interfaces a rig uses and checks that the
failure is reported with its reason and that nothing moves toward an estimate.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np
import pytest

from magsticker.errors import SensorError
from magsticker.localize.methods import make
from magsticker.localize.scan import record_scan
from magsticker.robots.base import LinearMotion
from magsticker.sensors.base import Magnetometer, Sample, SensorStats
from magsticker.sensors.recording import FLUSH_PERIOD, SAMPLE_TOPIC, Recorder, RecordingError, record
from magsticker.sensors.replay import ReplayMagnetometer
from magsticker.sensors.serial import SerialMagnetometer
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.live.virtual import VirtualSensorDevice, constant_source
from magsticker.sim.trials import run_trial
from magsticker.spec.scene import load_scene
from magsticker.spec.sticker import user_view
from magsticker.units import MM

SCENE = load_scene("paper-disc")


class DyingMagnetometer(Magnetometer):
    """A magnetometer that delivers ``samples`` samples, then fails as an unplugged one does:
    what was buffered comes out, every later read raises SensorError (a test double; the
    real serial path's loss is tested with a pty in test_replay and test_serial_mag)."""

    def __init__(self, inner: Magnetometer, samples: int):
        self.inner, self.left = inner, samples
        self.rate_hz, self.settings = inner.rate_hz, inner.settings

    @property
    def stats(self) -> SensorStats:
        return self.inner.stats

    def _gone(self) -> SensorError:
        return SensorError("magnetometer port '/dev/ttyACM0' failed: device reports readiness to read "
                           "but returned no data (unplugged?)")

    def read(self, timeout: float = 1.0) -> Sample:
        if self.left <= 0:
            raise self._gone()
        self.left -= 1
        return self.inner.read(timeout)

    def read_available(self) -> list[Sample]:
        if self.left <= 0:
            raise self._gone()
        got = self.inner.read_available()[: self.left]
        self.left -= len(got)
        return got

    def clear(self) -> None:
        self.inner.clear()

    def latest(self):
        return self.inner.latest()

    def now(self) -> float:
        return self.inner.now()


class WatchedArm:
    """Records every commanded target of the arm it wraps."""

    def __init__(self, arm):
        self.arm, self.targets = arm, []

    def move(self, motion: LinearMotion, asynchronous: bool = False):
        self.targets.append(motion.target.position.copy())
        return self.arm.move(motion, asynchronous)

    def __getattr__(self, name):
        return getattr(self.arm, name)


def test_a_sensor_unplugged_mid_scan_fails_the_scan_instead_of_shortening_it():
    w = FastWorld.at_start(SCENE, trial_seed=1)
    mag = DyingMagnetometer(w.magnetometer, samples=50)
    target = w.arm.pose().position + np.array([0.02, 0.0, 0.0])
    with pytest.raises(SensorError, match="unplugged"):
        record_scan(w.arm, mag, target, speed=0.02)


@pytest.mark.parametrize("method", ["model", "gauss-2d"])
def test_a_localization_whose_sensor_dies_fails_with_the_reason_and_never_moves_to_an_estimate(method):
    w = FastWorld.at_start(SCENE, trial_seed=2)
    arm = WatchedArm(w.arm)
    start = w.arm.pose().position.copy()
    mag = DyingMagnetometer(w.magnetometer, samples=300)
    with pytest.raises(SensorError, match="unplugged"):
        make(method).localize(arm, mag, user_view(SCENE.sticker()))
    # every commanded target was part of the scan plan, none the sticker's estimated face
    face = SCENE.sticker().center
    assert arm.targets and all(np.linalg.norm(t - face) > 5 * MM for t in arm.targets), start


def test_the_trial_harness_reports_a_dead_sensor_as_failed_with_its_reason(monkeypatch):
    import magsticker.sim.trials as trials

    real = trials.FastWorld

    class DyingWorld(real):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            self.magnetometer = DyingMagnetometer(self.magnetometer, samples=300)

    monkeypatch.setattr(trials, "FastWorld", DyingWorld)
    d = run_trial(SCENE, make("model"), np.array([5 * MM, 5 * MM, 10 * MM]), trial_seed=3)
    assert d["status"] == "failed" and "SensorError" in d["reason"] and "unplugged" in d["reason"]
    assert all(v is None for v in d["estimate_mm"])


def test_a_silent_sensor_makes_a_scan_fail_not_come_back_empty():
    w = FastWorld.at_start(SCENE, trial_seed=4)

    class Silent(DyingMagnetometer):
        def read(self, timeout: float = 1.0) -> Sample:
            from magsticker.errors import SensorTimeout

            raise SensorTimeout(f"no sample within {timeout:g} s")

        def read_available(self) -> list[Sample]:
            return []

    target = w.arm.pose().position + np.array([0.02, 0.0, 0.0])
    with pytest.raises(SensorError, match="no sample during a"):
        record_scan(w.arm, Silent(w.magnetometer, samples=0), target, speed=0.02)


# -- the recorder: a full disk, a kill --------------------------------------------------

RECORD_FIELD = np.array([1e-6, 2e-6, 3e-6])


def _recorded_so_far(path) -> list[int]:
    """The seq of every sample a streaming MCAP reader gets from a file cut short (no
    summary, perhaps a partial chunk at its end), up to where the file stops making sense."""
    import json

    from mcap.reader import NonSeekingReader

    seqs: list[int] = []
    with open(path, "rb") as f:
        try:
            for _, channel, msg in NonSeekingReader(f).iter_messages(log_time_order=False):
                if channel.topic == SAMPLE_TOPIC:
                    seqs.append(json.loads(msg.data)["seq"])
        except Exception:  # the file ends inside a record: everything before it was read
            pass
    return seqs


def _record_command(port: str, out, duration: float, preexec=None):
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-m", "magsticker", "record", "--port", port, "--out", str(out),
                             "--duration", f"{duration:g}"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=preexec)


def test_a_full_disk_refuses_the_recording_before_it_reads_a_sample():
    with VirtualSensorDevice(constant_source(RECORD_FIELD), rate_hz=100) as dev, \
            SerialMagnetometer(dev.port) as mag:
        with pytest.raises(RecordingError, match="No space left on device") as got:
            record(mag, "/dev/full", duration=1.0)
        assert got.value.saved == 0 and got.value.lost == 0 and "/dev/full" in str(got.value)


def test_the_record_command_exits_4_on_a_full_disk(capsys):
    from magsticker.cli import main

    with VirtualSensorDevice(constant_source(RECORD_FIELD), rate_hz=100) as dev:
        code = main(["record", "--port", dev.port, "--out", "/dev/full", "--force", "--duration", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 4 and len(err) == 1 and "No space left on device" in err[0] and "0 lost" in err[0]


@pytest.mark.slow
def test_a_file_that_stops_growing_mid_recording_keeps_every_sample_it_counts_as_saved(tmp_path):
    import re
    import resource
    import signal

    limit = 24_000  # bytes: the file cannot grow past this, as on a full disk

    def small_disk():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails (EFBIG) instead of killing
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    out, link = tmp_path / "full.mcap", str(tmp_path / "port")
    with VirtualSensorDevice(constant_source(RECORD_FIELD), rate_hz=200, link=link):
        proc = _record_command(link, out, 60.0, preexec=small_disk)
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 4, err
    m = re.search(r"(\d+) samples saved, (\d+) lost", err)
    assert m and "File too large" in err, err
    saved, lost = int(m[1]), int(m[2])
    seqs = _recorded_so_far(out)
    assert saved > 100 and lost > 0
    assert len(seqs) == saved and seqs == list(range(seqs[0], seqs[0] + saved))


@pytest.mark.slow
def test_a_recorder_killed_outright_leaves_every_sample_up_to_its_last_chunk(tmp_path):
    import json
    import signal
    import time

    out, link = tmp_path / "killed.mcap", str(tmp_path / "port")
    with VirtualSensorDevice(constant_source(RECORD_FIELD), rate_hz=100, link=link):
        proc = _record_command(link, out, 60.0)
        deadline = time.monotonic() + 30
        while not (out.exists() and _recorded_so_far(out)) and time.monotonic() < deadline:  # a chunk is out
            time.sleep(0.1)
        time.sleep(2.5)
        killed_at = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    seqs = _recorded_so_far(out)
    assert len(seqs) > 200 and seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    from mcap.reader import NonSeekingReader

    with open(out, "rb") as f:
        last_t = 0.0
        with contextlib.suppress(Exception):
            for _, channel, msg in NonSeekingReader(f).iter_messages(log_time_order=False):
                if channel.topic == SAMPLE_TOPIC:
                    last_t = json.loads(msg.data)["t"]
    # the samples' clock is the host's monotonic clock: at most FLUSH_PERIOD (and one batch,
    # and the loaded machine's scheduling) before the kill is lost
    assert killed_at - last_t < FLUSH_PERIOD + 1.0
    assert [s.seq for s in ReplayMagnetometer(out, speed="full").read_available()] == seqs


def test_a_recording_cut_short_replays_up_to_its_last_complete_chunk(tmp_path):
    import shutil

    path, cut, torn = tmp_path / "whole.mcap", tmp_path / "cut.mcap", tmp_path / "torn.mcap"
    rec = Recorder(path, flush_period=0.0)  # a chunk per sample
    for k in range(40):
        rec.write_sample(Sample(t=1.0 + 0.01 * k, field=RECORD_FIELD, seq=k))
    shutil.copy(path, cut)  # what a kill leaves: no summary, no footer
    rec.close()
    assert [s.seq for s in ReplayMagnetometer(cut, speed="full").read_available()] == list(range(40))
    data = cut.read_bytes()
    counts = set()
    for end in range(len(data) - 600, len(data), 7):  # the last chunks torn anywhere
        torn.write_bytes(data[:end])
        seqs = [s.seq for s in ReplayMagnetometer(torn, speed="full").read_available()]
        assert seqs == list(range(len(seqs))) and len(seqs) >= 36
        counts.add(len(seqs))
    assert max(counts) == 40 and min(counts) < 40


# -- a sensor that stalls while the hand closes -------------------------------------------

class WallClock:
    """The host's monotonic clock, for a simulated hand that closes in real time."""

    def now(self) -> float:
        return time.monotonic()

    def advance_to(self, t: float) -> None:
        time.sleep(max(0.0, t - time.monotonic()))


@pytest.mark.parametrize("detector", ["slope", "step"])
def test_a_sensor_that_stalls_while_the_hand_closes_stops_the_fingers_and_says_so(detector):
    import threading

    from magsticker.contact.minimum_contact import MinimumContactConfig, minimum_contact_grasp
    from magsticker.errors import SensorTimeout
    from magsticker.sim.gripper import SimGripper

    hand = SimGripper(WallClock(), width=0.05)
    cfg = MinimumContactConfig(detector=detector, start_width=0.05, min_width=0.01, noise_sd=0.5e-6)
    with VirtualSensorDevice(constant_source(RECORD_FIELD), rate_hz=100) as dev, \
            SerialMagnetometer(dev.port) as mag:
        stall = threading.Timer(0.3, dev.stop_writing)  # the firmware stops sending; the port stays
        stall.start()
        t0 = time.monotonic()
        with pytest.raises(SensorTimeout, match="the fingers were stopped at") as got:
            minimum_contact_grasp(hand, mag, expected_width=0.02, config=cfg)
        waited = time.monotonic() - t0
        stall.join()
    stopped = hand.width()
    time.sleep(0.3)
    assert hand.width() == pytest.approx(stopped, abs=1e-7)  # not closed further
    assert not hand.is_grasped()  # no fallback force grasp on a blind sensor
    assert f"{stopped * 1e3:.2f} mm" in str(got.value)
    # stopped soon after the stall: far from the 24 mm where the approach would have ended
    assert stopped > 0.04
    if detector == "slope":  # a continuous closing: at its speed, for no longer than it ran
        assert 0.05 - stopped <= cfg.speed * waited + 1e-6


# -- franky raises in the middle of a move (franky-sim) -------------------------------------

CARTESIAN_REFLEX = 7  # its place among libfranka's 41 error flags


class RobotSide:
    """Makes franky-sim's robot server fail the running motion as a real controller does
    (franky-sim simulates no errors of its own): ``reflex`` answers the Move command with
    ``ReflexAborted`` and reports the Reflex mode and the error flag in the state it streams;
    ``drop`` closes the connection. Either fires ``after`` simulated seconds into a motion."""

    def __init__(self, sim, fault: str, after: float = 0.3):
        self.rs, self.fault, self.after_steps = sim._server.robot_servers[0], fault, int(after * 1e3)
        self.steps, self.fired = 0, False
        sim.simulator.register_pre_step_callback(self._step)

    def _step(self, _sim) -> None:
        rs = self.rs
        if self.fired or not rs.current_motion_id:
            return
        self.steps += 1
        if self.steps < self.after_steps:
            return
        self.fired = True
        if self.fault == "drop":
            rs.reset_state()
            return
        from franky_sim.franka_robot_protocol import MoveStatus, RobotCommand, RobotMode
        from franky_sim.franka_server import BaseCommand

        flags = tuple(k == CARTESIAN_REFLEX for k in range(41))
        rs._get_state_bytes = lambda: rs.robot_state.replace(
            errors=flags, reflex_reason=flags, robot_mode=RobotMode.kReflex).pack_state()
        BaseCommand.send_response(rs._tcp_socket, RobotCommand.kMove, rs.current_motion_id,
                                  MoveStatus.kReflexAborted)
        rs.stop_motion(send_preemption_signal=False)
        rs.reset_current_motion_id()

    def clear(self) -> None:
        """The controller's error recovery: the flags and the mode are cleared."""
        self.rs.__dict__.pop("_get_state_bytes", None)


def _still(arm, seconds: float = 0.3) -> float:
    """How far the pad moved over ``seconds`` s, m."""
    p = arm.pose().position
    time.sleep(seconds)
    return float(np.linalg.norm(arm.pose().position - p))


@pytest.mark.slow
def test_a_reflex_mid_move_surfaces_the_arm_state_and_nothing_moves_after_it():
    pytest.importorskip("franky_sim")
    from magsticker.robots.base import ArmFault
    from magsticker.robots.franky_arm import FrankyArm, FrankyGripper
    from magsticker.sim.live.franky_server import start_franky_sim
    from magsticker.tasks.grip import move_in_segments

    with start_franky_sim() as sim:
        side = RobotSide(sim, "reflex")
        with FrankyArm(sim.host) as arm, FrankyGripper(sim.host, arm=arm) as hand:
            hand.move(0.03, 0.05)
            time.sleep(1.0)  # franky-sim's fingers settle after the move returns
            width, start = hand.width(), arm.pose().position
            with pytest.raises(ArmFault, match="cartesian_reflex") as got:
                move_in_segments(arm, start + [0.0, 0.0, -0.04], speed=0.02)
            state = got.value.state
            assert state.mode == "Reflex" and "cartesian_reflex" in state.errors
            here = arm.pose().position
            assert 2 * MM < start[2] - here[2] < 30 * MM  # it stopped part way
            assert np.linalg.norm(state.pose.position - here) < 1 * MM and _still(arm) < 0.05 * MM
            with pytest.raises(ArmFault, match="no motion until recover"):
                arm.move_to(start)
            with pytest.raises(ArmFault, match="stays as it is"):
                hand.grasp(0.01, 0.02, 20.0)
            # (franky-sim's fingers creep toward their last target by about 0.1 mm; a grasp would be 20 mm)
            assert _still(arm) < 0.05 * MM and hand.width() == pytest.approx(width, abs=0.5 * MM)
            side.clear()
            assert arm.recover() and arm.fault is None
            arm.move_to(start)  # recovered: it moves again
            assert np.linalg.norm(arm.pose().position - start) < 1 * MM


@pytest.mark.slow
def test_a_connection_lost_mid_move_surfaces_the_last_pose_and_refuses_motion():
    pytest.importorskip("franky_sim")
    from magsticker.robots.base import ArmFault
    from magsticker.robots.franky_arm import FrankyArm
    from magsticker.sim.live.franky_server import start_franky_sim

    with start_franky_sim() as sim:
        RobotSide(sim, "drop")
        arm = FrankyArm(sim.host)
        arm.connect()
        start = arm.pose().position
        try:
            with pytest.raises(ArmFault, match="NetworkException") as got:
                arm.move_to(start + [0.0, 0.0, -0.04], speed=0.02)
            state = got.value.state
            assert state.mode == "unknown" and state.pose is not None
            assert 2 * MM < start[2] - state.pose.position[2] < 30 * MM
            with pytest.raises(ArmFault, match="no motion until recover"):
                arm.move_to(start)
        finally:
            arm.disconnect()


@pytest.mark.slow
def test_a_reflex_while_the_arm_leads_a_closing_stops_the_fingers_there():
    """franky-sim's arm; the hand is the simulated one on the wall clock (franky-sim's hand
    closes at its own pace whatever the speed asked, and leaves a stopped move unanswered)."""
    pytest.importorskip("franky_sim")
    from magsticker.contact.minimum_contact import MinimumContactConfig, minimum_contact_grasp
    from magsticker.robots.base import ArmFault
    from magsticker.robots.franky_arm import FrankyArm
    from magsticker.sim.gripper import SimGripper
    from magsticker.sim.live.franky_server import start_franky_sim

    cfg = MinimumContactConfig(start_width=0.05, min_width=0.01, noise_sd=0.5e-6, lead=True)
    hand = SimGripper(WallClock(), width=0.05)
    with start_franky_sim() as sim, \
            VirtualSensorDevice(constant_source(RECORD_FIELD), rate_hz=100) as dev, \
            SerialMagnetometer(dev.port) as mag, FrankyArm(sim.host) as arm:
        arm.move_to(arm.pose().position + [0.0, 0.0, 0.03], speed=0.03)  # room below for the lead
        RobotSide(sim, "reflex", after=0.3)
        t0 = time.monotonic()
        with pytest.raises(ArmFault, match="the arm leading the closing failed") as got:
            minimum_contact_grasp(hand, mag, expected_width=0.02, config=cfg, arm=arm)
        waited = time.monotonic() - t0
        assert "cartesian_reflex" in got.value.state.errors and "fingers were stopped at" in str(got.value)
        stopped = hand.width()
        assert _still(arm) < 0.05 * MM and hand.width() == pytest.approx(stopped, abs=1e-7)
        assert 0.05 - stopped <= cfg.speed * waited + 1e-6 and stopped > 0.03  # not closed on
