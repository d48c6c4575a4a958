"""The grip force in the hand: the stand's fused estimate, with the hand's closing as the position.

:class:`HandForceEstimator` reads the grip of a rigid object from the fingertip's Bz and the
width the hand reports, with the sticker's stand calibration (its :class:`~.force.MotionCurves`).
Past the pinch the hand's closing goes into the sticker's compression ``d`` and the hand's own
deflection in series, ``closing = d + F(d) / k_hand``: the stand's curves are re-tabulated
against that closing (:func:`hand_curves`, per branch), so the fused estimator's position is
the closing itself. The unloaded sticker's contact position and the ambient are fitted from
the samples (the ambient profiled out, with a prior from the approach) while the fingers close
further than ever before (the first loading); the branch follows the hand's motion (closing:
loading). Between first contact and the pinch one finger pushes the
object across the table: if it was the bare finger, those samples are the sensing pad's
approach and are fitted too (the slope change at contact pins the contact and the ambient);
if it was the sensing finger, its sticker was pressed at the sliding force and only the
samples from the pinch on are used, with the Bz at first contact as the ambient's prior
(:func:`bare_finger_pushed` tells which). Why, and how close it lands (not yet within 0.5 N
after a sensing-finger push of a heavy object): docs/notes/2026-12-25-hand-force.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import CalibrationError, ConfigError
from .force import Branch, ForceCalibration, ForceEstimate, FusedForceEstimator, MotionCurves, _Candidates
from .force_calibration import contact_value
from .grip_stop import HAND_STIFFNESS

#: samples just before the pinch that stand for the sticker as the pinch left it
PRIOR_SAMPLES = 20
#: sd of the ambient's prior, T: Bz at first contact (the approach's quadratic over the
#: ``TOUCH_WINDOW`` of width before it) less the stand's (contact is placed to some
#: hundredths of a mm, the ambient drifts, the stand is not the hand)
PRIOR_SD = 0.5e-6
#: m of width
TOUCH_WINDOW = 0.3e-3
#: the largest sliding force a sensing-finger push is taken to press the sticker with, N: Bz at
#: the pinch more than its signal above the Bz at first contact means first contact was misplaced
#: (the ambient's prior is then the Bz at the pinch, less half that signal, with half as its sd)
PUSH_FORCE = 5.0
#: ...and when the pad's own approach is fitted with the contact (a bare-finger push), T
APPROACH_PRIOR_SD = 10e-6
#: samples this close to first contact or the pinch (m of width) do not tell who pushed
PUSH_MARGIN = 0.1e-3
#: half-width of the contact-position search, m of closing, about ``SEARCH_AHEAD`` wider than
#: the pinch (after a sensing-finger push the unloaded sticker would be touched wider than the
#: pinch by its compression at the sliding force; the pinch itself is placed to tenths of a mm)
SEARCH = 0.6e-3
#: m of width
SEARCH_AHEAD = 0.15e-3
#: grid spacing of the search, m
STEP = 2e-6
#: calibration meta that must match the hand's hardware
HARDWARE_KEYS = ("radius_mm", "thickness_mm", "sensor_settings")


def _series(b: Branch, hand_stiffness: float) -> Branch:
    """``b`` (force against compression) as force against the closing ``d + F / k``."""
    return Branch(b.signal + b.force / hand_stiffness, b.force, b.residual_sd)


def hand_curves(motion: MotionCurves, hand_stiffness: float = HAND_STIFFNESS) -> MotionCurves:
    """The stand's motion curves against the hand's closing past first contact, m.

    Force branches: ``closing = d + F(d) / hand_stiffness`` per branch. The signal: the
    same off contact (closing = pad travel), in contact at the loading branch's closing of
    each compression (the fit that uses it sees only the first closing). The blend travel
    after a reversal scales with the closing per compression at mid-range."""
    if not hand_stiffness > 0:
        raise ConfigError(f"hand_stiffness must be > 0 N/m; got {hand_stiffness}")
    lo = _series(motion.loading, hand_stiffness)
    un = _series(motion.unloading, hand_stiffness)
    x = motion.position
    inside = x > 0
    c = x.copy()
    c[inside] = x[inside] + motion.loading(x[inside]) / hand_stiffness
    mid = 0.5 * motion.loading.signal[-1]
    stretch = 1.0 + motion.loading.slope(mid) / hand_stiffness
    return MotionCurves(lo, un, c, motion.signal, motion.transition * stretch)


def bare_finger_pushed(motion: MotionCurves, widths, bz, first_contact_width: float,
                       pinch_width: float) -> bool:
    """True if the samples between first contact and the pinch are the sensing pad's
    approach to the sticker (the bare finger pushed the object onto it: Bz rises with the
    closing at least half as steeply as the stand's approach just before contact); False if
    they are flat (the sensing finger pushed the object, its sticker pressed at the sliding
    force) or too few to tell."""
    w, b = np.asarray(widths, float), np.asarray(bz, float)
    m = (w <= first_contact_width - PUSH_MARGIN) & (w >= pinch_width + PUSH_MARGIN)
    if m.sum() < 20:
        return False
    slope = -float(np.polyfit(w[m], b[m], 1)[0])  # T per m of closing
    k = motion.position <= 0
    near = k & (motion.position >= -PUSH_MARGIN * 2)
    if near.sum() < 2:
        return False
    stand = float(np.polyfit(motion.position[near], motion.signal[near], 1)[0])
    return slope >= 0.5 * stand


@dataclass(frozen=True)
class Hardware:
    """What a force calibration must have been made on: the sticker's radius and thickness, m,
    and the chip's settings as ``MLX90393Settings.describe()`` gives them."""

    radius: float
    thickness: float
    sensor_settings: str

    def expect(self) -> dict:
        return {"radius_mm": round(self.radius * 1e3, 9), "thickness_mm": round(self.thickness * 1e3, 9),
                "sensor_settings": self.sensor_settings}


def check_calibration(cal: ForceCalibration, hardware: Hardware | None) -> None:
    """CalibrationError unless ``cal`` has motion curves and was made on ``hardware`` (None: any)."""
    if cal.motion is None:
        raise CalibrationError("this force calibration has no motion curves (a version 1 file or one fitted "
                               "without the stand's positions): recalibrate on the stand")
    if hardware is None:
        return
    for k, v in hardware.expect().items():
        got = cal.meta.get(k)
        same = np.isclose(got, v) if isinstance(v, float) and isinstance(got, (int, float)) else got == v
        if not same:
            raise CalibrationError(f"force calibration [meta.{k}] is {got!r}, the hand has {v!r}: "
                                   "this calibration is for other hardware")


class HandForceEstimator:
    """The grip force, N, from the hand's width and Bz, sample by sample (module docstring).

    Args:
        calibration: the sticker's stand calibration (with motion curves).
        noise_sd: Bz noise of one sample, T.
        approach_widths, approach_bz: the closing's samples before the pinch (width m, Bz T):
            those between first contact and the pinch may be the pad's approach (module
            docstring); the ambient's prior is their Bz at first contact after a sensing-finger
            push, at the pinch (the last ``PRIOR_SAMPLES``) after a bare-finger push or when
            first contact was misplaced (``touch_consistent`` False).
        first_contact_width, pinch_width: where the grasp placed first contact and the pinch
            (both fingers on the object), m; NaN or None (no contact found) is refused.
        hardware: refuse a calibration made on other hardware (None: not checked).
        hand_stiffness: the hand's own, N/m, in series with the sticker.

    Attributes: ``bare_pushed`` (who pushed), ``touch_consistent``, ``curves`` (the hand's
    motion curves), ``ambient`` and ``contact_width`` (fitted so far).
    """

    def __init__(self, calibration: ForceCalibration, noise_sd: float, approach_widths, approach_bz,
                 first_contact_width: float | None, pinch_width: float | None, hardware: Hardware | None = None,
                 hand_stiffness: float = HAND_STIFFNESS):
        check_calibration(calibration, hardware)
        for name, v in (("first contact", first_contact_width), ("pinch", pinch_width)):
            if v is None or not np.isfinite(v) or v <= 0:
                raise ConfigError(f"the grasp's {name} width is {v!r}: no contact was found, so the grip "
                                  "force cannot be estimated (the hand's own force grasp was used)")
        bz, ws = np.asarray(approach_bz, float), np.asarray(approach_widths, float)
        if bz.ndim != 1 or bz.shape != ws.shape or len(bz) < PRIOR_SAMPLES or not (
                np.all(np.isfinite(bz)) and np.all(np.isfinite(ws))):
            raise ConfigError(f"approach_widths and approach_bz must be equal lists of at least {PRIOR_SAMPLES} "
                              f"finite samples (m, T) from before the pinch; got {ws.shape} and {bz.shape}")
        if not noise_sd > 0:
            raise ConfigError(f"noise_sd must be > 0 T; got {noise_sd}")
        assert calibration.motion is not None
        self.curves = hand_curves(calibration.motion, hand_stiffness)
        cal = ForceCalibration(self.curves.loading, self.curves.unloading, dict(calibration.meta), self.curves)
        assert first_contact_width is not None and pinch_width is not None
        self.pinch_width = float(pinch_width)
        self.bare_pushed = bare_finger_pushed(calibration.motion, ws, bz, float(first_contact_width),
                                              self.pinch_width)
        # Bz of the unloaded sticker: at the pinch after a bare-finger push (the approach then
        # pins the ambient anyway), else at first contact from the approach just before it
        at_pinch = float(np.mean(bz[-PRIOR_SAMPLES:]))
        s0 = float(self.curves.signal_at(0.0))
        self.touch_consistent = True
        if self.bare_pushed:  # the approach pins the ambient: the Bz at a misplaced pinch need not
            ambient, sd = at_pinch - s0, APPROACH_PRIOR_SD
        else:
            ambient, sd = contact_value(ws, bz, float(first_contact_width), TOUCH_WINDOW) - s0, PRIOR_SD
            # the sticker pressed at a plausible sliding force at the pinch, or first contact misplaced
            rise = at_pinch - (ambient + s0)
            span = float(calibration.motion.signal_at(_compression_at(calibration.motion, PUSH_FORCE))) - s0
            if not -PRIOR_SD * 3 <= rise <= span:
                self.touch_consistent = False
                ambient, sd = at_pinch - s0 - 0.5 * span, 0.5 * span
        self._fused = _FirstClosing(cal, float(noise_sd), ambient, search=SEARCH, step=STEP, ambient_sd=sd)
        self._fused.search_about(-(self.pinch_width + SEARCH_AHEAD))
        self._pinched = False
        if self.bare_pushed:  # the pad's own approach to the sticker: the slope change at contact
            for w, b in zip(ws, bz):
                if w <= first_contact_width - PUSH_MARGIN:
                    self._fused.update(-float(w), float(b))
        else:  # the sticker as the pinch left it: samples at the pinch width
            for b in bz[-PRIOR_SAMPLES:]:
                self._fused.update(-self.pinch_width, float(b))

    @property
    def ambient(self) -> float:
        """The ambient Bz fitted so far, T."""
        return self._fused.ambient_fit

    @property
    def contact_width(self) -> float:
        """The width at which the unloaded sticker would be first touched, fitted so far, m."""
        return -self._fused.contact_position

    def update(self, width: float, bz: float) -> ForceEstimate:
        """Take one sample (the hand's width m, Bz T); the grip estimate now. Samples wider
        than the pinch before the first at or past it are ignored (the estimate there is 0 N)."""
        if not (np.isfinite(width) and np.isfinite(bz)):
            raise ConfigError(f"width (m) and Bz (T) must be finite; got {width}, {bz}")
        if width > self.pinch_width and not self._pinched:
            return ForceEstimate(0.0, "loading", True, 0.0)
        self._pinched = True
        return self._fused.update(-float(width), float(bz))

    def run(self, widths, bz) -> np.ndarray:
        """Estimates, N, for a whole record of samples (a fresh estimator's view)."""
        return np.array([self.update(w, b).force_N for w, b in zip(widths, bz)])


def _compression_at(motion: MotionCurves, force: float) -> float:
    """Compression, m, at ``force`` N on the stand's loading branch."""
    b = motion.loading
    return float(np.interp(force, b.force, b.signal))


class _FirstClosing(FusedForceEstimator):
    """The fused estimator whose contact position and ambient are fitted only on samples
    closed further than ever before (the first loading: after an opening the closing maps
    to the compression by the other branch until the fingers pass their deepest closing)."""

    def reset(self) -> None:
        super().reset()
        self._deepest = -np.inf

    def search_about(self, position: float) -> None:
        """Search the contact position about ``position`` m (not about a guess from the signal)."""
        grid = position + np.arange(-self.search, self.search + self.step / 2, self.step)
        self._cand = _Candidates(grid, np.zeros(len(grid)), np.zeros(len(grid)))

    def _add(self, cand, p: float, y: float) -> None:
        if p >= self._deepest:
            self._deepest = p
            super()._add(cand, p, y)
