"""Faults mid-task: what the estimators do when the hardware fails under them.

Each test injects one fault through the same interfaces a rig uses and checks that the
failure is reported with its reason and that nothing moves toward an estimate.
"""

from __future__ import annotations

import numpy as np
import pytest

from magsticker.errors import SensorError
from magsticker.localize.methods import make
from magsticker.localize.scan import record_scan
from magsticker.robots.base import LinearMotion
from magsticker.sensors.base import Magnetometer, Sample, SensorStats
from magsticker.sim.fast_world import FastWorld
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
