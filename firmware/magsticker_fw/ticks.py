"""A microsecond device clock that never builds an integer above 2**30.

Uses ``time.monotonic_ns`` where the board has it, else ``supervisor.ticks_ms``
(boards without long integers, such as the Trinket M0, have only the latter).
Keeps the u32 device time of the frames as two u16 halves and a 2**28-wrapping
microsecond counter for scheduling.
"""

import time

WRAP = 1 << 28
HALF = 1 << 27
_MS_MASK = (1 << 29) - 1  # supervisor.ticks_ms wraps at 2**29


def diff(a, b):
    """a - b for two wrapping tick values, us."""
    return ((a - b + HALF) & (WRAP - 1)) - HALF


class DeviceClock:
    def __init__(self):
        if hasattr(time, "monotonic_ns"):
            self._raw, self._scale, self._mask = self._ns_to_us, 1, None
        else:
            import supervisor
            self._raw, self._scale, self._mask = supervisor.ticks_ms, 1000, _MS_MASK
        self._last = self._raw()
        self.lo = self.hi = 0   # device time, us, as two u16 halves of a u32
        self.now = 0            # device time, us, modulo 2**28

    @staticmethod
    def _ns_to_us():
        return time.monotonic_ns() // 1000

    def poll(self):
        """Advance to the present; returns ``self.now``."""
        raw = self._raw()
        delta = raw - self._last
        if self._mask is not None:
            delta &= self._mask
        self._last = raw
        delta *= self._scale
        self.now = (self.now + delta) & (WRAP - 1)
        lo = self.lo + (delta & 0xFFFF)
        self.hi = (self.hi + (delta >> 16) + (lo >> 16)) & 0xFFFF
        self.lo = lo & 0xFFFF
        return self.now


def sleep_us(us):
    if us > 0:
        time.sleep(us / 1000000)
