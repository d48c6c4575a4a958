"""Clocks shared by an arm and a magnetometer, so samples pair with poses.

A real setup uses :class:`MonotonicClock` (``time.monotonic``). The simulated
worlds use :class:`SimClock`, a virtual time that advances only when a backend
waits, so a simulated scan runs as fast as the computer allows and gives the
same result for the same seed.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """What a backend needs of a clock."""

    def now(self) -> float:
        """Current time, s."""

    def sleep(self, dt: float) -> None:
        """Let ``dt`` seconds pass."""


class VirtualClock(Clock, Protocol):
    """A clock whose time passes only when asked (:class:`SimClock`, a physics world's time)."""

    def advance_to(self, t: float) -> None:
        """Let time pass until ``t`` s; nothing if it is already later."""


class MonotonicClock:
    """Wall time from ``time.monotonic``."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, dt: float) -> None:
        if dt > 0:
            time.sleep(dt)


class SimClock:
    """Virtual time, s. Advances only through :meth:`sleep` and :meth:`advance_to`."""

    def __init__(self, t0: float = 0.0):
        self._t = float(t0)

    def now(self) -> float:
        return self._t

    def sleep(self, dt: float) -> None:
        if dt > 0:
            self._t += float(dt)

    def advance_to(self, t: float) -> None:
        """Jump to ``t`` s; nothing if it is already later."""
        if t > self._t:
            self._t = float(t)
