"""Scans: move the fingertip while the magnetometer streams, and pair every sample with
the pose at which it was taken.

This module is where the arm and the sensor meet. A real arm and a real sensor
share a monotonic clock; the simulated ones share a virtual clock. Samples are
paired by interpolating the arm's measured pose trace at the sample timestamps,
at the chip's measurement instant: ``Sample.t_measured`` where the backend maps the
device's own clock (the serial backend does), otherwise the arrival time shifted by the
latency the caller believes the sensor has (``latency`` s; 0 if unknown).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SaturationError, SensorError, SensorTimeout
from ..robots.base import Arm, LinearMotion
from ..robots.pose import Pose
from ..sensors.base import Magnetometer, Sample


@dataclass
class Scan:
    """Samples taken along one motion, with the fingertip pose of each.

    Attributes:
        t: (N,) host timestamps, s.
        pad_position: (N, 3) fingertip pad positions at the (latency-corrected) times, m.
        pad_rotation: (3, 3) fingertip orientation during the scan.
        field: (N, 3) chip-frame flux density, T.
        saturated: (N,) bool.
        duration: motion time of the scan, s.
        path_length: distance moved, m.
    """

    t: np.ndarray
    pad_position: np.ndarray
    pad_rotation: np.ndarray
    field: np.ndarray
    saturated: np.ndarray
    duration: float = 0.0
    path_length: float = 0.0
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)
    #: (N,) the chip's measurement times the poses were paired at, s, where the sensor gave
    #: them (a device clock); None otherwise. Arrival stamps repeat when USB delivers frames
    #: in a burst; these do not.
    t_measured: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.t)

    @property
    def bz(self) -> np.ndarray:
        return self.field[:, 2]

    def valid(self) -> Scan:
        """The same scan without saturated samples."""
        ok = ~self.saturated
        return Scan(self.t[ok], self.pad_position[ok], self.pad_rotation, self.field[ok],
                    self.saturated[ok], self.duration, self.path_length, dict(self.meta),
                    None if self.t_measured is None else self.t_measured[ok])


def scan_from_samples(samples: list[Sample], arm: Arm, t0: float, t1: float,
                      rotation: np.ndarray, latency: float = 0.0) -> Scan:
    """Pair ``samples`` with the arm's measured poses between ``t0`` and ``t1``."""
    trace = arm.pose_trace(t0 - 1.0, t1)
    if not samples:
        return Scan(np.zeros(0), np.zeros((0, 3)), rotation, np.zeros((0, 3)), np.zeros(0, bool))
    t = np.array([s.t for s in samples])
    # The chip's measurement instant: from the device's clock where the backend knows it,
    # else the arrival time minus the latency the caller believes.
    t_meas = np.array([s.t_measured for s in samples])
    t_pair = np.where(np.isfinite(t_meas), t_meas, t - latency)
    pos = trace.position_at(t_pair)
    fld = np.stack([s.field for s in samples])
    sat = np.array([s.saturated for s in samples])
    return Scan(t, pos, rotation, fld, sat, t_measured=t_pair if np.all(np.isfinite(t_meas)) else None)


def record_scan(arm: Arm, mag: Magnetometer, target: Pose | np.ndarray, speed: float | None = None,
                latency: float = 0.0, settle: float = 0.0, allow_saturation: bool = False) -> Scan:
    """Move the fingertip to ``target`` in a straight line, recording the field on the way.

    Args:
        arm: the arm.
        mag: the fingertip magnetometer.
        target: goal pose, or a goal position (3,) m keeping the current orientation.
        speed: m/s; the arm's default speed if None.
        latency: believed sensor latency, s, used to pair samples with poses.
        settle: time to wait after the motion before collecting its last samples, s.
        allow_saturation: if False, a saturated sample raises :class:`SaturationError`.
    """
    start = arm.pose()
    if not isinstance(target, Pose):
        target = Pose(np.asarray(target, float), start.rotation)
    speed = arm.default_speed if speed is None else speed
    mag.clear()
    t0 = arm.now()
    arm.move(LinearMotion(target, speed))
    t1 = arm.now()
    # Samples measured during the motion arrive up to `latency` later; wait for them.
    wait = max(settle, latency * 1.5 + 2.0 / max(mag.rate_hz, 1.0))
    samples = []
    deadline = t1 + wait
    samples.extend(mag.read_available())
    while arm.now() < deadline:
        try:
            samples.append(mag.read(timeout=max(deadline - arm.now(), 1e-3)))
        except SensorTimeout:  # the last samples are in: a stream only pauses
            break
    samples = [s for s in samples
               if t0 <= (s.t_measured if np.isfinite(s.t_measured) else s.t - latency) <= t1]
    if not samples and t1 - t0 > 2.0 / max(mag.rate_hz, 1.0):
        raise SensorError(f"the sensor sent no sample during a {t1 - t0:.2f} s scan (silent, or gone?); "
                          f"stats {mag.stats}")
    scan = scan_from_samples(samples, arm, t0, t1, start.rotation, latency)
    scan.duration = t1 - t0
    scan.path_length = float(np.linalg.norm(target.position - start.position))
    scan.meta.update(start=start.position.copy(), end=target.position.copy(), speed=speed)
    if not allow_saturation and scan.saturated.any():
        raise SaturationError(
            f"{int(scan.saturated.sum())} of {len(scan)} samples saturated during a scan to "
            f"{np.round(target.position * 1e3, 2).tolist()} mm: the fingertip is too close to a "
            "sticker for the sensor's gain; back off or lower GAIN_SEL")
    return scan
