"""A simulated MLX90393 stream on a simulated clock.

The chip measures on its own schedule (``rate_hz``); each measurement's true field
comes from a ``measure(times)`` callable that the world provides (the truth, in the
chip frame, at the chip's true pose at those times). Here the chip's own imperfections
apply: gain error, cross-axis sensitivity, noise from the settings, quantization to
counts, visible saturation; and the host stamps each sample when it arrives, after the
conversion time plus a USB latency with jitter.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from ..clock import VirtualClock
from ..errors import SensorError, SensorTimeout
from ..sensors.base import Magnetometer, Sample, SensorStats
from ..sensors.mlx90393 import MLX90393Settings, counts_to_tesla, quantize

#: time the firmware takes to write new settings into the chip's registers over I2C, s
APPLY_TIME = 0.5e-3


class SimulatedMagnetometer(Magnetometer):
    """A fingertip MLX90393 in a simulated world.

    Args:
        clock: the world's clock (shared with the arm).
        settings: chip settings (rate, gain, filters...).
        measure: ``measure(times (N,) s) -> (fields (N, 3) T, temperatures (N,) degC)``,
            the true field in the chip frame at the measurement times.
        rng: random generator for noise and latency jitter.
        gain_matrix: (3, 3) true sensitivity (identity + gain error + cross-axis).
        latency: mean time from the end of a conversion to the host's timestamp, s.
        latency_jitter: sd of that latency, s (USB frames; never reorders samples).
        buffer: samples kept before the oldest unread ones are dropped (and counted).
    """

    settings: MLX90393Settings  # always known here
    stats: SensorStats

    def __init__(self, clock: VirtualClock, settings: MLX90393Settings,
                 measure: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                 rng: np.random.Generator, gain_matrix: ArrayLike | None = None, latency: float = 0.0,
                 latency_jitter: float = 0.0, buffer: int = 100_000, t0: float = 0.0):
        self.clock = clock
        self.settings = settings
        self.rate_hz = settings.rate_hz
        self._measure = measure
        self._rng = rng
        self._gain = np.eye(3) if gain_matrix is None else np.asarray(gain_matrix, float)
        self.latency = latency
        self.latency_jitter = latency_jitter
        self._period = 1.0 / settings.rate_hz
        self._t0 = t0  # the start of measurement self._k_base
        self._k_base = 0
        self._k = 0  # next measurement index to generate
        self._last_arrival = -np.inf
        self._arr: list[float] = []  # arrival times of measurements self._k on, drawn so far
        self._pending: list[Sample] = []
        self._latest: Sample | None = None
        self._buffer = buffer
        self.stats = SensorStats()

    def now(self) -> float:
        return self.clock.now()

    # -- generation -------------------------------------------------------------------
    def _t_meas(self, ks: np.ndarray) -> np.ndarray:
        """Start times of measurements ``ks`` (on the schedule of the current settings)."""
        return self._t0 + (ks - self._k_base) * self._period

    def _arrivals(self, k_hi: int) -> list[float]:
        """Arrival times of measurements self._k .. k_hi (drawn once each, then cached)."""
        have = len(self._arr)
        need = k_hi - self._k + 1 - have
        if need > 0:
            prev = self._arr[-1] if have else self._last_arrival
            ks = np.arange(self._k + have, k_hi + 1)
            jitter = np.abs(self._rng.normal(0.0, self.latency_jitter, len(ks))) if self.latency_jitter \
                else np.zeros(len(ks))
            if need == 1:  # the common case, in the same operations on one number
                t = self._t0 + (int(ks[0]) - self._k_base) * self._period
                a = t + self.settings.conversion_time + self.latency + float(jitter[0])
                self._arr.append(max(a, prev))  # USB never reorders
            else:
                arr = self._t_meas(ks) + self.settings.conversion_time + self.latency + jitter
                self._arr.extend(np.maximum.accumulate(np.maximum(arr, prev)).tolist())  # USB never reorders
        return self._arr[: max(k_hi - self._k + 1, 0)]

    def _generate_until(self, t_now: float) -> None:
        """Make every sample that has arrived by ``t_now``."""
        lead = self.settings.conversion_time + self.latency
        k_hi = self._k_base + math.floor((t_now - lead - self._t0) / self._period + 1e-9)
        if k_hi < self._k:
            return
        arrivals = self._arrivals(k_hi)
        n = bisect_right(arrivals, t_now)
        if n == 0:
            return
        ks = np.arange(self._k, self._k + n)
        arrivals = arrivals[:n]
        t_meas = self._t_meas(ks)
        true, temp = self._measure(t_meas)
        sensed = true @ self._gain.T
        sensed = sensed + self._rng.normal(0.0, 1.0, sensed.shape) * self.settings.noise_sd
        counts, sat = quantize(sensed, self.settings)
        fields = counts_to_tesla(counts, self.settings)
        sat_rows = np.asarray(sat.any(axis=1), bool)
        for i, (t_arr, t_m, temp_i, sat_i) in enumerate(zip(arrivals, t_meas.tolist(), np.asarray(temp, float).tolist(),
                                                             sat_rows.tolist())):
            self._pending.append(Sample(t=t_arr, field=fields[i], temperature=temp_i, saturated=sat_i,
                                        seq=self._k + i, device_time=t_m))
        self.stats.received += n
        self.stats.saturated += int(sat_rows.sum())
        self._latest = self._pending[-1]
        self._last_arrival = float(arrivals[-1])
        self._k += n
        self._arr = self._arr[n:]
        if len(self._pending) > self._buffer:
            over = len(self._pending) - self._buffer
            self.stats.overflowed += over
            del self._pending[:over]

    def _next_arrival(self) -> float:
        return self._arrivals(self._k)[0]

    # -- Magnetometer -----------------------------------------------------------------
    def read(self, timeout: float = 1.0) -> Sample:
        self._generate_until(self.clock.now())
        if not self._pending:
            t_next = self._next_arrival()
            if t_next - self.clock.now() > timeout:
                self.clock.sleep(timeout)
                raise SensorTimeout(f"no sample within {timeout:.3f} s")
            self.clock.advance_to(t_next)
            self._generate_until(t_next)
            if not self._pending:  # pragma: no cover - a rounding guard
                raise SensorError(f"simulated sample due at {t_next:.6f} s did not arrive")
        return self._pending.pop(0)

    def read_available(self) -> list[Sample]:
        self._generate_until(self.clock.now())
        out, self._pending = self._pending, []
        return out

    def latest(self) -> Sample | None:
        self._generate_until(self.clock.now())
        return self._latest

    def configure(self, settings: MLX90393Settings, timeout: float = 1.0) -> None:
        """Switch the chip's settings as the firmware does (docs/protocol.md): the command
        reaches the device after the USB latency, the measurement under way finishes, the
        registers are written (``APPLY_TIME``) and the new schedule starts there. Returns
        once the first sample measured with the new settings has arrived, as
        `SerialMagnetometer` waits for its confirmation; the older samples not yet read are
        discarded (they count as read)."""
        if not isinstance(settings, MLX90393Settings):
            raise SensorError(f"configure needs an MLX90393Settings; instead received {settings!r}")
        now = self.clock.now()
        t_cmd = now + self.latency
        # the last measurement started by the time the command arrives, and its end
        k_last = self._k_base + int(np.floor((t_cmd - self._t0) / self._period + 1e-9))
        t_end = float(self._t_meas(np.array([k_last]))[0]) + self.settings.conversion_time
        t_apply = max(t_cmd, t_end) + APPLY_TIME
        if t_apply + settings.conversion_time + self.latency - now > timeout:
            raise SensorError(f"the new settings would not be confirmed within {timeout:.3f} s; "
                              f"the old ones ({self.settings.describe()}) stay")
        self._generate_until(now)
        self._pending = []
        self._arr = []
        self._k = self._k_base = max(k_last + 1, self._k)
        self._t0 = t_apply
        self.settings = settings
        self.rate_hz = settings.rate_hz
        self._period = 1.0 / settings.rate_hz
        t_first = self._next_arrival()
        self.clock.advance_to(max(t_first, now))
        self._generate_until(self.clock.now())

    def skip_to_now(self) -> None:
        """Forget measurements made before now without computing them (a long idle time)."""
        lead = self.settings.conversion_time + self.latency
        k_now = self._k_base + int(np.floor((self.clock.now() - lead - self._t0) / self._period)) - 2
        if k_now > self._k:
            skip = k_now - self._k
            self._arr = self._arr[skip:]
            self._k = k_now
        self.read_available()
