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
* :class:`KinkDetector` - ours, the default: the same kink test done at a few lags
  from running sums (O(N)), threshold from the noise model for a per-approach
  false-alarm rate; fast enough for slow closings with thousands of samples.
* :class:`SlopeChangeDetector` - the earlier version of ours: a sequential generalized likelihood ratio (GLR)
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
        if abs(w1 - w2) < 1e-6:  # the fingers did not move over a step: something blocks them
            return ContactEvent(i, w, t, "fingers blocked (no width change over a step)", 1.0)
        if abs(w0 - w1) < 1e-6:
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


def _window_sums(x, window: int) -> np.ndarray:
    """Sum of ``x`` over the last ``window`` samples ending at each index (NaN before full)."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    out = np.full(len(x), np.nan)
    if len(x) >= window:
        out[window - 1:] = c[window:] - c[:-window]
    return out


def hinge_statistics(closing, signal, window: int, lags, noise_sd: float, degree: int = 2) -> np.ndarray:
    """Signed z statistics of a slope change ("hinge") in signal vs closing distance.

    For each sample ``i`` and each lag ``m`` in ``lags``: over the last ``window``
    samples (ending at ``i``) the signal is modelled as a quadratic in the closing
    distance (the free approach, its coefficients unknown) plus, from sample
    ``k = i - m + 1`` on, a ramp ``a * (closing - closing[k])`` (a slope change at
    ``k``). Returns ``z = a_hat / sd(a_hat)`` with the quadratic profiled out, using
    the white-noise sd ``noise_sd``: under pure noise on a quadratic approach each z is
    exactly N(0, 1); a slope change ``a`` gives a mean of ``a * sqrt(D) / noise_sd``
    (``D`` = the ramp's squared norm orthogonal to the quadratic).

    All windows are done at once from cumulative sums (O(N) per lag), so the same
    function serves a recorded trace and the online detector (its buffer).

    Args:
        closing: (N,) closing distance, increasing with time (e.g. start width - width), any unit.
        signal: (N,) channel values, same unit as ``noise_sd``.
        window: samples per window (> max lag + 3).
        lags: samples since the hypothesized kink (each >= 3).
        noise_sd: sd of one sample.
        degree: of the polynomial approach profiled out (2: the quadratic above; 1: a
            straight line, for a short stretch known to be straight, e.g. a pushed object;
            3: a cubic, for a window long enough that the approach's curvature changes).

    Returns (N, len(lags)) z, NaN where the window is not full yet.
    """
    u = np.asarray(closing, float)
    s = np.asarray(signal, float)
    lags = [int(m) for m in lags]
    if u.shape != s.shape or u.ndim != 1:
        raise ConfigError("closing and signal must be equal-length 1-D arrays")
    if min(lags) < 3 or window <= max(lags) + 3:
        raise ConfigError(f"lags must be >= 3 and window ({window}) > max lag + 3; got lags {lags}")
    if not noise_sd > 0:
        raise ConfigError(f"noise_sd must be > 0; got {noise_sd}")
    n = len(u)
    out = np.full((n, len(lags)), np.nan)
    if n < window:
        return out
    # centre and scale for conditioning (the statistic is invariant to both)
    scale = max(np.ptp(u[-window:]), 1e-12)
    u = (u - u.mean()) / scale
    s = (s - s.mean()) / noise_sd
    if degree not in (1, 2, 3):
        raise ConfigError(f"degree must be 1, 2 or 3; got {degree}")
    k = degree + 1
    up = [u**p for p in range(2 * degree + 1)]
    S = [_window_sums(x, window) for x in up]  # S_p, p = 0..2 degree
    T = [_window_sums(s * up[p], window) for p in range(k)]
    rows = slice(window - 1, n)
    A = np.empty((n - window + 1, k, k))
    for a in range(k):
        for b in range(k):
            A[:, a, b] = S[a + b][rows]
    e0 = np.stack([T[p][rows] for p in range(k)], axis=1)
    A_inv_e0 = np.linalg.solve(A, e0[..., None])[..., 0]
    uk_all = u
    for j, m in enumerate(lags):
        P = [_window_sums(u**p, m) for p in range(k + 1)]  # sub-window sums, p = 0..degree + 1
        Q = [_window_sums(s * up[p], m) for p in range(2)]
        uk = np.full(n, np.nan)
        uk[m - 1:] = uk_all[: n - m + 1]  # closing at the kink sample k = i - m + 1
        uk, P = uk[rows], [p[rows] for p in P]
        Q = [q[rows] for q in Q]
        c = np.stack([P[p + 1] - uk * P[p] for p in range(k)], axis=1)
        d = P[2] - 2 * uk * P[1] + uk**2 * P[0]
        f = Q[1] - uk * Q[0]
        A_inv_c = np.linalg.solve(A, c[..., None])[..., 0]
        num = f - np.einsum("ij,ij->i", c, A_inv_e0)
        den = d - np.einsum("ij,ij->i", c, A_inv_c)
        out[rows, j] = num / np.sqrt(np.maximum(den, 1e-300))
    return out


def hinge_fit(closing, signal, degree: int = 2, step: int = 1, edge: int = 8) -> tuple[float, float, float]:
    """Least-squares position of one slope change in ``signal`` against ``closing``: a
    polynomial of ``degree`` plus a ramp ``a * (closing - c)`` from ``c`` on, with ``c``
    tried at every ``step``-th sample (keeping ``edge`` samples on each side); the ``c``
    with the least residual (the maximum-likelihood change point under white noise).

    Used to place a kink that a hinge test has declared at one of a few coarse lags (its
    position then known only to the lag spacing, ~0.1 mm). Returns (c, the fitted signal at
    ``c``, the slope change ``a``), in the units of the inputs."""
    u = np.asarray(closing, float)
    s = np.asarray(signal, float)
    if u.shape != s.shape or u.ndim != 1:
        raise ConfigError("closing and signal must be equal-length 1-D arrays")
    if degree not in (1, 2, 3) or step < 1 or edge < degree + 2:
        raise ConfigError(f"hinge_fit needs degree 1 to 3, step >= 1, edge >= degree + 2; got "
                          f"{degree}, {step}, {edge}")
    if len(u) < 2 * edge + 1:
        raise ConfigError(f"hinge_fit needs at least {2 * edge + 1} samples; got {len(u)}")
    u0, sc = u.mean(), max(np.ptp(u), 1e-300)
    x = (u - u0) / sc
    base = np.column_stack([x**p for p in range(degree + 1)])
    best = (np.inf, 0.0, 0.0, 0.0)
    for k in range(edge, len(u) - edge, step):
        ramp = np.maximum(x - x[k], 0.0)
        X = np.column_stack([base, ramp])
        b, *_ = np.linalg.lstsq(X, s, rcond=None)
        rss = float(np.sum((s - X @ b) ** 2))
        if rss < best[0]:
            best = (rss, float(u[k]), float(base[k] @ b[:-1]), float(b[-1] / sc))
    return best[1], best[2], best[3]


@dataclass(frozen=True)
class KinkPlan:
    """The KinkDetector's window and lags as closing distances, m (converted to samples for a
    closing speed m/s and sample rate Hz), and the degree of the approach polynomial: by
    default 1.5 mm of window, a quadratic, kinks 0.1 to 0.25 mm back (:data:`LONG_PLAN`:
    a longer window and a cubic, for more power)."""

    window: float = 1.5e-3
    lags: tuple = (0.1e-3, 0.15e-3, 0.2e-3, 0.25e-3)
    degree: int = 2

    def samples(self, speed: float, rate: float) -> tuple[int, tuple]:
        per = speed / rate  # m of closing per sample
        return int(round(self.window / per)), tuple(max(3, int(round(m / per))) for m in self.lags)

    def leading(self) -> KinkPlan:
        """The plan for a closing led by the sensing finger (``minimum_contact_grasp(lead=True)``):
        that finger then travels the whole closing, not half of it, so the window is halved
        to span the same approach of the chip to the sticker (the span over which the
        approach polynomial was chosen); the lags stay, as closing past contact."""
        return KinkPlan(self.window / 2, self.lags, self.degree)


#: more power for a small slope change (the glass bottle's sticker loading to its 1.47 N
#: sliding force: 12.3 -> 5.9 uT per mm of closing) at the price of a longer approach: a
#: cubic approach over 4 mm (a quadratic over a window longer than ~2 mm misfits the
#: approach's changing curvature, a bias of up to 1.7 in z before contact; the cubic's is
#: <= 0.2) and kinks up to 0.3 mm back, the target's whole span. Noise-free z 0.3 mm past
#: the glass bottle's first contact: 8.7 against 6.2 with the default plan (docs/benchmarks/grasp.md).
LONG_PLAN = KinkPlan(window=4.0e-3, lags=(0.1e-3, 0.2e-3, 0.3e-3), degree=3)


def first_kink(z: np.ndarray, threshold: float, stride: int = 1) -> int | None:
    """Index of the first row of hinge statistics ``z`` (N, lags) whose largest |z| reaches
    ``threshold``, testing only every ``stride``-th row (as :class:`KinkDetector` does
    online); None if none does. NaN (a window not yet full) never fires. ``z`` is changed in
    place where the stride skips a row."""
    if stride > 1:
        z[np.arange(len(z)) % stride != 0] = np.nan
    hit = np.flatnonzero(np.nanmax(np.abs(np.nan_to_num(z)), axis=1) >= threshold)
    return int(hit[0]) if len(hit) else None


def kink_threshold(false_alarm: float, looks: int) -> float:
    """|z| threshold so that ``looks`` two-sided N(0, 1) tests together false-alarm with
    probability at most ``false_alarm`` (Bonferroni; conservative for correlated looks)."""
    if not 0 < false_alarm < 1 or looks < 1:
        raise ConfigError(f"false_alarm must be in (0, 1) and looks >= 1; got {false_alarm}, {looks}")
    return float(norm.isf(false_alarm / (2.0 * looks)))


class KinkDetector(_Detector):
    """Ours: a sequential test for a slope change of the signal against gripper closing.

    Before contact the signal follows the free approach, smooth in the closing distance
    (a quadratic over one window, fitted online from the approach samples themselves:
    no sticker model needed). At contact the slope changes: a hard object only
    compresses the sticker, a soft one deforms instead. :func:`hinge_statistics` tests,
    at every sample, a slope change ``lags`` samples back against the quadratic fitted
    to the whole window, both signs, with the chip's noise sd; the detector fires at
    the first sample where any ``|z|`` reaches ``threshold``.

    The threshold comes from the noise model: :func:`kink_threshold` with
    ``false_alarm`` per approach of ``looks`` samples (Bonferroni over samples and lags).

    Args:
        noise_sd: sd of one sample's channel value, T.
        window: samples per window.
        lags: samples since the kink to test (e.g. 0.1, 0.2, 0.25 mm of closing).
        threshold: |z| to fire (default from ``false_alarm`` and ``looks``).
        false_alarm: per-approach false-alarm probability the default threshold allows.
        looks: samples per approach the default threshold is set for.
        sign: +1 (only slope increases fire), -1 (only decreases) or 0 (both); the
            threshold stays the two-sided one (conservative for one sign). Note that a kink
            that has aged in the window (past the longest lag) is misfitted by the quadratic
            and later shows as a slope change of the opposite sign: to find a second kink,
            test only the samples after the first (as ``minimum_contact``'s pinch search does).
        stride: test every ``stride``-th sample only (fewer looks: the false-alarm bound
            still holds, and ``looks`` may count only the tested samples; a kink is declared
            at most ``stride - 1`` samples later).
        degree: of the approach polynomial (:func:`hinge_statistics`; a plan's ``degree``).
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
        self.threshold = (kink_threshold(false_alarm, looks * len(self.lags)) if threshold is None
                          else float(threshold))
        self.channel = channel or Channel.bz()
        self.reset()

    def _reset(self):
        self._buf = deque(maxlen=self.window)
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
        self._buf.append((w, x))
        if len(self._buf) < self.window or self._i % self.stride:
            return None
        a = np.array(self._buf)
        z = hinge_statistics(self._w0 - a[:, 0], a[:, 1], self.window, self.lags, self.noise_sd,
                             degree=self.degree)[-1]
        if self.sign:
            z = np.where(np.sign(z) == self.sign, z, 0.0)
        self.statistic = float(np.max(np.abs(z)))
        if self.statistic >= self.threshold:
            return self._event(self._i, w, t, z, a[:, 0])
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
