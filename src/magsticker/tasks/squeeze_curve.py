"""The pipette's squeeze curve: the signal change against finger travel past the hold.

:func:`measure_squeeze_curve` closes the hand in position steps from the hold and reads the
settled signal at each; :class:`SqueezeCurve` turns a travel into the signal change that
marks it. With the bulb's volume per travel and a drop's volume (catalogue figures), a
drop count becomes a signal target: :func:`aim_volume` is the volume in the middle of the
pushes that let ``n`` whole drops fall, away from both edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..contact.rules import Channel
from ..errors import ConfigError, MagstickerError
from ..robots.base import Gripper
from ..sensors.base import Magnetometer
from .grip import SignalTrace, mean_of, read_n


@dataclass(frozen=True)
class SqueezeCurve:
    """Signal change (T, signed) against finger travel past the hold (m), both (N,) with
    travel increasing from 0; :meth:`change_at` interpolates a smoothed, monotone copy."""

    travel: np.ndarray
    change: np.ndarray

    def __post_init__(self) -> None:
        t, c = np.asarray(self.travel, float), np.asarray(self.change, float)
        if t.ndim != 1 or t.shape != c.shape or len(t) < 3 or np.any(np.diff(t) <= 0) or t[0] != 0.0:
            raise ConfigError(f"SqueezeCurve: travel must rise from 0 with change alongside (>= 3 points); "
                              f"got travel {t.shape}, change {c.shape}")

    @property
    def sign(self) -> float:
        """+1 if the signal rises as the hand closes, else -1."""
        return 1.0 if self.change[-1] > self.change[0] else -1.0

    def change_at(self, travel: float) -> float:
        """The signal change, T, at ``travel`` m past the hold; MagstickerError past the curve's end.
        The points are smoothed over three neighbours and made monotone (noise of one point
        would otherwise make two travels share one signal)."""
        t = np.asarray(self.travel, float)
        if not 0 <= travel <= t[-1]:
            raise MagstickerError(f"a travel of {travel * 1e3:.2f} mm is past the measured squeeze "
                                  f"({t[-1] * 1e3:.2f} mm): the bulb holds less than that size needs")
        s = self.sign * np.asarray(self.change, float)
        smooth = np.r_[s[0], np.convolve(s, np.ones(3) / 3, mode="valid"), s[-1]]
        mono = np.maximum.accumulate(np.r_[0.0, smooth[1:]])
        return float(self.sign * np.interp(travel, t, mono))


def aim_volume(n: int, drop_volume: float, residual: float, first: float = 1.0) -> float:
    """The volume, m^3, to push out of a tip that starts empty for ``n`` >= 1 drops: the first
    falls at a push of ``first`` drop volumes and each next one ``1 - residual`` later
    (``residual`` of a drop stays at the tip after each), so ``n`` fall for pushes between
    ``V (first + (1 - residual)(n - 1))`` and ``V (first + (1 - residual) n)``; this is the middle."""
    if int(n) < 1 or not drop_volume > 0 or not 0 <= residual < 1 or not first > 0:
        raise ConfigError(f"aim_volume: n >= 1, drop_volume > 0 m^3, residual in [0, 1), first > 0; got {n}, "
                          f"{drop_volume}, {residual}, {first}")
    return drop_volume * (first + (1.0 - residual) * (int(n) - 0.5))


def measure_squeeze_curve(gripper: Gripper, mag: Magnetometer, trace: SignalTrace, channel: Channel,
                          max_travel: float, step: float, speed: float, samples: int = 20,
                          discard: int = 2) -> SqueezeCurve:
    """Close from where the hand is in ``step`` m position moves until its width reading has
    travelled ``max_travel`` m (within half a step; a loaded servo falls short of its goal,
    so at most twice the steps), averaging ``samples`` settled samples (after ``discard``)
    at each; the curve against that travel. The hand stays where the last step left it."""
    if not (step > 0 and max_travel >= 2 * step and int(samples) >= 1):
        raise ConfigError(f"measure_squeeze_curve: step > 0 m, max_travel >= 2 steps, samples >= 1; got "
                          f"{step}, {max_travel}, {samples}")
    w0 = gripper.width()
    base = mean_of(read_n(mag, gripper, trace, int(samples)), channel)
    travel, change = [0.0], [0.0]
    k = 0
    while travel[-1] < max_travel - 0.5 * step and k < 2 * max_travel / step:  # the hand lags under load
        k += 1
        gripper.move(w0 - k * step, speed)
        x = mean_of(read_n(mag, gripper, trace, int(discard) + int(samples))[int(discard):], channel)
        tr = w0 - gripper.width()
        if tr > travel[-1] + 0.1 * step:  # the hand moved (a blocked step adds no point)
            travel.append(tr)
            change.append(x - base)
    if len(travel) < 3:
        raise MagstickerError(f"the squeeze curve has {len(travel)} points: the hand did not close past "
                              f"the hold (from {w0 * 1e3:.2f} mm)")
    return SqueezeCurve(np.array(travel), np.array(change))
