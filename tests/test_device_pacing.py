"""The virtual sensors keep their own rate whatever the host does: a stalled device thread
skips (and counts) the frames it missed instead of sending them in a burst, and a loaded
machine still gets 100 Hz of device time."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from magsticker.sensors.serial import SerialMagnetometer
from magsticker.sim.live.device_clock import FIRMWARE_TIME, PacedClock, Stopped
from magsticker.sim.live.firmware_device import make_device
from magsticker.sim.live.virtual import LATE_LIMIT, VirtualSensorDevice, constant_source
from magsticker.sim.live.world import FixedPose, LiveWorld
from magsticker.sim.starts import start_pose
from magsticker.spec.scene import load_scene

FIELD = np.array([10e-6, -20e-6, 40e-6])


def test_paced_clock_stamps_work_at_the_time_it_was_due_and_reports_its_lag():
    clock = PacedClock()
    clock.start()
    t0 = clock.now()
    time.sleep(0.05)  # the thread was starved
    assert clock.lag() >= 0.05
    clock.sleep(0.01)  # no wait: it runs late, and its present is where the schedule says
    assert clock.now() == pytest.approx(t0 + 0.01, abs=1e-12)
    clock.sleep(0.05)  # now ahead of the host: waits until the host clock gets there
    assert time.monotonic() >= t0 + 0.06 and clock.lag() < 0.05
    assert FIRMWARE_TIME.monotonic() == clock.now()  # the thread that started it reads it
    seen = []
    threading.Thread(target=lambda: seen.append(FIRMWARE_TIME.monotonic())).start()
    time.sleep(0.05)
    assert seen and seen[0] > clock.now()  # another thread reads the host's clock


def test_a_stopped_paced_clock_ends_the_wait_at_once():
    stop = threading.Event()
    clock = PacedClock(stop)
    clock.start()
    stop.set()
    t = time.monotonic()
    with pytest.raises(Stopped):
        clock.sleep(5.0)
    assert time.monotonic() - t < 1.0


class _StallOnce:
    """The monotonic clock, jumping ``stall`` s ahead once ``after`` s have passed (a thread
    that the host did not run for that long)."""

    def __init__(self, after: float, stall: float):
        self.t0, self.after, self.stall = time.monotonic(), after, stall

    def __call__(self) -> float:
        t = time.monotonic()
        return t + (self.stall if t - self.t0 > self.after else 0.0)


def test_a_stalled_model_device_skips_the_missed_frames_and_counts_them():
    dev = VirtualSensorDevice(constant_source(FIELD), rate_hz=100, clock=_StallOnce(0.2, 0.1))
    with dev, SerialMagnetometer(dev.port) as mag:
        got = [mag.read(timeout=2.0) for _ in range(40)]
        time.sleep(0.05)
        got += mag.read_available()
        seq = np.array([s.seq for s in got])
        t_dev = np.array([s.device_time for s in got])
        jumps = np.diff(seq)
        assert 8 <= jumps.max() - 1 <= 11  # the 100 ms the thread missed (a busy host adds its own)
        assert np.sum(jumps - 1) <= dev.frames_late
        np.testing.assert_allclose(np.diff(t_dev) / jumps, 0.01, atol=1e-6)  # on its grid
        assert mag.stats.dropped >= dev.frames_late  # the host counts the gap


def test_a_stalled_firmware_device_drops_late_frames_and_counts_them(monkeypatch):
    scene = load_scene("paper-disc")
    pose, calls = FixedPose(start_pose(scene)), []

    class Stalling:
        def pad_pose(self, t):
            calls.append(t)
            if len(calls) == 30:
                time.sleep(0.1)  # one field evaluation holds the device's thread for 100 ms
            return pose.pose

    dev = make_device(LiveWorld(scene, Stalling()), "firmware")
    with dev, SerialMagnetometer(dev.port) as mag:
        got = [mag.read(timeout=2.0) for _ in range(50)]
    assert dev.error is None
    assert dev.clock.jumps >= 1
    seq = np.array([s.seq for s in got])
    t_dev = np.array([s.device_time for s in got])
    jumps, dt = np.diff(seq), np.diff(t_dev)
    assert 8 <= jumps.max() - 1 <= 11  # the ticks of the 0.1 s it was held back, skipped
    assert np.sum(jumps - 1) == dev.frames_late  # and counted on both sides
    # the board's own 100 Hz, but for the frame the stall delayed (its seq was already due;
    # the next frame finds the ticks missed): the time and the seq gap agree overall
    assert np.median(dt[jumps == 1]) == pytest.approx(0.01, abs=2e-4)
    assert abs((t_dev[-1] - t_dev[0]) - 0.01 * (seq[-1] - seq[0])) < 0.015 * (1 + np.count_nonzero(jumps > 1))
    assert LATE_LIMIT < 0.1


@pytest.mark.slow  # loads both cores for a few seconds on purpose
@pytest.mark.parametrize("engine", ["firmware", "model"])
def test_on_a_loaded_machine_two_seconds_hold_two_seconds_of_device_time(engine):
    scene = load_scene("paper-disc")
    dev = make_device(LiveWorld(scene, FixedPose(start_pose(scene))), engine)
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        with dev, SerialMagnetometer(dev.port) as mag:
            mag.read(timeout=5.0)
            mag.clear()
            t0, got = time.monotonic(), []
            while time.monotonic() - t0 < 2.0:
                got += mag.read_available()
                time.sleep(0.01)
            dropped = mag.stats.dropped
    finally:
        for p in busy:
            p.kill()
            p.wait()
    seq = np.array([s.seq for s in got])
    t_dev = np.array([s.device_time for s in got])
    span = seq[-1] - seq[0] + 1
    # the device's 100 Hz whatever the host did (each time the firmware skips ahead its grid
    # restarts, up to a tick later), over 2 s of its own time
    assert 190 <= span <= 205
    arrived = got[-1].t - got[0].t  # the host's clock: the device ran neither slow nor in bursts
    assert t_dev[-1] - t_dev[0] > 1.8 and abs((t_dev[-1] - t_dev[0]) - arrived) < 0.1
    assert t_dev[-1] - t_dev[0] == pytest.approx((span - 1) * 0.01, abs=0.1)
    assert len(got) + dropped >= span  # every frame arrived or was counted
    assert len(got) >= 0.8 * span
