"""Minimum-contact detectors on the signal while the gripper closes.

Each detector takes a stream of samples (gripper width m, field (3,) or scalar T, time s)
through ``update(width, field, t) -> ContactEvent | None``, or ``run(widths, fields,
times)`` on a recorded trace; ``reset()`` starts a new closing. A saturated or non-finite
sample raises :class:`~magsticker.errors.SaturationError`.

* :class:`ThresholdDetector`: the authors' code, Bz 13 uT above its running minimum.
* :class:`StepGradientDetector`: the paper's rule on a closing in steps (gradient change).
* :class:`KinkDetector`: ours, a sequential test for a slope change (:mod:`.kink`).
* :class:`SlopeChangeDetector`: our earlier GLR test for a slope change.

How each behaves and why: docs/notes/design-contact.md.
"""

from __future__ import annotations

import abc
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2, norm

from ..errors import ConfigError, SaturationError
from .kink import first_kink, hinge_statistics, kink_threshold, last_hinge_statistics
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


class Detector(abc.ABC):
    """What every detector shares: a sample counter and the update / run loop."""

    channel: Channel
    _i: int

    @abc.abstractmethod
    def _reset(self) -> None:
        """Forget the closing (each detector's own state)."""

    @abc.abstractmethod
    def _update(self, w: float, f, t: float, sat: bool) -> ContactEvent | None:
        """One sample, counted in ``self._i``: the event if it decides."""

    def reset(self) -> None:
        """Start a new closing."""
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


class ThresholdDetector(Detector):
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


