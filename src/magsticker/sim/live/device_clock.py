"""A virtual device's own clock, locked to the host's monotonic clock.

A microcontroller keeps its schedule whatever the host does; a virtual device is a thread
the host's scheduler may starve. :class:`PacedClock` is the device's time on the host's
monotonic timeline: waiting advances it exactly, then sleeps until the host clock has
caught up, so work done a little late is stamped at the time it was due and
:meth:`PacedClock.lag` says how late the thread runs; past ``max_lag`` its present jumps to
the host's, and the device skips (and counts) what it missed instead of bursting it out.

:data:`FIRMWARE_TIME` is a ``time`` module for the firmware run in-process: in a thread
that has :meth:`PacedClock.start`-ed a clock it reads and waits on that clock, elsewhere on
the host's.
"""

from __future__ import annotations

import threading
import time
import types


class PacedClock:
    """Device time, s, on the host's ``time.monotonic`` timeline.

    Args:
        stop: an event that ends every wait at once (:class:`Stopped` is raised).
        max_lag: a wait that ends more than this late, s, jumps the device's present to the
            host's (the board was held back: what it missed is not made up); None: never.
    """

    def __init__(self, stop: threading.Event | None = None, max_lag: float | None = None):
        self._stop = stop or threading.Event()
        self._now = time.monotonic()
        self.max_lag = max_lag
        self.jumps = 0  #: how often the present jumped forward

    def now(self) -> float:
        """The device's present, s (host monotonic time of the work being done)."""
        return self._now

    def lag(self) -> float:
        """How far the host clock is past the device's present, s (0 when on time)."""
        return max(time.monotonic() - self._now, 0.0)

    def sleep(self, dt: float) -> None:
        """Let ``dt`` s of device time pass; wait for the host clock to reach it (no wait
        when the thread already runs late). Raises :class:`Stopped` once stopped."""
        if dt > 0:
            self._now += float(dt)
        wait = self._now - time.monotonic()
        if self.max_lag is not None and -wait > self.max_lag:
            self._now -= wait
            self.jumps += 1
        if (self._stop.wait(wait) if wait > 0 else self._stop.is_set()):
            raise Stopped

    def start(self) -> None:
        """Begin at the host's present, and be the clock :data:`FIRMWARE_TIME` uses in the
        calling thread (the device's)."""
        self._now = time.monotonic()
        _bound.clock = self


class Stopped(Exception):
    """A :class:`PacedClock` was stopped while its device waited."""


_bound = threading.local()


def _clock() -> PacedClock | None:
    return getattr(_bound, "clock", None)


def _monotonic() -> float:
    c = _clock()
    return time.monotonic() if c is None else c.now()


def _monotonic_ns() -> int:
    c = _clock()
    return time.monotonic_ns() if c is None else int(round(c.now() * 1e9))


def _sleep(seconds: float) -> None:
    c = _clock()
    if c is None:
        time.sleep(seconds)
    else:
        c.sleep(seconds)


FIRMWARE_TIME = types.ModuleType("time", "the firmware's clock: a bound PacedClock, else the host's")
FIRMWARE_TIME.monotonic = _monotonic  # type: ignore[attr-defined]
FIRMWARE_TIME.monotonic_ns = _monotonic_ns  # type: ignore[attr-defined]
FIRMWARE_TIME.sleep = _sleep  # type: ignore[attr-defined]
