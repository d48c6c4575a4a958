"""Minimum-contact detectors on the signal while the gripper closes.

Each detector takes a stream of samples (gripper width m, field (3,) or scalar T, time s)
through ``update(width, field, t) -> ContactEvent | None`` and ``run(widths, fields,
times)`` on a recorded trace. Three detectors:

* :class:`ThresholdDetector` - the authors' rule (code): Bz 13 uT above its running minimum.
  It fires on the approach itself, before contact, wherever that rise happens.
* :class:`StepGradientDetector` - the paper's rule: close in 2 mm steps; compare the
  signal gradient (per metre of closing) of each step with the previous one; stop on a
  large change (a hard object compresses the sticker) or a near-zero gradient (a soft
  object deforms instead).
* :class:`SlopeChangeDetector` - ours: a sequential generalized likelihood ratio (GLR)
  test for a *kink* in signal vs width. Before contact the signal follows a smooth
  approach curve (locally quadratic in width); contact changes its slope, up or down,
  at some unknown width. Over a sliding window it compares a quadratic with a quadratic
  plus a hinge at every candidate width, using the sensor noise sd; fires when the best
  hinge explains more than ``threshold`` (chi-square, 1 dof) of variance. It works while
  closing continuously and needs no model of the sticker.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2, norm

from ..errors import ConfigError, SaturationError
from .rules import Channel, RiseAboveMin


def _value(channel: Channel, t: float, field, saturated: bool) -> float:
    if saturated:
        raise SaturationError(f"saturated sample at t = {t:.4f} s while closing: a saturated reading "
                              "is not the field; contact cannot be judged from it")
    x = channel(field)
    if not np.isfinite(x):
        raise SaturationError(f"non-finite sample at t = {t:.4f} s while closing")
    return x


@dataclass(frozen=True)
class ContactEvent:
    """Attributes: index of the sample that decided; width m and t s at it; rule (which
    test fired, in words); confidence in [0, 1] that it is not noise."""

    index: int
    width: float
    t: float
    rule: str
    confidence: float


class _Detector:
    channel: Channel

    def reset(self) -> None:
        self._i = -1
        self._reset()

    def update(self, width: float, field, t: float, saturated: bool = False) -> ContactEvent | None:
        """Take one sample; the contact event if this sample decides it, else None."""
        self._i += 1
        return self._update(float(width), field, float(t), saturated)

    def run(self, widths, fields, times, saturated=None) -> ContactEvent | None:
        """The first contact event on a recorded trace, or None."""
        self.reset()
        sat = np.zeros(len(times), bool) if saturated is None else np.asarray(saturated, bool)
        fields = np.asarray(fields, float)
        for w, f, t, s in zip(widths, fields, times, sat):
            ev = self.update(w, f, t, bool(s))
            if ev is not None:
                return ev
        return None


class ThresholdDetector(_Detector):
    """The authors' rule: contact when the channel rises ``rise`` T above its running minimum."""

    def __init__(self, rise: float = 13e-6, noise_sd: float = 1e-6, channel: Channel | None = None):
        self.channel = channel or Channel.bz()
        self.rule = RiseAboveMin(rise, self.channel)
        self.noise_sd = float(noise_sd)
        self.reset()

    def _reset(self):
        self.rule.reset()

    def _update(self, w, f, t, sat):
        if self.rule.update(t, f, sat):
            z = self.rule.delta / (np.sqrt(2.0) * max(self.noise_sd, 1e-15))
            return ContactEvent(self._i, w, t, self.rule.describe(), float(norm.cdf(z)))
        return None


