"""A parallel gripper for the fast simulated world, on the world's `SimClock`.

The fingers follow a commanded width at a commanded speed (both fingers move
symmetrically, half the width change each, like the Franka hand). Whatever sits
between them is a :class:`FingerLoad`: it says at which width the fingers first touch
it and what force it pushes back with as they squeeze further (the world's object and
sticker mechanics). The fingers stop where that force reaches their force cap:
``max_force`` for a plain :meth:`move` (the hand is blocked), the grasp force for
:meth:`grasp`; a grasp ends at the commanded force or at ``force_floor``, whichever is
larger (the Franka hand cannot feel forces below about 20 N).

Time only passes when someone waits on the clock (a blocking move, a magnetometer
read); every query first integrates the fingers and their load up to the clock's now,
so a continuous closing read sample by sample sees the fingers where they are.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from ..clock import SimClock
from ..errors import ConfigError, UnsafeMotionError
from ..robots.base import Gripper
from ..robots.safety import MotionLimits

#: N/m, the two fingers of the hand together, from the motor (whose position is the width
#: the hand reports) to the pads: finger bending, the 3D-printed sensing fingertip, the
#: drive's play. Why it must exist: the paper's own force stand puts its T = 2 mm sticker
#: at 20 N near 1 mm of compression (the damage limit), yet its Figure 3 grasps the
#: glass bottle +1.31 mm wider with the magnetic stop than at 20 N; a rigid bottle cannot
#: give that unless something besides the sticker yields by a few tenths of a millimetre.
#: The value is chosen on one figure only, the key's (+1.03 mm): our sticker alone
#: accounts for +0.62 mm there (a rigid hand, docs/notes/2026-12-16-grasp-fitted-kink-and-long-plan.md), the rest,
#: about 0.4 mm over the ~17 N between the stop and the 20 N grasp, gives 43 N/mm. The
#: glass bottle and the squeeze bottle are then predictions, not fits. On a real hand it
#: is measured by grasping a rigid block at 20 N and at 70 N: the width difference over
#: 50 N. Not modelled: the hand's grasp force overshoot (libfranka issues 111 and 136
#: report 30 to 35 N delivered for 20 to 25 N commanded), which would add to it.
HAND_STIFFNESS = 43e3


def interp_one(x: float, xp, fp):
    """``np.interp(x, xp, fp)`` for one finite number ``x``, in np.interp's own operations on
    plain numbers (``xp`` increasing; ``fp``'s entries numbers, or rows each column of which
    np.interp would give so); None for a non-finite ``x``, which np.interp decides."""
    if not math.isfinite(x):
        return None
    if x >= xp[-1]:
        return fp[-1]
    j = bisect_right(xp, x) - 1
    if j < 0:
        return fp[0]
    if xp[j] == x:
        return fp[j]
    return (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]) * (x - xp[j]) + fp[j]


def interp_history(times: ArrayLike, t_hist: list[float], v_hist: list[float]) -> np.ndarray:
    """``np.interp(times, t_hist, v_hist)`` for a growing history (increasing ``t_hist``),
    reading only its part from the earliest of ``times`` on: the same numbers, in time
    independent of the history's length (a closing read sample by sample would otherwise
    convert the whole history at every sample, quadratic in the closing's length)."""
    times = np.asarray(times, float)
    if times.size == 0 or not len(t_hist):
        return np.interp(times, t_hist, v_hist)
    if times.size == 1:  # one time: on plain numbers
        v = interp_one(float(times.flat[0]), t_hist, v_hist)
        if v is not None and not math.isnan(v):
            return np.full(times.shape, float(v))
    i0 = max(bisect_left(t_hist, float(np.min(times))) - 1, 0)
    return np.interp(times, t_hist[i0:], v_hist[i0:])


class FingerLoad(Protocol):
    """What the fingers squeeze. Widths m, forces N, times s."""

    contact_width: float  #: finger opening at first contact, m

    def trial_force(self, width: float, t: float | None = None) -> float:
        """Force the load would push back with at ``width`` at time ``t`` (None: now), N
        (changes nothing)."""

    def settle(self, width: float, t: float, dt: float) -> float:
        """Advance the load to finger opening ``width`` at time ``t`` after ``dt``; force N."""


