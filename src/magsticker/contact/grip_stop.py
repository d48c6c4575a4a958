"""The grip in newtons: where the fingers stop after a minimum-contact pinch.

:class:`GripForce` sets the grip as a force, the same on every sticker. The grasp calibrates
the signal itself: past the pinch of a rigid object the hand's closing goes into the sticker
and the hand's own deflection in series, so the slope of Bz against closing, with the nominal
sticker's stiffness and the hand's, gives Bz per metre of the sticker's compression; the
nominal mechanics (the sticker's radius and thickness) turn the compression into a force.
:func:`close_until_force` closes until that force reaches the target. Where the slope is not
significant (a sticker too weak for the chip), it falls back to the closing alone: it stops
where the nominal sticker and the hand in series reach the target past the pinch, and says so.
Why, and how close it lands: docs/notes/2026-12-24-contact.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import ConfigError
from ..physics.mechanics import StickerMechanics
from .closing import Closing, TravelEnd

#: the hand's two fingers together, motor to pads, N/m (a rig constant: grasp a rigid block
#: at two forces and divide the force difference by the width difference)
HAND_STIFFNESS = 43e3
#: the slope of Bz against closing counts once it is this many sd above zero
SLOPE_SIGNIFICANCE = 5.0
#: a grip found this far above the target, N, is eased back to it (the pinch is declared
#: some tenths of a millimetre after it happens)...
BACK_OFF_OVER = 0.5
#: ...by opening the fingers at this speed, m/s of width
BACK_OFF_SPEED = 0.5e-3
#: the slope of Bz against closing is fitted over the last this much of closing, m
FIT_TRAVEL = 0.25e-3
#: an estimated compression may exceed the closing on the sticker by at most this, m
CONSISTENCY = 0.05e-3
#: with no estimate that counts by this many times ``GripForce.travel()`` past the pinch, the
#: newton stop falls back (at 2.0 the 1.2 N/mm squeeze bottle was held by 0.88 N nominal,
#: under the 0.92 N its 150 g need at friction 0.8)
FALLBACK_TRAVEL = 2.5
#: the fallback's wait for its rise ends where the nominal sticker and the hand would reach
#: this past the pinch, N (the hand's own force grasp; a sticker whose Bz hardly changes
#: with compression gives no rise)
FALLBACK_LIMIT = 20.0


@dataclass(frozen=True)
class GripForce:
    """The grip a pinch closes to. Forces N, lengths m, stiffness N/m.

    Attributes:
        force: the grip to stop at, N (in (0, 20]).
        radius, thickness: the sticker's, as its spec gives them (the nominal mechanics).
        hand_stiffness: the hand's own, in series with the sticker.
        calibration_travel: closing past the pinch before the slope is trusted, m.
    """

    force: float = 3.0
    radius: float = 10e-3
    thickness: float = 2e-3
    hand_stiffness: float = HAND_STIFFNESS
    calibration_travel: float = 0.1e-3

    def __post_init__(self) -> None:
        if not 0 < self.force <= 20.0:
            raise ConfigError(f"grip force must be in (0, 20] N; got {self.force}")
        if not (self.radius > 0 and self.thickness > 0 and self.hand_stiffness > 0
                and self.calibration_travel > 0):
            raise ConfigError("GripForce radius, thickness, hand_stiffness and calibration_travel must be > 0; "
                              f"got {self.radius}, {self.thickness}, {self.hand_stiffness}, "
                              f"{self.calibration_travel}")

    def loading(self) -> tuple[np.ndarray, np.ndarray]:
        """(compression m, force N) of the nominal sticker on a first loading, increasing."""
        return _loading(self.radius, self.thickness)

    def compression(self, force: float) -> float:
        """The nominal sticker's compression at ``force`` N on a first loading, m."""
        d, f = self.loading()
        return float(np.interp(force, f, d))

    def travel(self, force: float | None = None) -> float:
        """Closing past the pinch at which a sticker unloaded there reaches the target (or
        ``force`` N), m."""
        f = self.force if force is None else float(force)
        return self.compression(f) + f / self.hand_stiffness


    def unloading(self) -> tuple[np.ndarray, np.ndarray]:
        """(compression m, force N) of the nominal sticker on unloading, increasing."""
        d, f = self.loading()
        h = StickerMechanics.disc(self.radius, self.thickness).hysteresis
        return d, f * (1.0 - h) / (1.0 + h)