class StepGradientDetector(Detector):
    """The paper's step rule on a gripper closing in steps of ``step`` m of width.

    Samples at one width (within ``step / 4``) form a step; its mean signal gives a
    gradient g_k = (mean_k - mean_(k-1)) / (width_(k-1) - width_k), T/m. Once the approach
    is clear (g above 3 sd of a gradient), stop when g_k leaves [g_(k-1) / ratio,
    g_(k-1) * ratio] (a large gradient change) or falls under ``near_zero`` T/m, or
    when the fingers moved less than a quarter step over one (something blocks them).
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
        if abs(w1 - w2) < self.step / 4:  # the fingers hardly moved over a step: something blocks them
            return ContactEvent(i, w, t, f"fingers blocked (moved {abs(w1 - w2) * 1e3:.2f} mm over a "
                                f"{self.step * 1e3:.1f} mm step)", 1.0)
        if abs(w0 - w1) < self.step / 4:
            return None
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


class SlopeChangeDetector(Detector):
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


class KinkDetector(Detector):
    """Ours: a sequential test for a slope change of the signal against gripper closing.

    At every ``stride``-th sample, :func:`~.kink.last_hinge_statistics` tests a slope change
    ``lags`` samples back against the approach polynomial fitted to the whole window, both
    signs, with the chip's noise sd; the detector fires at the first sample where any |z|
    reaches ``threshold``. After an event, ``kink_width`` (m) and ``kink_sign`` (+1: the
    slope against closing rose, -1: it fell) say where and which way.

    Args:
        noise_sd: sd of one sample's channel value, T.
        window: samples per window.
        lags: samples since the kink to test.
        threshold: |z| to fire (default: :func:`~.kink.kink_threshold` of ``false_alarm``
            over ``looks`` samples times the lags).
        false_alarm: per-approach false-alarm probability the default threshold allows.
        looks: samples per approach the default threshold is set for (may count only the
            tested samples when ``stride`` > 1).
        channel: the signal (default Bz).
        sign: +1 (only slope increases fire), -1 (only decreases) or 0 (both); the
            threshold stays the two-sided one. A kink that has aged past the longest lag
            shows later as one of the opposite sign: to find a second kink, test only the
            samples after the first.
        stride: test every ``stride``-th sample only (a kink declared at most ``stride - 1``
            samples later).
        degree: of the approach polynomial (1, 2 or 3; a :class:`~.kink.KinkPlan`'s ``degree``).
    """

    def __init__(self, noise_sd: float, window: int = 600, lags=(100, 200, 300),
                 threshold: float | None = None, false_alarm: float = 1e-4, looks: int = 20000,
                 channel: Channel | None = None, sign: int = 0, stride: int = 1, degree: int = 2):
        if sign not in (-1, 0, 1):
            raise ConfigError(f"KinkDetector.sign must be -1, 0 or +1; got {sign}")
        if not (isinstance(stride, (int, np.integer)) and stride >= 1):
            raise ConfigError(f"KinkDetector.stride must be an integer >= 1; got {stride}")
        if degree not in (1, 2, 3):
            raise ConfigError(f"KinkDetector.degree must be 1, 2 or 3; got {degree}")
        self.sign, self.stride, self.degree = int(sign), int(stride), int(degree)
        if not noise_sd > 0:
            raise ConfigError(f"KinkDetector.noise_sd must be > 0 T; got {noise_sd}")
        self.noise_sd, self.window = float(noise_sd), int(window)
        self.lags = tuple(int(m) for m in lags)
        if min(self.lags) < 3 or self.window <= max(self.lags) + 3:
            raise ConfigError(f"KinkDetector lags must be >= 3 and window > max lag + 3; got "
                              f"{self.lags}, {self.window}")
        self.looks = int(looks)
        self.threshold = (kink_threshold(false_alarm, looks * len(self.lags)) if threshold is None
                          else float(threshold))
        self.channel = channel or Channel.bz()
        self.reset()

    def _reset(self):
        # the last ``window`` widths and values, each written twice (at j and j + window)
        # so that the last ``window`` always form one contiguous slice
        self._buf = np.empty((2, 2 * self.window))
        self._n = 0
        self._w0 = None
        self.statistic = 0.0
        self.kink_width = float("nan")
        self.kink_sign = 0  #: +1: the slope against closing rose at the kink; -1: it fell

    def _event(self, i, w, t, z_row, widths):
        j = int(np.nanargmax(np.abs(z_row)))
        m = self.lags[j]
        self.kink_width = float(widths[-m])
        z = float(z_row[j])
        self.kink_sign = 1 if z > 0 else -1
        return ContactEvent(i, w, t, f"slope change {'down' if z < 0 else 'up'} at about "
                            f"{self.kink_width * 1e3:.2f} mm (z {z:+.1f}, threshold {self.threshold:.1f})",
                            float(1.0 - 2.0 * norm.sf(abs(z))))

    def _update(self, w, f, t, sat):
        x = _value(self.channel, t, f, sat)
        if self._w0 is None:
            self._w0 = w
        j = self._n % self.window
        self._buf[:, j] = self._buf[:, j + self.window] = (w, x)
        self._n += 1
        if self._n < self.window or self._i % self.stride:
            return None
        ws, xs = self._buf[:, j + 1: j + 1 + self.window]
        z = last_hinge_statistics(self._w0 - ws, xs, self.lags, self.noise_sd, degree=self.degree)
        if self.sign:
            z = np.where(np.sign(z) == self.sign, z, 0.0)
        self.statistic = float(np.max(np.abs(z)))
        if self.statistic >= self.threshold:
            return self._event(self._i, w, t, z, ws)
        return None

    def run(self, widths, fields, times, saturated=None) -> ContactEvent | None:
        """The first event on a recorded trace (all windows at once; the same numbers as
        feeding :meth:`update` sample by sample)."""
        self.reset()
        widths, times = np.asarray(widths, float), np.asarray(times, float)
        sat = np.zeros(len(times), bool) if saturated is None else np.asarray(saturated, bool)
        vals = np.array([_value(self.channel, t, f, s) for t, f, s in zip(times, fields, sat)], float)
        if len(vals) < self.window:
            return None
        # the online detector sees windows of its buffer; every full window is one row here
        z = hinge_statistics(widths[0] - widths, vals, self.window, self.lags, self.noise_sd,
                             degree=self.degree)
        if self.sign:
            z = np.where(np.sign(z) == self.sign, z, 0.0)
        i = first_kink(z, self.threshold, self.stride)
        if i is None:
            return None
        self._i = i
        return self._event(i, float(widths[i]), float(times[i]), z[i], widths[: i + 1])
