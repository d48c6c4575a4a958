"""Fingertip calibration: where the chip really sits in the fingertip pad.

`calibrate_fingertip(arm, mag, sticker)` localizes one sticker, holds the nominal chip at
one point beside it (two for a ring) and turns the pad about that point, then fits the
chip's offset and tilt in the pad frame (with their sds) jointly with the sticker, the
ambient fields, the chip's gains and every move's arm error. It returns a
`FingertipCalibration` (saved as a versioned file; its ``geometry()`` is what estimators
take), or raises `CalibrationError` if the data cannot support one. Targets: every offset
axis within ``OFFSET_TARGET`` (0.05 mm), every tilt component within ``TILT_TARGET``
(0.3 deg), in under 60 s of arm motion.

Modules: `calibration` (the result and its file), `plan` (where to hover, by the
Cramer-Rao sd), `hover` (the motion), `joint_fit` (the joint fit), `procedure`. Why so, and the
measured figures: docs/notes/design-calibrate.md.
"""

from .calibration import FingertipCalibration
from .hover import record
from .joint_fit import FingertipFit, fit
from .plan import (
    HoverPlan,
    HoverSd,
    corner_standoff,
    hover_rotations,
    plan_hover,
    poses_in,
    predicted_sd,
    predicted_sd_legs,
)
from .procedure import OFFSET_TARGET, TILT_TARGET, TIME_BUDGET, calibrate_fingertip

__all__ = ["OFFSET_TARGET", "TILT_TARGET", "TIME_BUDGET", "FingertipCalibration", "FingertipFit", "HoverPlan",
           "HoverSd", "calibrate_fingertip", "corner_standoff", "fit", "hover_rotations", "plan_hover",
           "poses_in", "predicted_sd", "predicted_sd_legs", "record"]