class SimGripper(Gripper):
    """The Franka hand in the fast world.

    Args:
        clock: the world's clock.
        load: the object between the fingers (None: nothing, the fingers close freely).
        width: initial opening, m.
        limits: optional ``MotionLimits``; grasp forces pass its ``check_grasp``.
        max_step: longest finger travel per integration step, m.
        force_floor: smallest force the hand can feel, N (its grasps end at or above it).
        stop_latency: time from :meth:`stop` to the fingers standing still, s.
    """

    max_width = 0.08
    max_force = 70.0  #: N, the hand's continuous force: a plain move is blocked here

    def __init__(self, clock: SimClock, load: FingerLoad | None = None, width: float = 0.08,
                 limits: MotionLimits | None = None, max_step: float = 2e-5, force_floor: float = 20.0,
                 stop_latency: float = 0.01):
        if not 0.0 <= width <= self.max_width:
            raise ConfigError(f"SimGripper width must be in [0, {self.max_width * 1e3:.0f}] mm; "
                              f"instead received {width * 1e3:.3f} mm")
        self.clock, self.load, self.limits = clock, load, limits
        self.max_step, self.force_floor, self.stop_latency = float(max_step), float(force_floor), float(stop_latency)
        self._t = clock.now()
        self._w = float(width)
        self._force = 0.0
        self._goal, self._speed, self._cap = self._w, 0.0, self.max_force
        self._blocked = False
        self._grasped = False
        self._window = (0.0, 0.0)
        self.history_t: list[float] = [self._t]
        self.history_w: list[float] = [self._w]
        self.history_f: list[float] = [0.0]

    # -- integration -------------------------------------------------------------------
    @property
    def moving(self) -> bool:
        return not self._blocked and abs(self._goal - self._w) > 1e-12

    def advance(self, t: float) -> None:
        """Integrate fingers and load up to time ``t`` (s)."""
        while self._t < t - 1e-12:
            if self.moving:
                dt = min(t - self._t, self.max_step / max(self._speed, 1e-9))
                reach = self._speed * dt
                step = min(max(self._goal - self._w, -reach), reach)  # np.clip's numbers, on floats
                w_next = self._w + step
                if step < 0 and self._load_force(w_next, trial=True, t=self._t + dt) > self._cap:
                    w_next = self._width_at_cap(w_next, self._t + dt)
                    self._blocked = True
            else:
                dt = min(t - self._t, 0.01)  # standing still: the load only relaxes
                w_next = self._w
            self._t += dt
            self._w = w_next
            self._force = self._load_force(w_next, trial=False, dt=dt)
            self.history_t.append(self._t)
            self.history_w.append(self._w)
            self.history_f.append(self._force)

    def _load_force(self, width: float, trial: bool, dt: float = 0.0, t: float | None = None) -> float:
        if self.load is None:
            return 0.0
        if trial:
            return self.load.trial_force(width, t)
        return self.load.settle(width, self._t, dt)

    def _width_at_cap(self, w_lo: float, t: float) -> float:
        """Width in [w_lo, current] where the load force at time ``t`` reaches the cap (bisection)."""
        hi, lo = self._w, w_lo
        for _ in range(40):
            mid = 0.5 * (hi + lo)
            if self._load_force(mid, trial=True, t=t) > self._cap:
                lo = mid
            else:
                hi = mid
        return hi

    def _run_until_done(self, timeout: float) -> None:
        t_end = self.clock.now() + timeout
        while self.moving and self.clock.now() < t_end:
            remaining = abs(self._goal - self._w) / max(self._speed, 1e-9)
            self.clock.advance_to(min(self.clock.now() + max(remaining, 1e-3), t_end))
            self.advance(self.clock.now())

    def _start(self, width: float, speed: float, cap: float) -> None:
        if not np.isfinite(width) or not np.isfinite(speed) or speed <= 0:
            raise ConfigError(f"gripper width must be finite and speed > 0 m/s; got {width}, {speed}")
        self.advance(self.clock.now())
        self._goal = float(np.clip(width, 0.0, self.max_width))
        self._speed, self._cap, self._blocked = float(speed), float(cap), False
        self._grasped = False

    # -- Gripper -----------------------------------------------------------------------
    def width(self) -> float:
        self.advance(self.clock.now())
        return self._w

    def force(self) -> float:
        """Contact force on the fingers now, N (what the hand's motors push with)."""
        self.advance(self.clock.now())
        return self._force

    def move(self, width: float, speed: float = 0.02) -> bool:
        """Move to ``width`` m at ``speed`` m/s; False if blocked more than 0.1 mm short."""
        self._start(width, speed, self.max_force)
        self._run_until_done(abs(self._goal - self._w) / self._speed + 1.0)
        return abs(self._w - self._goal) < 1e-4

    def move_async(self, width: float, speed: float = 0.02) -> None:
        self._start(width, speed, self.max_force)

    def grasp(self, width: float, speed: float = 0.02, force: float = 20.0,
              epsilon_inner: float = 0.005, epsilon_outer: float = 0.005) -> bool:
        """Close until the contact force reaches ``force`` N (at least ``force_floor``);
        True if the fingers then stand within [width - epsilon_inner, width + epsilon_outer] m."""
        if self.limits is not None:
            self.limits.check_grasp(force)
        elif not (np.isfinite(force) and force > 0):
            raise UnsafeMotionError(f"grasp force {force!r} N is not a positive number")
        cap = max(float(force), self.force_floor)
        self._start(0.0, speed, cap)
        self._run_until_done(self._w / self._speed + 1.0)
        self._window = (width - epsilon_inner, width + epsilon_outer)
        self._grasped = self._blocked and self._window[0] <= self._w <= self._window[1]
        return self._grasped

    def stop(self) -> None:
        """Stop the fingers; they stand still ``stop_latency`` s later."""
        self.advance(self.clock.now())
        if self.moving:
            self.advance(self.clock.now() + self.stop_latency)
            self.clock.advance_to(self._t)
        self._goal = self._w

    def is_grasped(self) -> bool:
        self.advance(self.clock.now())
        return self._grasped and self._window[0] <= self._w <= self._window[1]

    def width_at(self, times: ArrayLike) -> np.ndarray:
        """Finger opening (N,) m at past ``times`` (N,) s, from the integration history."""
        self.advance(float(np.max(times)))
        return interp_history(times, self.history_t, self.history_w)
