"""The device's clock mapped onto the host's: when did the chip really measure?

A sample arrives some milliseconds after the chip measured it (conversion, USB frames,
buffering, the reader thread), and the delay varies. The firmware stamps every frame with
its own clock at the start of the measurement. The delay from that stamp to the arrival
is conversion + transport; its smallest value over a recent window is the fixed part of
it plus the offset between the two clocks. Mapping a device stamp through that running
minimum removes the varying part (the jitter), and subtracting half the known conversion
time puts the stamp at the middle of the conversion, when the field was sensed. What is
left is the smallest transport delay (a fraction of a millisecond on USB). A window of a
couple of seconds follows the slow drift between the two crystals. The pairing errors it
leaves: docs/notes/2026-12-14-live-simulation.md.
"""

from __future__ import annotations

import collections


class DeviceClockMapper:
    """Running-minimum mapping of device time (s) to host time (s).

    Args:
        window: arrivals kept for the minimum (about 2 s at 100 Hz).
    """

    def __init__(self, window: int = 200):
        self._window = window
        self._delays: collections.deque[float] = collections.deque(maxlen=window)
        self._min_q: collections.deque[tuple[int, float]] = collections.deque()  # (index, delay), increasing
        self._n = 0
        self._last_device: float | None = None

    def update(self, device_time: float, arrival: float) -> float:
        """Record one frame; returns the current offset (host minus device), s."""
        if self._last_device is not None and device_time < self._last_device - 1.0:
            self.reset()  # the device restarted: its clock started again
        self._last_device = device_time
        d = arrival - device_time
        i = self._n
        self._n += 1
        q = self._min_q
        while q and q[-1][1] >= d:
            q.pop()
        q.append((i, d))
        while q[0][0] <= i - self._window:
            q.popleft()
        self._delays.append(d)
        return q[0][1]

    @property
    def offset(self) -> float | None:
        """Host minus device time, s, None before the first frame."""
        return self._min_q[0][1] if self._min_q else None

    def measured_at(self, device_time: float, conversion_time: float) -> float:
        """Host time of the middle of a conversion that started at ``device_time``."""
        return device_time + self._min_q[0][1] - 0.5 * conversion_time

    def reset(self) -> None:
        """Forget every arrival (the device restarted)."""
        self._delays.clear()
        self._min_q.clear()
        self._last_device = None