@lru_cache(maxsize=8)
def _loading(radius: float, thickness: float) -> tuple[np.ndarray, np.ndarray]:
    mech = StickerMechanics.disc(radius, thickness)
    d = np.linspace(0.0, 0.9 * thickness, 451)
    return d, (1.0 + mech.hysteresis) * np.asarray(mech.force_static(d), float)


@dataclass(frozen=True)
class GripStop:
    """Where a newton stop ended. Forces N, T per m.

    Attributes:
        force: the grip estimated at the stop, N (NaN when stopped on the closing alone).
        gain: Bz per metre of the sticker's compression, T/m (NaN: not significant).
        rule: in words.
    """

    force: float
    gain: float
    rule: str


def _gain(x: np.ndarray, y: np.ndarray, noise_sd: float) -> tuple[float, float]:
    """(slope, its sd) of ``y`` against ``x`` by least squares, with white noise ``noise_sd``."""
    xc = x - x.mean()
    sxx = float(xc @ xc)
    if not sxx > 0:
        return 0.0, np.inf
    return float(xc @ (y - y.mean())) / sxx, noise_sd / np.sqrt(sxx)


def _back_off(c: Closing, grip: GripForce, e: _Estimate, travel: float) -> float:
    """Open the fingers from the estimated grip to the target on the unloading branch, by at
    most half the ``travel`` m past the pinch (the object stays pinched); the width opened, m."""
    d, f = grip.unloading()
    target = float(np.interp(grip.force, f, d))
    opening = max(e.delta - target, 0.0) + (e.force - grip.force) / grip.hand_stiffness
    opening = min(opening, 0.5 * travel)
    c.gripper.move(c.gripper.width() + opening, speed=max(c.speed, BACK_OFF_SPEED))
    return opening


def _force_from(rise: float, slope: float, grip: GripForce, min_gain: float = 0.0) -> tuple[float, float]:
    """(force N, gain T/m) for a Bz ``rise`` T since the unloaded sticker and a slope ``slope``
    T per m of closing past the pinch: the sticker's share of the closing is
    ``1 / (1 + k_sticker / k_hand)`` at the compression that the rise gives; the gain at
    least ``min_gain`` (a soft object's body takes most of the closing, so its slope is low)."""
    d, f = grip.loading()
    k = np.gradient(f, d)
    delta = grip.compression(grip.force)
    gain = slope
    for _ in range(3):  # the stiffness depends on the compression the gain gives
        gain = max(slope * (1.0 + float(np.interp(delta, d, k)) / grip.hand_stiffness), min_gain)
        delta = max(rise / gain, 0.0)
    return float(np.interp(delta, d, f)), gain


@dataclass(frozen=True)
class _Estimate:
    force: float  #: N
    gain: float  #: T per m of the sticker's compression
    delta: float  #: the sticker's compression, m
    slope: float  #: T per m of closing past the pinch, and its sd
    sd: float


def _estimate(c: Closing, start: int, pinch_width: float, ref: float, n: int, grip: GripForce,
              noise_sd: float, min_gain: float = 0.0) -> _Estimate:
    """The grip now from the slope over the last ``FIT_TRAVEL`` past the pinch and the rise."""
    ws, ss = c.trace.w[start:], c.trace.s[start:]
    recent = ws <= ws[-1] + FIT_TRAVEL
    slope, sd = _gain(pinch_width - ws[recent], ss[recent], noise_sd)
    if not slope > SLOPE_SIGNIFICANCE * sd:
        return _Estimate(np.nan, np.nan, np.nan, slope, sd)
    rise = float(np.mean(ss[-n:])) - ref
    force, gain = _force_from(rise, slope, grip, min_gain)
    return _Estimate(force, gain, rise / gain, slope, sd)


