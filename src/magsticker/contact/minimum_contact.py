"""The minimum-contact grasp (paper, Section V.B): close until the sticker says contact,
stop, lift. Written only against the `Gripper`, `Magnetometer` and (for the lift) `Arm`
interfaces, so it runs unchanged on the real hand.

Detectors, chosen by name (contact/detect.py):

* ``"step"``: the paper's rule, closing in 2 mm steps of width and stopping on a large
  gradient change or a near-zero gradient;
* ``"threshold"``: the authors' code, Bz 13 uT above its running minimum;
* ``"kink"``: ours, a sequential test for a slope change at a few lags (running sums),
  threshold from the noise model; for slow continuous closings;
* ``"pinch"``: ours for objects that stand off the grasp centre (they always do, by
  millimetres): the first finger to touch pushes the object across the table until the
  other finger touches (the pinch), and only then is the object held. Two kinks in Bz
  against closing: at first contact (the slope falls to ~0 if the sensing finger pushes,
  the sticker riding with the object; it doubles if the bare finger pushes the object
  toward the chip) and at the pinch, where it changes back (opposite sign). The first is
  found by a ``KinkDetector``; the pinch by a hinge test of that opposite sign on
  the samples after the first kink (``PINCH_PLAN``; over a straight line after a slope drop,
  over a quadratic after a slope rise, whose full-rate gap is curved); then the fingers
  close on until the sticker's own compression has raised Bz by ``grip_rise``: counted from
  the least-squares pinch after a slope rise (the sticker is first touched there), from the
  least-squares first contact after a slope drop (the push already compressed the sticker
  to the object's sliding force). The same rise means about the same grip force on a rigid
  and a soft object. When the sensing finger pushes a soft object the pinch leaves no kink
  (the wall takes the squeeze, Bz stays flat): the paper's near-zero-gradient stop then
  ends the closing ``2 * placement_tolerance + SOFT_SQUEEZE`` past the first kink;
* ``"slope"``: our earlier GLR test for a kink in Bz against width using the chip's noise
  model; used while closing continuously.

**Leading with the sensing finger** (``lead=True``, with an ``arm``; continuous detectors):
the hand closes symmetrically, so with the object centred both fingers touch at once, and
past that touch the compressed sticker's magnetic centre nears the chip at the same half
rate as the free approach did: Bz keeps its slope and the contact is invisible
(docs/benchmarks/grasp.md: 12.6 -> 11.8 uT/mm, noise-free z 0.2). With ``lead`` the arm
carries the hand along the sensing pad's outward normal at half the closing speed while
the fingers close, so the bare finger stands still and the sensing finger alone closes on
the object at the full rate. Whatever the placement, the sensing finger then touches
first, and the slope in Bz falls from the full-rate approach to ~0 as the object, pushed,
rides with the pad (to half if it cannot slide). At the first contact the arm stops, and
the fingers close symmetrically to the pinch as after any sensing-finger push. The price:
the object is pushed across the table for half the bare finger's gap at the touch (half the
opening then less the object's width; the pinch comes at the object's own width, so the
soft-object stop ends a led closing at ``expected_width - SOFT_SQUEEZE``). The detector's window is
:meth:`~contact.detect.KinkPlan.leading` (half the closing, the same approach of the chip).

A missing sticker shows as no rise of the signal while the fingers approach where the
object should be (``expected_width``): the procedure then falls back to the hand's own
force grasp and says so. A saturated sample stops the fingers and raises
:class:`~magsticker.errors.SaturationError`: a reading that is not the field is never a
contact.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.stats import norm

from ..errors import ConfigError, SaturationError
from ..robots.base import Arm, Gripper, LinearMotion
from ..robots.pose import Pose
from ..sensors.base import Magnetometer
from .detectors import (LONG_PLAN, ContactEvent, KinkDetector, KinkPlan, SlopeChangeDetector,
    StepGradientDetector, ThresholdDetector, hinge_fit, hinge_statistics, kink_threshold)
from .rules import Channel

DETECTORS = ("kink", "pinch", "slope", "step", "threshold")
#: the pinch search's window and lags as closing distances after the first kink
PINCH_PLAN = KinkPlan(window=1.0e-3, lags=(0.1e-3, 0.2e-3, 0.3e-3, 0.5e-3))
#: Bz rise past the pinch at which the fingers stop, T: about 0.34 mm of sticker compression
#: (~11.8 uT/mm for the T = 2 mm disc, world/grasp.py's table), ~2.2 N on a first loading of
#: the paper's disc sticker: enough to lift the 300 g glass bottle (1.84 N with two pads at
#: friction 0.8) with ~0.05 mm of margin over the noise of the mean (~0.4 uT).
GRIP_RISE = 4e-6
#: the sticker's presence is judged after at least this much closing, m
PRESENCE_SPAN = 0.001
#: how far off the grasp centre the object may stand along the closing axis, m (the aim's
#: accuracy: an RGB-D camera's object centre, ~1 mm, plus the arm's ~0.5 mm); the first
#: finger pushes the object for at most twice this before the pinch
PLACEMENT_TOLERANCE = 1.75e-3
#: the soft-object stop (the paper's near-zero gradient): after a first kink that drops the
#: slope, a slope below this, T per m of closing, held over the last ``PINCH_PLAN.window``...
SOFT_SLOPE = 4e-3
#: ...once the fingers have closed 2 x the placement tolerance (the longest push) plus this
#: past the first kink, m: then at least this much of a soft object's squeeze (1.2 N/mm
#: bottle: >= 1.2 N, enough for 150 g at friction 0.8) and at most 2 x 1.75 + 1 = 4.5 mm,
#: far from a 10 mm crush. A rigid pinch raises the slope back to ~12 uT/mm (the sticker's
#: compression), 3x this bound, and is found by the hinge test before.
SOFT_SQUEEZE = 1.0e-3
#: the first kink's plan when the sensing finger leads: LONG_PLAN's cubic over the same
#: 2 mm approach of the chip (2 mm of closing, not 4). The default plan's quadratic over
#: 0.75 mm rounds off the glass bottle's kink, whose slope falls over the ~0.3 mm that the
#: sticker takes to load to the bottle's sliding force (max |z| 3.7, never declared).
#: The closing must start at least this window plus clearance before the sensing finger's
#: earliest touch: ``LEAD_START_MARGIN`` with the placement's offsets on top.
LEAD_PLAN = LONG_PLAN.leading()
#: how far above the expected width a led closing starts with a centred object, m; twice
#: the placement tolerance on top for an object off centre (``lead_start_margin``)
LEAD_START_MARGIN = 2 * (LEAD_PLAN.window + 0.5e-3)
#: a declared kink is placed by least squares (``hinge_fit``) on candidates this far apart, m
KINK_RESOLUTION = 5e-6


def lead_start_margin(placement_tolerance: float = PLACEMENT_TOLERANCE) -> float:
    """How far above the expected width a closing led by the sensing finger starts, m: its
    gap, half of that, then holds the detector's window and 0.5 mm of clearance before the
    touch of an object standing ``placement_tolerance`` toward it."""
    return LEAD_START_MARGIN + 2.0 * placement_tolerance


def make_detector(name: str, noise_sd: float, **kw):
    """A fresh detector by name (``kink``, ``slope``, ``step``, ``threshold``); ``noise_sd`` is the Bz
    noise of one sample, T; keyword arguments go to its constructor."""
    if name == "kink":
        return KinkDetector(noise_sd, **kw)
    if name == "slope":
        return SlopeChangeDetector(noise_sd, **kw)
    if name == "step":
        return StepGradientDetector(noise_sd, **kw)
    if name == "threshold":
        return ThresholdDetector(noise_sd=noise_sd, **kw)
    raise ConfigError(f"unknown contact detector {name!r}; allowed: {', '.join(DETECTORS)}")


@dataclass
class MinimumContactResult:
    """How a minimum-contact grasp went. Widths m, signals T, times s.

    Attributes:
        status: ``"contact"`` (the detector stopped the fingers) or ``"baseline"`` (the
            hand's force grasp was used instead; ``reason`` says why).
        detector: the detector's name.
        width: opening when the fingers stopped (before lifting), m.
        contact_width: opening when contact was declared, m (NaN if never).
        event: the detector's event, or None.
        reason: in words.
        widths, signals, times: the trace of the closing (Bz of every sample).
        lifted: True if the arm lifted afterwards.
    """

    status: str
    detector: str
    width: float
    contact_width: float = float("nan")
    event: ContactEvent | None = None
    reason: str = ""
    widths: np.ndarray = field(default_factory=lambda: np.zeros(0))
    signals: np.ndarray = field(default_factory=lambda: np.zeros(0))
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lifted: bool = False

    @property
    def used_baseline(self) -> bool:
        return self.status == "baseline"


class _Trace:
    def __init__(self):
        self.w, self.s, self.t = [], [], []

    def add(self, w, s, t):
        self.w.append(w), self.s.append(s), self.t.append(t)

    def rise(self, n: int = 10) -> float:
        """Mean of the last n signals minus the mean of the first n, T."""
        if len(self.s) < 2 * n:
            return 0.0
        return float(np.mean(self.s[-n:]) - np.mean(self.s[:n]))

    def arrays(self):
        return np.array(self.w), np.array(self.s), np.array(self.t)


def _noise_sd(mag: Magnetometer, noise_sd: float | None) -> float:
    if noise_sd is not None:
        return float(noise_sd)
    settings = getattr(mag, "settings", None)
    if settings is None:
        raise ConfigError("noise_sd (T) is needed: this magnetometer does not say its settings")
    return float(settings.noise_sd[2])


def _read(mag, gripper, trace, channel):
    s = mag.read(timeout=1.0)
    w = gripper.width()
    if s.saturated or not np.all(np.isfinite(s.field)):
        gripper.stop()
        raise SaturationError(f"the fingertip sensor saturated at gripper width {w * 1e3:.2f} mm "
                              f"(t = {s.t:.3f} s): a saturated reading is not the field, so no "
                              "contact can be judged; the fingers were stopped")
    trace.add(w, channel(s.field), s.t)
    return s, w


def minimum_contact_grasp(gripper: Gripper, mag: Magnetometer, expected_width: float,
                          detector: str = "slope", noise_sd: float | None = None,
                          start_width: float | None = None, min_width: float | None = None,
                          speed: float = 0.004, step: float = 0.002, samples_per_step: int = 20,
                          hold_rise: float = 0.0, presence_rise: float = 30e-6,
                          presence_margin: float = 0.004, baseline_force: float = 20.0,
                          arm: Arm | None = None, lift_height: float = 0.05,
                          detector_options: dict | None = None, grip_rise: float = GRIP_RISE,
                          placement_tolerance: float = PLACEMENT_TOLERANCE,
                          lead: bool = False) -> MinimumContactResult:
    """Close on an object until first contact, then (with ``arm``) lift it.

    Args:
        gripper, mag: the hand and the fingertip magnetometer.
        expected_width: the object's width with its sticker as vision or a catalogue
            gives it, m.
        detector: ``slope`` (continuous closing), ``step`` (closing in steps) or ``threshold``
            (continuous).
        noise_sd: Bz noise of one sample, T (default: the magnetometer's settings).
        start_width: opening to close from, m (default expected + 12 mm).
        min_width: the fingers never close past this, m (default expected - 5 mm).
        speed: closing speed, m/s of width.
        step: width per step for ``step``, m; ``samples_per_step`` samples are read at each.
        hold_rise: after contact, keep closing until Bz has risen this much more, T (0: stop
            at contact). Heavier objects need some grip force to be lifted.
        presence_rise: the signal must have risen this much, T, by the time the fingers are
            ``presence_margin`` m of width from ``expected_width`` (and have closed at least
            ``PRESENCE_SPAN``), or the sticker is missing. A closing that starts near the
            object sees less rise: pass a smaller one (about 13 uT per mm of closing).
        baseline_force: force of the fallback grasp, N.
        arm: lift with it after the grasp (None: no lift).
        lift_height: m.
        detector_options: keyword arguments for the detector's constructor.
        grip_rise: for ``pinch``: Bz rise past the pinch at which the fingers stop, T.
        placement_tolerance: for ``pinch``: how far off the grasp centre the object may
            stand, m (sets the travel of the soft-object stop).
        lead: lead with the sensing finger (see the module docstring): needs ``arm`` and a
            continuous detector; the arm moves along the sensing pad's outward normal
            (its z axis) during the approach.
    """
    if not expected_width > 0:
        raise ConfigError(f"expected_width must be > 0 m; instead received {expected_width}")
    if detector not in DETECTORS:
        raise ConfigError(f"unknown contact detector {detector!r}; allowed: {', '.join(DETECTORS)}")
    start = expected_width + 0.012 if start_width is None else float(start_width)
    stop_at = max(expected_width - 0.005, 0.0) if min_width is None else float(min_width)
    if not stop_at < start <= gripper.max_width:
        raise ConfigError(f"need min_width < start_width <= {gripper.max_width * 1e3:.0f} mm; got "
                          f"{stop_at * 1e3:.2f} and {start * 1e3:.2f} mm")
    if lead and arm is None:
        raise ConfigError("lead=True needs the arm: it carries the hand so that the bare finger stands still")
    if lead and detector == "step":
        raise ConfigError("lead=True needs a continuous detector (kink, pinch, slope, threshold), not step")
    options = dict(detector_options or {})
    if detector in ("kink", "pinch") and "window" not in options:
        # window and lags as closing distances (KinkPlan) at this speed and sample rate
        rate = getattr(getattr(mag, "settings", None), "rate_hz", None)
        if rate is None:
            raise ConfigError("the kink detector needs window and lags (samples) in detector_options: "
                              "this magnetometer does not say its sample rate")
        plan = LEAD_PLAN if lead else KinkPlan()
        window, lags = plan.samples(speed, rate)
        looks = int((start - stop_at) / speed * rate)
        options.update(window=window, lags=lags, looks=max(looks, window), degree=plan.degree)
    det = make_detector("kink" if detector == "pinch" else detector, _noise_sd(mag, noise_sd), **options)
    det.reset()
    channel = Channel.bz()
    gripper.move(start, speed=max(speed, 0.02))
    mag.clear()
    trace = _Trace()
    presence_at = expected_width + presence_margin
    leader = _Lead(arm, start, stop_at, speed) if lead else None
    try:
        if detector == "pinch":
            outcome = _close_pinch(gripper, mag, det, trace, channel, stop_at, speed,
                                   min(presence_at, start - PRESENCE_SPAN), presence_rise, options, grip_rise,
                                   placement_tolerance, leader, expected_width)
        elif detector == "step":
            outcome = _close_stepped(gripper, mag, det, trace, channel, start, stop_at, step,
                                     samples_per_step, presence_at, presence_rise)
        else:
            outcome = _close_continuous(gripper, mag, det, trace, channel, stop_at, speed,
                                        min(presence_at, start - PRESENCE_SPAN), presence_rise, leader=leader)
    finally:
        if leader is not None:
            leader.stop()
    event, reason = outcome
    if event is not None and hold_rise > 0:
        _hold(gripper, mag, trace, channel, stop_at, speed, hold_rise)
    w, s, t = trace.arrays()
    if event is None:
        gripper.move(start, speed=max(speed, 0.02))  # re-open, then the hand's own grasp
        gripper.grasp(expected_width, speed=0.02, force=baseline_force, epsilon_inner=0.05,
                      epsilon_outer=0.05)
        result = MinimumContactResult("baseline", detector, gripper.width(), reason=reason,
                                      widths=w, signals=s, times=t)
    else:
        result = MinimumContactResult("contact", detector, gripper.width(), event.width, event,
                                      f"contact: {event.rule}", w, s, t)
    if arm is not None:
        p = arm.pose().position
        arm.move_to(p + np.array([0.0, 0.0, lift_height]))
        result.lifted = True
    return result


class _Lead:
    """The arm's part of a closing led by the sensing finger: along the sensing pad's outward
    normal at half the closing speed, for half the closing, so the bare finger stands still."""

    def __init__(self, arm: Arm, start: float, stop_at: float, speed: float):
        self.arm, self.travel, self.speed = arm, 0.5 * (start - stop_at), 0.5 * speed
        self.moving = False

    def begin(self) -> None:
        p = self.arm.pose()
        target = Pose(p.position + p.rotation[:, 2] * self.travel, p.rotation)
        self.arm.move(LinearMotion(target, self.speed), asynchronous=True)
        self.moving = True

    def stop(self) -> None:
        if self.moving:
            self.arm.stop()
            self.arm.wait()
            self.moving = False


def _close_continuous(gripper, mag, det, trace, channel, stop_at, speed, presence_at, presence_rise,
                      start: bool = True, stop: bool = True, leader: _Lead | None = None):
    if start:
        if leader is not None:
            leader.begin()
        gripper.move_async(stop_at, speed)
    checked = False
    last_w, still = None, 0
    while True:
        s, w = _read(mag, gripper, trace, channel)
        if not checked and w <= presence_at:
            checked = True
            if trace.rise() < presence_rise:
                gripper.stop()
                return None, (f"no sticker signal: Bz rose {trace.rise() * 1e6:.1f} uT (< "
                              f"{presence_rise * 1e6:.0f} uT) on the approach; used the "
                              "force grasp instead")
        ev = det.update(w, s.field, s.t)
        if ev is not None:
            if leader is not None:
                leader.stop()
            if stop:
                gripper.stop()
            return ev, ""
        still = still + 1 if last_w is not None and abs(w - last_w) < 1e-7 else 0
        last_w = w
        if w <= stop_at + 1e-6 or still > 20:
            gripper.stop()
            return None, (f"no contact detected down to {w * 1e3:.2f} mm; used the force grasp instead")


def _close_stepped(gripper, mag, det, trace, channel, start, stop_at, step, per_step,
                   presence_at, presence_rise):
    for target in np.arange(start, stop_at - 1e-9, -step):
        gripper.move(float(target))
        mag.clear()
        for _ in range(int(per_step)):
            s, w = _read(mag, gripper, trace, channel)
            ev = det.update(w, s.field, s.t)
            if ev is not None:
                return ev, ""
        ev = det.end_step()
        if ev is not None:
            return ev, ""
        if target <= presence_at and trace.rise() < presence_rise:
            return None, (f"no sticker signal: Bz rose {trace.rise() * 1e6:.1f} uT (< "
                          f"{presence_rise * 1e6:.0f} uT) on the approach; used the force grasp instead")
    return None, f"no contact detected down to {stop_at * 1e3:.2f} mm; used the force grasp instead"


def _hold(gripper, mag, trace, channel, stop_at, speed, hold_rise, n: int = 10):
    ref = float(np.mean(trace.s[-n:]))
    gripper.move_async(stop_at, speed)
    while True:
        _, w = _read(mag, gripper, trace, channel)
        if np.mean(trace.s[-n:]) - ref >= hold_rise or w <= stop_at + 1e-6:
            gripper.stop()
            return


def _close_pinch(gripper, mag, det, trace, channel, stop_at, speed, presence_at, presence_rise,
                 options, grip_rise, placement_tolerance=PLACEMENT_TOLERANCE, leader: _Lead | None = None,
                 expected_width: float = np.nan):
    """First kink, then the opposite-sign kink (the pinch), then close until the sticker's
    own compression has raised Bz by ``grip_rise``. Returns (event of the pinch, reason).

    Where that rise counts from: the pinch when the bare finger pushed (slope up: the
    sticker is first touched at the pinch); first contact when the sensing finger pushed
    (slope down: the sticker was already loaded to the object's sliding force before the
    pinch, ~0.24 mm for the 300 g glass bottle, and that compression grips too). Both
    reference values are the least-squares fit's value at the kink (``hinge_fit``), not the
    coarse lag at which the hinge test fired: a pinch declared one 0.1 mm lag early on the
    full-rate approach (~26 uT/mm) would count ~2.6 uT of approach as compression and stop
    with half the grip (docs/benchmarks/grasp.md).

    The pinch search: on the samples since the first kink only (up to ``PINCH_PLAN.window``
    of closing, at least its longest lag plus 0.1 mm), a polynomial approach plus a slope
    change at each of ``PINCH_PLAN.lags``, :func:`hinge_statistics`, of the sign opposite
    to the first kink's; threshold from the noise model as the first detector's. The
    polynomial: a straight line after a slope drop (the sensing finger pushes: the sticker
    rides with the object, the gap constant); a quadratic after a slope rise (the bare
    finger pushes the object toward the chip: the gap closes at the full rate, and the
    field's curvature over 1 mm at that rate is ~4x the half-rate approach's, which a
    straight line mistakes for a pinch 0.7 to 0.9 mm early).

    Soft-object stop (the paper's near-zero gradient): after a slope drop, if the fingers
    have closed ``2 * placement_tolerance + SOFT_SQUEEZE`` past the first kink (led by the
    sensing finger: once they are ``SOFT_SQUEEZE`` inside ``expected_width``) and the
    slope over the last window is still below ``SOFT_SLOPE``, the object is being squeezed
    (its wall takes the closing, the sticker hardly compresses): stop there.
    """
    first, reason = _close_continuous(gripper, mag, det, trace, channel, stop_at, speed,
                                      presence_at, presence_rise, stop=False, leader=leader)
    if first is None:
        return None, reason
    rate = 1.0 / max(float(np.median(np.diff(trace.t[-200:]))), 1e-6)
    wmax, lags = PINCH_PLAN.samples(speed, rate)
    wmin = max(lags) + max(3, int(round(1e-4 / speed * rate)))
    stride = int(options.get("stride", 1))
    looks = int(options.get("looks", 20000))
    thr = kink_threshold(1e-4, looks * len(lags))
    sign, k1 = -det.kink_sign, det.kink_width
    degree = 2 if det.kink_sign > 0 else 1
    fit_step = max(1, int(round(KINK_RESOLUTION / speed * rate)))
    ref1 = np.nan
    if det.kink_sign < 0:  # the sensing finger pushes: the rise counts from first contact
        wb, sb = np.asarray(trace.w[-det.window:]), np.asarray(trace.s[-det.window:])
        c1, ref1, _ = hinge_fit(wb[0] - wb, sb, degree=det.degree, step=fit_step)
        k1_fit = float(wb[0] - c1)  # reported; the pinch search keeps the test's own k1
    # where the soft-object stop may end the closing. Symmetric: the longest closing from the
    # first kink to the pinch is twice the placement tolerance. Led: the bare finger stood
    # still, so at the sensing finger's touch the opening is the object plus the bare gap,
    # and the pinch comes at the object's own width, wherever it stood
    if det.kink_sign >= 0:
        soft_at = -np.inf
    elif leader is not None:
        soft_at = expected_width - SOFT_SQUEEZE
    else:
        soft_at = k1 - (2.0 * placement_tolerance + SOFT_SQUEEZE)
    i1 = int(np.searchsorted(-np.asarray(trace.w), -k1, side="right"))  # first sample past k1
    k2, ev, n_read = np.nan, None, 0
    still, last_w = 0, None
    while True:
        s, w = _read(mag, gripper, trace, channel)
        n_read += 1
        seg = len(trace.w) - i1
        if seg >= wmin and n_read % stride == 0:
            m = min(seg, wmax)
            ws, ss = np.asarray(trace.w[-m:]), np.asarray(trace.s[-m:])
            z = hinge_statistics(ws[0] - ws, ss, m, lags, det.noise_sd, degree=degree)[-1] * sign
            if np.nanmax(z) >= thr:
                j = int(np.nanargmax(z))
                k2 = float(ws[-lags[j]])
                ev = ContactEvent(len(trace.w) - 1, w, s.t, "", float(1.0 - 2.0 * norm.sf(z[j])))
                break
            if w <= soft_at:
                slope = float(np.polyfit(ws[0] - ws, ss, 1)[0])
                if slope < SOFT_SLOPE:
                    gripper.stop()
                    rule = (f"first contact at about {k1 * 1e3:.2f} mm (slope down), then a near-zero "
                            f"gradient ({slope * 1e3:.1f} uT/mm < {SOFT_SLOPE * 1e3:.0f} uT/mm) for "
                            f"{(k1 - w) * 1e3:.2f} mm of closing: a soft object squeezed; stopped")
                    return ContactEvent(len(trace.w) - 1, w, s.t, rule, 1.0), ""
        still = still + 1 if last_w is not None and abs(w - last_w) < 1e-7 else 0
        last_w = w
        if w <= stop_at + 1e-6 or still > 20:
            gripper.stop()
            return None, (f"first contact at about {k1 * 1e3:.2f} mm but no pinch detected down to "
                          f"{w * 1e3:.2f} mm; used the force grasp instead")
    c2, ref2, _ = hinge_fit(ws[0] - ws, ss, degree=degree, step=fit_step)
    k2 = float(ws[0] - c2)
    ref = ref1 if det.kink_sign < 0 else ref2
    n = max(10, int(round(0.03e-3 / speed * rate)))
    while True:
        _, w = _read(mag, gripper, trace, channel)
        if np.mean(trace.s[-n:]) - ref >= grip_rise or w <= stop_at + 1e-6:
            gripper.stop()
            break
    k1 = k1_fit if det.kink_sign < 0 else k1
    rule = (f"first contact at about {k1 * 1e3:.2f} mm (slope {'up' if det.kink_sign > 0 else 'down'}), "
            f"pinch at about {k2 * 1e3:.2f} mm; closed until Bz rose {grip_rise * 1e6:.1f} uT past its value "
            f"at {'the pinch' if det.kink_sign > 0 else 'first contact'}")
    return ContactEvent(ev.index, ev.width, ev.t, rule, ev.confidence), ""