class StepGradientDetector(_Detector):
    """The paper's step rule on a gripper closing in steps of ``step`` m of width.

    Samples at one width (within ``step / 4``) form a step; its mean signal gives a
    gradient g_k = (mean_k - mean_(k-1)) / (width_(k-1) - width_k), T/m. Once the approach
    is clear (g above 3 sd of a gradient), stop when g_k leaves [g_(k-1) / ratio,
    g_(k-1) * ratio] (a large gradient change) or falls under ``near_zero`` T/m.
    The event is at the step's last sample.
    """

    def __init__(self, noise_sd: float, step: float = 2e-3, ratio: float = 2.0,
                 near_zero: float | None = None, channel: Channel | None = None):
        if not step > 0 or not ratio > 1:
            raise ConfigError(f"step must be > 0 m and ratio > 1; got {step}, {ratio}")
        self.noise_sd, self.step, self.ratio = float(noise_sd), float(step), float(ratio)
        self.near_zero = near_zero
        self.channel = channel or Channel.bz()
        self.reset()

    def _reset(self):
        self._steps = []  # (width, mean, n)
        self._cur = None  # [width, sum, n, t]

    def _gradient_sd(self, n0, n1):
        return self.noise_sd * np.sqrt(1 / n0 + 1 / n1) / self.step

    def _close_step(self):
        w, total, n, t, i = self._cur
        self._steps.append((w, total / n, n))
        if len(self._steps) < 3:
            return None
        (w0, m0, n0), (w1, m1, n1), (w2, m2, n2) = self._steps[-3:]
        g1, g2 = (m1 - m0) / (w0 - w1), (m2 - m1) / (w1 - w2)
        sd = self._gradient_sd(n1, n2)
        if g1 < 3 * sd:
            return None  # approach not clear yet
        near_zero = 2 * sd if self.near_zero is None else self.near_zero
        if abs(g2) < near_zero:
            return ContactEvent(i, w, t, f"near-zero gradient ({g2 * 1e3:.3g} uT/mm)",
                                float(norm.cdf((g1 - abs(g2)) / sd)))
        if g2 > g1 * self.ratio or g2 < g1 / self.ratio:
            return ContactEvent(i, w, t, f"gradient change {g1 * 1e3:.3g} -> {g2 * 1e3:.3g} uT/mm",
                                float(norm.cdf(abs(g2 - g1) / sd)))
        return None

    def end_step(self) -> ContactEvent | None:
        """Close the current step now (its samples are all in); the event if it decides."""
        if self._cur is None:
            return None
        ev = self._close_step()
        self._cur = None
        return ev

    def _update(self, w, f, t, sat):
        x = _value(self.channel, t, f, sat)
        ev = None
        if self._cur is not None and abs(w - self._cur[0]) > self.step / 4:
            ev = self._close_step()
            self._cur = None
        if ev is not None:
            return ev
        if self._cur is None:
            self._cur = [w, 0.0, 0, t, self._i]
        self._cur[1] += x
        self._cur[2] += 1
        self._cur[3], self._cur[4] = t, self._i
        return None


class SlopeChangeDetector(_Detector):
    """GLR test for a kink in signal vs width while the gripper closes continuously.

    Args:
        noise_sd: sd of one sample's channel value, T.
        window: samples in the sliding window.
        min_after: fewest samples after a candidate kink.
        threshold: GLR (variance explained by the hinge / noise variance) to fire;
            the default 30 gives false alarms at under one per 10^4 windows of white noise.
        stride: test every ``stride``-th candidate kink (cost per sample ~ window / stride fits).
    """

    def __init__(self, noise_sd: float, window: int = 80, min_after: int = 8, threshold: float = 30.0,
                 stride: int = 2, channel: Channel | None = None):
        if not noise_sd > 0:
            raise ConfigError(f"SlopeChangeDetector.noise_sd must be > 0 T; got {noise_sd}")
        if window < 2 * min_after + 4:
            raise ConfigError(f"window ({window}) must exceed 2 * min_after + 4 samples")
        self.noise_sd, self.window, self.min_after = float(noise_sd), int(window), int(min_after)
        self.threshold, self.stride = float(threshold), int(stride)
        self.channel = channel or Channel.bz()
        self.reset()

    def _reset(self):
        self._buf = deque(maxlen=self.window)
        self.statistic = 0.0
        self.kink_width = float("nan")

    def _glr(self):
        a = np.array(self._buf)
        w, s = a[:, 0], a[:, 1]
        scale = max(np.ptp(w), 1e-9)
        u = (w - w[-1]) / scale
        base = np.column_stack([np.ones_like(u), u, u**2])
        r0 = s - base @ np.linalg.lstsq(base, s, rcond=None)[0]
        rss0 = r0 @ r0
        best, best_k = 0.0, None
        n = len(s)
        for k in range(self.min_after, n - self.min_after, self.stride):
            hinge = np.maximum(0.0, u[k] - u) if w[0] > w[-1] else np.maximum(0.0, u - u[k])
            x = np.column_stack([base, hinge])
            r1 = s - x @ np.linalg.lstsq(x, s, rcond=None)[0]
            g = (rss0 - r1 @ r1) / self.noise_sd**2
            if g > best:
                best, best_k = g, k
        return best, best_k, w

    def _update(self, w, f, t, sat):
        x = _value(self.channel, t, f, sat)
        self._buf.append((w, x, t, self._i))
        if len(self._buf) < self.window:
            return None
        g, k, widths = self._glr()
        self.statistic = g
        if g >= self.threshold and k is not None:
            self.kink_width = float(widths[k])
            return ContactEvent(self._i, w, t, f"slope change at {self.kink_width * 1e3:.2f} mm "
                                f"(GLR {g:.0f})", float(chi2.cdf(g, 1)))
        return None
