"""The ``pinch`` closing: first contact, the pinch, then a small rise of Bz.

:func:`close_pinch` closes continuously until the first kink (a :class:`KinkDetector`), then
tests the samples after it for the pinch (the second finger's touch; :data:`PINCH_PLAN`): a
slope change of the opposite sign after a slope drop (the sensing finger pushed), of either
sign after a slope rise (the bare finger pushed: the sensing pad's full-rate approach may be
steeper or shallower than the sticker's compression; also a gradual flattening). First
contact is the kink test's, or a gradual flattening of the slope (:class:`FirstContact`:
the sensing finger's touch spread over too much closing for the kink test). Then the fingers close on until the
sticker's own compression has raised Bz by ``grip_rise`` T (or, with a grip in newtons, until
:func:`~.grip_stop.close_until_force` says so, its gain held at least ``GAIN_FLOOR`` of the
pad's own approach gradient, :func:`approach_gradient`). After a first kink that drops
the slope, a near-zero slope held long enough past it (``SOFT_SLOPE``, ``SOFT_SQUEEZE``) ends
the closing instead: a soft object's wall takes the squeeze. Why these rules and their
numbers: docs/notes/design-contact.md, docs/notes/2026-12-25-grasp-pinch.md,
docs/notes/2026-12-25-glass-contact.md, docs/notes/2026-12-25-grasp-misses.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import norm

from ..errors import ConfigError
from .closing import Closing, ClosingTrace, Ended, Stop, TravelEnd, close_continuous, close_until_rise
from .detectors import ContactEvent, Detector, KinkDetector
from .grip_stop import GripForce, close_until_force
from .kink import KinkPlan, hinge_fit, kink_threshold, last_hinge_statistics

#: the pinch search's window and lags as closing distances after the first kink, m
PINCH_PLAN = KinkPlan(window=1.0e-3, lags=(0.1e-3, 0.2e-3, 0.3e-3, 0.5e-3))
#: Bz rise past the pinch (or first contact after a slope drop) at which the fingers stop, T:
#: about 0.34 mm of compression of the 2 mm disc sticker, ~2.2 N
GRIP_RISE = 4e-6
#: the soft-object stop: a slope below this, T per m of closing, over the last window...
SOFT_SLOPE = 4e-3
#: ...once the fingers have closed twice the placement tolerance plus this past the first kink, m
SOFT_SQUEEZE = 1.0e-3
#: a declared kink is placed by least squares (``hinge_fit``) on candidates this far apart, m
KINK_RESOLUTION = 5e-6
#: false-alarm probability of the pinch search over its looks (both signs, whichever it tests)
PINCH_FALSE_ALARM = 1e-4
#: a gradual flattening: the slope of Bz against closing over the last ``FLAT_SPAN`` fell below
#: this fraction of the slope over the ``FLAT_SPAN`` before it (significantly: the kink threshold)...
FLAT_RATIO = 0.5
#: ...each stretch this long, m of closing. A pinch that stretch declared after a slope rise is
#: placed with a line and a ramp if that puts it a whole stretch or more before the declaration
#: (the window past it is then all compression, whose bend a quadratic before the pinch would
#: absorb, placing it late), else with a quadratic up to it and a line past it (the approach's
#: own bend, in the window's last stretch)
FLAT_SPAN = 0.6e-3
#: the newton stop assumes at least this fraction of the sensing pad's own approach gradient
#: (Bz per m of its gap, just before it touched the sticker) as Bz per m of the sticker's
#: compression: a soft object's body takes most of the closing past the pinch, so the slope
#: there understates the sticker's gain (at least 0.30 on 99 of tuning rigs 0 to 99)
GAIN_FLOOR = 0.3
#: that gradient is fitted over up to this much closing before the touch, m...
APPROACH_SPAN = 0.5e-3
#: ...at least this much...
APPROACH_MIN_SPAN = 0.15e-3
#: ...leaving out this much next to either kink, m
APPROACH_GUARD = 0.05e-3


def _line_slope(u: np.ndarray, s: np.ndarray) -> tuple[float, float]:
    """(slope, sum of squares of the centred ``u``) of ``s`` against ``u`` by least squares."""
    uc = u - u.mean()
    sxx = max(float(uc @ uc), 1e-300)
    return float(uc @ (s - s.mean())) / sxx, sxx


def _flattening(ws: np.ndarray, ss: np.ndarray, noise_sd: float) -> tuple[float, float, float]:
    """(slope before, slope now, z of their difference) of the two halves of ``ws``, ``ss``:
    Bz against closing, T per m, by least squares, with white noise ``noise_sd``."""
    n = len(ws) // 2
    u = ws[0] - ws
    before, sb = _line_slope(u[:n], ss[:n])
    now, sn = _line_slope(u[n:], ss[n:])
    return before, now, (before - now) / (noise_sd * np.sqrt(1.0 / sb + 1.0 / sn))


def _flattened(before: float, now: float, z: float, threshold: float) -> bool:
    """A rising slope fell below ``FLAT_RATIO`` of itself, significantly."""
    return before > 0 and now < FLAT_RATIO * before and z >= threshold


class FirstContact(Detector):
    """The pinch's first contact: ``kink``'s slope change, or a gradual flattening.

    Every ``kink.stride``-th sample, the slope of Bz against closing over the last ``span``
    samples is compared with the slope over the ``span`` before them (least-squares lines
    on ``trace``, the closing's own record): a fall below ``FLAT_RATIO`` of a rising approach,
    significant at ``kink.threshold``, is the sensing finger's touch spread over too much
    closing for the kink test (declared as a slope drop, ``kink_width`` where the two
    stretches meet). ``kink_width``, ``kink_sign``, ``window``, ``degree``, ``looks``,
    ``stride`` and ``noise_sd`` as ``kink``'s after an event; ``flattened`` says which fired.
    """

    def __init__(self, kink: KinkDetector, trace: ClosingTrace, span: int):
        if span < 10:
            raise ConfigError(f"the flattening test needs a span of at least 10 samples; got {span}")
        self.kink, self.trace, self.span = kink, trace, int(span)
        self.channel = kink.channel
        self.window, self.degree, self.looks = kink.window, kink.degree, kink.looks
        self.stride, self.noise_sd = kink.stride, kink.noise_sd
        self.reset()

    def _reset(self) -> None:
        self.kink.reset()
        self.kink_width, self.kink_sign, self.flattened = float("nan"), 0, False

    def _update(self, w, f, t, sat):
        ev = self.kink.update(w, f, t, sat)
        if ev is not None:
            self.kink_width, self.kink_sign = self.kink.kink_width, self.kink.kink_sign
            return ev
        n = self.span
        if len(self.trace) < 2 * n or self._i % self.stride:
            return None
        ws, ss = self.trace.w[-2 * n:], self.trace.s[-2 * n:]
        before, now, z = _flattening(ws, ss, self.noise_sd)
        if not _flattened(before, now, z, self.kink.threshold):
            return None
        self.kink_width, self.kink_sign, self.flattened = float(ws[n]), -1, True
        return ContactEvent(self._i, w, t, f"slope down gradually at about {ws[n] * 1e3:.2f} mm "
                            f"({before * 1e3:.1f} to {now * 1e3:.1f} uT/mm, z {z:.1f}, threshold "
                            f"{self.kink.threshold:.1f})", float(1.0 - 2.0 * norm.sf(z)))


@dataclass(frozen=True)
class _Search:
    """The pinch search, planned at the first kink. Windows and lags in samples, widths m."""

    rate: float  #: sample rate, Hz, from the trace
    window: int  #: the longest window (PINCH_PLAN's)
    min_window: int  #: the shortest window tested: the longest lag plus 0.1 mm
    lags: tuple[int, ...]
    stride: int  #: test every stride-th new sample (the first detector's)
    threshold: float
    sign: int  #: the pinch's sign: opposite the first kink's after a drop, 0 (either) after a rise
    degree: int  #: 1 after a slope drop, 2 after a slope rise
    fit_step: int  #: hinge_fit's candidate spacing
    soft_at: float  #: the soft-object stop may end the closing at or below this opening (-inf: never)
    start: int  #: index of the first sample past the first kink
    first_width: float  #: the first kink where the detector's test placed it
    first_fit: tuple[float, float]  #: after a slope drop: (width, Bz) of the least-squares first kink
    flat_span: int  #: after a slope rise: samples per stretch of the flattening test (0: none)


@dataclass(frozen=True)
class _Pinch:
    """The sample at which the pinch was declared, and the window it was tested on."""

    index: int
    width: float
    t: float
    confidence: float
    widths: np.ndarray
    signals: np.ndarray
    degree: int  #: of the approach polynomial to place the pinch with


def _plan(c: Closing, det: FirstContact, placement_tolerance: float, expected_width: float) -> _Search:
    """The pinch search after ``det``'s first kink (see the module docstring)."""
    trace, speed = c.trace, c.speed
    rate = 1.0 / max(float(np.median(np.diff(trace.t[-200:]))), 1e-6)
    window, lags = PINCH_PLAN.samples(speed, rate)
    min_window = max(lags) + max(3, int(round(1e-4 / speed * rate)))
    threshold = kink_threshold(PINCH_FALSE_ALARM, det.looks * len(lags))
    fit_step = max(1, int(round(KINK_RESOLUTION / speed * rate)))
    k1 = det.kink_width
    first_fit = (np.nan, np.nan)
    if det.kink_sign < 0:  # the sensing finger pushes: the grip's rise counts from first contact
        # a flattening fires up to two stretches past the touch: fit the approach before them
        # too, and a slope drop only (a quadratic over the kink window alone bends with the
        # touch and may place a rise up to a millimetre early)
        m = det.window + (det.span if det.flattened else 0)
        wb, sb = np.asarray(trace.w[-m:]), np.asarray(trace.s[-m:])
        c1, ref1, _ = hinge_fit(wb[0] - wb, sb, degree=det.degree, step=fit_step, sign=-1 if det.flattened else 0)
        first_fit = (float(wb[0] - c1), ref1)
    # Symmetric: the longest closing from the first kink to the pinch is twice the placement
    # tolerance. Led: the bare finger stood still, so the pinch comes at the object's own width
    if det.kink_sign >= 0:
        soft_at = -np.inf
    elif c.leader is not None:
        soft_at = expected_width - SOFT_SQUEEZE
    else:
        soft_at = k1 - (2.0 * placement_tolerance + SOFT_SQUEEZE)
    start = int(np.searchsorted(-np.asarray(trace.w), -k1, side="right"))
    return _Search(rate=rate, window=window, min_window=min_window, lags=lags, stride=det.stride,
                   threshold=threshold, sign=0 if det.kink_sign > 0 else 1, degree=2 if det.kink_sign > 0 else 1,
                   fit_step=fit_step, soft_at=soft_at, start=start, first_width=k1, first_fit=first_fit,
                   flat_span=det.span if det.kink_sign > 0 else 0)


def approach_gradient(trace: ClosingTrace, near: float, far: float, share: float) -> float:
    """Bz per m of the sensing pad's own approach, T/m: the least-squares slope of Bz against
    closing over the samples from ``near`` (the touch, m of opening) up to ``APPROACH_SPAN``
    before it (not beyond ``far``, the kink before; ``APPROACH_GUARD`` kept off both), divided
    by ``share``, the pad's part of the closing (1: it closes at the full rate, 0.5: the
    symmetric half). NaN if under ``APPROACH_MIN_SPAN`` of closing is left."""
    lo = near + APPROACH_GUARD
    hi = min(far - APPROACH_GUARD, lo + APPROACH_SPAN)
    if not hi - lo >= APPROACH_MIN_SPAN:
        return float("nan")
    w, s = trace.w, trace.s
    keep = (w >= lo) & (w <= hi)
    if keep.sum() < 10:
        return float("nan")
    slope, _ = _line_slope(-w[keep], s[keep])
    return slope / share


def _soft_stop(c: Closing, p: _Search, w: float, t: float, slope: float) -> Ended:
    k1 = p.first_width
    rule = (f"first contact at about {k1 * 1e3:.2f} mm (slope down), then a near-zero "
            f"gradient ({slope * 1e3:.1f} uT/mm < {SOFT_SLOPE * 1e3:.0f} uT/mm) for "
            f"{(k1 - w) * 1e3:.2f} mm of closing: a soft object squeezed; stopped")
    return Ended(Stop.SOFT_SQUEEZE, ContactEvent(len(c.trace.w) - 1, w, t, rule, 1.0), first_contact_width=k1)


def _find_pinch(c: Closing, noise_sd: float, p: _Search) -> _Pinch | Ended:
    """Close on, testing every ``p.stride``-th new sample's window for the pinch; the pinch,
    or how the closing ended without one (the soft-object stop, or the closing's end)."""
    travel_end = TravelEnd(c.stop_at)
    n_read = 0
    while True:
        s, w = c.read()
        n_read += 1
        seg = len(c.trace.w) - p.start
        if seg >= p.min_window and n_read % p.stride == 0:
            m = min(seg, p.window)
            ws, ss = np.asarray(c.trace.w[-m:]), np.asarray(c.trace.s[-m:])
            z = last_hinge_statistics(ws[0] - ws, ss, p.lags, noise_sd, degree=p.degree)
            z = np.abs(z) if p.sign == 0 else z * p.sign
            if np.nanmax(z) >= p.threshold:
                j = int(np.nanargmax(z))
                return _Pinch(len(c.trace.w) - 1, w, s.t, float(1.0 - 2.0 * norm.sf(z[j])), ws, ss, p.degree)
            if p.flat_span and seg >= 2 * p.flat_span:  # a pinch spread over more closing than the lags
                ws, ss = np.asarray(c.trace.w[-2 * p.flat_span:]), np.asarray(c.trace.s[-2 * p.flat_span:])
                before, now, zf = _flattening(ws, ss, noise_sd)
                if _flattened(before, now, zf, p.threshold):
                    return _Pinch(len(c.trace.w) - 1, w, s.t, float(1.0 - 2.0 * norm.sf(zf)), ws, ss, 1)
            if w <= p.soft_at:
                slope = float(np.polyfit(ws[0] - ws, ss, 1)[0])
                if slope < SOFT_SLOPE:
                    c.gripper.stop()
                    return _soft_stop(c, p, w, s.t, slope)
        if travel_end.reached(w):
            c.gripper.stop()
            return Ended(Stop.NO_PINCH, first_contact_width=p.first_width, reason=(
                f"first contact at about {p.first_width * 1e3:.2f} mm but no pinch detected down to "
                f"{w * 1e3:.2f} mm; used the force grasp instead"))


def _place_pinch(found: _Pinch, step: int, from_pinch: bool) -> tuple[float, float]:
    """(closing at the pinch from the window's start, m; Bz there, T) by least squares on the
    window the pinch was declared on: after a slope drop a line and a ramp; after a slope rise
    a quadratic up to it and a line past it, but for a pinch declared by the flattening a line
    and a ramp where that places it ``FLAT_SPAN`` or more before the window's end."""
    u, s = found.widths[0] - found.widths, found.signals
    if not from_pinch:
        c, at, _ = hinge_fit(u, s, degree=found.degree, step=step, line_after=True)
        return c, at
    if found.degree == 1:  # declared by the flattening test
        c, at, _ = hinge_fit(u, s, degree=1, step=step)
        if u[-1] - c >= FLAT_SPAN:
            return c, at
    c, at, _ = hinge_fit(u, s, degree=2, step=step, line_after=True)
    return c, at


def close_pinch(c: Closing, placement_tolerance: float, grip_rise: float, expected_width: float,
                grip: GripForce | None = None) -> Ended:
    """The pinch closing (module docstring) with ``c.detector`` a :class:`KinkDetector`.

    Args:
        c: the closing.
        placement_tolerance: how far off the grasp centre the object may stand, m (sets
            how far the soft-object stop waits past the first kink).
        grip_rise: Bz rise at which the fingers stop, T: counted from the least-squares
            pinch after a slope rise, from the least-squares first contact after a drop.
            Used only without ``grip``.
        expected_width: the object's width with its sticker, m (where a led closing's
            soft-object stop is measured from).
        grip: stop at this grip force instead (:func:`~.grip_stop.close_until_force`, the
            rise counted from the same reference); None: the fixed ``grip_rise``.
    """
    det = c.detector
    if not isinstance(det, KinkDetector):
        raise ConfigError(f"the pinch closing needs a KinkDetector; got {type(det).__name__}")
    det = FirstContact(det, c.trace, max(10, int(round(FLAT_SPAN / c.speed * c.mag.rate_hz))))
    first = close_continuous(c, stop=False, detector=det)
    if first.event is None:
        return first
    p = _plan(c, det, placement_tolerance, expected_width)
    found = _find_pinch(c, det.noise_sd, p)
    if isinstance(found, Ended):
        return found
    from_pinch = det.kink_sign > 0  # the bare finger pushed: the sticker was untouched until the pinch
    # After a slope rise the pad's full-rate approach curves until it touches the sticker, then
    # the compression is about straight: a quadratic up to the pinch and a line past it (a
    # polynomial carried on past the pinch placed it up to 0.8 mm early where the approach
    # flattens near the chip), unless a flattening declared it a stretch or more past it
    # (docs/notes/2026-12-25-grasp-misses.md)
    c2, ref2 = _place_pinch(found, p.fit_step, from_pinch)
    k2 = float(found.widths[0] - c2)
    ref = ref2 if from_pinch else p.first_fit[1]
    k1 = p.first_width if from_pinch else p.first_fit[0]
    first_how = "slope up" if from_pinch else ("slope down gradually" if det.flattened else "slope down")
    touch = k2 if from_pinch else k1
    n_mean = max(10, int(round(0.03e-3 / c.speed * p.rate)))
    where = "the pinch" if from_pinch else "first contact"
    if grip is None:
        close_until_rise(c, ref, grip_rise, n_mean)
        how, grip_force = f"closed until Bz rose {grip_rise * 1e6:.1f} uT past its value at {where}", np.nan
    else:
        # the sensing pad's own approach before it touched the sticker: after a slope rise
        # the full-rate stretch from the first kink to the pinch; after a drop the approach
        # before first contact, at half the closing rate unless led
        if from_pinch:
            pad = approach_gradient(c.trace, k2, p.first_width, 1.0)
        else:
            pad = approach_gradient(c.trace, k1, np.inf, 1.0 if c.leader is not None else 0.5)
        floor = GAIN_FLOOR * pad if np.isfinite(pad) and pad > 0 else 0.0
        g = close_until_force(c, ref, k2, touch, grip, n_mean, p.stride, det.noise_sd, fallback_rise=grip_rise,
                              min_gain=floor)
        how, grip_force = f"closed to {grip.force:.1f} N ({g.rule}; Bz counted from {where})", g.force
    rule = f"first contact at about {k1 * 1e3:.2f} mm ({first_how}), pinch at about {k2 * 1e3:.2f} mm; {how}"
    return Ended(Stop.PINCH, ContactEvent(found.index, found.width, found.t, rule, found.confidence),
                 first_contact_width=k1, pinch_width=k2, grip_force=grip_force)
