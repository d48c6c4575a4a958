"""Scan moves and signal checks shared by the localization methods."""

from __future__ import annotations

import math
import time

import numpy as np

from ..robots.base import Arm
from ..sensors.base import Magnetometer
from ..units import UT
from .scan import Scan, record_scan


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
        move_in_steps(arm, a, reposition_speed or speed)
    return record_scan(arm, mag, b, speed=speed, latency=latency)


def move_in_steps(arm: Arm, target, speed: float, max_step: float = 0.05) -> None:
    """Move the pad to ``target`` (3,) m in straight steps of at most ``max_step`` m."""
    p0 = arm.pose().position
    d = np.asarray(target, float) - p0
    n = max(1, int(np.ceil(np.linalg.norm(d) / max_step - 1e-9)))
    for k in range(1, n + 1):
        arm.move_to(p0 + d * k / n, speed=speed)


class Stopwatch:
    """Collects the compute times of a method's fits, one per ``with`` block: ``times``
    by the wall clock, ``cpu_times`` the calling thread's CPU time (s each); on a shared
    machine the wall clock also counts the time a fit waited for a core."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self.cpu_times: list[float] = []

    def __enter__(self) -> Stopwatch:
        self._t = time.perf_counter()
        self._c = time.thread_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.cpu_times.append(time.thread_time() - self._c)
        self.times.append(time.perf_counter() - self._t)


def noise_sd(field: np.ndarray, order: int = 2, floor: float = 0.05 * UT, default: float = 1 * UT):
    """Per-axis white-noise sd of one sample, T: (3,) for (N, 3) samples, a float for (N,).

    From the median absolute deviation of the ``order``-th differences (white noise of sd s
    gives differences of sd s * sqrt(C(2 order, order)): sqrt(2) for the first, sqrt(6) for
    the second), so a step or a stale sample among them does not inflate it as it would the
    plain sd. Second differences (the default) also cancel a steady ramp (a scan); first
    differences suit a still signal. Floored at ``floor``; ``default`` when there are fewer
    than ``order + 3`` samples."""
    x = np.asarray(field, float)
    if len(x) < order + 3:
        return np.full(x.shape[1:], default) if x.ndim > 1 else float(default)
    sd = _mad_sd(np.diff(x, n=order, axis=0), order, floor)
    return sd if x.ndim > 1 else float(sd)


def pooled_noise_sd(fields, order: int = 1, floor: float = 0.05 * UT, default: float = 1 * UT) -> np.ndarray:
    """Per-axis white-noise sd (3,) T of one sample from many short (N_k, 3) recordings
    (still poses), as `noise_sd` but from the differences within each recording only, so
    the steps between them do not count."""
    diffs = [np.diff(np.asarray(f, float), n=order, axis=0) for f in fields if len(f) > order]
    d = np.concatenate(diffs) if diffs else np.zeros((0, 3))
    if len(d) < 3:
        return np.full(3, default)
    return _mad_sd(d, order, floor)


def _mad_sd(d: np.ndarray, order: int, floor: float) -> np.ndarray:
    """The sd of one sample from its ``order``-th differences ``d``, by their median
    absolute deviation."""
    mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0)
    return np.maximum(1.4826 * mad / np.sqrt(math.comb(2 * order, order)), floor)


def detect(scan: Scan, sigma: np.ndarray, window: int = 15, factor: float = 10.0) -> float:
    """Is a sticker in sight? The largest change of the smoothed field along a scan, after
    removing a straight-line trend (the ambient gradient), in units of ``factor`` times
    the smoothed noise: 1 or more means yes. Pure noise stays below 0.8 (tested)."""
    if len(scan) < 2 * window:
        return 0.0
    ker = np.ones(window) / window
    sm = np.stack([np.convolve(scan.field[:, i], ker, mode="valid") for i in range(3)], axis=1)
    x = np.arange(len(sm))
    trend = np.polynomial.polynomial.polyfit(x, sm, 1)
    resid = sm - (trend[0] + np.outer(x, trend[1]))
    span = np.ptp(resid, axis=0)
    return float(np.max(span / (sigma / np.sqrt(window))) / factor)


