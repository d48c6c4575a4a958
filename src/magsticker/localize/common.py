"""Scan moves and signal checks shared by the localization methods."""

from __future__ import annotations

import time

import numpy as np

from ..robots.base import Arm
from ..scan import Scan, record_scan
from ..sensors.base import Magnetometer


def line_scan(arm: Arm, mag: Magnetometer, center, direction, length: float, speed: float,
              latency: float = 0.0, reposition_speed: float | None = None) -> Scan:
    """Move to ``center - direction * length / 2``, then scan to ``center + direction * length / 2``.

    Args:
        center: (3,) pad position at the middle of the scan, m.
        direction: (3,) unit vector of the scan.
        length: m. speed: scan speed, m/s. latency: believed sensor latency, s.
        reposition_speed: speed of the move to the scan's start, m/s (default: ``speed``).
    """
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    c = np.asarray(center, float)
    a, b = c - d * length / 2, c + d * length / 2
    if np.linalg.norm(arm.pose().position - a) > 1e-5:
        arm.move_to(a, speed=reposition_speed or speed)
    return record_scan(arm, mag, b, speed=speed, latency=latency)


def signal_span(scan: Scan) -> float:
    """Largest peak-to-peak change of any field axis along a scan, T."""
    if len(scan) < 2:
        return 0.0
    return float(np.max(np.ptp(scan.field, axis=0)))


class Stopwatch:
    """Collects compute times (s) of a method's fits."""

    def __init__(self):
        self.times: list[float] = []

    def __enter__(self):
        self._t = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.times.append(time.perf_counter() - self._t)
        return False