def close_until_force(c: Closing, ref: float, pinch_width: float, touch_width: float, grip: GripForce,
                      n: int, stride: int, noise_sd: float, fallback_rise: float | None = None,
                      min_gain: float = 0.0) -> GripStop:
    """Close on from the pinch until the grip reaches ``grip.force``, then stop the fingers.

    An estimate counts only if the sticker's compression it implies is no more than the
    closing since ``touch_width`` (the sticker cannot be compressed more than the fingers
    closed on it); one that counts but is short of the target closes on (a soft object's
    body takes most of the closing). With none that counts by ``FALLBACK_TRAVEL * grip.travel()`` past the
    pinch, the fingers stop there, or, given ``fallback_rise``, once Bz has risen that much
    past ``ref`` (the fixed rule, so a soft object that gives no slope is still gripped as
    firmly as by it), at the latest where the nominal sticker and hand reach
    ``FALLBACK_LIMIT`` past the pinch.

    Args:
        c: the closing (the fingers still closing, past the pinch).
        ref: Bz of the unloaded sticker (at first contact or at the pinch), T.
        pinch_width: where the pinch was placed, m.
        touch_width: where the sticker was first touched (first contact or the pinch), m.
        grip: the target and the nominal mechanics.
        n: samples averaged for the present Bz.
        stride: test every ``stride``-th sample.
        noise_sd: Bz noise of one sample, T.
        fallback_rise: T, the fixed rise to fall back to (None: stop at ``FALLBACK_TRAVEL`` times the travel).
        min_gain: the least Bz per metre of the sticker's compression to assume, T/m (0: none);
            the fallback's rise is at least this gain times the nominal compression at the target.
    """
    start = int(np.searchsorted(-c.trace.w, -pinch_width, side="left"))
    k = 0
    end = TravelEnd(c.stop_at)
    while True:
        _, w = c.read()
        k += 1
        travel = pinch_width - w
        if end.reached(w):
            c.gripper.stop()
            where = "reached the closing's end" if w <= c.stop_at + 1e-6 else "the fingers stood still"
            return GripStop(np.nan, np.nan, f"{where} ({w * 1e3:.2f} mm) before {grip.force:.1f} N")
        if travel < grip.calibration_travel or k % stride:
            continue
        e = _estimate(c, start, pinch_width, ref, n, grip, noise_sd, min_gain)
        counts = bool(np.isfinite(e.force) and e.delta <= (touch_width - w) + CONSISTENCY)
        if counts and e.force >= grip.force:
            c.gripper.stop()
            how = f"Bz {e.gain * 1e3:.1f} uT per mm of the sticker's compression, from the closing past the pinch"
            if e.force > grip.force + BACK_OFF_OVER:
                opened = _back_off(c, grip, e, travel)
                return GripStop(grip.force, e.gain, f"grip {e.force:.2f} N when the pinch was found, eased "
                                f"to {grip.force:.1f} N by opening {opened * 1e3:.2f} mm ({how})")
            return GripStop(e.force, e.gain, f"grip {e.force:.2f} N ({how})")
        if travel >= FALLBACK_TRAVEL * grip.travel() and not counts:  # a soft object's body may take more closing
            why = (f"no consistent rise of Bz with the closing past the pinch (slope {e.slope * 1e3:.1f} "
                   f"+- {e.sd * 1e3:.1f} uT/mm)")
            if fallback_rise is None:
                c.gripper.stop()
                return GripStop(np.nan, np.nan, f"{why}: stopped {travel * 1e3:.2f} mm past it, {FALLBACK_TRAVEL:g} "
                                f"times where the nominal sticker reaches {grip.force:.1f} N")
            rise = max(fallback_rise, min_gain * grip.compression(grip.force))  # at least the floor's target
            if float(np.mean(c.trace.s[-n:])) - ref >= rise:
                c.gripper.stop()
                return GripStop(np.nan, np.nan, f"{why}: fell back to the fixed rule, stopped once Bz rose "
                                f"{rise * 1e6:.1f} uT, {travel * 1e3:.2f} mm past it")
            if travel >= grip.travel(FALLBACK_LIMIT):
                c.gripper.stop()
                return GripStop(np.nan, np.nan, f"{why}, and Bz never rose {rise * 1e6:.1f} uT: stopped "
                                f"{travel * 1e3:.2f} mm past it, where the nominal sticker reaches "
                                f"{FALLBACK_LIMIT:.0f} N")
